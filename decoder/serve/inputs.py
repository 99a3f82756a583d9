"""Input readers: bytes of an MPEG-TS as they arrive, handed to the demuxer as a file.

    src = open_input(kind, where, stop)       # a reader thread, started
    f = src.session(loss_ms)                  # a file-like object for PyAV: read(n) blocks for data;
                                              # after loss_ms with nothing it reports end of file
    f.arrival_of(pos)                         # when the byte at stream position pos arrived (monotonic s)
    src.q.bytes_in, src.q.last_data           # counters for /metrics and /health; src.q.drops: InputDrops
    src.close()

Kinds: ``udp`` (a socket bound to HOST:PORT, datagrams of any size),
``http`` (a GET on the URL, reconnected with a back-off when it drops) and
``file`` (any container: ffmpeg plays it at real-time pace, ``-re``,
remuxed to MPEG-TS with the streams copied). A reader never interprets the bytes: garbage
goes to the demuxer, which resynchronises on the TS sync byte.

Every loss on the way in is counted (``InputDrops``): datagrams the kernel dropped because the
socket's buffer was full (``SO_RXQ_OVFL``, Linux), bytes and chunks dropped from a full queue,
and the TS continuity counter errors seen in what did arrive (a loss upstream, or ours).
"""

from __future__ import annotations

import bisect
import collections
import logging
import socket
import struct
import threading
import time
import urllib.request
from dataclasses import dataclass

log = logging.getLogger(__name__)

#: at most this many bytes wait for the demuxer (older ones are dropped: we never fall behind the input)
MAX_BUFFER = 4 << 20


@dataclass
class InputDrops:
    """What was lost on the way in (all cumulative)."""
    socket_datagrams: int = 0        #: dropped by the kernel: the socket's receive buffer was full
    queue_bytes: int = 0             #: dropped from the byte queue (the demuxer did not keep up)
    queue_chunks: int = 0            #: ... in so many datagrams / reads
    continuity_errors: int = 0       #: TS packets whose continuity counter skipped (a packet lost before)
    datagrams: int = 0               #: datagrams (or reads) received


#: linux/socket.h: ancillary data with the count of datagrams dropped for a full receive buffer
SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)
TS_SIZE = 188
#: a TS packet's PID for padding (no continuity counter)
NULL_PID = 0x1FFF


class ContinuityCheck:
    """Counts TS continuity counter errors in a byte stream cut anywhere (ISO 13818-1 2.4.3.3:
    the counter of a PID steps by one for each packet with a payload; one duplicate is allowed,
    and the discontinuity indicator resets it)."""

    def __init__(self):
        self.cc: dict[int, int] = {}
        self.dup: dict[int, bool] = {}
        self.errors = 0
        self.rest = b""

    def feed(self, b: bytes) -> None:
        d = self.rest + b if self.rest else b
        i, n = 0, len(d)
        while i + TS_SIZE <= n:
            if d[i] != 0x47:                      # not aligned (garbage, or a cut): find the next sync
                j = d.find(b"\x47", i + 1)
                i = j if j >= 0 else n
                continue
            self._packet(d[i + 1], d[i + 2], d[i + 3], d[i + 5] if d[i + 3] & 0x20 and d[i + 4] else 0)
            i += TS_SIZE
        self.rest = d[i:] if n - i < TS_SIZE else b""

    def _packet(self, b1: int, b2: int, b3: int, af_flags: int) -> None:
        pid = ((b1 & 0x1F) << 8) | b2
        if pid == NULL_PID or b1 & 0x80:          # padding, or transport_error_indicator set
            return
        cc, payload = b3 & 0x0F, bool(b3 & 0x10)
        last = self.cc.get(pid)
        self.cc[pid] = cc
        if last is None or af_flags & 0x80:      # first packet of the PID, or a declared discontinuity
            return
        if not payload:
            if cc != last:
                self.errors += 1
            return
        if cc == last and not self.dup.get(pid):
            self.dup[pid] = True                  # one duplicate packet is allowed
            return
        self.dup[pid] = False
        if cc != (last + 1) & 0x0F:
            self.errors += 1


class ByteQueue:
    """Bytes from a reader thread to the demuxer thread, each chunk with the time it arrived."""

    def __init__(self):
        self._chunks: collections.deque[tuple[bytes, float]] = collections.deque()
        self._size = 0
        self._cv = threading.Condition()
        self.bytes_in = 0
        self.drops = InputDrops()
        self.last_data = 0.0            # time.monotonic() of the last bytes
        self.closed = False
        self.ts = ContinuityCheck()

    @property
    def dropped_bytes(self) -> int:
        return self.drops.queue_bytes

    def put(self, b: bytes, arrived: float | None = None) -> None:
        if not b:
            return
        t = time.monotonic() if arrived is None else arrived
        self.ts.feed(b)
        with self._cv:
            self._chunks.append((b, t))
            self._size += len(b)
            self.bytes_in += len(b)
            self.drops.datagrams += 1
            self.drops.continuity_errors = self.ts.errors
            self.last_data = t
            while self._size > MAX_BUFFER:
                old, _ = self._chunks.popleft()
                self._size -= len(old)
                self.drops.queue_bytes += len(old)
                self.drops.queue_chunks += 1
            self._cv.notify_all()

    def get(self, n: int, timeout: float) -> tuple[bytes, list[tuple[int, float]]] | None:
        """Up to n bytes and [(length, arrival), ...] of the chunks they came from; None when nothing
        came for ``timeout`` s (or closed)."""
        end = time.monotonic() + timeout
        with self._cv:
            while not self._chunks:
                left = end - time.monotonic()
                if self.closed or left <= 0:
                    return None
                self._cv.wait(min(left, 0.1))
            out, parts = bytearray(), []
            while self._chunks and len(out) < n:
                c, t = self._chunks.popleft()
                take = n - len(out)
                if len(c) > take:
                    self._chunks.appendleft((c[take:], t))
                    c = c[:take]
                out += c
                parts.append((len(c), t))
                self._size -= len(c)
            return bytes(out), parts

    def wait_data(self, timeout: float) -> bool:
        end = time.monotonic() + timeout
        with self._cv:
            while not self._chunks and not self.closed:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(min(left, 0.1))
            return bool(self._chunks)

    def clear(self) -> None:
        with self._cv:
            self.drops.queue_bytes += self._size
            self.drops.queue_chunks += len(self._chunks)
            self._chunks.clear()
            self._size = 0

    def close(self) -> None:
        with self._cv:
            self.closed = True
            self._cv.notify_all()


#: arrival times kept per session (chunk ends): the demuxer reports positions at most its buffer behind
ARRIVALS_KEPT = 8192


class Session:
    """The file PyAV reads: ends (read() -> b"") after ``loss_ms`` without bytes, or when stopped.
    ``arrival_of(pos)``: when the byte at stream position ``pos`` arrived (for the latency measured
    from the datagram's arrival).

    After ``flush_ms`` without bytes it also reports an end (``quiet``), once: the demuxer then gives
    its last packets, which an MPEG-TS holds back until the next packet of the stream starts (a
    picture's end is not marked). The last picture before a pause or the input's end goes out then,
    not ``loss_ms`` later. If bytes come again before ``loss_ms``, ``resume()`` and a new demuxer carry
    on in the same session."""

    def __init__(self, q: ByteQueue, loss_ms: int, stop: threading.Event, flush_ms: int | None = None):
        self.q, self.loss_s, self.stop = q, loss_ms / 1000, stop
        self.flush_s = min(self.loss_s, (flush_ms if flush_ms is not None else loss_ms) / 1000)
        self.quiet = False
        self._waited = 0.0
        self.ended_by_loss = False
        self.pos = 0                             # bytes read, in all
        self.base = 0                            # where the current demuxer's position 0 is
        self._ends: list[int] = []               # stream position just after each chunk read
        self._times: list[float] = []            # ... and when that chunk arrived
        self.last_arrival = 0.0

    def read(self, n: int = 65536) -> bytes:
        if self.stop.is_set() or self.ended_by_loss or self.quiet:   # sticky: the demuxer asks again
            return b""
        self._waited = 0.0
        while True:
            got = self.q.get(max(1, min(n, 65536)), 0.1)
            if got:
                b, parts = got
                for ln, t in parts:
                    self.pos += ln
                    self._ends.append(self.pos)
                    self._times.append(t)
                    self.last_arrival = t
                if len(self._ends) > ARRIVALS_KEPT:
                    del self._ends[:ARRIVALS_KEPT // 2], self._times[:ARRIVALS_KEPT // 2]
                return b
            if self.stop.is_set() or self.q.closed:
                return b""
            self._waited += 0.1
            if self._waited >= self.flush_s:
                self.quiet = True
                if self._waited >= self.loss_s:
                    self.ended_by_loss = True
                return b""

    def resume(self) -> bool:
        """After a quiet end: wait for bytes until ``loss_ms`` in all; True when they came (a new
        demuxer may read on), False when the input is lost (``ended_by_loss``)."""
        if self.ended_by_loss or self.stop.is_set():
            return False
        left = self.loss_s - self._waited
        if left > 0 and self.q.wait_data(left):
            self.quiet = False
            self.base = self.pos                 # a new demuxer counts its positions from here
            return True
        self.ended_by_loss = not self.stop.is_set()
        return False

    def arrival_of(self, pos: int | None) -> float:
        """Arrival (monotonic s) of the chunk holding byte ``pos``; the latest when unknown or older
        than what is kept."""
        if pos is None or pos < 0 or not self._ends:
            return self.last_arrival or time.monotonic()
        i = bisect.bisect_right(self._ends, pos + self.base)
        return self._times[i] if i < len(self._times) else self.last_arrival

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return False

    def tell(self) -> int:
        return self.pos - self.base


class Reader(threading.Thread):
    kind = "?"

    def __init__(self, stop: threading.Event):
        super().__init__(daemon=True, name=f"input-{self.kind}")
        self.q = ByteQueue()
        self.stop = stop
        self.connects = 0
        self.error = ""

    def session(self, loss_ms: int, flush_ms: int | None = None) -> Session:
        return Session(self.q, loss_ms, self.stop, flush_ms)

    def close(self) -> None:
        self.q.close()


class UdpReader(Reader):
    kind = "udp"

    def __init__(self, host: str, port: int, stop: threading.Event):
        super().__init__(stop)
        from codec.errors import InputError
        self.sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
            try:                                   # the kernel's count of datagrams it dropped (Linux)
                self.sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
                self.ovfl = True
            except OSError:
                self.ovfl = False
            self.sock.bind((host, port))
        except OSError as e:
            self.sock.close()
            raise InputError(f"--input udp://{host}:{port}: cannot listen there ({e.strerror}); "
                             f"is another program using the port?") from None
        self.sock.settimeout(0.2)
        self.connects = 1

    def run(self) -> None:
        space = socket.CMSG_SPACE(4)
        while not self.stop.is_set() and not self.q.closed:
            try:
                b, anc, _, _ = self.sock.recvmsg(65536, space)
            except socket.timeout:
                continue
            except OSError as e:
                self.error = str(e)
                time.sleep(0.2)
                continue
            t = time.monotonic()
            for level, kind, data in anc:
                if level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL and len(data) >= 4:
                    # cumulative for the socket's life (a fresh socket: from 0)
                    self.q.drops.socket_datagrams = struct.unpack("I", data[:4])[0]
            self.q.put(b, t)
        self.sock.close()


class HttpReader(Reader):
    kind = "http"

    def __init__(self, url: str, stop: threading.Event):
        super().__init__(stop)
        self.url = url

    def run(self) -> None:
        backoff = 0.25
        while not self.stop.is_set() and not self.q.closed:
            try:
                with urllib.request.urlopen(self.url, timeout=2) as r:
                    self.connects += 1
                    backoff = 0.25
                    while not self.stop.is_set():
                        try:
                            b = r.read1(65536)
                        except socket.timeout:
                            continue
                        if not b:
                            break
                        self.q.put(b)
            except Exception as e:             # refused, reset, HTTP error: try again, slower and slower
                if str(e) != self.error:
                    log.warning("input %s: %s (retrying)", self.url, e)
                self.error = str(e)
            self.stop.wait(backoff)
            backoff = min(4.0, backoff * 2)


class FileReader(Reader):
    """A file (any container ffmpeg reads) played at real-time pace as MPEG-TS (ffmpeg -re, streams copied)."""
    kind = "file"

    def __init__(self, path, stop: threading.Event, loop: bool = False):
        super().__init__(stop)
        self.path, self.loop = path, loop
        self.proc = None

    def run(self) -> None:
        import subprocess
        from codec.media import ffmpeg_exe
        while not self.stop.is_set() and not self.q.closed:
            args = [ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-nostdin", "-re"]
            if self.loop:
                args += ["-stream_loop", "-1"]
            args += ["-i", str(self.path), "-map", "0:v:0?", "-map", "0:a:0?", "-c", "copy", "-f", "mpegts", "pipe:1"]
            self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
            self.connects += 1
            try:
                while not self.stop.is_set():
                    b = self.proc.stdout.read1(65536)
                    if not b:
                        break
                    self.q.put(b)
            finally:
                if self.proc.poll() is None:
                    self.proc.terminate()
                try:
                    _, err = self.proc.communicate(timeout=2)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    err = b""
                if err:
                    self.error = err.decode(errors="replace").strip()[-300:]
            if not self.loop:
                break

    def close(self) -> None:
        super().close()
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()


def open_input(kind: str, where, stop: threading.Event, loop: bool = False) -> Reader:
    if kind == "udp":
        r: Reader = UdpReader(where[0], where[1], stop)
    elif kind == "http":
        r = HttpReader(where, stop)
    else:
        r = FileReader(where, stop, loop)
    r.start()
    return r
