"""`cuecast cues`: the interface scripts read (JSON shapes), the table, the errors."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from cuecast.cli import main

SAMPLE = Path(__file__).resolve().parents[2] / "samples" / "journal.srt"

SRT = """1
00:00:01,000 --> 00:00:02,500
<i>Bonjour</i> à tous.

2
00:00:02,400 --> 00:00:04,000
[Musique]

3
00:00:04,100 --> 00:00:04,100
Il est 21h30.
"""


def run(argv, capsys):
    status = main(argv)
    out = capsys.readouterr()
    return status, out.out, out.err


def test_text_json_has_the_documented_key_objects(capsys):
    status, out, _ = run(["cues", "--json", "bonjour"], capsys)
    assert status == 0
    d = json.loads(out)
    assert d["keys"][0] == {"shape": 4, "placement": 2, "phonemes": ["b", "ɔ̃"], "word": "bonjour", "kind": "CV",
                            "position": 0, "group": 0, "word_index": 0}
    assert [(k["shape"], k["placement"]) for k in d["keys"]] == [(4, 2), (1, 3), (3, 1)]


def test_subtitle_json_has_cues_and_warnings(tmp_path, capsys):
    p = tmp_path / "journal.srt"
    p.write_text(SRT, encoding="utf-8")
    status, out, _ = run(["cues", "--json", "--subs", str(p)], capsys)
    assert status == 0
    d = json.loads(out)
    assert [c["index"] for c in d["cues"]] == [1, 2, 3]
    c1 = d["cues"][0]
    assert (c1["start_ms"], c1["end_ms"], c1["text"]) == (1000, 2400, "Bonjour à tous.")
    assert c1["keys"][0]["kind"] == "CV" and set(c1["keys"][0]) >= {"shape", "placement", "phonemes", "word", "kind"}
    assert d["cues"][1]["keys"] == [] and d["cues"][1]["events"][0]["text"] == "[Musique]"
    assert any("overlaps" in w for w in d["warnings"]) and any("zero duration" in w for w in d["warnings"])


def test_the_readable_table_shows_keys_and_phonemes(capsys):
    status, out, _ = run(["cues", "--flags", "Les amis, 3,5 %"], capsys)
    assert status == 0
    assert "6/5" in out and "z a" in out and "rest" in out
    assert "expanded-number" in out


def test_a_lexicon_option_overrides_espeak(tmp_path, capsys):
    lex = tmp_path / "lex.tsv"
    lex.write_text("zorglub\tzɔʁɡlyb\n", encoding="utf-8")
    _, out, _ = run(["cues", "--json", "--lexicon", str(lex), "zorglub"], capsys)
    assert [k["phonemes"] for k in json.loads(out)["keys"]] == [["z", "ɔ"], ["ʁ"], ["ɡ"], ["l", "y"], ["b"]]


@pytest.mark.parametrize("argv,message", [
    (["cues"], "give either TEXT or --subs FILE"),
    (["cues", "texte", "--subs", "x.srt"], "give either TEXT or --subs FILE"),
    (["cues", "--subs", "/nonexistent/x.srt"], "x.srt: cannot open"),
    (["cues", "journal.srt"], "use `cuecast cues --subs journal.srt`"),
])
def test_bad_input_is_one_clear_line_and_status_2(argv, message, capsys):
    status, out, err = run(argv, capsys)
    assert status == 2 and message in err and "Traceback" not in err


def test_a_binary_file_is_refused_without_a_traceback(tmp_path, capsys):
    p = tmp_path / "garbage.bin"
    p.write_bytes(bytes(range(256)) * 20)
    status, _, err = run(["cues", "--subs", str(p)], capsys)
    assert status == 2 and "garbage.bin" in err and "Traceback" not in err


def test_help_and_python_dash_m_encoder_work():
    r = subprocess.run([sys.executable, "-m", "encoder", "cues", "--help"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and "--subs" in r.stdout and "--lexicon" in r.stdout and "--json" in r.stdout


def test_cues_of_the_bundled_sample_print_as_a_table(capsys):
    status, out, _ = run(["cues", "--subs", str(SAMPLE)], capsys)
    assert status == 0
    assert "#2" in out and "[music] [Musique]" in out and "runs on into the next cue" in out
    assert out.strip().splitlines()[-1].startswith("20 cues,")


def test_the_bundled_sample_has_the_imperfections_it_is_for():
    from encoder.frontend import analyze_subtitles
    an = analyze_subtitles(str(SAMPLE))
    w = " ".join(an.warnings)
    assert "overlaps" in w and "zero duration" in w and "no blank line" in w and "empty cue" in w
    kinds = {e.kind for c in an.cues for e in c.events}
    assert kinds == {"music", "non-speech"}
    assert any(c.joins_next for c in an.cues)
    assert sum(1 for c in an.cues if c.keys) >= 15


def test_the_table_shows_the_hours_of_a_cue_past_the_first_hour(tmp_path, capsys):
    p = tmp_path / "long.srt"
    p.write_text("1\n01:59:59,000 --> 02:00:02,500\nBonjour.\n\n2\n00:00:01,000 --> 00:00:02,000\nSalut.\n",
                 encoding="utf-8")
    status, out, _ = run(["cues", "--subs", str(p)], capsys)
    assert status == 0
    assert "#1  1:59:59.000 → 2:00:02.500" in out and "#2  00:01.000 → 00:02.000" in out
