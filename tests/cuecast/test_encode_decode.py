"""`cuecast encode` and `cuecast decode`: the round trip through a broadcast transcode, and bad input.

One short generated programme (11 s, 320x180: French speech from espeak-ng
over a music bed, subtitles with loose timing and a [Musique] cue), marked
with both carriers, then the whole file transcoded by ffmpeg to AAC 128 kbit/s
and H.264 2 Mbit/s, then decoded: the keys and their times must come back.
The bench (`python -m bench mainjob`) does the same on every sample.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import subprocess

import pytest

from codec.media import ffmpeg_exe
from codec.probe import probe
from codec.score import Score
from cuecast.cli import main

pytestmark = pytest.mark.slow

FIELDS = ("shape_onset_ms", "shape_target_ms", "shape_offset_ms",
          "placement_onset_ms", "placement_target_ms", "placement_offset_ms")


def key_agreement(sent: Score, got: Score) -> tuple[float, int, int]:
    """(share of the sent keys decoded identically in order, matched keys, worst time error ms)."""
    a = [(k.shape, k.placement, k.kind) for k in sent.keys]
    b = [(k.shape, k.placement, k.kind) for k in got.keys]
    sm = difflib.SequenceMatcher(a=a, b=b, autojunk=False)
    worst, n = 0, 0
    for bl in sm.get_matching_blocks():
        for i in range(bl.size):
            x, y = sent.keys[bl.a + i], got.keys[bl.b + i]
            worst = max([worst] + [abs(getattr(x, f) - getattr(y, f)) for f in FIELDS])
            n += 1
    return n / max(1, len(a)), n, worst


def _sha(p) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def programme(tmp_path_factory):
    from cuecast.demo import short_programme
    from cuecast.material import programmes
    d = tmp_path_factory.mktemp("prog")
    programmes.PROGRAMMES["t11"] = short_programme("t11", 11, 2)
    try:
        s = programmes.build("t11", d, size=(320, 180))
    finally:
        programmes.PROGRAMMES.pop("t11", None)
    return s


def _run_json(args, capsys) -> dict:
    capsys.readouterr()
    assert main(["-q", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_round_trip_through_a_broadcast_transcode_gives_back_the_keys_and_their_times(programme, tmp_path, capsys):
    src, subs = programme.media, programme.srt
    before = _sha(src)
    marked = tmp_path / "t11.cs.mp4"
    enc = _run_json(["encode", str(src), "--subs", str(subs), "-o", str(marked), "--carriers", "audio,video",
                     "--video-preset", "ultrafast", "--score", str(tmp_path / "sent.json")], capsys)
    assert _sha(src) == before                                    # the input is never modified
    assert enc["keys"] > 20 and enc["cues"] >= 3
    assert enc["layers"]["video"]["P"]["bits_per_s"] > 500
    assert set(enc["seconds"]) >= {"probe", "score", "capacity", "mark_and_write", "total"}
    sent = Score.load(tmp_path / "sent.json")
    assert len(sent.keys) == enc["keys"]
    a, b = probe(src, scan=True), probe(marked, scan=True)
    assert [s.kind for s in a.streams] == [s.kind for s in b.streams]
    assert abs(a.duration_ms - b.duration_ms) <= 40
    tx = tmp_path / "t11.tx.mp4"
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-i", str(marked), "-c:a", "aac",
                    "-b:a", "128k", "-c:v", "libx264", "-b:v", "2M", "-preset", "veryfast", str(tx)], check=True)
    cued = tmp_path / "t11.cued.mp4"
    dec = _run_json(["decode", str(tx), "-o", str(cued), "--score", str(tmp_path / "got.json"),
                     "--c3d", str(tmp_path / "cuer.c3d")], capsys)
    assert dec["layers_seen"] == ["K", "P"] and dec["cuer_from"] == "P layer"
    got = Score.load(tmp_path / "got.json")
    share, n, worst = key_agreement(sent, got)
    assert share >= 0.995, (share, n, len(sent.keys))
    assert worst <= 40
    info = probe(cued, scan=True)
    assert info.video_stream().frames == probe(tx, scan=True).video_stream().frames
    from codec.videomark.io import detect_file
    assert dec["overlay"]["band_hidden_lines"] > 0 and not detect_file(cued)   # the viewer sees no dashes
    from codec.cuer import c3d_io
    mk, labels, rate = c3d_io.read(tmp_path / "cuer.c3d")
    assert mk.shape[1:] == (113, 3) and rate == 25


def test_audio_carrier_alone_round_trips_the_keys_and_the_cuer_is_resynthesized(programme, tmp_path, capsys):
    src, subs = programme.media, programme.srt
    marked = tmp_path / "a.cs.mp4"
    enc = _run_json(["encode", str(src), "--subs", str(subs), "-o", str(marked),
                     "--score", str(tmp_path / "sent.json")], capsys)
    assert "video" not in enc["layers"] and not enc["cues_undelivered"]
    # the picture is copied untouched
    a = [(p.pts, bytes(p)) for p in _packets(src, "video")]
    assert a == [(p.pts, bytes(p)) for p in _packets(marked, "video")]
    tx = tmp_path / "a.tx.mp4"
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-i", str(marked), "-c:a", "aac",
                    "-b:a", "128k", "-c:v", "copy", str(tx)], check=True)
    dec = _run_json(["decode", str(tx), "--score", str(tmp_path / "got.json")], capsys)
    assert dec["layers_seen"] == ["K"] and dec["cuer_from"].startswith("resynthesized")
    assert dec["carriers"]["video"]["frames"] == 0
    share, n, worst = key_agreement(Score.load(tmp_path / "sent.json"), Score.load(tmp_path / "got.json"))
    assert share >= 0.995 and worst <= 40, (share, worst)


def _packets(path, kind):
    import av
    with av.open(str(path)) as c:
        s = c.streams.video[0] if kind == "video" else c.streams.audio[0]
        return [p for p in c.demux(s) if p.size]


def test_wrong_key_unmarked_input_and_broken_subtitles_are_one_line_errors_with_no_output(programme, tmp_path,
                                                                                          capsys):
    src, subs = programme.media, programme.srt
    key = tmp_path / "other.key"
    key.write_bytes(b"not the broadcaster's key, 32 bytes")
    out = tmp_path / "x.mp4"
    assert main(["-q", "decode", str(src), "-o", str(out)]) == 2            # never marked
    err = capsys.readouterr().err
    assert "not marked" in err and "Traceback" not in err
    bad = tmp_path / "bad.srt"
    bad.write_text("Bonjour\nce ne sont pas des sous-titres\n", encoding="utf-8")
    assert main(["-q", "encode", str(src), "--subs", str(bad), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "bad.srt" in err and "Traceback" not in err
    assert main(["-q", "encode", str(src), "--subs", str(subs), "-o", str(src)]) == 2   # onto its input
    assert "input" in capsys.readouterr().err
    marked = tmp_path / "m.mp4"
    assert main(["-q", "encode", str(src), "--subs", str(subs), "-o", str(marked), "--key", str(key)]) == 0
    capsys.readouterr()
    assert main(["-q", "decode", str(marked), "-o", str(out)]) == 2          # default key: no stream
    assert "another key" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob("*.part*"))


@pytest.mark.slow
def test_require_mac_decodes_a_programme_marked_with_a_mac_and_refuses_one_without_by_name(programme, tmp_path,
                                                                                          capsys):
    src, subs = programme.media, programme.srt
    for mac in (True, False):
        marked = tmp_path / f"m{mac}.mp4"
        enc = _run_json(["encode", str(src), "--subs", str(subs), "-o", str(marked),
                         "--score", str(tmp_path / "sent.json")] + (["--mac"] if mac else []), capsys)
        dec = _run_json(["decode", str(marked), "--require-mac", "--score", str(tmp_path / "got.json")], capsys)
        k = dec["K"]
        assert k["lost"] == 0
        if mac:
            assert k["mac_rejected"] == 0 and k["mac_groups"]["ok"] > 0 and dec["keys"] == enc["keys"]
        else:
            assert k["mac_rejected"] == k["good"] + k["repaired"] > 0 and dec["keys"] == 0
            assert any("refused for want of a valid MAC" in w and "without --mac" in w for w in dec["warnings"])
