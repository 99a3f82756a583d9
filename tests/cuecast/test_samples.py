"""cuecast.material.programmes and `cuecast samples`: programmes a bench can trust."""

import json

import numpy as np
import pysrt
import pytest

from codec.probe import probe
from codec.mediaread import read_audio
from cuecast.cli import main
from cuecast.material.programmes import PROGRAMMES, mix

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("samples")
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["-q", "samples", "-o", str(out), "--only", "dialogue", "--only", "journal-ts",
                   "--size", "320x180", "--json"])
    assert rc == 0
    return out / "generated", json.loads(buf.getvalue())


def test_there_are_at_least_three_programmes_of_30_to_60_seconds():
    assert len(PROGRAMMES) >= 3
    assert all(30_000 <= p.duration_ms <= 60_000 for p in PROGRAMMES.values())
    kinds = {p.description for p in PROGRAMMES.values()}
    assert {"a newsreader over a music bed", "a two-voice dialogue", "music, silence and speech"} <= kinds
    voices = {ln.voice for p in PROGRAMMES.values() for ln in p.lines}
    rates = {ln.rate for p in PROGRAMMES.values() for ln in p.lines}
    assert len(voices) >= 5 and len(rates) >= 5


def test_the_command_reports_what_it_wrote(built):
    folder, report = built
    names = [s["name"] for s in report["samples"]]
    assert names == ["dialogue", "journal-ts"]
    for s in report["samples"]:
        for k in ("media", "srt", "truth"):
            assert (folder / s[k].split("/")[-1]).is_file()


def test_the_mp4_is_h264_and_aac_at_25_fps_with_a_subtitle_track(built):
    folder, _ = built
    info = probe(folder / "dialogue.mp4", scan=True)
    v, a = info.video_stream(0), info.audio_stream(0)
    assert (v.codec, v.frame_rate, v.width, v.height) == ("h264", 25, 320, 180)
    assert (a.codec, a.sample_rate, a.channels, a.language) == ("aac", 48000, 2, "fra")
    assert info.subtitles and info.subtitles[0].text
    assert abs(info.duration_ms - PROGRAMMES["dialogue"].duration_ms) <= 40


def test_the_transport_stream_has_mp2_two_languages_and_the_subtitles(built):
    folder, _ = built
    info = probe(folder / "journal-ts.ts", scan=True)
    assert info.format == "mpegts"
    assert [(a.codec, a.language) for a in info.audio] == [("mp2", "fra"), ("mp2", "eng")]
    # ffmpeg muxes SRT into MPEG-TS as a private data stream: it is there, and copied like any other
    assert info.subtitles or any(s.kind == "data" and s.packets for s in info.streams)


def test_the_subtitles_have_a_broadcasters_imperfections(built):
    folder, _ = built
    truth = json.loads((folder / "dialogue.truth.json").read_text(encoding="utf-8"))
    raw = (folder / "dialogue.srt").read_bytes()
    assert raw.startswith(b"\xef\xbb\xbf") and b"\r\n" in raw          # as Windows tools write it
    subs = pysrt.open(str(folder / "dialogue.srt"))
    texts = [s.text for s in subs]
    assert any(t.startswith("[Musique") for t in texts)                 # a hearing-impaired description
    assert any(t.startswith("<i>") for t in texts)                      # a voice off screen
    merged = [t for t in texts if t.count("- ") >= 2]
    assert merged                                                       # two speakers in one cue
    offs = []
    for s, c in zip(subs, truth["cues"]):
        assert s.start.ordinal == c["start_ms"]
        if c["utterances"]:
            u = truth["utterances"][c["utterances"][0]]
            offs.append(c["start_ms"] - u["start_ms"])
    offs = np.abs(offs)
    assert offs.max() <= 400 and np.mean(offs > 50) > 0.5                # loose, never wild


def test_the_truth_matches_the_sound(built):
    folder, _ = built
    truth = json.loads((folder / "dialogue.truth.json").read_text(encoding="utf-8"))
    a = read_audio(folder / "dialogue.mp4")
    x = a.samples.mean(axis=1)
    sr = a.sample_rate
    prev_end = 0
    for u in truth["utterances"]:
        assert u["start_ms"] >= prev_end
        ph = u["phonemes"]
        assert ph and ph[0][1] >= u["start_ms"] - 1 and ph[-1][2] <= u["end_ms"] + 1
        prev_end = u["end_ms"]
        speech = x[u["start_ms"] * sr // 1000:u["end_ms"] * sr // 1000]
        assert np.sqrt(np.mean(speech ** 2)) > 0.03                     # speech is loud where the truth says
    # before the first line there is only the music bed, well below the speech
    intro = x[: truth["utterances"][0]["start_ms"] * sr // 1000 - sr // 2]
    assert np.sqrt(np.mean(intro ** 2)) < 0.05
    assert {u["voice"] for u in truth["utterances"]} >= {"fr+f3", "fr+m1"}


def test_the_magazine_has_music_digital_silence_and_speech():
    p = PROGRAMMES["magazine"]
    tracks, utts = mix(p)
    x = tracks[0]
    (a, b), = p.silence
    assert np.all(x[a * 48 + 480:b * 48 - 480] == 0)
    music_only = x[1000 * 48:7000 * 48]
    assert np.sqrt(np.mean(music_only ** 2)) > 0.02
    assert utts[0].start_ms >= 8000 and any(u.start_ms > b for u in utts)


def test_an_unknown_programme_is_one_line_of_error_not_a_traceback(capsys):
    assert main(["samples", "--only", "telematin", "-o", "unused"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "telematin" in err and "journal" in err and "Traceback" not in err
