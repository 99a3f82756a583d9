"""`cuecast mark embed`: never onto its input, OUT only when complete, clear errors for bad output paths."""

from __future__ import annotations

import hashlib

import numpy as np
import soundfile as sf

from cuecast.cli import main


def _wav(path, seconds=3, sr=48000):
    g = np.random.default_rng(2)
    sf.write(path, (0.1 * g.standard_normal((sr * seconds, 2))).astype(np.float32), sr, subtype="PCM_16")
    return path


def test_embed_refuses_to_write_over_its_input(tmp_path, capsys):
    src = _wav(tmp_path / "in.wav")
    before = hashlib.sha256(src.read_bytes()).hexdigest()
    for out in (src, tmp_path / "." / "in.wav"):
        assert main(["-q", "mark", "embed", str(src), str(out), "--random-bits", "40"]) == 2
        assert "input itself" in capsys.readouterr().err
    assert hashlib.sha256(src.read_bytes()).hexdigest() == before


def test_embed_to_a_missing_folder_or_an_unknown_extension_is_one_line_and_leaves_nothing(tmp_path, capsys):
    src = _wav(tmp_path / "in.wav")
    assert main(["-q", "mark", "embed", str(src), str(tmp_path / "no" / "out.wav"), "--random-bits", "40"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["-q", "mark", "embed", str(src), str(tmp_path / "out.xyz"), "--random-bits", "40"]) == 2
    err = capsys.readouterr().err
    assert "out.xyz" in err and ".wav" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.wav"]          # no part file left behind
    assert main(["-q", "mark", "embed", str(src), str(tmp_path / "out.flac"), "--random-bits", "40"]) == 0
    assert sf.info(str(tmp_path / "out.flac")).format == "FLAC"
