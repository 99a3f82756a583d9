"""cuecast serve, end to end on loopback: a marked programme sent in real time over UDP by ffmpeg,
the daemon's output and event stream read back; the input cut for 5 s and resumed mid-programme
(a restarted sender: a new time base); garbage bytes; an unmarked programme; a reload to another key
(the marked programme is then "no mark"); SIGTERM.

One daemon for the whole module (a sequence of what a box lives through), about 80 s; then a second
one on an HTTP input paced like a head-end, writing HLS (about 25 s).

Real-time checks are timed from what the daemon received, not from when the test started a sender:
every sender goes through a UDP relay that notes when its first datagram went on to the daemon. Other
waits are on conditions (health, metrics, events) with generous deadlines, so that a loaded machine
makes the module slower, not wrong.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request

import numpy as np
import pytest

from codec.media import ffmpeg_exe
from codec.score import Score

pytestmark = pytest.mark.slow

PY = sys.executable
#: the latency budget of the daemons of tests 1-6: the default (delay 300 ms, budget 1000 ms) when this
#: process gets the CPU a box would (CI: 2 cores running only make test), else a loosened one, on a
#: machine shared with other jobs only. Why: at the default budget a daemon short of CPU rightly gives
#: way (cuer slowed, programme passed through, lag over the budget while the switch waits for a key
#: frame), and test 1's checks of the fully cued output (every picture within the budget, the cuer from
#: P) fail; how it gives way is the starved test's subject, at the default budget. Measured at 7e1d41b
#: on a 2-core machine at load average 18-23: with one core guaranteed to the test (a cgroup CPU
#: quota, an under-estimate of CI; the busy loop below got 0.96) the default budget held in 4 runs of
#: tests 1-6 (300/300 pictures within 1 s, max 537-618 ms, first cue 0.34-0.40 s, join 0.18-0.24 s);
#: without it (a busy loop got 0.1-0.3 of a core) test 1 failed at the default budget (a picture 1.68 s
#: late: passed through), the others passed.
DEFAULT_BUDGET = {"delay_ms": 300, "max_latency_ms": 1000}
LOOSE_BUDGET = {"delay_ms": 600, "max_latency_ms": 10000}
#: below this share of a core for a busy loop, the machine is shared: the loosened budget
SHARED_BELOW = 0.5


def _cpu_share(seconds: float = 0.5) -> float:
    """The share of one core a busy loop in this thread gets (CPU time over wall time)."""
    t, c = time.monotonic(), time.thread_time()
    while time.monotonic() - t < seconds:
        pass
    return (time.thread_time() - c) / (time.monotonic() - t)


@pytest.fixture(scope="module")
def budget():
    from decoder.serve.config import ServeConfig
    d = ServeConfig()
    assert DEFAULT_BUDGET == {"delay_ms": d.delay_ms, "max_latency_ms": d.max_latency_ms}
    share = _cpu_share()
    b = DEFAULT_BUDGET if share >= SHARED_BELOW else LOOSE_BUDGET
    print(f"\n[serve] a busy loop got {share:.2f} of a core (load average {os.getloadavg()[0]:.1f}): "
          f"{'the default' if b is DEFAULT_BUDGET else 'a loosened'} budget {b}")
    return b


def _free_port(kind=socket.SOCK_DGRAM) -> int:
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


@pytest.fixture(scope="module")
def programme(tmp_path_factory):
    """A 12 s marked programme (two spoken lines over music, 320x240) as MPEG-TS, its sent score, and
    the unmarked original."""
    from cuecast.cli import main
    from cuecast.demo import short_programme
    from cuecast.material import programmes
    d = tmp_path_factory.mktemp("serve")
    programmes.PROGRAMMES["s12"] = short_programme("s12", 12, 2)
    try:
        s = programmes.build("s12", d, size=(320, 240))
    finally:
        programmes.PROGRAMMES.pop("s12", None)
    marked = d / "marked.mp4"
    assert main(["-q", "encode", str(s.media), "--subs", str(s.srt), "-o", str(marked), "--carriers",
                 "audio,video", "--video-preset", "ultrafast", "--score", str(d / "sent.json")]) == 0
    # what a head-end sends: the picture re-encoded with a key frame every second (one can join mid-way)
    ts = d / "marked.ts"
    subprocess.run([ffmpeg_exe(), "-v", "error", "-y", "-i", str(marked), "-c:v", "libx264", "-preset", "ultrafast",
                    "-crf", "18", "-g", "25", "-c:a", "copy", "-f", "mpegts", str(ts)], check=True)
    tail = d / "tail.ts"                   # the same programme from 5 s on: a sender joining mid-programme
    subprocess.run([ffmpeg_exe(), "-v", "error", "-y", "-ss", "5", "-i", str(ts), "-c", "copy", "-f", "mpegts",
                    str(tail)], check=True)
    plain = d / "plain.ts"
    subprocess.run([ffmpeg_exe(), "-v", "error", "-y", "-i", str(s.media), "-c:v", "libx264", "-preset",
                    "ultrafast", "-g", "25", "-c:a", "copy", "-f", "mpegts", str(plain)], check=True)
    return {"ts": ts, "tail": tail, "plain": plain, "sent": Score.load(d / "sent.json"), "dir": d}


class Receiver(threading.Thread):
    def __init__(self, port: int):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self.data = bytearray()
        self.stop = threading.Event()
        self.last = None                   # wall time of the latest datagram

    def run(self):
        while not self.stop.is_set():
            try:
                self.data += self.sock.recv(65536)
                self.last = time.time()
            except socket.timeout:
                pass
        self.sock.close()


class Relay(threading.Thread):
    """UDP in on ``port`` -> the daemon's port; ``first``: wall time the first datagram since ``arm()``
    went through; ``last``: the latest."""

    def __init__(self, to_port: int, keep: bool = False):
        super().__init__(daemon=True)
        self.data = bytearray() if keep else None     # what went on to the daemon, when kept
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # as large as the daemon's own: a test process starved of CPU must not drop what the sender sent
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.to = ("127.0.0.1", to_port)
        self.out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.first = self.last = None
        self.stop = threading.Event()

    def arm(self):
        self.first = None

    def run(self):
        while not self.stop.is_set():
            try:
                b = self.sock.recv(65536)
            except socket.timeout:
                continue
            self.out.sendto(b, self.to)
            if self.data is not None:
                self.data += b
            self.last = time.time()
            if self.first is None:
                self.first = self.last
        self.sock.close()
        self.out.close()


def _send(src, port: int, *extra, seconds: float | None = None, start: float | None = None):
    args = [ffmpeg_exe(), "-hide_banner", "-v", "error", "-nostdin", "-re"]
    if start is not None:
        args += ["-ss", str(start)]
    args += ["-i", str(src)]
    if seconds is not None:
        args += ["-t", str(seconds)]
    args += ["-c", "copy", *extra, "-f", "mpegts", f"udp://127.0.0.1:{port}?pkt_size=1316"]
    subprocess.run(args, check=True, timeout=120)


def _get(port: int, path: str):
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=3) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.read()


def _health(port):
    return json.loads(_get(port, "/health")[1])


def _events(path):
    if not path.exists():
        return []
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def _wait(cond, timeout: float, step: float = 0.2):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(step)
    return cond()


def _metric(text: str, name: str) -> float:
    tot = 0.0
    for line in text.splitlines():
        if line.startswith(name) and not line.startswith("#"):
            tot += float(line.rsplit(" ", 1)[1])
    return tot


@pytest.fixture(scope="module")
def daemon(programme, budget):
    d = programme["dir"]
    pin, pout, phttp = _free_port(), _free_port(), _free_port(socket.SOCK_STREAM)
    rec = Receiver(pout)
    rec.start()
    ev = d / "events.jsonl"
    ov = d / "overlay.nut"
    conf = d / "serve.json"
    conf.write_text(json.dumps({"corner": "bottom-right", "log_level": "info", **budget}))
    env = {**os.environ, "CUECAST_RENDER_BACKEND": os.environ.get("CUECAST_RENDER_BACKEND", "auto")}
    log = d / "serve.log"                 # a file, not a pipe: a full pipe would stall the daemon's logging
    with open(log, "wb") as err:
        proc = subprocess.Popen([PY, "-m", "cuecast", "serve", "--input", f"udp://127.0.0.1:{pin}", "--output",
                                 f"udp://127.0.0.1:{pout}", "--http", f"127.0.0.1:{phttp}", "--events", str(ev),
                                 "--overlay", str(ov), "--config", str(conf)], stdout=subprocess.DEVNULL,
                                stderr=err, env=env)
    relay = Relay(pin)
    relay.start()
    assert _wait(lambda: (_try_health(phttp) or {}).get("ready"), 120), "the daemon never got ready"
    info = {"budget": budget, "conf": conf, "proc": proc, "in": relay.port, "relay": relay, "http": phttp, "events": ev,
            "overlay": ov, "rec": rec, "log": log}
    yield info
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    rec.stop.set()
    relay.stop.set()


def _try_health(port):
    try:
        return _health(port)
    except OSError:
        return None


def _keys(events, epoch=None):
    out = {}
    for e in events:
        if e["event"] == "window" and (epoch is None or e["epoch"] == epoch):
            for k in e["keys"]:
                out[(k["placement_target_ms"], k["shape"], k["placement"], k["kind"])] = k
    return sorted(out)


def test_1_the_keys_out_are_the_encoders_and_the_programme_comes_out_cued(programme, daemon):
    sent = programme["sent"]
    relay = daemon["relay"]
    relay.arm()
    _send(programme["ts"], daemon["in"])
    assert _wait(lambda: _health(daemon["http"])["state"] == "no input", 30)
    # the session's end is written out once its last pictures are: the overlay's "hidden" event
    assert _wait(lambda: _overlay_off(daemon["events"]), 30)
    ev = _events(daemon["events"])
    got = _keys(ev)
    want = [(k.placement_target_ms, k.shape, k.placement, k.kind) for k in sent.keys]
    assert [g[1:] for g in got] == [w[1:] for w in want]
    assert max(abs(g[0] - w[0]) for g, w in zip(got, want)) <= 10        # the stream's 10 ms grid
    states = [e["state"] for e in ev if e["event"] == "status"]
    assert "cueing" in states
    shown = [e for e in ev if e["event"] == "overlay"]
    assert shown and shown[0]["shown"] is True and shown[-1]["shown"] is False   # shown, then gone
    # the first cue is drawn within 3 s of its key's time in the programme (timed from the first datagram)
    first_key_ms = min(k.shape_onset_ms for k in sent.keys if k.kind != "rest")
    on = shown[0]["t"] - relay.first
    assert on < first_key_ms / 1000 + 3.0, (on, first_key_ms)

    def drained():                                   # every picture received is out (or counted undecodable)
        m = _get(daemon["http"], "/metrics")[1].decode()
        n_in = _metric(m, "cuecast_frames_in_total")
        return m if n_in and _metric(m, "cuecast_frames_out_total") + \
            _metric(m, "cuecast_frames_undecodable_total") == n_in else None
    m = _wait(drained, 20)
    assert m, "pictures received but neither written nor counted undecodable"
    # K packets counted as they came: received whole, or restored by the FEC (a loaded machine may drop a
    # few audio blocks, and the parity puts them back)
    assert _metric(m, 'cuecast_packets_total{layer="K",outcome="good"}') \
        + _metric(m, 'cuecast_packets_total{layer="K",outcome="repaired"}') >= 5
    # the cuer on the pictures (drawn for them, or the last drawing reused when the drawer was behind)
    assert _metric(m, "cuecast_overlay_frames_rendered_total") + _metric(m, "cuecast_overlay_frames_dropped_total") > 0
    # the video carrier brings the P layer: the cuer is drawn from it (K resynthesis only where P is missing)
    assert _metric(m, 'cuecast_p_windows_total{outcome="decoded"}') >= 10
    assert _metric(m, 'cuecast_cuer_drawn_total{source="P"}') > 0
    assert _metric(m, 'cuecast_cuer_drawn_total{source="P"}') >= _metric(m, 'cuecast_cuer_drawn_total{source="K"}')
    n_in, n_out = _metric(m, "cuecast_frames_in_total"), _metric(m, "cuecast_frames_out_total")
    assert n_in >= 290 and n_out + _metric(m, "cuecast_frames_undecodable_total") == n_in
    assert _metric(m, "cuecast_frames_late_total") == 0
    # bounded latency (from the datagram's arrival): every picture out within the budget
    budget = daemon["budget"]["max_latency_ms"] / 1000
    assert _metric(m, "cuecast_frame_latency_max_seconds") <= budget
    within = _metric(m, 'cuecast_frame_latency_seconds_bucket{le="1.0"}') / n_out
    top = 1000 * _metric(m, "cuecast_frame_latency_max_seconds")
    from_p = _metric(m, 'cuecast_cuer_drawn_total{source="P"}')
    from_k = _metric(m, 'cuecast_cuer_drawn_total{source="K"}')
    print(f"\n[serve] first cue shown {on:.2f} s after the first datagram (first key at {first_key_ms} ms); "
          f"{within:.3f} of {n_out:.0f} pictures out within 1 s, max {top:.0f} ms; cuer from P {from_p:.0f}, "
          f"from K {from_k:.0f}")


def _overlay_off(path) -> bool:
    ov = [e for e in _events(path) if e["event"] == "overlay"]
    return bool(ov) and ov[-1]["shown"] is False


def test_2_the_output_is_a_playable_programme_with_the_cuer_on_it(programme, daemon):
    import av
    data = bytes(daemon["rec"].data)
    assert len(data) > 100_000
    p = programme["dir"] / "out.ts"
    p.write_bytes(data)
    with av.open(str(p)) as c:
        assert c.streams.video and c.streams.audio
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(frames) > 200 and frames[0].shape == (240, 320, 3)
    # the cuer's corner changes with the cues; the opposite corner (the programme's own picture) less so
    br = np.array([f[-72:, -72:].astype(float).mean() for f in frames])
    assert br.std() > 1.0
    # the video carrier's dashes are hidden once the mark is read: the band repeats the line below it
    # (on every picture the daemon cued; one it had to pass through uncued is the programme as it came)
    from codec.videomark.params import embed_lines
    band = embed_lines(240)
    late = frames[len(frames) // 2:]
    shown = sum(np.abs(f[:band].astype(int) - f[band].astype(int)).mean() >= 30 for f in late)
    passed = _metric(_get(daemon["http"], "/metrics")[1].decode(), 'cuecast_degraded_pictures_total{step="passthrough"}')
    assert shown <= passed, (shown, passed)
    # the overlay stream: RGBA, transparent when off, drawn while cueing
    with av.open(str(daemon["overlay"])) as c:
        a = [f.to_ndarray(format="rgba")[..., 3] for f in c.decode(video=0)]
    assert len(a) > 200 and a[0].shape == (240, 240)
    on = [x.max() > 0 for x in a]
    assert any(on) and not on[0] and not on[-1]


def _audio(path, seconds: float) -> tuple[np.ndarray, int, int | None]:
    """The first ``seconds`` of a file's sound, mono float at its own rate; its first sample's time (90 kHz)."""
    import av
    with av.open(str(path)) as c:
        s = c.streams.audio[0]
        rate = s.codec_context.sample_rate
        rs = av.AudioResampler(format="flt", layout="mono", rate=rate)
        out, n, t0 = [], 0, None
        for fr in c.decode(s):
            if t0 is None and fr.pts is not None:
                t0 = int(fr.pts * fr.time_base * 90000)
            for r in rs.resample(fr):
                x = r.to_ndarray().reshape(-1)
                out.append(x)
                n += len(x)
            if n >= seconds * rate:
                break
    return np.concatenate(out)[:int(seconds * rate)], rate, t0


def _where_in(x: np.ndarray, y: np.ndarray) -> tuple[int, float]:
    """Where ``y`` starts in ``x`` (samples, the normalized cross-correlation's peak) and that peak."""
    n = len(x) + len(y)
    f = 1 << (n - 1).bit_length()
    c = np.fft.irfft(np.fft.rfft(x, f) * np.conj(np.fft.rfft(y, f)), f)[:len(x) - len(y) + 1]
    cs = np.concatenate([[0.0], np.cumsum(x.astype(np.float64) ** 2)])
    e = np.sqrt((cs[len(y):] - cs[:-len(y)]) * float(y @ y)) + 1e-12          # |x[k:k+len(y)]| |y|
    k = int(np.argmax(c / e))
    return k, float(c[k] / e[k])


def _first_sound(inp, out, tmp) -> tuple[int, int, float, int, int]:
    """Where the output's first audio sample is in the input (samples; found by the sound itself: the
    output's sound from 0.25 s on placed in the input's first 6 s, which allows an output that starts
    early), the sample rate, the correlation's peak, and the sound before the first picture (90 kHz
    ticks) in the input and in the output."""
    import av
    paths = []
    for name, b in (("in", inp), ("out", out)):
        p = tmp / f"first_sound_{name}.ts"
        if isinstance(b, (bytes, bytearray)):
            p.write_bytes(bytes(b))
        else:
            p = b
        paths.append(p)
    x, rate, a_in = _audio(paths[0], 6.0)
    y, rate_out, a_out = _audio(paths[1], 3.0)
    assert rate_out == rate
    w = rate // 4
    k, peak = _where_in(x, y[w:])

    def first_picture(p):
        with av.open(str(p)) as c:
            fr = next(c.decode(video=0))
            return int(fr.pts * fr.time_base * 90000)
    return k - w, rate, peak, first_picture(paths[0]) - a_in, first_picture(paths[1]) - a_out


def _check_first_sound(what: str, got) -> None:
    n, rate, peak, lead_in, lead_out = got
    print(f"\n[serve] {what}: the output's first audio sample is the input's sample {n} "
          f"({1000 * n / rate:.1f} ms, correlation {peak:.3f}); sound before the first picture: input "
          f"{lead_in / 90:.1f} ms, output {lead_out / 90:.1f} ms")
    assert peak > 0.9, peak                          # the same sound (copied)
    # nothing of the input's first sound lost (an output starting up to one AAC frame early is not a loss)
    assert -1024 <= n <= rate // 100, n / rate
    frame = 90 * 1024 * 1000 // rate + 90
    assert abs(lead_out - lead_in) <= frame, (lead_in, lead_out)      # and as far ahead of the picture


def test_2b_the_programmes_first_sound_is_in_the_output(programme, daemon):
    """The session of test 1 (the programme from its start): its first sound is the output's first."""
    _check_first_sound("programme's start", _first_sound(programme["ts"], daemon["rec"].data, programme["dir"]))


def test_3_input_cut_for_5_s_then_resumed_mid_programme_cues_again_within_3_s(programme, daemon):
    h, relay = daemon["http"], daemon["relay"]
    _send(programme["ts"], daemon["in"], seconds=4)
    cut = relay.last                                    # the last datagram the daemon got
    assert _wait(lambda: _health(h)["state"] == "no input", 20)
    code, _ = _get(h, "/health")
    assert code == 503
    assert _wait(lambda: _health(h)["overlay"] == "hidden", 20)   # after the session's last pictures
    time.sleep(max(0.0, cut + 5.0 - time.time()))       # 5 s without input in all
    epoch_before = _health(h)["epoch"]
    relay.arm()
    sender = threading.Thread(target=_send, args=(programme["tail"], daemon["in"]))
    sender.start()
    try:
        assert _wait(lambda: _health(h)["state"] == "cueing", 30)

        def new_windows():
            ev[:] = _events(daemon["events"])
            return [e for e in ev if e["event"] == "window" and e["epoch"] > epoch_before]
        ev: list = []
        _wait(lambda: bool(new_windows()), 20)           # the event file may lag the status a little
        new = new_windows()
        assert relay.first - cut >= 5.0                  # the cut was 5 s long
        # the event's own time against the first datagram of the new sender: cueing again within 3 s
        assert new and new[0]["t"] - relay.first < 3.0, new[0]["t"] - relay.first
        print(f"\n[serve] joined mid-programme after a {relay.first - cut:.1f} s cut: first K window "
              f"{new[0]['t'] - relay.first:.2f} s after the first datagram")
    finally:
        sender.join()
    sent = programme["sent"]
    got = _keys(ev, new[0]["epoch"])
    want = [(k.placement_target_ms, k.shape, k.placement, k.kind) for k in sent.keys]
    # every key decoded after the join is one the encoder sent, at its time in the programme
    for g in got:
        assert any(g[1:] == w[1:] and abs(g[0] - w[0]) <= 10 for w in want), g
    assert all(g[0] >= 4000 for g in got)               # nothing from before the join point (5 s)
    assert len(got) >= 5                                 # the second line's last keys (joined at 5 s)


def test_4_garbage_and_an_unmarked_programme_do_not_cue_and_it_says_so(programme, daemon):
    h = daemon["http"]
    n_windows = _health(h)["windows_decoded"]
    rng = np.random.default_rng(5)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for _ in range(400):                                 # 2 s of noise, some of it with TS sync bytes
        b = bytearray(rng.integers(0, 256, 1316, dtype=np.uint8).tobytes())
        b[::188] = b"\x47" * len(b[::188])
        s.sendto(bytes(b), ("127.0.0.1", daemon["in"]))
        time.sleep(0.005)
    s.close()
    assert daemon["proc"].poll() is None
    n_events = len(_events(daemon["events"]))
    sender = threading.Thread(target=_send, args=(programme["plain"], daemon["in"]), kwargs={"seconds": 9})
    sender.start()
    try:
        def no_mark():
            return "no mark" in [e["state"] for e in _events(daemon["events"])[n_events:] if e["event"] == "status"]
        assert _wait(no_mark, 30)                        # NO_MARK_MS (6 s) into its session
        assert _health(h)["state"] == "no mark" and _health(h)["overlay"] == "hidden"
    finally:
        sender.join()
    assert _health(h)["windows_decoded"] == n_windows
    assert daemon["proc"].poll() is None


def test_5_sighup_to_another_key_makes_the_marked_programme_no_mark_sigterm_stops_it_within_2_s(
        programme, daemon):
    p, h = daemon["proc"], daemon["http"]
    key = programme["dir"] / "other.key"
    key.write_bytes(np.random.default_rng(9).integers(0, 256, 32, dtype=np.uint8).tobytes())
    daemon["conf"].write_text(json.dumps({"corner": "top-left", "log_level": "info", "key_file": str(key),
                                          **daemon["budget"]}))
    p.send_signal(signal.SIGHUP)
    assert _wait(lambda: _health(h)["reloads"] == 1, 20)
    assert p.poll() is None
    n_windows = _health(h)["windows_decoded"]
    n_events = len(_events(daemon["events"]))
    sender = threading.Thread(target=_send, args=(programme["ts"], daemon["in"]), kwargs={"seconds": 9})
    sender.start()
    try:
        def no_mark():
            return "no mark" in [e["state"] for e in _events(daemon["events"])[n_events:] if e["event"] == "status"]
        assert _wait(no_mark, 30)                        # marked, but with the key it was told before
        assert _health(h)["overlay"] == "hidden"
    finally:
        sender.join()
    assert _health(h)["windows_decoded"] == n_windows
    t = time.monotonic()
    p.send_signal(signal.SIGTERM)
    p.wait(timeout=10)
    assert time.monotonic() - t < 2.0 and p.returncode == 0
    err = daemon["log"].read_bytes()
    lines = [json.loads(x) for x in err.decode().splitlines() if x.strip()]
    assert lines and all("level" in x and "msg" in x for x in lines)
    assert any(x.get("event") == "stopped" for x in lines)
    assert any(x.get("event") == "reload" for x in lines)
    assert "Traceback" not in err.decode()


def test_a_taken_port_or_a_bad_setting_is_one_line_on_stderr_exit_2(capsys):
    from cuecast.cli import main
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    try:
        code = main(["serve", "--input", f"udp://127.0.0.1:{port}", "--output", "none", "--http", "none"])
    finally:
        s.close()
    err = capsys.readouterr().err
    assert code == 2 and "cannot listen there" in err and len(err.strip().splitlines()) == 1
    code = main(["serve", "--input", "udp://127.0.0.1:9", "--output", "none", "--http", "0.0.0.0:8080"])
    err = capsys.readouterr().err
    assert code == 2 and "loopback" in err and "Traceback" not in err



def _pictures(data: bytes, path) -> list[int]:
    """The presentation times (90 kHz) of the pictures in an MPEG-TS."""
    import av
    path.write_bytes(data)
    with av.open(str(path)) as c:
        return [f.pts for f in c.decode(video=0)]


@pytest.mark.slow
def test_a_starved_daemon_keeps_the_inputs_clock_and_counts_how_it_gave_way(programme, monkeypatch, tmp_path):
    """The decoder made slow (60 ms a picture: 1.5 frame times at 25 fps), the daemon in this process
    at the default latency budget: the programme still comes out on the input's clock, every picture of
    it, and the steps taken to get there are counted and said in /health."""
    from codec.videomark import modem
    from decoder.serve import config as C
    from decoder.serve.engine import Engine
    from decoder.serve.outputs import EventWriter
    real = modem.VideoModem.detect_frame

    def slow(self, y):
        time.sleep(0.06)
        return real(self, y)
    monkeypatch.setattr(modem.VideoModem, "detect_frame", slow)
    pin, pout = _free_port(), _free_port()
    rec = Receiver(pout)
    rec.start()
    ev = tmp_path / "events.jsonl"
    eng = Engine(C.load(None, input=f"udp://127.0.0.1:{pin}", output=f"udp://127.0.0.1:{pout}", http="none"),
                 events=EventWriter("file", ev))
    th = threading.Thread(target=eng.run, daemon=True)
    th.start()
    relay = Relay(pin)
    relay.start()
    said = []
    watching = threading.Event()

    def watch():                                      # what /health says while it gives way
        while not watching.wait(0.1):
            h = eng.health()
            if h.get("degraded"):
                said.append(h.get("degraded_reason"))
    try:
        assert _wait(lambda: eng.health()["ready"], 120), "the engine never got ready"
        threading.Thread(target=watch, daemon=True).start()
        relay.arm()
        _send(programme["ts"], relay.port)
        end_in = relay.last
        _wait(lambda: rec.last and time.time() - rec.last > 1.5, 60)
        out_end = rec.last                           # before the engine stops (closing writes a trailer)
        get = eng.m.registry.get_sample_value
        n_in, n_out = get("cuecast_frames_in_total"), get("cuecast_frames_out_total")
    finally:
        watching.set()
        eng.stop.set()
        th.join(10)
        rec.stop.set()
        relay.stop.set()
    lag = out_end - end_in
    pts = _pictures(bytes(rec.data), tmp_path / "out.ts")
    src = _pictures(programme["ts"].read_bytes(), tmp_path / "in.ts")
    steps = [e["step"] for e in _events(ev) if e["event"] == "degradation"]
    print(f"\n[serve] starved: the output ended {lag:.2f} s after the input; {n_out:.0f} of {n_in:.0f} pictures "
          f"out, {len(pts)} in the output (input {len(src)}); steps {steps}; passed through "
          f"{get('cuecast_degraded_pictures_total', {'step': 'passthrough'})}, cuer slowed "
          f"{get('cuecast_degraded_pictures_total', {'step': 'cuer_rate'})}; recent latency "
          f"{eng.health().get('latency_recent_ms')}")
    assert lag <= 1.0, lag                           # the output's end within 1 s of the input's end
    assert n_in >= 290 and n_out == n_in             # no programme picture dropped ...
    assert len(pts) == len(src)                      # ... in what came out either
    # on the input's clock: the pictures one frame apart, the span the input's
    assert (pts[-1] - pts[0]) == pytest.approx(src[-1] - src[0], abs=3600)
    # the degradation, in its order, counted and said
    assert "cuer_rate" in steps and "passthrough" in steps
    assert steps.index("cuer_rate") < steps.index("passthrough")
    assert get("cuecast_degraded_pictures_total", {"step": "passthrough"}) > 0
    assert get("cuecast_degradation_changes_total", {"to": "passthrough"}) >= 1
    assert said and any("passed through" in (r or "") for r in said)


@pytest.mark.slow
def test_a_session_joined_between_key_frames_keeps_its_first_sound(programme, tmp_path):
    """A box tuning in mid-GOP (every channel change): the sound comes before the first key frame, about
    1 s here. None of it is lost (before issue 24 the output began at the first picture decoded, and
    that sound was missing from every session). The daemon in this process, at the default budget;
    what it received is kept by the relay and compared with what it sent out."""
    import av
    from decoder.serve import config as C
    from decoder.serve.engine import Engine
    with av.open(str(programme["ts"])) as c:
        vid = [(p.pos, p.is_keyframe, p.pts) for p in c.demux(video=0) if p.pts is not None]
    t0 = vid[0][2]
    key = next(i for i, (_, k, pts) in enumerate(vid) if k and pts - t0 >= 4 * 90000)
    # the bytes from 22 pictures before that key frame: further than the demuxer's 64 kB probe reads, so
    # the session starts without the picture's size and its writer waits for the first picture decoded
    cut = tmp_path / "joined.ts"
    data = programme["ts"].read_bytes()
    cut.write_bytes(data[vid[key - 22][0] // 188 * 188:])
    pin, pout = _free_port(), _free_port()
    rec = Receiver(pout)
    rec.start()
    eng = Engine(C.load(None, input=f"udp://127.0.0.1:{pin}", output=f"udp://127.0.0.1:{pout}", http="none"))
    th = threading.Thread(target=eng.run, daemon=True)
    th.start()
    relay = Relay(pin, keep=True)
    relay.start()
    try:
        assert _wait(lambda: eng.health()["ready"], 120), "the engine never got ready"
        # as a head-end's stream is joined: the pictures before the key frame sent too (-copyinkf)
        _send(cut, relay.port, "-copyinkf", seconds=4)
        _wait(lambda: rec.last and time.time() - rec.last > 1.5, 60)
    finally:
        eng.stop.set()
        th.join(10)
        rec.stop.set()
        relay.stop.set()
    got = _first_sound(relay.data, rec.data, tmp_path)
    assert got[3] >= 90 * 500, got[3] / 90             # the joined input: sound ~1 s before its first picture
    _check_first_sound("joined between key frames", got)


class _PacedTS(threading.Thread):
    """An IPTV head-end on loopback: GET /live.ts streams the programme at its own pace (its bytes over
    its duration), as a live channel does, then ends the response."""

    def __init__(self, path, seconds: float):
        from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
        super().__init__(daemon=True)
        data = path.read_bytes()
        rate = len(data) / seconds

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self):
                if self.path != "/live.ts" or served.is_set():   # one showing: reconnections get nothing
                    self.send_error(404)
                    return
                served.set()
                self.send_response(200)
                self.send_header("Content-Type", "video/mp2t")
                self.end_headers()
                t0 = time.monotonic()
                for i in range(0, len(data), 1316 * 8):
                    time.sleep(max(0.0, t0 + i / rate - time.monotonic()))
                    try:
                        self.wfile.write(data[i:i + 1316 * 8])
                    except OSError:
                        return

            def log_message(self, *a):
                pass
        served = self.served = threading.Event()
        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.port = self.httpd.server_address[1]

    def run(self):
        self.httpd.serve_forever(poll_interval=0.2)


def test_6_an_http_input_paced_like_a_head_end_and_an_hls_output(programme, budget, tmp_path):
    import av
    src = _PacedTS(programme["ts"], 12.0)
    src.start()
    phttp = _free_port(socket.SOCK_STREAM)
    hls, ev = tmp_path / "hls", tmp_path / "events.jsonl"
    log = tmp_path / "serve.log"
    conf = tmp_path / "serve.json"
    conf.write_text(json.dumps(budget))
    with open(log, "wb") as err:
        proc = subprocess.Popen([PY, "-m", "cuecast", "serve", "--input", f"http://127.0.0.1:{src.port}/live.ts",
                                 "--output", f"hls:{hls}", "--http", f"127.0.0.1:{phttp}", "--events", str(ev),
                                 "--config", str(conf)], stdout=subprocess.DEVNULL, stderr=err)
    try:
        assert _wait(lambda: src.served.is_set(), 120), "the daemon never asked for the stream"
        # the showing ended (the response over, reconnections refused): "no input", once all was written
        assert _wait(lambda: any(e["event"] == "status" and e["state"] == "no input" for e in _events(ev)), 60), \
            "the showing never ended in the event stream"
        sent = programme["sent"]
        got = _keys(_events(ev))
        want = [(k.placement_target_ms, k.shape, k.placement, k.kind) for k in sent.keys]
        assert [g[1:] for g in got] == [w[1:] for w in want]
        assert max(abs(g[0] - w[0]) for g, w in zip(got, want)) <= 10
        assert any(e["event"] == "overlay" and e["shown"] for e in _events(ev))
        # the HLS folder: a rolling playlist of 2 s segments (6 listed, older ones deleted), playable
        assert _wait(lambda: (hls / "index.m3u8").exists() and len(list(hls.glob("*.ts"))) >= 3, 20)
        listed = [x for x in (hls / "index.m3u8").read_text().splitlines() if x.endswith(".ts")]
        assert 3 <= len(listed) <= 6 and all((hls / x).exists() for x in listed[:-1])
        with av.open(str(hls / listed[-2])) as c:
            assert c.streams.video and c.streams.audio
            frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
        assert 40 <= len(frames) <= 60 and frames[0].shape == (240, 320, 3)
    finally:
        p = proc
        p.send_signal(signal.SIGTERM)
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
        src.httpd.shutdown()
    assert p.returncode == 0, log.read_text()[-2000:]
    assert "Traceback" not in log.read_text()
