"""decoder.serve.engine: the audio carrier's thread across epochs (no daemon, no media)."""

from __future__ import annotations

import pytest
import threading
import time

import numpy as np

from decoder.serve import config as C
from decoder.serve.engine import Engine, Epoch


def _engine(monkeypatch, seen):
    eng = Engine(C.ServeConfig(input="udp://127.0.0.1:9", output="none", http=""))

    def fake_loop(e, blocks):                 # what the detector would be handed, per epoch
        for b in blocks:
            seen.append((e.n, int(b[0, 0])))
    monkeypatch.setattr(eng, "_audio_loop", fake_loop)
    return eng


def _wait(cond, s=5.0):
    t = time.monotonic() + s
    while time.monotonic() < t and not cond():
        time.sleep(0.01)
    return cond()


def test_one_audio_thread_for_all_epochs_and_each_epochs_blocks_go_to_its_own_detector(monkeypatch):
    seen: list = []
    eng = _engine(monkeypatch, seen)
    before = {t.ident for t in threading.enumerate()}
    rng = np.random.default_rng(1)
    want = []
    try:
        for n in range(1, 6):
            eng._new_epoch("test", 48000)
            e = eng.epoch
            for i in range(3):
                x = rng.normal(0, 0.1, (1024, 2)).astype(np.float32)
                x[0, 0] = 100 * n + i             # a tag: which epoch, which block
                e.audio_q.put((e, x))
                want.append((n, 100 * n + i))
        assert _wait(lambda: len(seen) == len(want))
        assert seen == want
        new = [t for t in threading.enumerate() if t.ident not in before]
        assert [t.name for t in new] == ["audio"]
    finally:
        eng.stop.set()
        eng._end_epoch()
    assert _wait(lambda: not eng._audio_thread.is_alive(), 2.0)


def test_an_epoch_whose_end_was_not_queued_is_ended_by_the_next_epochs_first_block(monkeypatch):
    seen: list = []
    eng = _engine(monkeypatch, seen)
    try:
        eng._new_epoch("test", 48000)
        e1 = eng.epoch
        e1.audio_q.put((e1, np.full((8, 1), 1, np.float32)))
        e1.audio_q = None                         # its end marker lost (the queue was full)
        eng.epoch = None
        eng._new_epoch("test", 48000)
        e2 = eng.epoch
        e2.audio_q.put((e2, np.full((8, 1), 2, np.float32)))
        e2.audio_q.put((e2, np.full((8, 1), 3, np.float32)))
        assert _wait(lambda: len(seen) == 3)
        assert seen == [(1, 1), (2, 2), (2, 3)]
    finally:
        eng.stop.set()


def test_a_failing_detector_stays_in_its_epoch_and_the_thread_carries_on(monkeypatch):
    seen: list = []
    eng = Engine(C.ServeConfig(input="udp://127.0.0.1:9", output="none", http=""))

    def loop(e, blocks):
        for b in blocks:
            if e.n == 1:
                raise RuntimeError("detector bug")
            seen.append((e.n, int(b[0, 0])))
    monkeypatch.setattr(eng, "_audio_loop", loop)
    try:
        eng._new_epoch("test", 48000)
        e1 = eng.epoch
        for v in (1, 2, 3):                       # the rest of epoch 1 is drained, not handed on
            e1.audio_q.put((e1, np.full((8, 1), v, np.float32)))
        eng._new_epoch("test", 48000)
        e2 = eng.epoch
        e2.audio_q.put((e2, np.full((8, 1), 7, np.float32)))
        assert _wait(lambda: len(seen) == 1)
        time.sleep(0.3)
        assert seen == [(2, 7)]
        assert any("audio-1" in x for x in eng.errors)
        assert eng._audio_thread.is_alive()
    finally:
        eng.stop.set()


@pytest.mark.slow
def test_the_watch_thread_gives_the_allocators_free_pages_back_periodically(monkeypatch):
    from decoder.serve import engine as E
    from decoder.serve import memory
    calls = []
    monkeypatch.setattr(E, "TRIM_EVERY_MS", 100)
    monkeypatch.setattr(memory, "trim", lambda: calls.append(time.monotonic()) or True)
    eng = Engine(C.ServeConfig(input="udp://127.0.0.1:9", output="none", http=""))
    t = threading.Thread(target=eng._watch_loop, daemon=True)
    t.start()
    try:
        assert _wait(lambda: len(calls) >= 3, 5.0)
    finally:
        eng.stop.set()
        t.join(2.0)
    assert min(b - a for a, b in zip(calls, calls[1:])) >= 0.09
    if memory.held_free_bytes() is not None:          # glibc: the gauge says what was held before a trim
        assert b"cuecast_malloc_held_free_bytes" in eng.m.text()
        assert eng.m.heap_free._value.get() > 0


@pytest.mark.slow
def test_ready_only_once_the_input_listens_a_datagram_sent_then_is_received(monkeypatch):
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    eng = Engine(C.ServeConfig(input=f"udp://127.0.0.1:{port}", output="none", http=""))

    def load():                                    # no models: what matters is the order of start-up
        eng._synth = object()
    monkeypatch.setattr(eng, "_load", load)
    monkeypatch.setattr(eng, "_draw_loop", lambda: setattr(eng, "renderer_name", "test"))
    monkeypatch.setattr(eng, "_session", lambda: eng.stop.wait(0.05))
    opened = eng._open_reader

    def slow_open():                               # a loaded machine: the input opens late
        time.sleep(0.5)
        opened()
    monkeypatch.setattr(eng, "_open_reader", slow_open)
    t = threading.Thread(target=eng.run, daemon=True)
    t.start()
    try:
        assert _wait(lambda: eng.health()["ready"], 5.0)
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx.sendto(b"\x47" * 188, ("127.0.0.1", port))
        tx.close()
        assert _wait(lambda: eng.reader.q.bytes_in == 188, 2.0)
    finally:
        eng.stop.set()
        t.join(3.0)


def test_mac_groups_that_fail_are_counted_in_the_metrics_apart_from_losses():
    from codec.stream import scheduler
    from lab.stream import corpus, fuzz
    from decoder.serve.cues import CueTrack
    eng = Engine(C.ServeConfig(input="udp://127.0.0.1:9", output="none", http=""))
    outs = scheduler.build(corpus.french_score(20, seed=4), scheduler.StreamConfig(mac_key=eng.key), 4000)
    data = [o.data for o in outs]
    k = next(i for i, o in enumerate(outs) if o.pkt.ptype == 0 and i > 20)
    forged = bytearray(data[k])
    forged[6] ^= 0x10                      # valid CRC, changed payload: not the broadcaster's
    data[k] = fuzz.refresh_crc(bytes(forged))
    e = Epoch(1, CueTrack(eng.key))
    for i, d in enumerate(data):
        e.track.audio_payload(100 * i, d)
    eng._windows(e)
    text = eng.m.text().decode()
    groups = sum(o.pkt.ptype == 2 and o.pkt.payload[0] >> 3 & 7 == 0 for o in outs)
    assert 'cuecast_mac_groups_total{layer="K",outcome="failed"} 1.0' in text
    assert f'cuecast_mac_groups_total{{layer="K",outcome="verified"}} {groups - 1}.0' in text
    assert 'outcome="lost"} 1.0' not in text


def test_a_5_1_frame_is_read_in_the_carriers_downmix_not_the_plain_mean_of_its_channels():
    import av
    from codec.probe import DOWNMIX
    from decoder.serve.engine import audio_block
    g = np.random.default_rng(3)
    x = g.uniform(-0.3, 0.3, (6, 1152)).astype(np.float32)      # FL FR FC LFE BL BR
    x[3] = 0.9                                                   # the LFE: loud, and not in the mix
    y = audio_block(av.AudioFrame.from_ndarray(x, format="fltp", layout="5.1"))
    w = np.array([DOWNMIX[c] for c in ("FL", "FR", "FC")] + [0.0] + [DOWNMIX[c] for c in ("BL", "BR")])
    assert y.shape == (1152, 1) and y.dtype == np.float32
    assert np.allclose(y[:, 0], (w / w.sum()) @ x, atol=1e-6)
    assert not np.allclose(y[:, 0], x.mean(0), atol=1e-2)
    s = (x[:2].T * 32767).astype(np.int16)                       # stereo, interleaved: as it was
    z = audio_block(av.AudioFrame.from_ndarray(s.reshape(1, -1), format="s16", layout="stereo"))
    assert z.shape == (1152, 2) and np.allclose(z, s / 32768.0)


@pytest.mark.slow
@pytest.mark.slow
def test_a_high_bitrate_sessions_sound_is_probed_whole_so_that_the_output_can_be_opened(tmp_path):
    """At 8 Mbit/s (1080i25 broadcast) the first 64 KB held no MP2 frame: the demuxer's audio stream had
    no sample rate and the output's header was refused (no programme out). The session's options probe
    until every stream has its parameters."""
    import io
    import subprocess
    import av
    from codec.media import ffmpeg_exe
    from decoder.serve.engine import DEMUX_OPTIONS
    ts = tmp_path / "hi.ts"
    subprocess.run([ffmpeg_exe(), "-v", "error", "-f", "lavfi", "-i", "nullsrc=s=640x360:r=25,geq=random(1)*255:128:128",
                    "-f", "lavfi", "-i", "sine=f=440:sample_rate=48000", "-t", "2", "-c:v", "libx264", "-preset",
                    "ultrafast", "-b:v", "8000k", "-minrate", "8000k", "-maxrate", "8000k", "-bufsize", "8000k",
                    "-g", "25", "-c:a", "mp2", "-b:a", "192k", "-f", "mpegts", str(ts)], check=True)
    data = ts.read_bytes()

    def sound(options):
        with av.open(io.BytesIO(data), format="mpegts", options=options) as c:
            a = c.streams.audio[0].codec_context
            return a.name, a.sample_rate
    assert sound({"probesize": "65536", "analyzeduration": "500000"})[1] == 0      # the test's input bites
    assert sound(dict(DEMUX_OPTIONS)) == ("mp2", 48000)
