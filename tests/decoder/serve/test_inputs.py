"""decoder.serve.inputs: every input loss counted (the kernel's, the queue's, the TS continuity counter's),
arrival times for the latency, the quiet end that lets the last picture out."""

from __future__ import annotations

import pytest
import socket
import threading
import time

from decoder.serve import inputs as I


def ts_packet(pid: int, cc: int, payload: bool = True, discontinuity: bool = False) -> bytes:
    afc = 0x10 if payload else 0x20
    b = bytearray(188)
    b[0], b[1], b[2], b[3] = 0x47, (pid >> 8) & 0x1F, pid & 0xFF, afc | (cc & 0x0F)
    if discontinuity or not payload:
        b[3] |= 0x20
        b[4], b[5] = 183 if not payload else 1, 0x80 if discontinuity else 0
    return bytes(b)


def test_continuity_errors_are_counted_per_pid_in_a_stream_cut_anywhere():
    ok = b"".join(ts_packet(0x100, i) + ts_packet(0x101, i) for i in range(20))     # wraps at 16
    chk = I.ContinuityCheck()
    for i in range(0, len(ok), 100):                 # cut across packets
        chk.feed(ok[i:i + 100])
    assert chk.errors == 0
    lost = b"".join(ts_packet(0x100, i) for i in (0, 1, 2, 5, 6, 7))   # 3 and 4 lost
    dup = b"".join(ts_packet(0x101, i) for i in (0, 1, 1, 2))          # one duplicate: allowed
    disc = b"".join(ts_packet(0x102, i, discontinuity=(i == 9)) for i in (0, 1, 9, 10))
    null = ts_packet(0x1FFF, 3) + ts_packet(0x1FFF, 9)
    af = ts_packet(0x103, 4) + ts_packet(0x103, 4, payload=False) + ts_packet(0x103, 5)  # no payload: no step
    chk = I.ContinuityCheck()
    chk.feed(b"\x00garbage" + lost + dup + disc + null + af)
    assert chk.errors == 1


def test_the_queue_counts_what_it_drops_and_gives_each_bytes_arrival(monkeypatch):
    monkeypatch.setattr(I, "MAX_BUFFER", 1000)
    q = I.ByteQueue()
    for i in range(5):
        q.put(bytes([i]) * 300, arrived=10.0 + i)
    assert q.drops.queue_bytes == 600 and q.drops.queue_chunks == 2 and q.drops.datagrams == 5
    assert q.bytes_in == 1500
    s = I.Session(q, 1500, threading.Event())
    assert s.read(450) == bytes([2]) * 300 + bytes([3]) * 150
    assert s.read(1000) == bytes([3]) * 150 + bytes([4]) * 300
    assert [s.arrival_of(p) for p in (0, 299, 300, 449, 450, 599, 600, 10 ** 6)] == \
        [12.0, 12.0, 13.0, 13.0, 13.0, 13.0, 14.0, 14.0]


@pytest.mark.slow
def test_a_pause_ends_the_demuxers_file_quietly_and_the_session_resumes_until_loss():
    q = I.ByteQueue()
    stop = threading.Event()
    s = I.Session(q, 1000, stop, flush_ms=200)
    q.put(b"x" * 10)
    assert s.read() == b"x" * 10
    t = time.monotonic()
    assert s.read() == b"" and s.quiet and not s.ended_by_loss
    assert 0.15 <= time.monotonic() - t < 0.6
    assert s.read() == b""                           # sticky until resumed
    threading.Timer(0.2, lambda: q.put(b"y")).start()
    assert s.resume() and s.read() == b"y"
    assert s.read() == b"" and s.quiet
    assert not s.resume() and s.ended_by_loss        # nothing more before loss_ms


@pytest.mark.slow
def test_a_udp_input_counts_datagrams_the_kernel_dropped():
    port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    port.bind(("127.0.0.1", 0))
    p = port.getsockname()[1]
    port.close()
    stop = threading.Event()
    r = I.UdpReader("127.0.0.1", p, stop)
    r.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)   # a tiny buffer, filled before reading
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for _ in range(400):
        tx.sendto(b"\x47" + bytes(1315), ("127.0.0.1", p))
    r.start()
    try:
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and r.q.drops.datagrams < 1:
            time.sleep(0.05)
        time.sleep(0.3)
        for _ in range(5):                           # the kernel tells the count with the next datagrams
            tx.sendto(b"\x47" + bytes(1315), ("127.0.0.1", p))
            time.sleep(0.05)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and r.q.drops.datagrams + r.q.drops.socket_datagrams < 405:
            time.sleep(0.05)
        got, dropped = r.q.drops.datagrams, r.q.drops.socket_datagrams
    finally:
        tx.close()
        stop.set()
        r.join(2)
    if not r.ovfl:                                   # not Linux: the count is not available
        return
    assert got > 5 and dropped > 0 and got + dropped == 405, (got, dropped)
