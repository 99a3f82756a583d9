"""Where the daemon's pictures and events go.

    ProgrammeWriter(kind, where, VideoSpec | None, audio stream | None, bitrate)  the programme: MPEG-TS
        over UDP (datagrams of 7 TS packets) or an HLS folder (2 s segments, 6 in the list); its sound
        copied, its pictures encoded with the cuer composited (``picture``) or copied (``copy``: passthrough)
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
from dataclasses import dataclass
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


#: the output's clock: 90 kHz ticks (MPEG-TS's own)
TICKS = 90000
TB = Fraction(1, TICKS)


@dataclass(frozen=True)
class VideoSpec:
    codec: str              #: the input's codec ("h264": passthrough possible)
    width: int
    height: int
    rate: Fraction          #: frames per second


class ProgrammeWriter:
    """The programme out: its sound and, in passthrough, its pictures copied packet for packet;
    cued pictures encoded (libx264) into the same video stream. Every timestamp is given on the
    output clock in 90 kHz ticks; decoding timestamps are kept increasing per stream (an encoded
    picture's is its presentation time less the input's reordering delay, ``reorder``, so that the
    input's packets and ours follow each other in one stream)."""

    def __init__(self, kind: str, where, video: VideoSpec | None, audio=None, bitrate: str = "1500k"):
        import av
        self.kind = kind
        self.sink = None
        opts = {"max_interleave_delta": "100000"}     # never hold a stream back for long (live)
        if kind == "udp":
            self.sink = UdpSink(*where)
            # a small I/O buffer, flushed after each packet, and the sink's part datagram sent after each
            # write: a picture's last bytes would otherwise wait for the next picture's (32 KB: ~0.5 s
            # of a 500 kbit/s programme, the whole tail at the input's end)
            self.c = av.open(self.sink, "w", format="mpegts", options={**opts, "flush_packets": "1"},
                             buffer_size=TS_DATAGRAM)
        elif kind == "hls":
            where.mkdir(parents=True, exist_ok=True)
            self.c = av.open(str(where / "index.m3u8"), "w", format="hls",
                             options={**opts, "hls_time": "2", "hls_list_size": "6",
                                      "hls_flags": "delete_segments+independent_segments"})
        else:
            raise MediaError(f"unknown output kind {kind}")
        self.video, self.v, self.a = video, None, None
        if video is not None:
            self.v = self.c.add_stream("libx264", rate=video.rate)
            self.v.width, self.v.height = video.width, video.height
            self.v.pix_fmt = "yuv420p"
            self.v.bit_rate = _bits(bitrate)
            fps = max(1, round(video.rate))
            self.v.options = {"preset": "ultrafast", "tune": "zerolatency", "g": str(2 * fps), "threads": "1",
                              "forced-idr": "1"}
            self.v.time_base = TB
            self.v.codec_context.time_base = TB
        if audio is not None:
            self.a = self.c.add_stream_from_template(audio)   # the programme's own sound, copied
            self.a.time_base = TB
        self.spec = spec_of(video, audio)
        self.reorder = 0                    # ticks: the input's largest pts - dts
        self._dts = {"v": None, "a": None}
        self.frames = 0                     # pictures written (copied or encoded)
        self.copied = 0
        self.encoded = 0
        self.audio_packets = 0
        self.broken = ""

    def copy(self, pkt, kind: str, pts: int, dts: int | None) -> None:
        """An input packet (kind "v" or "a") at ``pts``/``dts`` ticks of the output clock."""
        stream = self.v if kind == "v" else self.a
        if stream is None:
            return
        pkt.stream = stream
        pkt.time_base = TB
        self._stamp(pkt, kind, pts, dts if dts is not None else pts)
        self._mux([pkt])
        if kind == "v":
            self.frames += 1
            self.copied += 1
        else:
            self.audio_packets += 1

    def picture(self, rgb: np.ndarray, pts: int, key: bool = False) -> None:
        """A picture to encode, shown at ``pts`` ticks; ``key``: an IDR (after passed-through pictures)."""
        import av
        f = av.VideoFrame.from_ndarray(rgb, format="rgb24")
        f.pts = pts
        f.time_base = TB
        if key:
            f.pict_type = av.video.frame.PictureType.I
        pkts = self.v.encode(f)
        for q in pkts:
            self._stamp(q, "v", q.pts, q.pts - self.reorder)
        self._mux(pkts)
        self.frames += 1
        self.encoded += 1

    def _stamp(self, pkt, kind: str, pts: int, dts: int) -> None:
        last = self._dts[kind]
        if last is not None and dts <= last:
            dts = last + 1
        pkt.dts, pkt.pts = dts, max(pts, dts)
        self._dts[kind] = dts

    @property
    def audio_ms(self) -> int:
        d = self._dts["a"]
        return 0 if d is None else d * 1000 // TICKS

    def _mux(self, pkts) -> None:
        if self.broken:
            return
        try:
            self.c.mux(pkts)
            if self.sink is not None:
                self.sink.flush()
        except Exception as e:                      # a full disk, a removed folder: that output stops
            self.broken = str(e)
            log.error("output %s stopped: %s", self.kind, e, exc_info=True)

    def close(self) -> None:
        try:
            if self.v is not None and self.encoded:
                for q in self.v.encode(None):
                    self._stamp(q, "v", q.pts, q.pts - self.reorder)
                    self._mux([q])
            self.c.close()
        except Exception as e:
            log.warning("output close: %s", e)
        if self.sink is not None:
            self.sink.close()


def spec_of(video: VideoSpec | None, audio) -> tuple:
    """What a writer is made for: a new session with the same spec keeps the writer (and the output)."""
    a = None
    if audio is not None:
        cc = audio.codec_context
        a = (cc.name, cc.sample_rate, getattr(cc.layout, "name", None), bytes(cc.extradata or b""))
    return (video, a)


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
