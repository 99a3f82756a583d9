"""Broadcast subtitle formats in: EBU STL, TTML (EBU-TT, EBU-TT-D, IMSC), SCC; and ASS/SSA, MicroDVD.

input:  a subtitle file's bytes (``encoder.subtitles.read_subtitles`` finds
        the format from them and calls ``read``);
output: timed paragraphs (``Para``: ms times, text with one line per row,
        a speaker change as a new ``- `` turn, the speakers of the turns, and
        where in the file it is: the TTI block, the XML line, the SCC line and
        timecode), and warnings for every defect met.

The file formats go through ttconv (STL, TTML and SCC into one model: times,
rows, styles), ASS/SSA and MicroDVD through pysubs2. Both libraries skip what
they cannot read (a bad block, a caption never displayed) with at most a log
line, so each format has a pre-pass here that finds those defects first and
names them with the text they lose: never a traceback, never text lost
without a word.

Who speaks: a change of text colour (teletext's, TTML's ``tts:color``,
CEA-608's PAC and mid-row colours, ASS's ``\\c`` overrides), of ``ttm:agent``,
of the ASS Name field, is a change of speaker — a pause (a breath-group
boundary) and no run-on across it. Positions and italics are kept out of it
(a subtitle moved up over a caption, a voice off screen, is the same voice).

Broadcast timecodes: STL counts from its programme start (the GSI's TCP,
often 10:00:00:00), which is subtracted; an SCC or EBU-TT whose first cue is
an hour or more in has the whole hours before it subtracted, with a warning.
"""

from __future__ import annotations

import logging
import re
import struct
from contextlib import contextmanager
from dataclasses import dataclass
from fractions import Fraction

from codec.errors import SubtitleError

#: formats read here, by name (the CLI's choices and the bench's tables read it)
FORMATS = {"stl": "EBU STL (Tech 3264)", "ttml": "TTML: EBU-TT, EBU-TT-D, IMSC", "scc": "SCC (CEA-608)",
           "ass": "ASS/SSA", "microdvd": "MicroDVD"}
#: frame rate a MicroDVD file is read at when neither the file nor the caller gives one
MICRODVD_FPS = 25
GSI_BYTES, TTI_BYTES = 1024, 128
STL_RATES = {b"STL23.01": Fraction(24000, 1001), b"STL24.01": Fraction(24), b"STL25.01": Fraction(25),
             b"STL30.01": Fraction(30000, 1001), b"STL50.01": Fraction(50)}
HOUR_MS = 3_600_000


@dataclass
class Para:
    start_ms: int | None
    end_ms: int | None
    text: str
    where: str                  # "subtitle 3 (TTI block 3)", "line 12", "line 7 (00:00:04:01)"
    line: int = 0
    speakers: tuple[str, ...] = ()


def sniff(data: bytes) -> str | None:
    """The format of a subtitle file, from its bytes; None for SRT/WebVTT (read by encoder.subtitles)."""
    if len(data) >= 8 and data[3:6] == b"STL" and data[6:8].isdigit():
        return "stl"
    head = data[:4000].decode("latin-1").lstrip("\ufeff\xef\xbb\xbf \r\n\t")
    if head.startswith("Scenarist_SCC"):
        return "scc"
    if re.match(r"(<\?xml[^>]*>\s*)?(<!--.*?-->\s*)*<(\w+:)?tt[\s>]", head, re.S):
        return "ttml"
    if re.match(r"\[Script Info\]", head, re.I):
        return "ass"
    if re.match(r"\{\d+\}\{\d*\}", head):
        return "microdvd"
    return None


def language(data: bytes) -> str | None:
    """The language a subtitle file says it is in (TTML xml:lang, the STL GSI's LC, a WebVTT or ASS
    "Language:" header), or None."""
    fmt = sniff(data)
    if fmt == "stl":
        from ttconv.stl.datafile import _LC_BCP47_MAP
        return _LC_BCP47_MAP.get(data[14:16]) or None
    head = data[:8000].decode("utf-8", "replace")
    if fmt == "ttml":
        m = re.search(r"<(?:\w+:)?tt\b[^>]*\bxml:lang=\"([^\"]+)\"", head)
        return m.group(1) if m else None
    m = re.search(r"^\s*Language:\s*([A-Za-z-]{2,8})\s*$", head[:2000], re.M)
    return m.group(1) if m and fmt in (None, "ass") else None


def read(fmt: str, data: bytes, name: str, warnings: list[str], fps: float | None = None) -> list[Para]:
    with _ttconv_log(name, warnings):
        paras = READERS[fmt](data, name, warnings, fps)
    return paras


@contextmanager
def _ttconv_log(name: str, warnings: list[str]):
    """ttconv's and pysubs2's log lines of warning level and above, as warnings naming the file."""
    class H(logging.Handler):
        def emit(self, rec):
            msg = rec.getMessage()
            if "overflows from the safe area" not in msg:      # layout only: the text is all there
                warnings.append(f"{name}: {msg} (ttconv)")
    h = H(logging.WARNING)
    loggers = [logging.getLogger("ttconv"), logging.getLogger("pysubs2")]
    old = [(lg.propagate, lg.level) for lg in loggers]
    for lg in loggers:
        lg.addHandler(h)
        lg.propagate = False
        lg.setLevel(logging.WARNING)
    try:
        yield
    finally:
        for lg, (prop, lvl) in zip(loggers, old):
            lg.removeHandler(h)
            lg.propagate, lg.level = prop, lvl


# --- the ttconv model into paragraphs --------------------------------------------------------

_NAMED = {(255, 255, 255): "white", (255, 255, 0): "yellow", (0, 255, 255): "cyan", (0, 255, 0): "green",
          (255, 0, 0): "red", (255, 0, 255): "magenta", (0, 0, 255): "blue", (0, 0, 0): "black"}


def _colour_name(c) -> str | None:
    if c is None:
        return None
    rgb = tuple(c.components[:3])
    return _NAMED.get(rgb, "#%02x%02x%02x" % rgb)


def _colour(e) -> str:
    """The element's text colour: its own, an ancestor's or its region's (TTML's default is white)."""
    from ttconv import style_properties as sp
    x = e
    while x is not None:
        c = x.get_style(sp.StyleProperties.Color)
        if c is not None:
            return _colour_name(c)
        r = x.get_region()
        if r is not None and r.get_style(sp.StyleProperties.Color) is not None:
            return _colour_name(r.get_style(sp.StyleProperties.Color))
        x = x.parent()
    return "white"


def _segments(p) -> list[tuple[str, str, bool]]:
    """(colour, text, starts a row) of a paragraph's text, in order."""
    from ttconv import model
    out: list[tuple[str, str, bool]] = []
    new_row = [True]

    def walk(e):
        if isinstance(e, model.Br):
            new_row[0] = True
            return
        if isinstance(e, (model.Rt, model.Rp)):
            return                                        # a reading aid, not speech
        if isinstance(e, model.Text):
            t = e.get_text()
            if t.strip():
                out.append((_colour(e.parent()), t, new_row[0]))
                new_row[0] = False
            return
        for c in e:
            walk(c)
    walk(p)
    return out


def compose(segments, agent: str | None = None) -> tuple[str, tuple[str, ...]]:
    """The cue text (one line a row; a new speaker starts a ``- `` turn) and the turns' speakers."""
    lines: list[str] = []
    speakers: list[str] = []
    last = None
    for colour, text, row in segments:
        who = f"{agent}, colour:{colour}" if agent else f"colour:{colour}"
        text = " ".join(text.split()) if text.strip() else ""
        if last is not None and who != last:
            lines.append(text if re.match(r"[-–—]", text) else f"- {text}")
            speakers.append(who)
        elif row or not lines:
            lines.append(text)
            if not speakers:
                speakers.append(who)
        else:
            lines[-1] = f"{lines[-1]} {text}" if not lines[-1].endswith(("-", " ")) else lines[-1] + text
        last = who
    if len(speakers) > 1 and not re.match(r"[-–—]", lines[0]):
        lines[0] = f"- {lines[0]}"
    return "\n".join(x for x in lines if x), tuple(speakers)


def _model_paras(doc, wheres: list[tuple[str, int, str | None]] | None, shift_ms: int = 0) -> list[Para]:
    """Every ``p`` of a ttconv document with its absolute times (TTML: a begin counts from the parent's)."""
    from ttconv import model
    out: list[Para] = []

    def walk(e, t0: Fraction, parent_end: Fraction | None):
        b = e.get_begin()
        start = t0 + (b or 0)
        end = t0 + e.get_end() if e.get_end() is not None else parent_end
        if parent_end is not None and end is not None:
            end = min(end, parent_end)
        if isinstance(e, model.P):
            k = len(out)
            where, line, agent = wheres[k] if wheres and k < len(wheres) else (f"paragraph {k + 1}", 0, None)
            agent = f"agent:{agent}" if agent else None
            text, speakers = compose(_segments(e), agent)
            ms = lambda x: None if x is None else int(round(x * 1000)) - shift_ms
            out.append(Para(ms(start), ms(end), text, where, line, speakers))
            return
        for c in e:
            walk(c, start, end)
    body = doc.get_body()
    if body is not None:
        walk(body, Fraction(0), None)
    return out


# --- EBU STL ------------------------------------------------------------------------------------

def _tc(b: bytes) -> tuple[int, int, int, int]:
    return b[0], b[1], b[2], b[3]


def _tc_ok(tc, fps: Fraction) -> bool:
    h, m, s, f = tc
    return h < 24 and m < 60 and s < 60 and f < int(round(fps)) + 1


def _tc_str(tc) -> str:
    return "%02d:%02d:%02d:%02d" % tc


def _stl_text(tf: bytes) -> str:
    """The printable text of a TTI text field (for a warning about a block that is not read)."""
    from ttconv.stl import iso6937
    keep = bytes(b for b in tf if 0x20 <= b <= 0x7F or 0xA0 <= b) if tf else b""
    try:
        return " ".join(iso6937.decode(keep, "replace")[0].split()) if keep else ""
    except Exception:
        return " ".join(keep.decode("latin-1").split())


def _read_stl(data: bytes, name: str, warnings: list[str], fps=None) -> list[Para]:
    if len(data) < GSI_BYTES + TTI_BYTES:
        raise SubtitleError(f"{name}: an EBU STL file of {len(data)} bytes has no subtitle block "
                            f"(a 1024-byte GSI block and 128-byte TTI blocks); export it again")
    gsi, body = data[:GSI_BYTES], data[GSI_BYTES:]
    rate = STL_RATES.get(gsi[3:11])
    if rate is None:
        warnings.append(f"{name}: GSI frame rate code {gsi[3:11].decode('latin-1')!r} is not one of EBU Tech 3264's "
                        f"(STL25.01, STL30.01...); read at 25 fps — check the times")
        rate = Fraction(25)
    if len(body) % TTI_BYTES:
        n = len(body) // TTI_BYTES
        lost = _stl_text(body[n * TTI_BYTES + 16:])
        warnings.append(f"{name}: the file ends inside TTI block {n + 1} ({len(body) % TTI_BYTES} of 128 bytes): "
                        f"the file is cut short; that block is not read" + (f": \"{lost}\"" if lost else ""))
        body = body[:n * TTI_BYTES]
    good = []
    for k in range(len(body) // TTI_BYTES):
        blk = body[k * TTI_BYTES:(k + 1) * TTI_BYTES]
        sgn, sn, ebn, cs = struct.unpack("<BHBB", blk[:5])
        tci, tco, tf = _tc(blk[5:9]), _tc(blk[9:13]), blk[16:]
        where = f"subtitle {sn} (TTI block {k + 1}, {_tc_str(tci)})"
        text = _stl_text(tf)
        if ebn == 0xFE:
            good.append(blk)                              # a user data block: ignored by the reader
            continue
        if not _tc_ok(tci, rate) or not _tc_ok(tco, rate):
            warnings.append(f"{name}: {where}: timecode {_tc_str(tci)} --> {_tc_str(tco)} is not a valid "
                            f"hh:mm:ss:ff at {float(rate):g} fps; not cued" + (f": \"{text}\"" if text else ""))
            continue
        if not text:
            if any(0x20 <= b < 0x7F for b in tf) or all(b == 0x8F for b in tf):
                good.append(blk)
                continue
            warnings.append(f"{name}: {where}: its text field holds no readable text (control codes only); "
                            f"the block is damaged — not cued")
            continue
        if (tco[0] * 3600 + tco[1] * 60 + tco[2]) * rate + tco[3] <= (tci[0] * 3600 + tci[1] * 60 + tci[2]) * rate + tci[3]:
            warnings.append(f"{name}: {where}: ends at {_tc_str(tco)}, not after it starts; not cued: \"{text}\"")
            continue
        good.append(blk)
    if not good:
        raise SubtitleError(f"{name}: no readable subtitle in this EBU STL file")
    from ttconv.stl import reader
    from ttconv.stl.config import STLReaderConfiguration
    import io
    gsi = gsi[:238] + b"%05d" % len(good) + gsi[243:]             # TNB: the blocks kept
    tcp = gsi[256:264]
    start_tc = "TCP" if tcp.isdigit() and tcp != b"00000000" and _tc_ok(tuple(int(tcp[i:i + 2]) for i in range(0, 8, 2)), rate) else None
    try:
        doc = reader.to_model(io.BytesIO(gsi + b"".join(good)), STLReaderConfiguration(program_start_tc=start_tc))
    except Exception as e:
        raise SubtitleError(f"{name}: the EBU STL file cannot be read ({e}); export it again") from None
    paras = _model_paras(doc, _stl_wheres(good))
    if not start_tc:
        paras = _hours_off(paras, name, warnings, "its GSI gives no programme start (TCP)")
    return paras


def _stl_wheres(good: list[bytes]) -> list[tuple[str, int, str | None]]:
    """Where each subtitle the ttconv reader makes comes from: extension blocks (EBN < 0xFE) join the next."""
    out = []
    for _k, blk in enumerate(good):
        sn, ebn, tci = struct.unpack("<H", blk[1:3])[0], blk[3], _tc(blk[5:9])
        if ebn == 0xFF:
            out.append((f"subtitle {sn} ({_tc_str(tci)})", sn, None))
    return out


def _hours_off(paras: list[Para], name: str, warnings: list[str], why: str) -> list[Para]:
    """Broadcast timecodes start at 10:00:00:00 or 01:00:00:00: whole hours before the first cue go."""
    starts = [p.start_ms for p in paras if p.start_ms is not None]
    if not starts or min(starts) < HOUR_MS:
        return paras
    h = min(starts) // HOUR_MS
    warnings.append(f"{name}: the first subtitle is at {h}:{min(starts) % HOUR_MS // 60000:02d}:.. and {why}: "
                    f"read as broadcast timecodes from {h:02d}:00:00:00 (subtract {h} h); check the times")
    sh = lambda x: None if x is None else x - h * HOUR_MS
    return [Para(sh(p.start_ms), sh(p.end_ms), p.text, p.where, p.line, p.speakers) for p in paras]


# --- TTML: EBU-TT, EBU-TT-D, IMSC -------------------------------------------------------------

_TTML_TIME = re.compile(r"^\s*(\d+:\d{2}:\d{2}(\.\d+|:\d+(\.\d+)?)?|\d+(\.\d+)?(h|m|s|ms|f|t))\s*$")
TTM = "http://www.w3.org/ns/ttml#metadata"
TT = "http://www.w3.org/ns/ttml"


def _ttml_scan(data: bytes, name: str) -> tuple[list[dict], dict]:
    """Each <p> of a TTML file in document order: its line, id, begin/end as written, ttm:agent, text;
    and the root's attributes. A file that is not well-formed XML is refused naming its line."""
    import xml.parsers.expat
    ps: list[dict] = []
    root: dict = {}
    stack: list[dict | None] = []
    parser = xml.parsers.expat.ParserCreate(namespace_separator=" ")

    def start(tag, attrs):
        local = tag.split(" ")[-1]
        if not root and local == "tt":
            root.update(attrs)
        xid = attrs.get("http://www.w3.org/XML/1998/namespace id")
        if xid:
            root.setdefault("_ids", set()).add(xid)
        if attrs.get("style"):
            root.setdefault("_style_refs", []).append((parser.CurrentLineNumber, attrs["style"]))
        if local == "p" and tag.startswith(TT):
            ps.append({"line": parser.CurrentLineNumber, "id": attrs.get("http://www.w3.org/XML/1998/namespace id"),
                       "begin": attrs.get("begin"), "end": attrs.get("end"), "dur": attrs.get("dur"),
                       "agent": attrs.get(f"{TTM} agent"), "text": []})
            stack.append(ps[-1])
        else:
            stack.append(stack[-1] if stack else None)

    def end(tag):
        stack.pop()

    def chars(t):
        if stack and stack[-1] is not None:
            stack[-1]["text"].append(t)
    parser.StartElementHandler, parser.EndElementHandler, parser.CharacterDataHandler = start, end, chars
    try:
        parser.Parse(data, True)
    except xml.parsers.expat.ExpatError as e:
        got = " / ".join(" ".join("".join(p["text"]).split()) for p in ps[-2:])
        raise SubtitleError(f"{name}: line {e.lineno}, column {e.offset}: not well-formed XML "
                            f"({xml.parsers.expat.ErrorString(e.code)}); the TTML file is damaged — "
                            f"nothing after it can be read" + (f" (last text read: \"{got}\")" if got else "")
                            + "; repair or export it again") from None
    return ps, root


def _read_ttml(data: bytes, name: str, warnings: list[str], fps=None) -> list[Para]:
    ps, root = _ttml_scan(data, name)
    ids = root.get("_ids", set())
    for line, refs in root.get("_style_refs", []):
        for ref in refs.split():
            if ref not in ids:
                warnings.append(f"{name}: line {line}: style=\"{ref}\" names no style of the document; its text "
                                f"is read with the styles it inherits (a speaker colour may be lost)")
    if not ps:
        raise SubtitleError(f"{name}: a TTML document with no <p> paragraph: no subtitles in it")
    for p in ps:
        p["text"] = " ".join("".join(p["text"]).split())
        for a in ("begin", "end", "dur"):
            if p[a] is not None and not _TTML_TIME.match(p[a]):
                warnings.append(f"{name}: line {p['line']}: {a}=\"{p[a]}\" is not a TTML time "
                                f"(00:00:01.000, 1.5s, 00:00:01:12 with frames); the paragraph is not cued: "
                                f"\"{p['text'][:60]}\"")
                p["bad"] = True
    import io
    import xml.etree.ElementTree as et
    from ttconv.imsc import reader
    try:
        doc = reader.to_model(et.parse(io.BytesIO(data)))
    except Exception as e:
        raise SubtitleError(f"{name}: the TTML document cannot be read ({e}); check that it is TTML "
                            f"(EBU-TT, EBU-TT-D or IMSC)") from None
    if doc is None:
        raise SubtitleError(f"{name}: not a TTML document ttconv reads (the root is not <tt>)")
    wheres = [(f"line {p['line']}" + (f" (<p xml:id=\"{p['id']}\">)" if p["id"] else ""), p["line"], p["agent"])
              for p in ps]
    paras = _model_paras(doc, wheres)
    if len(paras) != len(ps):                        # they no longer line up: name paragraphs by number
        warnings.append(f"{name}: {len(ps)} <p> in the file but {len(paras)} read; the paragraphs are named by "
                        f"number in what follows")
        paras = _model_paras(doc, None)
    out = []
    for k, para in enumerate(paras):
        src = ps[k] if len(paras) == len(ps) else {}
        if src.get("bad"):
            continue
        if para.end_ms is None and src:
            warnings.append(f"{name}: {para.where}: no end time (nor one inherited); given one from its text")
        out.append(para)
    timebase = root.get("http://www.w3.org/ns/ttml#parameter timeBase", "media")
    if timebase == "smpte":
        out = _hours_off(out, name, warnings, "the document's time base is SMPTE timecode")
    return out


# --- SCC (CEA-608) ------------------------------------------------------------------------------

_SCC_LINE = re.compile(r"^(\d{2}):(\d{2}):(\d{2})([:;.,])(\d{2})\s+(.*)$")
_SCC_WORD = re.compile(r"^[0-9a-fA-F]{4}$")


#: CEA-608 characters that are not ASCII: standard ones, specials (0x11 0x30-0x3F), extended (0x12 0x20-0x3F)
_608_STANDARD = {0x2A: "á", 0x5C: "é", 0x5E: "í", 0x5F: "ó", 0x60: "ú", 0x7B: "ç", 0x7C: "÷", 0x7D: "Ñ", 0x7E: "ñ"}
_608_SPECIAL = dict(zip(range(0x30, 0x40), "®°½¿™¢£♪à èâêîôû"))
_608_EXTENDED = dict(zip(range(0x20, 0x40), "ÁÉÓÚÜü‘¡*’—©℠•“”ÀÂÇÈÊËëÎÏïÔÙùÛ«»"))


def _scc_chars(words: list[str]) -> str:
    """The characters of SCC words (what a line would have shown), for a warning."""
    out: list[str] = []
    for w in words:
        if not _SCC_WORD.match(w):
            continue
        a, b = int(w[:2], 16) & 0x7F, int(w[2:], 16) & 0x7F
        if a in (0x11, 0x19) and b in _608_SPECIAL:
            if not out or out[-1] != _608_SPECIAL[b]:      # control pairs come twice
                out.append(_608_SPECIAL[b])
            continue
        if a in (0x12, 0x1A) and b in _608_EXTENDED:
            if out and out[-1] != _608_EXTENDED[b]:
                out[-1] = _608_EXTENDED[b]                   # it replaces the stand-in before it
            continue
        if a < 0x20:
            continue
        out += [_608_STANDARD.get(x, chr(x)) for x in (a, b) if 0x20 <= x < 0x7F]
    return " ".join("".join(out).split())


def _bad_parity(words: list[str]) -> int:
    """Bytes whose parity is not odd (a transmission error; 0x80, the padding, counts as good)."""
    n = 0
    for w in words:
        for x in (int(w[:2], 16), int(w[2:], 16)):
            n += x != 0x80 and bin(x).count("1") % 2 == 0
    return n


def _read_scc(data: bytes, name: str, warnings: list[str], fps=None) -> list[Para]:
    text = data.decode("latin-1").lstrip("\ufeff\xef\xbb\xbf")
    lines = text.splitlines()
    keep = [lines[0]]
    loaded: tuple[int, str, str] | None = None       # a pop-on caption loaded and not yet shown
    wheres = []
    for n, ln in enumerate(lines[1:], 2):
        if not ln.strip():
            keep.append(ln)
            continue
        m = _SCC_LINE.match(ln.strip())
        if not m:
            warnings.append(f"{name}: line {n}: not an SCC line (timecode, tab, hex words): \"{ln.strip()[:40]}\"; "
                            f"skipped" + (f": \"{_scc_chars(ln.split())}\"" if _scc_chars(ln.split()) else ""))
            continue
        h, mi, s, sep, f, rest = m.groups()
        words = rest.split()
        tc = f"{h}:{mi}:{s}{sep}{f}"
        if int(mi) > 59 or int(s) > 59 or int(f) > 29:
            warnings.append(f"{name}: line {n}: timecode {tc} is out of range; the line is not read"
                            + (f": \"{_scc_chars(words)}\"" if _scc_chars(words) else ""))
            continue
        bad = [w for w in words if not _SCC_WORD.match(w)]
        if bad:
            warnings.append(f"{name}: line {n} ({tc}): {len(bad)} word(s) that are not 4 hex digits "
                            f"({' '.join(bad[:3])}); dropped, the rest of the line read — check that caption")
            words = [w for w in words if _SCC_WORD.match(w)]
        parity = _bad_parity(words)
        if parity:
            warnings.append(f"{name}: line {n} ({tc}): {parity} byte(s) with even parity (CEA-608 bytes have odd "
                            f"parity: a transmission error); read anyway — check that caption: "
                            f"\"{_scc_chars(words)}\"")
        lw = [w.lower() for w in words]
        if "9420" in lw or "9425" in lw or "9426" in lw or "94a7" in lw or "9429" in lw:
            if loaded and "9420" in lw and loaded[2]:
                warnings.append(f"{name}: line {loaded[0]} ({loaded[1]}): a caption was loaded but never shown "
                                f"(no End Of Caption, 942f, before the next one): \"{loaded[2]}\"; not cued")
            loaded = (n, tc, _scc_chars(words)) if "9420" in lw else None
        if "942f" in lw:
            if loaded:
                wheres.append((f"line {loaded[0]} ({loaded[1]})", loaded[0], None))
            else:
                wheres.append((f"line {n} ({tc})", n, None))
            loaded = None
        elif loaded and loaded[0] != n and _scc_chars(words):
            loaded = (loaded[0], loaded[1], f"{loaded[2]} {_scc_chars(words)}".strip())
        keep.append(f"{tc}\t{' '.join(words)}")
    if loaded and loaded[2]:
        warnings.append(f"{name}: line {loaded[0]} ({loaded[1]}): the last caption was loaded but never shown "
                        f"(no End Of Caption, 942f): \"{loaded[2]}\"; not cued")
    from ttconv.scc import reader
    try:
        doc = reader.to_model("\n".join(keep))
    except Exception as e:
        raise SubtitleError(f"{name}: the SCC file cannot be read ({e}); export it again") from None
    paras = _model_paras(doc, None)
    pop = [p for p in paras]
    if len(wheres) == len(pop):
        for p, (w, line, _) in zip(pop, wheres):
            p.where, p.line = w, line
    return _hours_off(paras, name, warnings, "SCC timecodes count from the tape's start")


# --- ASS/SSA, MicroDVD (pysubs2) ---------------------------------------------------------------

_ASS_TIME = re.compile(r"^\s*\d+:\d{1,2}:\d{1,2}[.:]\d{1,3}\s*$")
_ASS_COLOUR = re.compile(r"\\1?c&H([0-9a-fA-F]{1,8})&?")
_OVERRIDE = re.compile(r"\{[^}]*\}")


def _text_of(data: bytes, name: str, warnings: list[str]) -> str:
    from .subtitles import decode_bytes
    text, _enc, w = decode_bytes(data, name)
    warnings.extend(w)
    return text.replace("\r\n", "\n").replace("\r", "\n")


def _bgr(h: str) -> str:
    v = int(h, 16) & 0xFFFFFF
    b, g, r = v >> 16, (v >> 8) & 0xFF, v & 0xFF
    return _NAMED.get((r, g, b), "#%02x%02x%02x" % (r, g, b))


def _ass_segments(text: str, colour: str) -> list[tuple[str, str, bool]]:
    out = []
    text = text.replace("\\h", " ")                   # a hard space (ffmpeg's teletext decoder writes them)
    for row in re.split(r"\\N|\\n", text):
        first = True
        pos = 0
        for m in list(_OVERRIDE.finditer(row)) + [None]:
            piece = row[pos:m.start()] if m else row[pos:]
            if piece.strip():
                out.append((colour, piece, first))
                first = False
            if m is None:
                break
            c = _ASS_COLOUR.search(m.group(0))
            if c:
                colour = _bgr(c.group(1))
            pos = m.end()
    return out


def _read_ass(data: bytes, name: str, warnings: list[str], fps=None) -> list[Para]:
    import pysubs2
    text = _text_of(data, name, warnings)
    lines = text.split("\n")
    ev = next((i for i, ln in enumerate(lines) if ln.strip().lower() == "[events]"), None)
    if ev is None:
        raise SubtitleError(f"{name}: an ASS/SSA file with no [Events] section: no subtitles in it")
    fmt_i = next((i for i in range(ev + 1, len(lines)) if lines[i].lower().startswith("format:")), None)
    fields = [f.strip().lower() for f in lines[fmt_i].split(":", 1)[1].split(",")] if fmt_i else \
        ["layer", "start", "end", "style", "name", "marginl", "marginr", "marginv", "effect", "text"]
    keep, where = list(lines[:ev + 1]), []
    if fmt_i is None:
        keep.append("Format: " + ", ".join(f.capitalize() for f in fields))
    for n in range(ev + 1, len(lines)):
        ln = lines[n]
        if not ln.lower().startswith("dialogue:"):
            keep.append(ln if not ln.lower().startswith("comment:") else "")
            continue
        parts = ln.split(":", 1)[1].split(",", len(fields) - 1)
        said = _OVERRIDE.sub("", parts[-1]).replace("\\N", " ").strip()
        if len(parts) < len(fields):
            warnings.append(f"{name}: line {n + 1}: a Dialogue line with {len(parts)} of the {len(fields)} fields "
                            f"its Format names; not cued: \"{said[:60]}\"")
            continue
        d = dict(zip(fields, parts))
        if not _ASS_TIME.match(d.get("start", "")) or not _ASS_TIME.match(d.get("end", "")):
            warnings.append(f"{name}: line {n + 1}: times {d.get('start', '').strip()!r} --> {d.get('end', '').strip()!r} "
                            f"are not h:mm:ss.cc; not cued: \"{said[:60]}\"")
            continue
        keep.append(ln)
        where.append(n + 1)
    try:
        subs = pysubs2.SSAFile.from_string("\n".join(keep), format_="ass" if "[v4+" in text.lower() else "ssa")
    except Exception as e:
        raise SubtitleError(f"{name}: the ASS/SSA file cannot be read ({e}); export it again") from None
    events = [e for e in subs.events if not e.is_comment]
    out = []
    for k, e in enumerate(events):
        st = subs.styles.get(e.style)
        base = _NAMED.get((st.primarycolor.r, st.primarycolor.g, st.primarycolor.b), e.style) if st else e.style
        text, speakers = compose(_ass_segments(e.text, base), f"name:{e.name.strip()}" if e.name.strip() else None)
        line = where[k] if k < len(where) else 0
        out.append(Para(e.start, e.end, text, f"line {line}", line, speakers))
    return out


_MDVD = re.compile(r"^\{(\d+)\}\{(\d*)\}(.*)$")
_MDVD_COLOUR = re.compile(r"\{[cC]:\$([0-9a-fA-F]{6})\}")


def _read_microdvd(data: bytes, name: str, warnings: list[str], fps=None) -> list[Para]:
    text = _text_of(data, name, warnings)
    rows = []
    for n, ln in enumerate(text.split("\n"), 1):
        if not ln.strip():
            continue
        m = _MDVD.match(ln.strip())
        if not m:
            warnings.append(f"{name}: line {n}: not a MicroDVD line ({{start frame}}{{end frame}}text); not cued: "
                            f"\"{_OVERRIDE.sub('', ln).replace('|', ' ').strip()[:60]}\"")
            continue
        rows.append((n, int(m.group(1)), int(m.group(2)) if m.group(2) else None, m.group(3)))
    if rows and rows[0][1] in (0, 1) and rows[0][2] in (0, 1) and re.fullmatch(r"\s*\d+([.,]\d+)?\s*", rows[0][3]):
        rate = float(rows[0][3].replace(",", "."))
        rows = rows[1:]
        if fps and abs(rate - fps) > 0.01:
            warnings.append(f"{name}: the file says {rate:g} fps and the programme runs at {fps:g}; "
                            f"frames read at the file's {rate:g} fps")
    elif fps:
        rate = float(fps)
    else:
        rate = MICRODVD_FPS
        warnings.append(f"{name}: a MicroDVD file counts frames and names no frame rate (no {{1}}{{1}}25 line); "
                        f"read at {rate:g} fps — check the times, or give the programme's rate")
    out = []
    for n, a, b, body in rows:
        segs = []
        colour = "white"
        whole = _MDVD_COLOUR.search(body) if body.startswith("{C:") else None
        for k, row in enumerate(body.split("|")):
            c = _MDVD_COLOUR.search(row)
            colour = _bgr(c.group(1)) if c else (_bgr(whole.group(1)) if whole else colour if k == 0 else "white")
            t = _OVERRIDE.sub("", row).strip()
            if t:
                segs.append((colour, t, True))
        text, speakers = compose(segs)
        ms = lambda f: None if f is None else int(round(f * 1000 / rate))
        out.append(Para(ms(a), ms(b), text, f"line {n}", n, speakers))
    return out


READERS: dict = {"stl": _read_stl, "ttml": _read_ttml, "scc": _read_scc, "ass": _read_ass,
                 "microdvd": _read_microdvd}
