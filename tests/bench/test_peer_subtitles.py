"""Other parsers' test files (pysrt 1.1.2's 11, webvtt-py 0.6.0's 38) through cuecast's front end: no
internal error, every refusal names the file, every word the peer reads cued or warned of.
``python -m bench peers`` runs them through ``cuecast cues`` and ``cuecast encode`` as well."""

import pytest

from bench import peer_subtitles as P

FILES = P.files()


def test_the_peers_files_are_all_here():
    assert len([f for f in FILES if "pysrt" in f.parent.name]) == 11
    assert len([f for f in FILES if "webvtt" in f.parent.name]) == 38


@pytest.mark.slow
@pytest.mark.parametrize("path", FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_nothing_the_peer_reads_is_lost_silently(path):
    got = P.read_by_front_end(path)
    assert got.internal_error is None
    if got.refusal:
        assert P.names_the_file(path, got.refusal), got.refusal
    peer = P.peer_captions(path)
    assert P.unaccounted(path, peer or [], got) == []
    if peer and not got.refusal:
        assert got.cues                     # a file the peer reads is read here too


def test_the_checker_finds_a_word_lost_silently():
    path = next(f for f in FILES if f.name == "capability_tester.srt")
    got = P.read_by_front_end(path)
    held = [c for c in got.cues if c.start_ms <= 52_501 < c.end_ms]
    assert len(held) == 1 and {"normal", "text"} <= held[0].words
    held[0].words -= {"normal", "text"}     # as cuecast did with "{normal text}" before
    missing = P.unaccounted(path, P.peer_captions(path), got)
    assert [(m["caption"], m["missing"]) for m in missing] == [(29, "normal text")]
