import json
import subprocess
import sys

import pytest

from lab.stream import corpus


def _run(*args):
    return subprocess.run([sys.executable, "-m", "cuecast", *args], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def score_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("stream") / "score.json"
    corpus.french_score(20, seed=21).save(str(p))
    return p


@pytest.mark.slow
def test_pack_then_unpack_gives_the_score_back(score_file, tmp_path):
    cs = tmp_path / "score.cs"
    r = _run("stream", "pack", str(score_file), "-o", str(cs), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["bytes"] == cs.stat().st_size
    r = _run("stream", "unpack", str(cs), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    src = json.loads(score_file.read_text("utf-8"))
    assert out["report"]["lost"] == 0
    assert [p["symbol"] for p in out["score"]["phonemes"]] == [p["symbol"] for p in src["phonemes"]]
    assert [(k["shape"], k["placement"]) for k in out["score"]["keys"]] == \
        [(k["shape"], k["placement"]) for k in src["keys"]]


@pytest.mark.slow
def test_stats_prints_the_four_figures(score_file):
    r = _run("stream", "stats", str(score_file), "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert {"k_bits_per_s", "syllables_per_s", "p_bits_per_s", "p_mae_mm"} <= set(d)
    assert 20 < d["k_bits_per_s"] < 150 and 3 < d["syllables_per_s"] < 8


@pytest.mark.slow
def test_a_bad_stream_file_is_an_error_without_traceback(tmp_path):
    r = _run("stream", "unpack", str(tmp_path / "missing.cs"))
    assert r.returncode == 2 and "Traceback" not in r.stderr and "missing.cs" in r.stderr
    bad = tmp_path / "bad.json"
    bad.write_text("{}", "utf-8")
    r = _run("stream", "pack", str(bad), "-o", str(tmp_path / "x.cs"))
    assert r.returncode == 2 and "Traceback" not in r.stderr


@pytest.mark.slow
def test_the_p_layer_travels_with_the_k_layer(score_file, tmp_path):
    pytest.importorskip("codec.synth")
    cs = tmp_path / "both.cs"
    r = _run("stream", "pack", str(score_file), "-o", str(cs), "--with-p", "--rate", "6000", "--json")
    if r.returncode == 2 and "synthesizer" in r.stderr:
        pytest.skip(r.stderr)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["p_packets"] > 0
    out = tmp_path / "track.npz"
    r = _run("stream", "unpack", str(cs), "--track-out", str(out))
    assert r.returncode == 0, r.stderr
    import numpy as np
    z = np.load(out)
    assert z["params"].shape[1] == 29 and int(z["fps"]) == 120 and not np.isnan(z["params"]).any()


@pytest.mark.slow
def test_unpacking_a_file_without_one_packet_is_an_error_not_an_empty_score(tmp_path):
    junk = tmp_path / "junk.cs"
    junk.write_bytes(bytes(range(256)) * 3)
    r = _run("stream", "unpack", str(junk), "--json")
    assert r.returncode == 2 and "junk.cs" in r.stderr and "not one cuecast packet" in r.stderr
    assert "Traceback" not in r.stderr and not r.stdout


@pytest.mark.slow
def test_writing_a_stream_or_a_score_onto_a_folder_is_one_line_and_leaves_no_part_file(score_file, tmp_path):
    (tmp_path / "d").mkdir()
    r = _run("stream", "pack", str(score_file), "-o", str(tmp_path / "d"))
    assert r.returncode == 2 and "is a folder" in r.stderr
    cs = tmp_path / "s.cs"
    assert _run("stream", "pack", str(score_file), "-o", str(cs)).returncode == 0
    r = _run("stream", "unpack", str(cs), "-o", str(tmp_path / "d"))
    assert r.returncode == 2 and "is a folder" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "s.cs"]


@pytest.mark.slow
def test_a_hostile_p_packet_is_refused_by_name_not_an_internal_error(score_file, tmp_path):
    # the negp.cs: a K stream and one valid P packet at time 0 whose first-frame field is 200
    import numpy as np
    from codec.score import Score
    from codec.stream import packet, player, scheduler
    cfg = player.PConfig(fps=120, window_frames=8, model_version=0)
    neg = packet.Packet(packet.T_P, 0, 0, player.encode_indices(np.zeros((8, 29), np.int64), cfg, 200))
    cs = tmp_path / "negp.cs"
    cs.write_bytes(scheduler.to_bytes(scheduler.build(Score.load(str(score_file)))) + neg.to_bytes())
    r = _run("stream", "unpack", str(cs), "--track-out", str(tmp_path / "t.npz"))
    assert r.returncode == 2, r.stderr
    assert "P first frame" in r.stderr and "negp.cs" in r.stderr and "internal" not in r.stderr
    assert not (tmp_path / "t.npz").exists()
    r = _run("stream", "unpack", str(cs), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["report"]["rejections"] == {}     # no P track asked: nothing decoded


@pytest.mark.slow
def test_require_mac_with_another_key_says_the_packets_were_refused_not_lost(score_file, tmp_path):
    pytest.importorskip("codec.synth")
    (tmp_path / "ours.key").write_bytes(b"the broadcaster's own key, 32 b.")
    (tmp_path / "theirs.key").write_bytes(b"somebody else's key, 32 bytes..")
    cs = tmp_path / "mac.cs"
    r = _run("stream", "pack", str(score_file), "-o", str(cs), "--with-p", "--rate", "6000",
             "--key", str(tmp_path / "ours.key"))
    if r.returncode == 2 and "synthesizer" in r.stderr:
        pytest.skip(r.stderr)
    assert r.returncode == 0, r.stderr
    args = ["stream", "unpack", str(cs), "--require-mac", "--key", str(tmp_path / "theirs.key")]
    r = _run(*args, "--json")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)["report"]
    assert rep["mac_rejected"] == rep["good"] > 0 and rep["lost"] == 0 and rep["p_lost"] == 0
    assert rep["mac_ok"] == 0 and rep["mac_failed"] > 0
    r = _run(*args)
    assert r.returncode == 0 and "refused for want of a valid MAC" in r.stdout and "0 lost" in r.stdout
    r = _run(*args, "--track-out", str(tmp_path / "t.npz"))
    assert r.returncode == 2 and "no P layer" not in r.stderr
    assert "MAC" in r.stderr and "refused" in r.stderr and not (tmp_path / "t.npz").exists()
    r = _run("stream", "unpack", str(cs), "--require-mac", "--key", str(tmp_path / "ours.key"),
             "--track-out", str(tmp_path / "t.npz"), "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["report"]["mac_rejected"] == 0
