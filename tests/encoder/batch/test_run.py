"""encoder.batch.run on a local Dask cluster of two workers (loopback): a worker is killed mid-batch,
every programme still ends encoded and verified; a failing programme is reported and does not stop the
batch; a rerun skips what is done and verified; `cuecast batch` prints the summary."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time

import pytest

from codec.media import ffmpeg_exe
from cuecast.cli import main
from encoder.batch import local_cluster, read, run_batch, write_summary
from encoder.batch.record import sha256, sidecar_path

pytestmark = pytest.mark.slow


def derive(src, dst, audio_filter: str) -> None:
    """DST: SRC with its sound changed by an ffmpeg filter (picture copied) — another programme."""
    r = subprocess.run([ffmpeg_exe(), "-v", "error", "-y", "-i", str(src), "-map", "0", "-c:v", "copy",
                        "-af", audio_filter, "-c:a", "aac", "-b:a", "128k", str(dst)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


@pytest.fixture(scope="module")
def catalogue(tiny, tmp_path_factory):
    """A manifest of four programmes (two generated, two derived from them by changing their sound)
    and one whose subtitles are missing."""
    d = tmp_path_factory.mktemp("catalogue")
    one, two = tiny["one"], tiny["two"]
    derive(one.media, d / "one-quiet.mp4", "volume=-5dB,highpass=f=120")
    derive(two.media, d / "two-late.mp4", "adelay=300:all=1,atrim=0:10")
    (d / "m.csv").write_text(
        "programme,subtitles,name\n"
        f"{two.media},{two.srt},two\n"
        f"{one.media},{one.srt},one\n"
        f"one-quiet.mp4,{one.srt},one-quiet\n"
        f"two-late.mp4,{two.srt},two-late\n"
        f"{one.media},gone.srt,no-subtitles\n", encoding="utf-8")
    return d / "m.csv"


def test_a_batch_survives_a_worker_killed_mid_batch_and_a_rerun_skips_what_is_done(catalogue, tmp_path, capsys):
    from distributed import Client
    entries = read(catalogue)
    out = tmp_path / "cued"
    with local_cluster(2) as cluster, Client(cluster) as client:
        pids = client.run(os.getpid)
        box, seen = [], []
        th = threading.Thread(target=lambda: box.append(run_batch(entries, out, client, retries=1,
                                                                 progress=lambda *a: seen.append(a))))
        th.start()
        victim, busy_since, t0 = None, {}, time.monotonic()
        while victim is None and time.monotonic() - t0 < 120 and th.is_alive():
            for addr, keys in client.processing().items():
                if keys:
                    busy_since.setdefault((addr, keys[0]), time.monotonic())
                    if time.monotonic() - busy_since[(addr, keys[0])] > 2.0:     # mid-encode
                        victim = addr, keys[0]
                        break
            time.sleep(0.1)
        assert victim is not None, "no worker was ever busy"
        os.kill(pids[victim[0]], signal.SIGKILL)
        th.join(timeout=300)
        assert not th.is_alive()
        s = box[0]
        by = {r["name"]: r for r in s["results"]}
        assert [r["name"] for r in s["results"]] == [e.name for e in entries]
        assert len(seen) == 5 and seen[-1][:2] == (5, 5)
        for name in ("two", "one", "one-quiet", "two-late"):
            r = by[name]
            assert r["status"] == "encoded", r
            assert r["verified"]["ok"] and r["verified"]["keys_matching"] == r["figures"]["keys"] > 10
            f = out / r["output"]
            assert f.is_file() and sha256(f) == r["output_sha256"]
            assert json.loads(sidecar_path(f).read_text())["verified"]["ok"]
        killed = max((n for n in by if victim[1].startswith(f"cuecast-{n}-")), key=len)   # "two" is a prefix of "two-late"
        assert by[killed]["status"] == "encoded" and by[killed]["worker"] != victim[0]   # finished elsewhere
        assert by["no-subtitles"]["status"] == "failed" and "gone.srt" in by["no-subtitles"]["reason"]
        assert (s["encoded"], s["failed"], s["skipped"]) == (4, 1, 0)
        assert s["programme_hours_encoded"] == pytest.approx(32 / 3600, abs=1e-3)
        assert not [p for p in out.iterdir() if ".part" in p.name]                # no half-written file
        j, m = write_summary(s, out)
        assert json.loads(j.read_text())["encoded"] == 4 and "| two-late | encoded |" in m.read_text()

        before = {p.name: p.stat().st_mtime_ns for p in out.glob("*.mp4")}
        again = run_batch(entries, out, client)
        assert (again["skipped"], again["failed"], again["encoded"]) == (4, 1, 0)
        assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.mp4")} == before   # nothing rewritten

    # an output damaged since: encoded again by `cuecast batch`, the rest skipped; exit 1 for the failed line
    f = out / by["one"]["output"]
    f.write_bytes(f.read_bytes()[:-100])
    capsys.readouterr()
    rc = main(["-q", "batch", str(catalogue), "--workers", "1", "--out", str(out), "--json"])
    assert rc == 1
    doc = json.loads(capsys.readouterr().out)
    st = {r["name"]: r["status"] for r in doc["results"]}
    assert st == {"two": "skipped", "one": "encoded", "one-quiet": "skipped", "two-late": "skipped",
                  "no-subtitles": "failed"}
    assert [r["redo_because"] for r in doc["results"] if r["name"] == "one"] == ["output changed"]
    assert (out / "batch-summary.md").is_file() and doc["workers"] == 1


def test_cuecast_batch_refuses_a_bad_manifest_in_one_line(tmp_path, capsys):
    m = tmp_path / "m.csv"
    m.write_text("programme,subtitles\na.mp4,a.srt\nb.mp4,b.srt,c\n", encoding="utf-8")
    assert main(["-q", "batch", str(m), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "line 3" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def _listening(pids) -> list:
    import psutil                                       # distributed's own dependency
    out = []
    for pid in pids:
        for c in psutil.Process(pid).net_connections(kind="inet"):
            if c.status == psutil.CONN_LISTEN:
                out.append((pid, c.laddr.ip, c.laddr.port))
    return out


def test_the_local_cluster_listens_on_loopback_only_scheduler_nannies_workers_and_no_dashboard(monkeypatch):
    from distributed import Client
    before = {(ip, port) for _, ip, port in _listening([os.getpid()])}
    with local_cluster(2) as cluster, Client(cluster) as client:
        workers = set(client.run(os.getpid).values())
        assert len(workers) == 2
        # the scheduler and the nannies live in this process, each worker in its own
        socks = [s for s in _listening([os.getpid(), *workers]) if (s[1], s[2]) not in before]
        assert {pid for pid, _, _ in socks} >= workers and any(pid == os.getpid() for pid, _, _ in socks)
        assert all(ip == "127.0.0.1" for _, ip, _ in socks), socks
        # the scheduler's HTTP server on a port of the system's choosing (given none, it takes 8787,
        # where a second batch on the machine would collide), and no dashboard on it
        assert 8787 not in {port for _, _, port in socks}
        info = client.scheduler_info()
        assert info["address"].startswith("tcp://127.0.0.1:")
        assert all(a.startswith("tcp://127.0.0.1:") for a in info["workers"])
        http = info.get("services", {}).get("dashboard")       # the HTTP server's port (named so)
        if http:
            import urllib.error
            import urllib.request
            with urllib.request.urlopen(f"http://127.0.0.1:{http}/health", timeout=5) as r:
                assert r.status == 200
            with pytest.raises(urllib.error.HTTPError) as e:   # no dashboard pages on it
                urllib.request.urlopen(f"http://127.0.0.1:{http}/status", timeout=5)
            assert e.value.code == 404


def test_cuecast_batch_workers_n_starts_that_loopback_cluster(catalogue, tmp_path, monkeypatch, capsys):
    import encoder.batch as B
    made = []

    def spy(workers, *a, **k):
        made.append(workers)
        return local_cluster(workers, *a, **k)
    monkeypatch.setattr(B, "local_cluster", spy)
    m = tmp_path / "m.csv"
    m.write_text(f"programme,subtitles\n{catalogue.parent / 'one-quiet.mp4'},gone.srt\n", encoding="utf-8")
    assert main(["-q", "batch", str(m), "--workers", "2", "--out", str(tmp_path / "o")]) == 1   # the line fails
    assert made == [2]
