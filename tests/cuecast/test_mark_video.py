import json

import pytest

from cuecast.cli import main
from codec.videomark.synth import write_video


@pytest.mark.slow
def test_embed_video_then_detect_video_round_trips_the_payload(tmp_path, capsys):
    src, out = tmp_path / "in.mp4", tmp_path / "out.mp4"
    write_video(src, 640, 360, 25, 1, 1.0, encoder_args=("-c:v", "libx264", "-preset", "ultrafast", "-b:v", "3M"))
    pay, back, key = tmp_path / "p.bin", tmp_path / "back.bin", tmp_path / "key"
    pay.write_bytes(bytes(range(200)))
    key.write_bytes(b"0123456789abcdef-cli-key\n")
    assert main(["-q", "mark", "embed-video", str(src), str(out), "--payload", str(pay), "--key", str(key),
                 "--once", "--crf", "16", "--preset", "ultrafast", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["frames"] == 25 and rep["packets"] == 7 and rep["bitrate_bps"] == 6400
    assert main(["-q", "mark", "detect-video", str(out), "--key", str(key), "--out", str(back), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["distinct_packets"] == 7 and len(res["packet_list"]) == 7
    assert back.read_bytes() == pay.read_bytes()
    # without the key nothing is found, and the exit status says so
    assert main(["-q", "mark", "detect-video", str(out)]) == 1
    assert "0 packets" in capsys.readouterr().out


def test_detect_video_on_a_missing_file_is_one_line_without_traceback(tmp_path, capsys):
    assert main(["mark", "detect-video", str(tmp_path / "nope.mp4")]) == 2
    err = capsys.readouterr().err
    assert "nope.mp4" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_both_commands_have_help(capsys):
    for cmd in ("embed-video", "detect-video"):
        with pytest.raises(SystemExit) as e:
            main(["mark", cmd, "--help"])
        assert e.value.code == 0
        assert "--json" in capsys.readouterr().out


def test_embed_video_says_before_any_work_what_ffmpeg_would_fail_on(tmp_path, capsys):
    pay = tmp_path / "p.bin"
    pay.write_bytes(bytes(range(64)))
    odd = tmp_path / "odd.mkv"
    import subprocess
    from codec.media import ffmpeg_exe
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    "testsrc=size=321x181:rate=25:duration=0.4", "-c:v", "libx264", "-preset", "ultrafast",
                    "-pix_fmt", "yuv444p", str(odd)], check=True)
    good = tmp_path / "in.mp4"
    write_video(good, 320, 180, 25, 1, 1.0, encoder_args=("-c:v", "libx264", "-preset", "ultrafast"))
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size * 2 // 3])
    cases = [(odd, tmp_path / "o.mkv", "even width and height"), (good, tmp_path / "o.wav", "holds no picture"),
             (good, tmp_path / "no" / "o.mp4", "does not exist"), (cut, tmp_path / "o.mp4", "cut.mp4")]
    for src, out, words in cases:
        capsys.readouterr()
        assert main(["-q", "mark", "embed-video", str(src), str(out), "--payload", str(pay),
                     "--preset", "ultrafast"]) == 2
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err and "ffmpeg failed" not in err, err
        assert not out.exists()
