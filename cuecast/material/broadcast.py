"""Subtitles carried inside a programme the way broadcasts carry them (test material).

- ``teletext_ts(cues, path, page=0x888)``: an MPEG transport stream with one
  DVB teletext stream (EN 300 472 PES of EN 300 706 packets): a subtitle page
  (C4 erase, C6 subtitle, French national characters) sent at each cue's
  start with its rows in boxed double height and the speaker's colour, an
  empty page at its end, each page closed by a time-filling header (page FF)
  as broadcasters do. ``with_stream(programme, ts, out)`` muxes it into a
  programme with ffmpeg (streams copied).
- ``with_cea608(programme, cues, out)``: the programme's H.264 re-encoded
  without B-frames and CEA-608 captions (pop-on, field 1) put into its
  pictures as ATSC A/53 SEI user data, the way a US programme carries them
  (``cuecast.material.subfiles`` writes the same captions as SCC).

Written from the specifications, independently of ffmpeg's decoders that
read them back (libzvbi's teletext decoder, ``cc_dec``).
"""

from __future__ import annotations

import os
import subprocess
from typing import Sequence

from codec.media import ffmpeg_exe
from .subfiles import SubCue

# --- teletext (EN 300 706) -------------------------------------------------------------------

HAMMING84 = (0x15, 0x02, 0x49, 0x5E, 0x64, 0x73, 0x38, 0x2F, 0xD0, 0xC7, 0x8C, 0x9B, 0xA1, 0xB6, 0xFD, 0xEA)
#: the French national option subset of the Latin G0 set (C12 C13 C14 = 0 0 1)
FRENCH_G0 = {"é": 0x23, "ï": 0x24, "à": 0x40, "ë": 0x5B, "ê": 0x5C, "ù": 0x5D, "î": 0x5E, "è": 0x60, "â": 0x7B,
             "ô": 0x7C, "û": 0x7D, "ç": 0x7E}
TELETEXT_COLOUR = {"red": 0x01, "green": 0x02, "yellow": 0x03, "blue": 0x04, "magenta": 0x05, "cyan": 0x06,
                   "white": 0x07}


def _odd(b: int) -> int:
    return b | (0x80 if bin(b & 0x7F).count("1") % 2 == 0 else 0)


def _chars(text: str) -> list[int]:
    import unicodedata
    out = []
    for ch in text.replace("’", "'").replace("œ", "oe").replace("…", "...").replace("«", '"').replace("»", '"'):
        if ch in FRENCH_G0:
            out.append(FRENCH_G0[ch])
        elif 0x20 <= ord(ch) < 0x7F and ch not in "#$@[\\]^_`{|}~":
            out.append(ord(ch))
        else:
            base = unicodedata.normalize("NFD", ch)[0]
            out.append(ord(base) if 0x20 <= ord(base) < 0x7F else 0x20)
    return out


def _mrag(row: int, magazine: int = 8) -> list[int]:
    m = magazine & 7
    return [HAMMING84[m | ((row & 1) << 3)], HAMMING84[row >> 1]]


def _header(page: int, erase: bool, subtitle: bool = True) -> bytes:
    units, tens = page & 0xF, (page >> 4) & 0xF
    s2 = 0x8 if erase else 0                          # C4 erase page
    s4 = 0x8 if subtitle else 0                       # C6 subtitle
    c7_10 = 0x1 if subtitle else 0                    # C7 suppress header
    c11_14 = 0x2                                      # C12 C13 C14 = 1 0 0: the French national option
    body = [HAMMING84[units], HAMMING84[tens], HAMMING84[0], HAMMING84[s2], HAMMING84[0], HAMMING84[s4],
            HAMMING84[c7_10], HAMMING84[c11_14]]
    return bytes(_mrag(0, page >> 8) + body + [_odd(0x20)] * 32)


def _row(row: int, colour: str, text: str, magazine: int = 8) -> bytes:
    chars = [0x0D, 0x0B, 0x0B, TELETEXT_COLOUR.get(colour, 0x07)] + _chars(text)[:34] + [0x0A, 0x0A]
    chars = chars[:40] + [0x20] * (40 - len(chars[:40]))
    return bytes(_mrag(row, magazine) + [_odd(c) for c in chars])


def _rev(b: int) -> int:
    return int(f"{b:08b}"[::-1], 2)


def _data_unit(packet42: bytes, line: int) -> bytes:
    """An EN 300 472 data unit (EBU teletext subtitle): bits in transmission order (each byte reversed)."""
    return bytes([0x03, 0x2C, 0xE0 | (line & 0x1F), 0xE4]) + bytes(_rev(b) for b in packet42)


def _pes(units: list[bytes], pts_90k: int) -> bytes:
    payload = bytes([0x10]) + b"".join(units)
    header_data = _pts(pts_90k) + b"\xff" * (0x24 - 5)
    body = bytes([0x84, 0x80, 0x24]) + header_data + payload
    total = 6 + len(body)
    pad = (-total) % 184
    while pad >= 46:
        body += bytes([0xFF, 0x2C]) + b"\xff" * 44
        pad -= 46
    body += b"\xff" * pad if pad else b""
    return b"\x00\x00\x01\xbd" + len(body).to_bytes(2, "big") + body


def _pts(t: int) -> bytes:
    t &= (1 << 33) - 1
    return bytes([0x21 | ((t >> 29) & 0x0E), (t >> 22) & 0xFF, 0x01 | ((t >> 14) & 0xFE), (t >> 7) & 0xFF,
                  0x01 | ((t << 1) & 0xFE)])


def _crc32(data: bytes) -> int:
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b << 24
        for _ in range(8):
            crc = ((crc << 1) ^ 0x04C11DB7) & 0xFFFFFFFF if crc & 0x80000000 else (crc << 1) & 0xFFFFFFFF
    return crc


def _section(table_id: int, ext: int, body: bytes) -> bytes:
    n = len(body) + 9
    sec = bytes([table_id, 0xB0 | (n >> 8), n & 0xFF, ext >> 8, ext & 0xFF, 0xC1, 0, 0]) + body
    return sec + _crc32(sec).to_bytes(4, "big")


class _TS:
    def __init__(self):
        self.cc: dict[int, int] = {}
        self.out = bytearray()

    def packets(self, pid: int, data: bytes, pcr: int | None = None) -> None:
        """``data`` (a PES or a pointer field and section) cut into 188-byte packets, the last stuffed."""
        first = True
        while first or data:
            has_af, af = False, b""
            if first and pcr is not None:
                base = pcr & ((1 << 33) - 1)
                af = bytes([0x10, base >> 25 & 0xFF, base >> 17 & 0xFF, base >> 9 & 0xFF, base >> 1 & 0xFF,
                            (base & 1) << 7 | 0x7E, 0])
                has_af = True
            room = 184 - (1 + len(af) if has_af else 0)
            if len(data) < room:
                need = room - len(data)
                if not has_af:
                    has_af, need = True, need - 1
                    af = (b"\x00" + b"\xff" * (need - 1)) if need > 0 else b""
                else:
                    af += b"\xff" * need
                room = 184 - (1 + len(af))
            chunk, data = data[:room], data[room:]
            cc = self.cc.get(pid, 0)
            self.cc[pid] = (cc + 1) & 0xF
            hdr = bytes([0x47, (0x40 if first else 0) | (pid >> 8), pid & 0xFF, (0x30 if has_af else 0x10) | cc])
            pkt = hdr + (bytes([len(af)]) + af if has_af else b"") + chunk
            assert len(pkt) == 188, len(pkt)
            self.out += pkt
            first = False


def teletext_ts(cues: Sequence[SubCue], path: str | os.PathLike, page: int = 0x888, pid: int = 0x101,
                language: str = "fra", start_ms: int = 0, end_ms: int | None = None) -> str:
    """Write an MPEG-TS whose one stream is DVB teletext subtitles on ``page`` (hex, 0x888); cue times
    count from ``start_ms`` on the transport stream's clock (where the programme's file starts)."""
    ts = _TS()
    pat = _section(0x00, 1, bytes([0, 1, 0xE0 | 0x10, 0x00]))                    # programme 1 -> PMT 0x1000
    desc = bytes([0x56, 5]) + language.encode()[:3] + bytes([(0x02 << 3) | (page >> 8 & 7), page & 0xFF])
    pmt = _section(0x02, 1, bytes([0xE0 | pid >> 8, pid & 0xFF, 0xF0, 0]) +
                   bytes([0x06, 0xE0 | pid >> 8, pid & 0xFF, 0xF0, len(desc)]) + desc)
    filler = _header((page & 0xF00) | 0xFF, erase=False, subtitle=False)
    events = []
    for c in cues:
        rows = c.rows[-2:]
        lines = [22] if len(rows) == 1 else [20, 22]
        packets = [_header(page, erase=True)] + [_row(r, col, t, page >> 8) for r, (col, t) in zip(lines, rows)]
        events.append((c.start_ms, packets + [filler]))
        events.append((c.end_ms, [_header(page, erase=True), filler]))
    if end_ms is not None:
        events.append((end_ms, [filler]))
    for t_ms, pkts in sorted(events, key=lambda e: e[0]):
        t90 = (t_ms + start_ms) * 90
        ts.packets(0, b"\x00" + pat)
        ts.packets(0x1000, b"\x00" + pmt)
        ts.packets(pid, _pes([_data_unit(p, 7 + k) for k, p in enumerate(pkts)], t90), pcr=t90 - 9000)
    with open(path, "wb") as f:
        f.write(bytes(ts.out))
    return os.fspath(path)


def dvb_bitmap_ts(path: str | os.PathLike, pid: int = 0x102, language: str = "fra") -> str:
    """An MPEG-TS with one DVB bitmap subtitle stream (EN 300 743: the subtitling descriptor, one PES
    with an end-of-display-set segment): what a DVB broadcast's pictures-of-text track looks like to a
    demuxer."""
    ts = _TS()
    pat = _section(0x00, 1, bytes([0, 1, 0xE0 | 0x10, 0x00]))
    desc = bytes([0x59, 8]) + language.encode()[:3] + bytes([0x10, 0, 1, 0, 1])
    pmt = _section(0x02, 1, bytes([0xE0 | pid >> 8, pid & 0xFF, 0xF0, 0]) +
                   bytes([0x06, 0xE0 | pid >> 8, pid & 0xFF, 0xF0, len(desc)]) + desc)
    for t_ms in (500, 2000):
        t90 = t_ms * 90 + 126000
        seg = bytes([0x0F, 0x80, 0, 1, 0, 0])                         # end of display set, page 1
        body = bytes([0x80, 0x80, 5]) + _pts(t90) + bytes([0x20, 0x00]) + seg + b"\xff"
        ts.packets(0, b"\x00" + pat)
        ts.packets(0x1000, b"\x00" + pmt)
        ts.packets(pid, b"\x00\x00\x01\xbd" + len(body).to_bytes(2, "big") + body, pcr=t90 - 9000)
    with open(path, "wb") as f:
        f.write(bytes(ts.out))
    return os.fspath(path)


def with_stream(programme: str | os.PathLike, extra_ts: str | os.PathLike, out: str | os.PathLike,
                language: str = "fra") -> str:
    """The programme with the subtitle stream of ``extra_ts`` added (every stream copied), as MPEG-TS."""
    cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-y", "-i", os.fspath(programme),
           "-i", os.fspath(extra_ts), "-map", "0", "-map", "1:s", "-c", "copy", "-copyts", "-muxdelay", "0",
           "-muxpreload", "0",
           "-metadata:s:s:0", f"language={language}", "-f", "mpegts", os.fspath(out)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(f"ffmpeg could not mux the subtitle stream: {r.stderr.strip()[-400:]}")
    return os.fspath(out)


# --- CEA-608 in the picture (ATSC A/53 user data in H.264 SEI) -------------------------------------

def _cc_pairs(cues: Sequence[SubCue], n_frames: int, fps: float) -> list[tuple[int, int]]:
    """The CEA-608 field-1 byte pair of every frame (0x80 0x80 when nothing is sent): pop-on captions,
    each loaded so that its End Of Caption falls on its start frame, erased at its end."""
    from .subfiles import _608_COLOUR, _608_text, _608_words
    pairs = [(0x80, 0x80)] * n_frames
    for c in cues:
        raw = [0x14, 0x20, 0x14, 0x2E]
        rows = c.rows[-2:]
        for k, (colour, text) in enumerate(rows):
            raw += [0x14, (0x60 if k == len(rows) - 1 else 0x40) | _608_COLOUR.get(colour, 0)] + _608_text(text)
        raw += [0x14, 0x2F]
        words = _608_words(raw)
        f0 = int(round(c.start_ms * fps / 1000)) - len(words) + 1
        for k, w in enumerate(words):
            if 0 <= f0 + k < n_frames:
                pairs[f0 + k] = (int(w[:2], 16), int(w[2:], 16))
        fe = int(round(c.end_ms * fps / 1000))
        for k in range(2):
            if 0 <= fe + k < n_frames:
                pairs[fe + k] = (0x94, 0x2C)
    return pairs


def _escape(rbsp: bytes) -> bytes:
    out, zeros = bytearray(), 0
    for b in rbsp:
        if zeros >= 2 and b <= 3:
            out.append(3)
            zeros = 0
        out.append(b)
        zeros = zeros + 1 if b == 0 else 0
    return bytes(out)


def _a53_sei(pair: tuple[int, int]) -> bytes:
    cc = bytes([0xFC, pair[0], pair[1]])
    payload = bytes([0xB5, 0x00, 0x31]) + b"GA94" + bytes([0x03, 0x40 | 1, 0xFF]) + cc + b"\xff"
    rbsp = bytes([4, len(payload)]) + payload + b"\x80"
    return b"\x00\x00\x00\x01\x06" + _escape(rbsp)


def _nals(stream: bytes) -> list[bytes]:
    import re
    starts = [m.start() for m in re.finditer(b"\x00\x00\x01", stream)]
    out = []
    for k, s in enumerate(starts):
        e = starts[k + 1] if k + 1 < len(starts) else len(stream)
        nal = stream[s + 3:e]
        while nal.endswith(b"\x00") and k + 1 < len(starts):
            nal = nal[:-1]
        out.append(nal)
    return out


def with_cea608(programme: str | os.PathLike, cues: Sequence[SubCue], out: str | os.PathLike) -> str:
    """The programme (its first video and audio tracks) with CEA-608 captions in its H.264 pictures."""
    import tempfile
    from codec.probe import probe
    info = probe(programme)
    v = info.video_stream(0)
    rate = v.frame_rate
    with tempfile.TemporaryDirectory() as td:
        raw = os.path.join(td, "v.h264")
        subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-i", os.fspath(programme),
                        "-map", "0:v:0", "-c:v", "libx264", "-preset", "veryfast", "-bf", "0",
                        "-x264-params", "aud=1", "-f", "h264", raw], check=True)
        data = open(raw, "rb").read()
        nals = _nals(data)
        n_frames = sum(1 for n in nals if n and n[0] & 0x1F == 9)
        pairs = _cc_pairs(cues, n_frames, float(rate))
        outb, frame, pending = bytearray(), -1, False
        for n in nals:
            t = n[0] & 0x1F if n else 0
            if t == 9:
                frame += 1
                pending = True
            if t in (1, 5) and pending:
                outb += _a53_sei(pairs[frame] if 0 <= frame < len(pairs) else (0x80, 0x80))
                pending = False
            outb += b"\x00\x00\x00\x01" + n
        marked = os.path.join(td, "cc.h264")
        open(marked, "wb").write(bytes(outb))
        r = subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y",
                            "-framerate", f"{rate.numerator}/{rate.denominator}", "-i", marked,
                            "-i", os.fspath(programme), "-map", "0:v", "-map", "1:a:0", "-c", "copy",
                            os.fspath(out)], capture_output=True, text=True)
        if r.returncode:
            raise RuntimeError(f"ffmpeg could not mux the captioned picture: {r.stderr.strip()[-400:]}")
    return os.fspath(out)
