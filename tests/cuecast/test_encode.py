"""`cuecast encode`: what the subtitles lost is told on stderr; the subtitle encoding can be given."""

from __future__ import annotations

import pytest
import json
import subprocess

from codec.media import ffmpeg_exe
from cuecast.cli import main


def _programme(path, seconds: int = 5):
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    f"anoisesrc=color=pink:amplitude=0.2:duration={seconds}:sample_rate=48000", "-ac", "2",
                    "-c:a", "aac", "-b:a", "128k", str(path)], check=True)
    return path


@pytest.mark.slow
def test_encode_prints_every_subtitle_warning_and_the_cues_after_the_end(tmp_path, capsys):
    src = _programme(tmp_path / "prog.m4a")
    subs = tmp_path / "sous-titres.srt"
    subs.write_bytes("1\n00:00:00,500 --> 00:00:03,000\nÇa a été déjà.\n\n"
                     "2\n00:0x:03,000 --> 00:00:04,000\nUne heure illisible.\n\n"
                     "3\n00:00:08,000 --> 00:00:09,000\nAu revoir.\n".encode("cp1252"))
    # cue 1 starts 0.5 s in, before the carrier's first slot ends: allowed to go out uncued here
    assert main(["-q", "encode", str(src), "--subs", str(subs), "-o", str(tmp_path / "out.m4a"),
                 "--vad", "energy", "--allow-undelivered"]) == 0
    err = capsys.readouterr().err
    assert "Windows-1252" in err                                   # how the file was read
    assert "cue 2" in err and "illisible" in err                   # a cue skipped is never silent
    assert "after the end of the programme" in err and "Au revoir" in err
    assert "Traceback" not in err


@pytest.mark.slow
def test_encode_takes_the_subtitle_encoding_and_reports_warnings_in_its_json(tmp_path, capsys):
    src = _programme(tmp_path / "prog.m4a")
    subs = tmp_path / "s.srt"
    subs.write_bytes("1\n00:00:02,000 --> 00:00:04,500\nLe cœur a été déjà là.\n".encode("cp1252"))
    capsys.readouterr()
    assert main(["-q", "encode", str(src), "--subs", str(subs), "-o", str(tmp_path / "out.m4a"), "--vad", "energy",
                 "--encoding", "cp1252", "--score", str(tmp_path / "sent.json"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["warnings"] == []                                # given, not guessed: nothing to warn about
    sent = json.loads((tmp_path / "sent.json").read_text(encoding="utf-8"))
    assert sent["cues"][0]["text"] == "Le cœur a été déjà là."


def test_an_output_that_is_a_folder_is_refused_before_any_work(tmp_path, capsys):
    src = _programme(tmp_path / "prog.m4a", seconds=2)
    subs = tmp_path / "s.srt"
    subs.write_text("1\n00:00:00,500 --> 00:00:01,500\nBonjour.\n", encoding="utf-8")
    (tmp_path / "dir").mkdir()
    for extra in (["-o", str(tmp_path / "dir")], ["-o", str(tmp_path / "o.m4a"), "--score", str(tmp_path / "dir")]):
        assert main(["-q", "encode", str(src), "--subs", str(subs), *extra]) == 2
        err = capsys.readouterr().err
        assert "is a folder" in err and "internal error" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir", "prog.m4a", "s.srt"]


def test_an_unknown_video_preset_is_refused_before_any_work(tmp_path, capsys):
    assert main(["-q", "encode", str(tmp_path / "any.mp4"), "--subs", str(tmp_path / "s.srt"), "-o",
                 str(tmp_path / "o.mp4"), "--carriers", "audio,video", "--video-preset", "bogus"]) == 2
    err = capsys.readouterr().err
    assert "--video-preset bogus" in err and "veryfast" in err


def _quiet_programme(path, seconds: int = 6):
    """Digital silence: the audio carrier has no room for any cue."""
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    f"anullsrc=r=48000:cl=stereo:d={seconds}", "-c:a", "pcm_s16le", str(path)], check=True)
    return path


def _undelivered_case(tmp_path):
    src = _quiet_programme(tmp_path / "quiet.wav")
    subs = tmp_path / "s.srt"
    subs.write_text("1\n00:00:03,000 --> 00:00:04,500\nBonjour à tous.\n\n"
                    "2\n00:00:04,600 --> 00:00:05,800\nÀ demain.\n", encoding="utf-8")
    return src, subs


@pytest.mark.slow
def test_encode_exits_4_naming_every_undelivered_cue_and_its_time(tmp_path, capsys):
    from cuecast.commands.encode import UNDELIVERED
    src, subs = _undelivered_case(tmp_path)
    out = tmp_path / "out.wav"
    assert main(["-q", "encode", str(src), "--subs", str(subs), "-o", str(out), "--vad", "energy"]) == UNDELIVERED == 4
    err = capsys.readouterr().err
    assert "cue 1  00:00:03,000 --> 00:00:04,500  Bonjour à tous." in err
    assert "cue 2  00:00:04,600 --> 00:00:05,800" in err
    assert "--allow-undelivered" in err and "Traceback" not in err
    assert out.exists()                                             # written, but said loudly


@pytest.mark.slow
def test_encode_json_keeps_cues_undelivered_and_allow_undelivered_exits_0(tmp_path, capsys):
    src, subs = _undelivered_case(tmp_path)
    capsys.readouterr()
    assert main(["-q", "encode", str(src), "--subs", str(subs), "-o", str(tmp_path / "o.wav"), "--vad", "energy",
                 "--json"]) == 4
    cap = capsys.readouterr()
    report = json.loads(cap.out)
    assert report["cues_undelivered"] == [1, 2]
    assert [(c["index"], c["start_ms"], c["end_ms"]) for c in report["cues_undelivered_detail"]] == \
        [(1, 3000, 4500), (2, 4600, 5800)]
    assert "cue 1" in cap.err
    assert main(["-q", "encode", str(src), "--subs", str(subs), "-o", str(tmp_path / "o2.wav"), "--vad", "energy",
                 "--allow-undelivered"]) == 0
    assert "warning: 2 of 2 cues cannot be delivered" in capsys.readouterr().err


@pytest.mark.slow
def test_the_video_carrier_s_capacity_at_50_fps_is_mark_embed_video_s_one_packet_per_two_frames(tmp_path, capsys):
    # at 50 fps the video carrier sends one packet per 2 frames: encode said 12800 bit/s, embed-video 6400
    src = tmp_path / "p50.mkv"
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    "testsrc=size=320x180:rate=50:duration=3", "-f", "lavfi", "-i",
                    "anoisesrc=color=pink:amplitude=0.2:duration=3:sample_rate=48000", "-c:v", "libx264",
                    "-preset", "ultrafast", "-ac", "2", "-c:a", "aac", "-b:a", "128k", "-shortest", str(src)],
                   check=True)
    subs = tmp_path / "s.srt"
    subs.write_text("1\n00:00:01,000 --> 00:00:02,500\nBonjour à tous.\n", encoding="utf-8")
    capsys.readouterr()
    assert main(["-q", "encode", str(src), "--subs", str(subs), "-o", str(tmp_path / "out.mkv"), "--vad", "energy",
                 "--carriers", "audio,video", "--video-preset", "ultrafast", "--allow-undelivered", "--json"]) == 0
    video = json.loads(capsys.readouterr().out)["layers"]["video"]
    pay = tmp_path / "p.bin"
    pay.write_bytes(bytes(range(40)))
    assert main(["-q", "mark", "embed-video", str(src), str(tmp_path / "emb.mp4"), "--payload", str(pay),
                 "--once", "--preset", "ultrafast", "--json"]) == 0
    embed = json.loads(capsys.readouterr().out)
    assert video["repeat"] == embed["repeat"] == 2
    assert video["capacity_bps"] == embed["bitrate_bps"] == 32 * 8 * 50 // 2
