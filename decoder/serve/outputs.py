"""Where the daemon's pictures and events go.

    ProgrammeWriter(kind, where, width, height, fps, bitrate)  the programme with the cuer composited:
        MPEG-TS over UDP (datagrams of 7 TS packets) or an HLS folder (2 s segments, 6 in the list)
    OverlayWriter(kind, where, size, fps)    the cuer alone, RGBA (NUT, rawvideo rgba): a path/FIFO or UDP
    EventWriter(kind, where)                 JSON lines: a path (appended, flushed), UDP datagrams, stdout

Every writer takes its own timestamps (the output clock never goes back, whatever the
input's time base does) and never raises on a consumer that went away: a UDP
receiver that is not there costs nothing, a closed FIFO stops that output only.
"""

from __future__ import annotations

import json
import logging
import socket
import sys
import threading
from fractions import Fraction

import numpy as np

from codec.errors import MediaError

log = logging.getLogger(__name__)

TS_DATAGRAM = 188 * 7


class UdpSink:
    """A write-only file that sends what it is given as UDP datagrams."""

    def __init__(self, host: str, port: int, size: int = TS_DATAGRAM):
        self.addr = (host, port)
        self.sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_DGRAM)
        self.size = size
        self.buf = bytearray()
        self.sent = 0
        self.errors = 0

    def write(self, b) -> int:
        self.buf += b
        while len(self.buf) >= self.size:
            self._send(bytes(self.buf[:self.size]))
            del self.buf[:self.size]
        return len(b)

    def _send(self, d: bytes) -> None:
        try:
            self.sock.sendto(d, self.addr)
            self.sent += len(d)
        except OSError:                       # nobody listening (ICMP refused), buffer full: a lost datagram
            self.errors += 1

    def flush(self) -> None:
        if self.buf:
            self._send(bytes(self.buf))
            self.buf.clear()

    def seekable(self) -> bool:
        return False

    def writable(self) -> bool:
        return True

    def close(self) -> None:
        self.flush()
        self.sock.close()


class ProgrammeWriter:
    def __init__(self, kind: str, where, width: int, height: int, fps: int = 25, bitrate: str = "1500k"):
        import av
        self.kind, self.fps = kind, fps
        self.sink = None
        if kind == "udp":
            self.sink = UdpSink(*where)
            self.c = av.open(self.sink, "w", format="mpegts")
        elif kind == "hls":
            where.mkdir(parents=True, exist_ok=True)
            self.c = av.open(str(where / "index.m3u8"), "w", format="hls",
                             options={"hls_time": "2", "hls_list_size": "6",
                                      "hls_flags": "delete_segments+independent_segments"})
        else:
            raise MediaError(f"unknown output kind {kind}")
        self.v = self.c.add_stream("libx264", rate=fps)
        self.v.width, self.v.height = width, height
        self.v.pix_fmt = "yuv420p"
        self.v.bit_rate = _bits(bitrate)
        self.v.options = {"preset": "ultrafast", "tune": "zerolatency", "g": str(2 * fps), "threads": "1"}
        self.v.codec_context.time_base = Fraction(1, fps)
        self.a = self.c.add_stream("aac", rate=48000, layout="stereo")
        self.a.bit_rate = 128000
        self.a.codec_context.time_base = Fraction(1, 48000)
        self.resampler = av.AudioResampler(format="fltp", layout="stereo", rate=48000)
        self.v_pts = -1
        self.a_pts = 0
        self.frames = 0
        self.lock = threading.Lock()
        self.broken = ""

    def video(self, rgb: np.ndarray, out_ms: int) -> None:
        import av
        pts = max(self.v_pts + 1, out_ms * self.fps // 1000)
        f = av.VideoFrame.from_ndarray(rgb, format="rgb24")
        f.pts = pts
        f.time_base = Fraction(1, self.fps)
        self.v_pts = pts
        self._mux(self.v.encode(f))
        self.frames += 1

    def audio(self, frame, out_ms: int) -> None:
        """``frame``: a decoded av.AudioFrame (any format/rate/layout)."""
        want = out_ms * 48000 // 1000
        if want > self.a_pts + 48000 // 5:        # a gap in the input: jump the clock (no silence filler)
            self.a_pts = want
        frame.pts = None
        for r in self.resampler.resample(frame):
            r.pts = self.a_pts
            r.time_base = Fraction(1, 48000)
            self.a_pts += r.samples
            self._mux(self.a.encode(r))

    @property
    def audio_ms(self) -> int:
        return self.a_pts * 1000 // 48000

    def _mux(self, pkts) -> None:
        if self.broken:
            return
        try:
            self.c.mux(pkts)
        except Exception as e:                      # a full disk, a removed folder: that output stops
            self.broken = str(e)
            log.error("output %s stopped: %s", self.kind, e)

    def close(self) -> None:
        try:
            self._mux(self.v.encode(None))
            self._mux(self.a.encode(None))
            self.c.close()
        except Exception as e:
            log.warning("output close: %s", e)
        if self.sink is not None:
            self.sink.close()


class OverlayWriter:
    """The cuer alone as RGBA (transparent when off), NUT with rawvideo rgba, one frame per programme frame."""

    def __init__(self, kind: str, where, size: int, fps: int = 25):
        import av
        self.sink = UdpSink(where[0], where[1], 60000) if kind == "udp" else open(where, "wb", buffering=0)
        # no seek index: the NUT muxer would keep an entry per syncpoint (one per frame here) for the
        # index it writes at the end, ~140 bytes a frame for the daemon's life (+12 MB/h at 25 fps)
        self.c = av.open(self.sink, "w", format="nut", options={"write_index": "0"})
        self.s = self.c.add_stream("rawvideo", rate=fps)
        self.s.width = self.s.height = size
        self.s.pix_fmt = "rgba"
        self.s.codec_context.time_base = Fraction(1, fps)
        self.fps, self.pts, self.size = fps, -1, size
        self.broken = ""
        self.blank = np.zeros((size, size, 4), np.uint8)

    def frame(self, rgba: np.ndarray | None, out_ms: int) -> None:
        import av
        if self.broken:
            return
        f = av.VideoFrame.from_ndarray(self.blank if rgba is None else rgba, format="rgba")
        self.pts = max(self.pts + 1, out_ms * self.fps // 1000)
        f.pts = self.pts
        f.time_base = Fraction(1, self.fps)
        try:
            self.c.mux(self.s.encode(f))
        except Exception as e:                     # the reader closed the FIFO
            self.broken = str(e)
            log.warning("overlay output stopped: %s", e)

    def close(self) -> None:
        try:
            if not self.broken:
                self.c.close()
        except Exception:
            pass
        try:
            self.sink.close()
        except Exception:
            pass


class EventWriter:
    def __init__(self, kind: str, where):
        self.kind = kind
        self.lock = threading.Lock()
        self.count = 0
        if kind == "udp":
            self.sink = UdpSink(where[0], where[1], 65000)
        elif kind == "file":
            self.f = open(where, "a", encoding="utf-8")
        elif kind == "stdout":
            self.f = sys.stdout

    def write(self, obj: dict) -> None:
        if self.kind == "none":
            return
        line = json.dumps(obj, ensure_ascii=False, separators=(",", ":"))
        with self.lock:
            self.count += 1
            try:
                if self.kind == "udp":
                    self.sink._send(line.encode())
                else:
                    self.f.write(line + "\n")
                    self.f.flush()
            except (OSError, ValueError) as e:
                log.warning("event output: %s", e)
                self.kind = "none"

    def close(self) -> None:
        if self.kind == "file":
            self.f.close()
        elif self.kind == "udp":
            self.sink.sock.close()


def _bits(rate: str) -> int:
    r = rate.strip().lower()
    mult = 1000 if r.endswith("k") else 1_000_000 if r.endswith("m") else 1
    try:
        return int(float(r.rstrip("km")) * mult)
    except ValueError:
        from codec.errors import InputError
        raise InputError(f"video_bitrate {rate!r}: give bits per second, e.g. 1500k") from None
