import pytest
import json
import subprocess
import sys


def _run(*args):
    return subprocess.run([sys.executable, "-m", "cuecast.cli", *args], capture_output=True, text=True, timeout=120)


@pytest.mark.slow
def test_models_commands_have_help():
    for sub in ("train", "evaluate", "corpus"):
        r = _run("models", sub, "--help")
        assert r.returncode == 0 and "usage" in r.stdout


@pytest.mark.slow
def test_training_from_a_folder_without_c3d_is_a_clear_error(tmp_path):
    r = _run("models", "train", "--c3d", str(tmp_path), "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and "no .c3d files" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_train_from_c3d_recordings_written_by_models_corpus(tmp_path):
    r = _run("models", "corpus", str(tmp_path / "c3d"), "--which", "1,3", "--sentences", "0:2")
    assert r.returncode == 0, r.stderr
    assert len(list((tmp_path / "c3d").glob("*.c3d"))) == 4
    r = _run("models", "train", "--c3d", str(tmp_path / "c3d"), "--out", str(tmp_path / "m"), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["n_hand_train"] > 50 and (tmp_path / "m" / "cuer.onnx").is_file()
