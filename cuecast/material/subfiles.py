"""Subtitle files of every format a broadcaster delivers, written from cues (test material).

    cues = [SubCue(1000, 3500, (("yellow", "Bonjour à tous."), ("cyan", "Merci, Marie.")))]
    write("stl", cues, "prog.stl", defects=("bad-tti",))

Each writer is written from the format's specification, not with the reader
cuecast uses (``ttconv``, ``pysubs2``), so that a file read back is a check of
the reader:

- EBU STL (Tech 3264): a GSI block and one 128-byte TTI block per subtitle,
  text in ISO 6937 with teletext colour codes (a speaker's colour), CR/LF
  0x8A between rows, 0x8F padding; times as SMPTE timecodes at 25 fps,
  counted from the programme's start timecode (TCP, 10:00:00:00 here as in
  broadcast files).
- EBU-TT-D / IMSC 1 (TTML): ``<p begin end>`` with coloured ``<span>``s;
  EBU-TT (Part 1, ``ttp:timeBase="smpte"`` with frames) as archives keep it.
- SCC (CEA-608 pop-on captions at 29.97 fps, non-drop timecodes), odd
  parity, control codes doubled, a PAC per row whose colour tells the speaker.
- SRT, WebVTT (``<v>`` voices, ``<c.yellow>``), ASS (the Name field, a
  style per speaker), MicroDVD (frame numbers, ``{c:$BBGGRR}``).

``defects`` damage a file the way real ones are damaged (see DEFECTS); the
cue whose text a defect damages is named in ``SubFile.damaged``.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field
from typing import Sequence
from xml.sax.saxutils import escape

#: the formats written, and the defects each can be given
DEFECTS = {
    "stl": ("bad-tti", "truncated", "bad-timecode", "wrong-tcp", "unknown-dfc"),
    "ttml": ("unclosed-tag", "bad-time", "no-end", "unknown-colour"),
    "ebu-tt": ("bad-time",),
    "scc": ("bad-hex", "no-eoc", "bad-timecode", "parity"),
    "srt": ("ms-digits", "no-end"),
    "vtt": ("ms-digits", "no-header"),
    "ass": ("no-events", "bad-time", "missing-fields"),
    "microdvd": ("bad-frame", "no-fps"),
}
EXTENSIONS = {"stl": ".stl", "ttml": ".ttml", "ebu-tt": ".xml", "scc": ".scc", "srt": ".srt", "vtt": ".vtt",
              "ass": ".ass", "microdvd": ".sub"}

#: speaker colours (the usual ones of French and EBU subtitling: white, yellow, cyan, green)
COLOURS = {"white": (255, 255, 255), "yellow": (255, 255, 0), "cyan": (0, 255, 255), "green": (0, 255, 0),
           "red": (255, 0, 0), "magenta": (255, 0, 255)}


@dataclass(frozen=True)
class SubCue:
    start_ms: int
    end_ms: int
    #: rows as (speaker colour, text); a new colour is a new speaker
    rows: tuple[tuple[str, str], ...]

    @property
    def text(self) -> str:
        return " ".join(t for _, t in self.rows)


@dataclass
class SubFile:
    path: str
    format: str
    cues: list[SubCue]
    defects: tuple[str, ...] = ()
    #: indexes of the cues a defect damaged (their text may be lost, but never silently)
    damaged: set[int] = field(default_factory=set)
    #: of those, the cues whose text the defect destroyed (no reader can give it back: a warning must say so)
    destroyed: set[int] = field(default_factory=set)


def write(fmt: str, cues: Sequence[SubCue], path: str | os.PathLike, defects: Sequence[str] = ()) -> SubFile:
    bad = [d for d in defects if d not in DEFECTS[fmt]]
    if bad:
        raise ValueError(f"{fmt} has no defect {bad}; choose from {DEFECTS[fmt]}")
    out = SubFile(os.fspath(path), fmt, list(cues), tuple(defects))
    data = WRITERS[fmt](list(cues), set(defects), out)
    with open(path, "wb") as f:
        f.write(data)
    return out


# --- EBU STL -----------------------------------------------------------------------------------

#: ISO 6937 for French: a non-spacing diacritic byte before the letter
_DIACRITIC = {"\u0300": 0xC1, "\u0301": 0xC2, "\u0302": 0xC3, "\u0308": 0xC8, "\u0327": 0xCB}
_ISO6937 = {"œ": b"\xfa", "Œ": b"\xea", "«": b"\xab", "»": b"\xbb", "’": b"\xb9", "‘": b"\xa9", "…": b"...",
            "€": b"E", "—": b"-", "–": b"-", "\u00a0": b" "}
TELETEXT_COLOUR = {"red": 0x01, "green": 0x02, "yellow": 0x03, "magenta": 0x05, "cyan": 0x06, "white": 0x07}


def iso6937(text: str) -> bytes:
    import unicodedata
    out = bytearray()
    for ch in text:
        if ch in _ISO6937:
            out += _ISO6937[ch]
            continue
        if ord(ch) < 128:
            out.append(ord(ch))
            continue
        base, *marks = unicodedata.normalize("NFD", ch)
        for m in marks:
            out.append(_DIACRITIC.get(m, 0xC2))
        out.append(ord(base) if ord(base) < 128 else ord("?"))
    return bytes(out)


def _tc(ms: int, fps: int = 25, offset_h: int = 10) -> tuple[int, int, int, int]:
    f = round(ms * fps / 1000)
    s, fr = divmod(f, fps)
    m, s = divmod(s, 60)
    h, m = divmod(m, 60)
    return h + offset_h, m, s, fr


def _gsi(n_tti: int, n_subs: int, defects: set[str]) -> bytes:
    dfc = b"STL99.01" if "unknown-dfc" in defects else b"STL25.01"
    tcp = b"00000000" if "wrong-tcp" in defects else b"10000000"
    fields = [b"850", dfc, b"1", b"00", b"0F", b"Journal".ljust(32), b"".ljust(32), b"Journal".ljust(32),
              b"".ljust(32), b"".ljust(32), b"".ljust(32), b"".ljust(16), b"260101", b"260101", b"00",
              b"%05d" % n_tti, b"%05d" % n_subs, b"001", b"40", b"23", b"1", tcp, b"10000000", b"1", b"1",
              b"FRA", b"cuecast".ljust(32), b"".ljust(32), b"".ljust(32)]
    gsi = struct.pack("3s8sc2s2s32s32s32s32s32s32s16s6s6s2s5s5s3s2s2s1s8s8s1s1s3s32s32s32s75x576s",
                      *fields, b" " * 576)
    assert len(gsi) == 1024
    return gsi


def _tti(sn: int, cue: SubCue, defects: set[str], damage: bool) -> bytes:
    tf = bytearray()
    for k, (colour, text) in enumerate(cue.rows):
        if k:
            tf += b"\x8a"
        tf += bytes([TELETEXT_COLOUR.get(colour, 0x07), 0x0B, 0x0B]) + iso6937(text) + b"\x0a\x0a"
    tf = tf[:112].ljust(112, b"\x8f")
    tci, tco = _tc(cue.start_ms), _tc(cue.end_ms)
    if damage and "bad-timecode" in defects:
        tci = (10, 0, 75, 30)                             # seconds and frames out of range
    vp = 20 if len(cue.rows) > 1 else 22
    block = struct.pack("<BHBB4B4BBBB", 0, sn, 0xFF, 0, *tci, *tco, vp, 2, 0) + bytes(tf)
    if damage and "bad-tti" in defects:
        block = block[:16] + bytes([0x1F]) * 112           # the text field overwritten by control bytes
    assert len(block) == 128
    return block


def _stl(cues, defects, out: SubFile) -> bytes:
    victim = len(cues) // 2
    blocks = []
    for i, c in enumerate(cues):
        damage = i == victim and bool(defects & {"bad-tti", "bad-timecode"})
        if damage:
            out.damaged.add(i)
            if "bad-tti" in defects:
                out.destroyed.add(i)
        blocks.append(_tti(i + 1, c, defects, damage))
    data = _gsi(len(blocks), len(blocks), defects) + b"".join(blocks)
    if "truncated" in defects:
        data = data[:1024 + 128 * (len(blocks) - 1) + 50]   # the last block cut half-way
        out.damaged.add(len(cues) - 1)
    return data


# --- TTML: EBU-TT-D / IMSC, and EBU-TT Part 1 (SMPTE time base) --------------------------------

def _clock(ms: int) -> str:
    h, r = divmod(ms, 3_600_000)
    m, r = divmod(r, 60_000)
    s, r = divmod(r, 1000)
    return f"{h:02d}:{m:02d}:{s:02d}.{r:03d}"


def _spans(cue: SubCue, defects: set[str], damage: bool) -> str:
    parts = []
    for _k, (colour, text) in enumerate(cue.rows):
        style = "unknowncolour" if damage and "unknown-colour" in defects else colour
        parts.append(f'<span style="{style}">{escape(text)}</span>')
    return "<br/>".join(parts)


def _ttml(cues, defects, out: SubFile, smpte: bool = False) -> bytes:
    victim = len(cues) // 2
    styles = "".join(f'<style xml:id="{n}" tts:color="#{r:02X}{g:02X}{b:02X}"/>' for n, (r, g, b) in COLOURS.items())
    ps = []
    for i, c in enumerate(cues):
        damage = i == victim and bool(defects)
        if damage:
            out.damaged.add(i)
        if smpte:
            b, e = ":".join(f"{x:02d}" for x in _tc(c.start_ms)), ":".join(f"{x:02d}" for x in _tc(c.end_ms))
        else:
            b, e = _clock(c.start_ms), _clock(c.end_ms)
        if damage and "bad-time" in defects:
            b = "00:00:xx.000"
        end = "" if damage and "no-end" in defects else f' end="{e}"'
        body = _spans(c, defects, damage)
        if damage and "unclosed-tag" in defects:
            body = body.replace("</span>", "", 1)
        ps.append(f'<p xml:id="s{i + 1}" begin="{b}"{end}>{body}</p>')
    if smpte:
        head = ('<tt xmlns="http://www.w3.org/ns/ttml" xmlns:tts="http://www.w3.org/ns/ttml#styling" '
                'xmlns:ttp="http://www.w3.org/ns/ttml#parameter" xmlns:ebuttm="urn:ebu:tt:metadata" '
                'ttp:timeBase="smpte" ttp:frameRate="25" ttp:markerMode="discontinuous" xml:lang="fr">')
    else:
        head = ('<tt xmlns="http://www.w3.org/ns/ttml" xmlns:tts="http://www.w3.org/ns/ttml#styling" '
                'xmlns:ttp="http://www.w3.org/ns/ttml#parameter" xmlns:ebuttd="urn:ebu:tt:style" '
                'ttp:timeBase="media" ttp:cellResolution="50 30" xml:lang="fr">')
    doc = (f'<?xml version="1.0" encoding="UTF-8"?>\n{head}<head><styling>{styles}</styling><layout>'
           f'<region xml:id="bottom" tts:origin="10% 75%" tts:extent="80% 20%"/></layout></head>'
           f'<body region="bottom"><div>\n' + "\n".join(ps) + "\n</div></body></tt>\n")
    return doc.encode("utf-8")


def _ebutt(cues, defects, out):
    return _ttml(cues, defects, out, smpte=True)


# --- SCC (CEA-608) -----------------------------------------------------------------------------

#: a PAC's colour (second byte's bits 1-3) and the row pairs' first bytes (rows 14/15: 0x14)
_608_COLOUR = {"white": 0x0, "green": 0x2, "cyan": 0x6, "red": 0x8, "yellow": 0xA, "magenta": 0xC}
#: CEA-608 special (0x11 0x30-) and extended (0x12/0x13 0x20-) characters used in French
_608_SPECIAL = {"à": 0x38, "è": 0x3A, "â": 0x3B, "ê": 0x3C, "î": 0x3D, "ô": 0x3E, "û": 0x3F}
_608_EXTENDED = {"É": (0x12, 0x21), "ü": (0x12, 0x25), "À": (0x12, 0x30), "Â": (0x12, 0x31), "Ç": (0x12, 0x32),
                 "È": (0x12, 0x33), "Ê": (0x12, 0x34), "Ë": (0x12, 0x35), "ë": (0x12, 0x36), "Î": (0x12, 0x37),
                 "Ï": (0x12, 0x38), "ï": (0x12, 0x39), "Ô": (0x12, 0x3A), "Ù": (0x12, 0x3B), "ù": (0x12, 0x3C),
                 "Û": (0x12, 0x3D), "«": (0x12, 0x3E), "»": (0x12, 0x3F)}
#: standard characters that differ from ASCII
_608_STANDARD = {"é": 0x5C, "ç": 0x7B, "á": 0x2A, "í": 0x5E, "ó": 0x5F, "ú": 0x60, "ñ": 0x7E}


def _odd(b: int) -> int:
    return b | (0x80 if bin(b).count("1") % 2 == 0 else 0)


def _608_text(text: str) -> list[int]:
    """Bytes (without parity) of a row of text; an extended character follows a stand-in it replaces."""
    import unicodedata
    out: list[int] = []
    for ch in text.replace("’", "'").replace("œ", "oe").replace("…", "...").replace("€", "E"):
        if ch in _608_STANDARD:
            out.append(_608_STANDARD[ch])
        elif ch in _608_SPECIAL:
            out += [0x11, _608_SPECIAL[ch]]
        elif ch in _608_EXTENDED:
            base = unicodedata.normalize("NFD", ch)[0]
            out += [ord(base) if ord(base) < 128 else 0x20, *_608_EXTENDED[ch]]
        elif 0x20 <= ord(ch) < 0x7F:
            out.append(ord(ch))
        else:
            out.append(ord(unicodedata.normalize("NFD", ch)[0]) if ord(unicodedata.normalize("NFD", ch)[0]) < 128
                       else 0x20)
    return out


def _608_words(raw: list[int]) -> list[str]:
    """Byte pairs as SCC words; a control pair (0x10-0x1F first) is sent twice."""
    words, i = [], 0
    while i < len(raw):
        if 0x10 <= raw[i] <= 0x1F:
            w = f"{_odd(raw[i]):02x}{_odd(raw[i + 1]):02x}"
            words += [w, w]
            i += 2
        else:
            a, b = raw[i], raw[i + 1] if i + 1 < len(raw) and not 0x10 <= raw[i + 1] <= 0x1F else 0x00
            words.append(f"{_odd(a):02x}{_odd(b):02x}" if b else f"{_odd(a):02x}80")
            i += 2 if b else 1
    return words


def _scc_tc(ms: int) -> str:
    n = max(0, round(ms * 30000 / 1001000))             # 29.97 fps frames, non-drop labels (base 30)
    s, f = divmod(n, 30)
    m, s = divmod(s, 60)
    h, m = divmod(m, 60)
    return f"{h:02d}:{m:02d}:{s:02d}:{f:02d}"


def _scc(cues, defects, out: SubFile) -> bytes:
    victim = len(cues) // 2
    lines = ["Scenarist_SCC V1.0", ""]
    for i, c in enumerate(cues):
        damage = i == victim and bool(defects)
        raw: list[int] = [0x14, 0x20, 0x14, 0x2E]          # RCL, ENM
        rows = c.rows[-2:]
        for k, (colour, text) in enumerate(rows):
            row15 = k == len(rows) - 1
            raw += [0x14, (0x60 if row15 else 0x40) | _608_COLOUR.get(colour, 0)]
            raw += _608_text(text)
        raw += [0x14, 0x2F]                                  # EOC: the caption appears
        words = _608_words(raw)
        if damage:
            out.damaged.add(i)
            if "bad-hex" in defects:
                words[len(words) // 2] = "zz9q"
            if "no-eoc" in defects:
                words = words[:-2]
            if "parity" in defects:
                words = [w[:2] + f"{int(w[2:], 16) & 0x7F:02x}" if not w.startswith(("94", "91", "92", "13"))
                         else w for w in words]
        tc = _scc_tc(c.start_ms - 1001 * (len(words) - 1) // 30)
        if damage and "bad-timecode" in defects:
            tc = "00:00:7x:00"
        lines += [f"{tc}\t" + " ".join(words), ""]
        lines += [f"{_scc_tc(c.end_ms)}\t942c 942c", ""]   # EDM: cleared
    for i, c in enumerate(cues):
        if len(c.rows) > 2:
            out.damaged.add(i)                               # SCC shows two rows here: the rest is cut
    return ("\r\n".join(lines) + "\r\n").encode("ascii")


# --- SRT, WebVTT -------------------------------------------------------------------------------

def _srt_time(ms: int, short_ms: bool = False) -> str:
    h, r = divmod(ms, 3_600_000)
    m, r = divmod(r, 60_000)
    s, r = divmod(r, 1000)
    frac = str(r // 100) if short_ms else f"{r:03d}"
    return f"{h:02d}:{m:02d}:{s:02d},{frac}"


def _srt(cues, defects, out: SubFile) -> bytes:
    victim = len(cues) // 2
    lines = []
    for i, c in enumerate(cues):
        damage = i == victim and bool(defects)
        if damage:
            out.damaged.add(i)
        end = "" if damage and "no-end" in defects else _srt_time(c.end_ms, damage and "ms-digits" in defects)
        lines += [str(i + 1), f"{_srt_time(c.start_ms, damage and 'ms-digits' in defects)} --> {end}"]
        speakers = len({col for col, _ in c.rows}) > 1
        lines += [("- " if speakers else "") + t for _, t in c.rows] + [""]
    return "\n".join(lines).encode("utf-8")


def _vtt(cues, defects, out: SubFile) -> bytes:
    victim = len(cues) // 2
    lines = [] if "no-header" in defects else ["WEBVTT", ""]
    lines += ["STYLE", "::cue(.yellow) { color: yellow }", ""]
    for i, c in enumerate(cues):
        damage = i == victim and "ms-digits" in defects
        if damage:
            out.damaged.add(i)
        t = (_srt_time(c.start_ms, damage) + " --> " + _srt_time(c.end_ms, damage)).replace(",", ".")
        lines += [t] + [f"<v {col}>{escape(txt)}" for col, txt in c.rows] + [""]
    if "no-header" in defects:
        out.damaged.update(range(len(cues)))
    return "\n".join(lines).encode("utf-8")


# --- ASS, MicroDVD -----------------------------------------------------------------------------

def _ass_time(ms: int) -> str:
    cs = ms // 10
    h, r = divmod(cs, 360000)
    m, r = divmod(r, 6000)
    s, r = divmod(r, 100)
    return f"{h:d}:{m:02d}:{s:02d}.{r:02d}"


def _ass(cues, defects, out: SubFile) -> bytes:
    victim = len(cues) // 2

    def bgr(n):
        r, g, b = COLOURS[n]
        return f"&H00{b:02X}{g:02X}{r:02X}"
    lines = ["[Script Info]", "ScriptType: v4.00+", "PlayResX: 384", "PlayResY: 288", "",
             "[V4+ Styles]", "Format: Name, Fontname, Fontsize, PrimaryColour, Bold, Italic, Alignment, MarginV"]
    lines += [f"Style: {n},Arial,16,{bgr(n)},0,0,2,10" for n in COLOURS]
    lines += [""]
    if "no-events" in defects:
        out.damaged.update(range(len(cues)))
        return "\n".join(lines).encode("utf-8")
    lines += ["[Events]", "Format: Layer, Start, End, Style, Name, MarginL, MarginR, MarginV, Effect, Text"]
    for i, c in enumerate(cues):
        damage = i == victim and bool(defects)
        if damage:
            out.damaged.add(i)
        start = "0:00:xx.00" if damage and "bad-time" in defects else _ass_time(c.start_ms)
        col0 = c.rows[0][0]
        text = "\\N".join(("" if col == col0 else "{\\c" + bgr(col) + "&}") + t for col, t in c.rows)
        row = f"Dialogue: 0,{start},{_ass_time(c.end_ms)},{col0},{col0},0,0,0,,{text}"
        if damage and "missing-fields" in defects:
            row = f"Dialogue: 0,{start},{_ass_time(c.end_ms)},{text}"
        lines.append(row)
    return ("\n".join(lines) + "\n").encode("utf-8")


def _microdvd(cues, defects, out: SubFile, fps: int = 25) -> bytes:
    victim = len(cues) // 2
    lines = [] if "no-fps" in defects else [f"{{1}}{{1}}{fps}"]
    for i, c in enumerate(cues):
        damage = i == victim and "bad-frame" in defects
        if damage:
            out.damaged.add(i)
        a, b = c.start_ms * fps // 1000, c.end_ms * fps // 1000
        first = "{x1}" if damage else f"{{{a}}}"
        text = "|".join(("" if col == "white" else "{c:$%02X%02X%02X}" % tuple(reversed(COLOURS[col]))) + t
                        for col, t in c.rows)
        lines.append(f"{first}{{{b}}}{text}")
    return ("\n".join(lines) + "\n").encode("cp1252", "replace")


WRITERS = {"stl": _stl, "ttml": _ttml, "ebu-tt": _ebutt, "scc": _scc, "srt": _srt, "vtt": _vtt, "ass": _ass,
           "microdvd": _microdvd}
