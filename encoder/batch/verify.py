"""The self-check: read the stream back out of a marked file and compare its keys with the score sent.

    self_check(path, sent, key, carriers=("audio",)) -> Check

input:  a marked programme as written (the file itself, not the encoder's
        buffers), the score the encoder sent, the key, the carriers it used;
output: a ``Check``: ok when every key of the score came back from the file,
        in order, with the same shape, placement and kind, and each of its six
        gesture times within half a K-layer tick (the K layer's resolution),
        and no K window was lost; else the first difference in words.

Built on ``codec`` only (the encoder never imports the decoder): carrier
frames by ``codec.audiomark.AudioModem.detect_blocks`` over the decoded audio
track (and ``codec.videomark.io.scan_file`` with the video carrier), their
payloads concatenated in order into one byte stream, cut into packets
(``codec.stream.packet.split``), fed to ``codec.stream.reassembly.Reassembler``
(parity restores what a frame lost), its K layer joined into a score.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass

from codec.score import Score
from codec.stream import klayer, packet
from codec.stream.reassembly import Reassembler

#: the largest time difference a K layer round trip makes (times travel on a 10 ms grid)
TIME_TOLERANCE_MS = klayer.TICK_MS // 2


@dataclass
class Check:
    ok: bool
    reason: str
    keys_sent: int
    keys_back: int
    keys_matching: int
    worst_time_error_ms: int
    k_windows: int
    k_windows_lost: int
    audio_packets: int
    video_packets: int | None
    seconds: float

    def to_json(self) -> dict:
        return asdict(self)


def _audio_payloads(path, info, key: bytes, audio_stream: int) -> list[bytes]:
    from codec.audiomark import AudioModem
    from codec.mediaread import audio_blocks
    a = info.audio_stream(audio_stream)
    modem = AudioModem(a.sample_rate, key)
    return [f.payload for f in modem.detect_blocks(audio_blocks(path, 1 << 16, audio_stream, info=info))]


def _video_payloads(path, key: bytes) -> list[bytes]:
    from codec.videomark.io import probe as vprobe, scan_file
    vi = vprobe(path)
    seen: dict[int, bytes] = {}
    base, last = 0, None
    for _, p in scan_file(path, key, vi):
        if p is None:
            continue
        c = p.counter
        if last is not None and c < last and last - c > 0x8000:      # the 16-bit counter wrapped
            base += 0x10000
        last = c
        seen.setdefault(base + c, p.payload)
    return [b for _, b in sorted(seen.items())]


def _packets(payloads: list[bytes]) -> list[packet.Packet]:
    return [p for _, p in packet.split(b"".join(payloads)) if p is not None]


def compare_keys(sent: Score, back: Score) -> tuple[int, int, str]:
    """(keys matching from the start, worst time error among them ms, first difference or "")."""
    worst, n = 0, 0
    for i, (a, b) in enumerate(zip(sent.keys, back.keys)):
        if (a.shape, a.placement, a.kind) != (b.shape, b.placement, b.kind):
            return n, worst, (f"key {i} at {a.shape_target_ms} ms: sent shape {a.shape} placement {a.placement} "
                              f"({a.kind}), read back shape {b.shape} placement {b.placement} ({b.kind})")
        err = max(abs(getattr(a, f) - getattr(b, f)) for f in klayer.FIELDS)
        if err > TIME_TOLERANCE_MS:
            return n, max(worst, err), f"key {i} at {a.shape_target_ms} ms: its times differ by {err} ms"
        worst = max(worst, err)
        n += 1
    if len(sent.keys) != len(back.keys):
        return n, worst, f"{len(sent.keys)} keys sent, {len(back.keys)} read back"
    return n, worst, ""


def self_check(path: str | os.PathLike, sent: Score, key: bytes, carriers=("audio",),
               audio_stream: int = 0) -> Check:
    """Read the stream out of PATH and compare it with SENT (see the module's docstring)."""
    from codec.probe import probe
    t0 = time.monotonic()
    info = probe(path, scan=False)
    pk = _packets(_audio_payloads(path, info, key, audio_stream))
    n_audio = len(pk)
    n_video = None
    if "video" in carriers:
        vp = _packets(_video_payloads(path, key))
        n_video = len(vp)
        pk += vp                                           # K again: the reassembler drops duplicates
    r = Reassembler(key)
    for p in pk:
        if packet.layer_of(p) == packet.T_K:               # (None: a damaged header, of no use)
            r.push(p.to_bytes())
    wins = r.k_windows()
    lost = sum(w is None for w in wins)
    back = klayer.join_windows(wins) if wins else Score()
    n, worst, diff = compare_keys(sent, back)
    if not pk:
        diff = "no cuecast stream in the file (not marked, or marked with another key)"
    elif lost:
        diff = f"{lost} of {len(wins)} key-layer windows lost" + (f"; {diff}" if diff else "")
    return Check(ok=not diff, reason=diff or "every key read back", keys_sent=len(sent.keys),
                 keys_back=len(back.keys), keys_matching=n, worst_time_error_ms=worst, k_windows=len(wins),
                 k_windows_lost=lost, audio_packets=n_audio, video_packets=n_video,
                 seconds=round(time.monotonic() - t0, 3))
