"""The broadcast subtitle formats (encoder/subformats.py), on files written from their specifications
(cuecast/material/subfiles.py), clean and with each defect a real file has."""

import re

import pytest

from codec.errors import SubtitleError
from cuecast.material.subfiles import DEFECTS, EXTENSIONS, SubCue, write
from encoder.subformats import sniff
from encoder.subtitles import read_subtitles
from encoder.textclean import clean_cue_text

CUES = [SubCue(1000, 3500, (("white", "Bonjour à tous et bienvenue."),)),
        SubCue(4000, 6500, (("yellow", "Où êtes-vous, Marie ?"), ("cyan", "Je suis là, Jean."))),
        SubCue(7000, 9000, (("cyan", "Il fera très beau demain."),)),
        SubCue(10000, 12000, (("yellow", "Merci, à ce soir."),)),
        SubCue(13000, 15000, (("white", "Le journal est terminé."),))]
#: how far a format's times may be from the ms written: its frames (STL 25 fps, SCC 29.97, MicroDVD 25)
TOLERANCE_MS = {"stl": 20, "ebu-tt": 20, "scc": 40, "microdvd": 40, "ass": 10}
FORMATS = list(EXTENSIONS)


def words(s: str) -> list[str]:
    return re.findall(r"[^\W\d_]+", s.lower())


def _file(tmp_path, fmt, defects=()):
    return write(fmt, CUES, tmp_path / f"prog{'-' + '-'.join(defects) if defects else ''}{EXTENSIONS[fmt]}", defects)


@pytest.mark.parametrize("fmt", FORMATS)
def test_if_every_format_is_read_with_its_words_times_and_speakers(tmp_path, fmt):
    f = _file(tmp_path, fmt)
    cues, warnings = read_subtitles(f.path)
    assert [words(clean_cue_text(c.text).text) for c in cues] == [words(c.text) for c in CUES]
    tol = TOLERANCE_MS.get(fmt, 1)
    assert all(abs(c.start_ms - t.start_ms) <= tol and abs(c.end_ms - t.end_ms) <= tol for c, t in zip(cues, CUES))
    two = clean_cue_text(cues[1].text)
    assert len(two.turns) == 2                               # the second speaker is a new turn (a pause)
    assert not any("Traceback" in w for w in warnings)
    if fmt == "microdvd":
        assert any("Windows-1252" in w for w in warnings)   # the writer's encoding, said
    elif fmt == "ebu-tt":
        assert any("10:00:00:00" in w for w in warnings)    # broadcast timecodes, said
    else:
        assert warnings == []


@pytest.mark.parametrize("fmt", ["stl", "ttml", "ebu-tt", "scc", "ass", "microdvd"])
def test_if_speaker_colours_are_kept_per_turn(tmp_path, fmt):
    cues, _ = read_subtitles(_file(tmp_path, fmt).path)
    sp = cues[1].speakers
    assert len(sp) == 2 and sp[0] != sp[1] and "yellow" in sp[0] and "cyan" in sp[1]
    assert "cyan" in cues[2].speakers[0]


@pytest.mark.parametrize("fmt, defect", [(f, d) for f in FORMATS for d in DEFECTS[f]])
def test_if_a_damaged_file_loses_no_text_silently_and_names_where(tmp_path, fmt, defect):
    f = _file(tmp_path, fmt, (defect,))
    name = f.path
    try:
        cues, warnings = read_subtitles(name)
    except SubtitleError as e:
        assert name in str(e) and re.search(r"line \d+|block|subtitle|\d\d:\d\d|section", str(e)), str(e)
        return
    said = " ".join([c.text for c in cues] + warnings).lower()
    for i, c in enumerate(CUES):
        if i in f.destroyed:
            continue                            # its text is gone from the file: a warning names its place
        lost = [w for w in words(c.text) if w not in said]
        assert not lost, f"{defect}: cue {i} lost {lost} silently"
    damaged = [c for i, c in enumerate(CUES) if i in f.damaged]
    if damaged:
        assert warnings, f"{defect}: damage without a warning"
        assert all(name in w for w in warnings)
        assert any(re.search(r"line \d+|block \d+|subtitle \d+|\d\d:\d\d:\d\d", w) for w in warnings), warnings


def test_if_an_stl_programme_start_timecode_is_taken_off(tmp_path):
    cues, warnings = read_subtitles(_file(tmp_path, "stl").path)
    assert cues[0].start_ms == 1000 and not warnings          # TCP 10:00:00:00, first cue at 10:00:01:00
    cues, warnings = read_subtitles(_file(tmp_path, "stl", ("wrong-tcp",)).path)
    assert cues[0].start_ms == 1000 and any("subtract 10 h" in w for w in warnings)


def test_if_an_stl_block_with_a_bad_timecode_is_named_with_its_text(tmp_path):
    cues, warnings = read_subtitles(_file(tmp_path, "stl", ("bad-timecode",)).path)
    assert len(cues) == len(CUES) - 1
    w = [x for x in warnings if "not a valid" in x]
    assert len(w) == 1 and "subtitle 3 (TTI block 3" in w[0] and "Il fera très beau demain." in w[0]


def test_if_a_cut_ttml_file_is_refused_naming_the_line(tmp_path):
    f = _file(tmp_path, "ttml", ("unclosed-tag",))
    with pytest.raises(SubtitleError, match=r"line 5, column \d+: not well-formed XML.*last text read"):
        read_subtitles(f.path)


def test_if_an_scc_caption_never_shown_is_named(tmp_path):
    cues, warnings = read_subtitles(_file(tmp_path, "scc", ("no-eoc",)).path)
    w = [x for x in warnings if "never shown" in x]
    assert len(cues) == len(CUES) - 1 and len(w) == 1 and "Il fera tr" in w[0] and re.search(r"line \d+", w[0])


def test_if_a_microdvd_file_is_read_at_the_programme_rate_when_it_names_none(tmp_path):
    f = _file(tmp_path, "microdvd", ("no-fps",))
    cues, warnings = read_subtitles(f.path, fps=25)
    assert cues[0].start_ms == 1000 and not any("names no frame rate" in w for w in warnings)
    cues, warnings = read_subtitles(f.path)
    assert any("names no frame rate" in w and "25 fps" in w for w in warnings)


@pytest.mark.parametrize("fmt", FORMATS)
def test_if_the_format_is_found_from_the_bytes_not_the_name(tmp_path, fmt):
    f = _file(tmp_path, fmt)
    data = open(f.path, "rb").read()
    assert sniff(data) == {"ebu-tt": "ttml", "srt": None, "vtt": None}.get(fmt, fmt)
    p = tmp_path / "renamed.txt"
    p.write_bytes(data)
    cues, _ = read_subtitles(str(p))
    assert len(cues) == len(CUES)
