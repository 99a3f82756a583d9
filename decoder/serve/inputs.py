"""Input readers: bytes of an MPEG-TS as they arrive, handed to the demuxer as a file.

    src = open_input(kind, where, stop)       # a reader thread, started
    f = src.session(loss_ms)                  # a file-like object for PyAV: read(n) blocks for data;
                                              # after loss_ms with nothing it reports end of file
    src.bytes_in, src.last_data               # counters for /metrics and /health
    src.close()

Kinds: ``udp`` (a socket bound to HOST:PORT, datagrams of any size),
``http`` (a GET on the URL, reconnected with a back-off when it drops) and
``file`` (any container: ffmpeg plays it at real-time pace, ``-re``,
remuxed to MPEG-TS with the streams copied). A reader never interprets the bytes: garbage
goes to the demuxer, which resynchronises on the TS sync byte.
"""

from __future__ import annotations

import collections
import logging
import socket
import threading
import time
import urllib.request

log = logging.getLogger(__name__)

#: at most this many bytes wait for the demuxer (older ones are dropped: we never fall behind the input)
MAX_BUFFER = 4 << 20


class ByteQueue:
    """Bytes from a reader thread to the demuxer thread."""

    def __init__(self):
        self._chunks: collections.deque[bytes] = collections.deque()
        self._size = 0
        self._cv = threading.Condition()
        self.bytes_in = 0
        self.dropped_bytes = 0
        self.last_data = 0.0            # time.monotonic() of the last bytes
        self.closed = False

    def put(self, b: bytes) -> None:
        if not b:
            return
        with self._cv:
            self._chunks.append(b)
            self._size += len(b)
            self.bytes_in += len(b)
            self.last_data = time.monotonic()
            while self._size > MAX_BUFFER:
                old = self._chunks.popleft()
                self._size -= len(old)
                self.dropped_bytes += len(old)
            self._cv.notify_all()

    def get(self, n: int, timeout: float) -> bytes | None:
        """Up to n bytes; None when nothing came for ``timeout`` s (or closed)."""
        end = time.monotonic() + timeout
        with self._cv:
            while not self._chunks:
                left = end - time.monotonic()
                if self.closed or left <= 0:
                    return None
                self._cv.wait(min(left, 0.1))
            out = bytearray()
            while self._chunks and len(out) < n:
                c = self._chunks.popleft()
                take = n - len(out)
                if len(c) > take:
                    self._chunks.appendleft(c[take:])
                    c = c[:take]
                out += c
                self._size -= len(c)
            return bytes(out)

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
            self.dropped_bytes += self._size
            self._chunks.clear()
            self._size = 0

    def close(self) -> None:
        with self._cv:
            self.closed = True
            self._cv.notify_all()


class Session:
    """The file PyAV reads: ends (read() -> b"") after ``loss_ms`` without bytes, or when stopped."""

    def __init__(self, q: ByteQueue, loss_ms: int, stop: threading.Event):
        self.q, self.loss_s, self.stop = q, loss_ms / 1000, stop
        self.ended_by_loss = False
        self.pos = 0

    def read(self, n: int = 65536) -> bytes:
        if self.stop.is_set() or self.ended_by_loss:      # sticky: the demuxer asks again after an end
            return b""
        waited = 0.0
        while True:
            b = self.q.get(max(1, min(n, 65536)), 0.1)
            if b:
                self.pos += len(b)
                return b
            if self.stop.is_set() or self.q.closed:
                return b""
            waited += 0.1
            if waited >= self.loss_s:
                self.ended_by_loss = True
                return b""

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return False

    def tell(self) -> int:
        return self.pos


class Reader(threading.Thread):
    kind = "?"

    def __init__(self, stop: threading.Event):
        super().__init__(daemon=True, name=f"input-{self.kind}")
        self.q = ByteQueue()
        self.stop = stop
        self.connects = 0
        self.error = ""

    def session(self, loss_ms: int) -> Session:
        return Session(self.q, loss_ms, self.stop)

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
            self.sock.bind((host, port))
        except OSError as e:
            self.sock.close()
            raise InputError(f"--input udp://{host}:{port}: cannot listen there ({e.strerror}); "
                             f"is another program using the port?") from None
        self.sock.settimeout(0.2)
        self.connects = 1

    def run(self) -> None:
        while not self.stop.is_set() and not self.q.closed:
            try:
                b = self.sock.recv(65536)
            except socket.timeout:
                continue
            except OSError as e:
                self.error = str(e)
                time.sleep(0.2)
                continue
            self.q.put(b)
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
