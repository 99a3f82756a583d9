"""encoder.batch.manifest: CSV and JSON lines, relative paths, options, errors that name the line."""

from __future__ import annotations

import pytest

from codec.errors import InputError
from encoder.batch.manifest import parse, read
from encoder.pipeline import WINDOW_MS


def test_a_csv_manifest_gives_one_entry_per_line_with_paths_from_the_manifest_folder(tmp_path):
    text = ("# the evening's programmes\n"
            "programme,subtitles,carriers,timing\n"
            "news/journal.mp4,news/journal.srt,,\n"
            "\n"
            "/abs/film.mkv,,audio;video,attina\n")
    a, b = parse(text, tmp_path / "m.csv")
    assert a.line == 3 and a.name == "journal" and a.programme == str(tmp_path / "news/journal.mp4")
    assert a.subtitles == str(tmp_path / "news/journal.srt") and a.output == "journal.cs.mp4"
    assert a.options == {"carriers": "audio", "timing": "gibert2005", "window_ms": WINDOW_MS,
                         "video_preset": None, "audio_track": 0, "subtitle_track": 0}
    assert b.line == 5 and b.subtitles is None and b.output == "film.cs.mkv"
    assert b.options["carriers"] == "audio,video" and b.options["timing"] == "attina"


def test_json_lines_give_the_same_entries_as_the_csv(tmp_path):
    csv_text = "programme,subtitles,name,output,window_ms\na.mp4,a.srt,first,x/one.mp4,1500\n"
    jl = '{"programme": "a.mp4", "subtitles": "a.srt", "name": "first", "output": "x/one.mp4", "window_ms": 1500}\n'
    (c,), (j,) = parse(csv_text, tmp_path / "m.csv"), parse(jl, tmp_path / "m.jsonl")
    assert c.to_json() | {"line": 0} == j.to_json() | {"line": 0}
    assert c.line == 2 and j.line == 1 and j.options["window_ms"] == 1500


@pytest.mark.parametrize("text, match", [
    ("programme,subtitles\na.mp4,a.srt\n,b.srt\n", r"m\.csv line 3: no programme"),
    ("programme,subs\na.mp4,a.srt\n", r"line 1: unknown column 'subs'"),
    ("file,subtitles\na.mp4,a.srt\n", r"line 1: the first line must name the columns"),
    ("programme,subtitles,carriers\na.mp4,a.srt,video\n", r"line 2: carriers 'video'"),
    ("programme,subtitles,timing\na.mp4,a.srt,fast\n", r"line 2: timing 'fast'"),
    ("programme,subtitles,window_ms\na.mp4,a.srt,2s\n", r"line 2: window_ms '2s' is not a whole number"),
    ("programme,subtitles,window_ms\na.mp4,a.srt,50\n", r"line 2: window_ms 50 is out of range"),
    ("programme,subtitles,output\na.mp4,a.srt,../up.mp4\n", r"line 2: output '../up.mp4' must be a file name"),
    ("programme,subtitles\na.mp4,a.srt,extra\n", r"line 2: 3 values for 2 columns"),
    ("programme,subtitles\nd1/a.mp4,a.srt\nd2/a.mp4,b.srt\n", r"line 3: the name 'a' is already used on line 2"),
    ("programme,name,output\na.mp4,a,x.mp4\nb.mp4,b,X.mp4\n", r"line 3: the output 'X.mp4' is already written by line 2"),
    ('{"programme": "a.mp4"}\n{"programme": "b.mp4",}\n', r"m\.csv line 2: not a JSON object"),
    ('{"programme": "a.mp4", "carrier": "audio"}\n', r"line 1: unknown field 'carrier'"),
    ("# nothing here\n\n", r"no programme in the manifest"),
])
def test_a_bad_manifest_is_refused_naming_the_line_and_what_to_do(tmp_path, text, match):
    with pytest.raises(InputError, match=match):
        parse(text, tmp_path / "m.csv")


def test_read_refuses_a_missing_or_non_utf8_manifest(tmp_path):
    with pytest.raises(InputError, match="no such manifest"):
        read(tmp_path / "none.csv")
    p = tmp_path / "latin1.csv"
    p.write_bytes("programme,subtitles\né.mp4,é.srt\n".encode("latin-1"))
    with pytest.raises(InputError, match="not UTF-8"):
        read(p)
