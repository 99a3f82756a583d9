import pytest
import json

import soundfile as sf

from cuecast.cli import main
from cuecast.material.music import music


def _wav(tmp_path, name="in.wav", ms=4000, sr=48000):
    p = tmp_path / name
    sf.write(p, music(ms, sr, "pop", seed=5), sr, subtype="PCM_16")
    return p


@pytest.mark.slow
def test_embed_then_detect_round_trips_a_payload_file(tmp_path, capsys):
    src = _wav(tmp_path)
    payload = tmp_path / "payload.bin"
    payload.write_bytes(bytes(range(60)))
    out = tmp_path / "out.wav"
    assert main(["mark", "embed", str(src), str(out), "--payload", str(payload), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["bytes"] == 60 and len(res["frames"]) == 3
    assert main(["mark", "detect", str(out), "--json"]) == 0
    det = json.loads(capsys.readouterr().out)
    assert bytes.fromhex(det["payload_hex"]) == bytes(range(60))
    data = [f for f in det["frames"] if not f["beacon"]]
    assert [f["start_sample"] for f in data] == [f["start_sample"] for f in res["frames"]]
    # the slot after the payload holds a beacon (a frame of zero bytes)
    assert [f["bytes"] for f in det["frames"] if f["beacon"]] == [0] * (len(det["frames"]) - len(data))
    assert all({"time_ms", "sync_score", "error_estimate"} <= set(f) for f in det["frames"])


@pytest.mark.slow
def test_random_bits_and_a_key_file(tmp_path, capsys):
    src = _wav(tmp_path)
    key = tmp_path / "k.key"
    key.write_bytes(b"0123456789abcdef0123")
    out = tmp_path / "out.wav"
    assert main(["mark", "embed", str(src), str(out), "--random-bits", "300", "--key", str(key), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["bytes"] == 38
    assert main(["mark", "detect", str(out), "--key", str(key), "--json"]) == 0
    det = json.loads(capsys.readouterr().out)
    assert det["payload_hex"] == "".join(f["payload_hex"] for f in res["frames"])
    # without the key: nothing, exit status 1
    assert main(["mark", "detect", str(out)]) == 1
    assert "no watermark frame found" in capsys.readouterr().out


@pytest.mark.slow
def test_capacity_reports_a_profile(tmp_path, capsys):
    src = _wav(tmp_path, ms=3000)
    assert main(["mark", "capacity", str(src), "--json"]) == 0
    cap = json.loads(capsys.readouterr().out)
    assert cap["frames"] == 3 and cap["payload_bytes_per_frame"] == 28
    assert len(cap["per_second_bps"]) == 3


def test_errors_are_one_line_without_traceback(tmp_path, capsys):
    assert main(["mark", "detect", str(tmp_path / "missing.wav")]) == 2
    err = capsys.readouterr().err
    assert "missing.wav" in err and "Traceback" not in err
    bad = tmp_path / "bad.wav"
    bad.write_bytes(b"not audio at all")
    assert main(["mark", "capacity", str(bad)]) == 2
    assert "cannot read the audio" in capsys.readouterr().err
    src = _wav(tmp_path, ms=2000)
    big = tmp_path / "big.bin"
    big.write_bytes(b"x" * 5000)
    assert main(["mark", "embed", str(src), str(tmp_path / "o.wav"), "--payload", str(big)]) == 2
    assert "carries 56 bytes, not 5000" in capsys.readouterr().err
