"""Subtitle files in: SubRip and WebVTT here, whatever their encoding; the broadcast formats through
``encoder.subformats`` (EBU STL, TTML: EBU-TT / EBU-TT-D / IMSC, SCC, ASS/SSA, MicroDVD).

input: a path to a subtitle file as broadcasters really deliver them (the
       format is found from its bytes, not its name);
output: ``(cues, warnings)``: the cues sorted by time, with integer
        millisecond times, their raw text (markup kept; ``textclean`` removes
        it) and the line of the file they start on; one warning per defect
        met and repaired or skipped, each naming the file and the cue number
        or line.

Defects and what happens to them (never a traceback, never text dropped
without a word):

=========================  ===============================================
file too large             SubtitleError (limit ``max_bytes``, 20 MB)
binary garbage, no cues    SubtitleError
encoding                   BOM, UTF-16 without BOM, UTF-8, else detected by
                           charset-normalizer among the Western encodings
                           and checked (French letters, no control bytes);
                           a warning names the encoding used
text with no timing line   warning with the text; not cued
timing line unreadable     warning with the text; not cued
end missing, end <= start  warning; end repaired from the text's length
                           (never past the next cue)
overlapping cues           warning; the earlier cue ends where the next
                           starts (same start: the two are merged)
cues out of order          warning; sorted by start time
empty cue                  warning; skipped
SRT/WebVTT ms in 1-2 digits read as whole milliseconds ("07,5" is 7.005 s),
                           as players and ffmpeg read them; a warning names
                           the line
another format             SubtitleError naming it (SAMI) and how to convert it
=========================  ===============================================
"""

from __future__ import annotations

import codecs
import os
import re
import unicodedata
from dataclasses import dataclass, replace

from codec.errors import InputError, SubtitleError

#: a subtitle file larger than this is refused (a feature film's is ~100 kB)
MAX_BYTES = 20_000_000
#: reading rate used to give a cue with no usable end a duration: ms per character
MS_PER_CHAR = 60
MIN_REPAIRED_MS = 800
MAX_REPAIRED_MS = 6000
#: encodings charset-normalizer may choose between for a non-UTF file
WESTERN = ["cp1252", "latin_1", "iso8859_15", "mac_roman", "cp850"]
FRENCH_LETTERS = set("éèêëàâäùûüîïôöçœæÉÈÊËÀÂÙÛÎÏÔÇŒÆ«»’€")
#: what a right decoding of French shows: its letters and its typography (the apostrophe ’, the
#: ellipsis …, dashes); not æ, which a wrong code page makes of Windows-1252's ’ ("CÆest")
FRENCH_SIGNS = (FRENCH_LETTERS - set("æÆ")) | set("…–—")


@dataclass(frozen=True)
class Cue:
    """One subtitle: index as numbered in the file, times in ms, raw text, first line.

    ``speakers``: who speaks each turn where the file tells it (a colour, an agent, a name), else ();
    ``where_in_file``: where the cue is when a line says too little (an STL block, an SCC timecode).
    """
    index: int
    start_ms: int
    end_ms: int
    text: str
    line: int
    speakers: tuple[str, ...] = ()
    where_in_file: str = ""

    @property
    def where(self) -> str:
        return f"cue {self.index} ({self.where_in_file or f'line {self.line}'})"

    @property
    def duration_ms(self) -> int:
        return self.end_ms - self.start_ms


def fmt_ms(ms: int) -> str:
    """00:01:02,345"""
    sign = "-" if ms < 0 else ""
    ms = abs(ms)
    h, r = divmod(ms, 3_600_000)
    m, r = divmod(r, 60_000)
    s, r = divmod(r, 1000)
    return f"{sign}{h:02d}:{m:02d}:{s:02d},{r:03d}"


# --------------------------------------------------------------------------
# bytes -> text

def decode_bytes(data: bytes, name: str, encoding: str | None = None) -> tuple[str, str, list[str]]:
    """Decode a subtitle file's bytes; return (text, encoding used, warnings)."""
    warnings: list[str] = []
    if encoding:
        try:
            return data.decode(encoding).lstrip("\ufeff"), encoding, warnings
        except (UnicodeDecodeError, LookupError) as e:
            raise SubtitleError(f"{name}: cannot be read as {encoding} ({e}); "
                                f"leave out the encoding to detect it") from None
    for bom, enc in ((codecs.BOM_UTF32_LE, "utf-32"), (codecs.BOM_UTF32_BE, "utf-32"),
                     (codecs.BOM_UTF8, "utf-8-sig"), (codecs.BOM_UTF16_LE, "utf-16"),
                     (codecs.BOM_UTF16_BE, "utf-16")):
        if data.startswith(bom):
            try:
                return data.decode(enc).lstrip("\ufeff"), enc, warnings
            except UnicodeDecodeError as e:
                raise SubtitleError(f"{name}: starts with a {enc} byte-order mark but byte {e.start} "
                                    f"is not {enc}; the file is damaged — re-export it") from None
    head = data[:4000]
    if len(head) >= 4 and head.count(0) > len(head) // 4:
        # UTF-16 without BOM: one zero byte in two, on the same side
        even, odd = head[0::2].count(0), head[1::2].count(0)
        enc = "utf-16-le" if odd > even * 4 else "utf-16-be" if even > odd * 4 else None
        if enc:
            try:
                text = data.decode(enc)
                warnings.append(f"{name}: UTF-16 without a byte-order mark; read as {enc.upper()}")
                return text, enc, warnings
            except UnicodeDecodeError:
                pass
        raise SubtitleError(f"{name}: binary data (zero bytes from byte {head.index(0)}): "
                            f"not a subtitle file; give an .srt or .vtt file")
    try:
        return data.decode("utf-8"), "utf-8", warnings
    except UnicodeDecodeError as e:
        bad = e.start
    mixed = _mixed_utf8(data, name, warnings)
    if mixed is not None:
        return mixed, "utf-8+cp1252", warnings
    from charset_normalizer import from_bytes
    best = from_bytes(data, cp_isolation=WESTERN).best()
    candidates = [best.encoding] if best is not None else []
    candidates += [c for c in WESTERN if c not in candidates]
    scored = []
    for enc in candidates:
        try:
            text = data.decode(enc)
        except UnicodeDecodeError:
            continue
        scored.append((_french_score(text), enc, text))
    if not scored:
        raise SubtitleError(f"{name}: not UTF-8 (bad byte at {bad}) and no Western encoding fits; "
                            f"convert it to UTF-8")
    scored.sort(key=lambda s: -s[0])
    score, enc, text = scored[0]
    # cp1252 and latin-1 agree except on 0x80-0x9F: prefer cp1252 where it reads them as letters
    if enc == "latin_1" and any(t[1] == "cp1252" and t[0] >= score for t in scored):
        enc, text = "cp1252", data.decode("cp1252")
    controls = sum(1 for ch in text if unicodedata.category(ch) == "Cc" and ch not in "\r\n\t\f")
    if controls > max(2, len(text) // 200):
        raise SubtitleError(f"{name}: binary data ({controls} control bytes): not a subtitle file; "
                            f"give an .srt or .vtt file")
    label = {"cp1252": "Windows-1252", "latin_1": "Latin-1", "iso8859_15": "Latin-9",
             "mac_roman": "Mac Roman", "cp850": "DOS 850"}.get(enc, enc)
    letters = sum(1 for ch in text if ch in FRENCH_LETTERS)
    warnings.append(f"{name}: not UTF-8 (byte {bad}); read as {label} "
                    f"({letters} accented letters found, checked); convert the file to UTF-8 "
                    f"or pass --encoding if the accents look wrong")
    return text, enc, warnings


def _mixed_utf8(data: bytes, name: str, warnings: list[str]) -> str | None:
    """A UTF-8 file with some lines in Windows-1252 (files pasted together): decode line by line.

    Only when UTF-8 letters are really there (at least as many valid non-ASCII
    UTF-8 lines as bad lines); otherwise the file is a single-byte one.
    """
    lines = data.split(b"\n")
    good = bad_lines = 0
    out: list[str] = []
    where: list[int] = []
    for n, ln in enumerate(lines, 1):
        try:
            s = ln.decode("utf-8")
            good += any(b > 127 for b in ln)
        except UnicodeDecodeError:
            s = ln.decode("cp1252", "replace")
            bad_lines += 1
            where.append(n)
        out.append(s)
    if good == 0 or good < bad_lines:
        return None
    shown = ", ".join(str(n) for n in where[:8]) + (" ..." if len(where) > 8 else "")
    warnings.append(f"{name}: UTF-8 with {len(where)} line(s) in another encoding (line {shown}); "
                    f"those lines read as Windows-1252 — check their accents")
    return "\n".join(out)


def _french_score(text: str) -> float:
    """How much a decoding looks like French: accented letters up, odd symbols and controls down."""
    good = sum(1 for ch in text if ch in FRENCH_SIGNS)
    bad = 0
    for ch in text:
        if ord(ch) < 128 or ch in FRENCH_SIGNS:
            continue
        cat = unicodedata.category(ch)
        bad += 3 if cat == "Cc" else 1 if not cat.startswith("L") else 0
    return good - 2 * bad


def _fix_double_utf8(text: str, name: str, warnings: list[str]) -> str:
    """UTF-8 read as Windows-1252 then saved again as UTF-8 ("Ã©" for "é"): undo it."""
    if text.count("Ã") < 3:
        return text
    try:
        fixed = text.encode("cp1252").decode("utf-8")
    except (UnicodeEncodeError, UnicodeDecodeError):
        warnings.append(f"{name}: the text looks double-encoded (\"Ã©\" for \"é\") and cannot be "
                        f"repaired; accents will be wrong — re-export the file as UTF-8")
        return text
    warnings.append(f"{name}: the text was double-encoded UTF-8 (\"Ã©\" for \"é\"); repaired")
    return fixed


# --------------------------------------------------------------------------
# text -> cues

_ARROW = re.compile(r"-+ ?>|[—–] ?>")     # -->, ->, -- >, —>, — > (a word processor's dashes)
_VTT_TIME = re.compile(r"^\s*(?:(\d+):)?(\d{1,2}):(\d{1,2})[.,](\d{1,3})\s*$")
#: hh:mm:ss:ff — a broadcast timecode's frames where SRT has milliseconds
_FRAMES_TIME = re.compile(r"\b\d{1,2}:\d{2}:\d{2}:\d{2}\b")
_SBV_TIME = re.compile(r"^\s*(\d+:\d{1,2}:\d{1,2}[.,]\d{1,3})\s*,\s*(\d+:\d{1,2}:\d{1,2}[.,]\d{1,3})\s*$")
_SRT_TIME = re.compile(r"^\s*(\d+)\s*:\s*(\d{1,2})\s*:\s*(\d{1,2})\s*[,.:]\s*(\d{1,3})\s*$")


#: a time whose milliseconds have one or two digits ("00:00:07,5")
_SHORT_MS = re.compile(r"(?<![\d:])((?:\d+:)?\d{1,2}:\d{1,2}[,.](\d{1,2}))(?!\d)")


def _parse_time(s: str, vtt: bool) -> int | None:
    """A cue time in ms, or None; hours are optional in WebVTT.

    Milliseconds are a number, as SubRip players and ffmpeg read them: "07,5" is 7.005 s (not
    7.5 s); ``_split_cues`` warns of such times.
    """
    s = s.strip().split(" ")[0] if vtt else s.strip()
    if vtt:
        m = _VTT_TIME.match(s)
        if not m:
            return None
        h, mi, se, ms = (int(g) if g else 0 for g in m.groups())
        return ((h * 60 + mi) * 60 + se) * 1000 + ms
    m = _SRT_TIME.match(s)  # a strict shape: "xx:00:07,000" is no time
    if not m:
        return None
    h, mi, se, ms = (int(g) for g in m.groups())
    return ((h * 60 + mi) * 60 + se) * 1000 + ms


def read_subtitles(path: str, *, encoding: str | None = None, max_bytes: int = MAX_BYTES,
                   fps: float | None = None) -> tuple[list[Cue], list[str]]:
    """Read a subtitle file of any format read here; return (cues sorted by time, warnings).

    ``fps``: the programme's frame rate, for a format that counts frames and may not say at which
    rate (MicroDVD)."""
    name = os.fspath(path)
    try:
        size = os.path.getsize(name)
    except OSError as e:
        raise InputError(f"{name}: cannot open the subtitle file ({e.strerror})") from None
    if os.path.isdir(name):
        raise InputError(f"{name}: is a folder; give a subtitle file (.srt or .vtt)")
    if size > max_bytes:
        raise SubtitleError(f"{name}: {size / 1e6:.1f} MB is too large for a subtitle file "
                            f"(limit {max_bytes / 1e6:.0f} MB; a feature film's subtitles are about "
                            f"100 kB): check that this is the subtitle track")
    try:
        with open(name, "rb") as f:
            data = f.read()
    except OSError as e:
        raise InputError(f"{name}: cannot read the subtitle file ({e.strerror})") from None
    if not data.strip():
        raise SubtitleError(f"{name}: the file is empty: no cues to read")
    from . import subformats
    fmt = subformats.sniff(data)
    if fmt is not None:
        warnings: list[str] = []
        paras = subformats.read(fmt, data, name, warnings, fps)
        raw = [_Raw(k + 1, p.start_ms, p.end_ms, p.text, p.line, p.where, p.speakers) for k, p in enumerate(paras)]
        return _check(raw, name, warnings), warnings
    text, _enc, warnings = decode_bytes(data, name, encoding)
    text = _fix_double_utf8(text, name, warnings)
    cues = parse_subtitles(text, name, warnings)
    return cues, warnings


def parse_subtitles(text: str, name: str, warnings: list[str]) -> list[Cue]:
    """Parse SRT or WebVTT text (detected by the WEBVTT header) into checked cues."""
    # CR CR LF: a file whose line ends went through a CRLF conversion twice
    text = text.replace("\r\r\n", "\n").replace("\r\n", "\n").replace("\r", "\n").lstrip("\ufeff")
    lines = text.split("\n")
    vtt = lines[0].strip().startswith("WEBVTT")
    if not vtt and not any("-->" in ln for ln in lines):
        lines = [_SBV_TIME.sub(r"\1 --> \2", ln) for ln in lines]     # YouTube SubViewer (.sbv): "0:00:01.000,0:00:02.000"
    if not any(_is_timing(ln.strip()) for ln in lines):
        if vtt:
            rest = sum(1 for ln in lines[1:] if ln.strip())
            raise SubtitleError(f"{name}: a WebVTT file with no cues (its WEBVTT header"
                                + (f" and {rest} line(s) of header, notes or styles" if rest else "")
                                + ", no timing line \"00:00:01.000 --> 00:00:02.000\"): nothing to cue")
        other = _other_format(text, name)
        if other:
            raise SubtitleError(f"{name}: {other}")
        bad = sum(1 for ch in text[:20000] if unicodedata.category(ch) in ("Cc", "Co", "Cn")
                  and ch not in "\n\t\f")
        what = "binary data" if bad else "no cue timing line (\"00:00:01,000 --> 00:00:02,000\")"
        raise SubtitleError(f"{name}: {what}: not an SRT or WebVTT file")
    raw = _split_cues(lines, name, vtt, warnings)
    frames = next((n for n, ln in enumerate(lines, 1) if "-->" in ln and _FRAMES_TIME.search(ln)), None)
    if frames is not None:
        shown = _FRAMES_TIME.search(lines[frames - 1]).group(0)
        warnings.append(f"{name}: line {frames}: a time ends in :NN (\"{shown}\"), "
                        f"read as milliseconds; if those are frames (a timecode), convert the file to SRT times "
                        f"(00:00:01,480) with the subtitling software")
    return _check(raw, name, warnings)


#: subtitle formats that are not read, by how their text begins or looks: (pattern, what it is,
#: whether ffmpeg converts it)
_OTHER_FORMATS = (
    (re.compile(r"^\s*<SAMI>", re.I), "a SAMI file", True),
)


def _other_format(text: str, name: str) -> str | None:
    """What a subtitle file in a format cuecast does not read is, and how to convert it; else None."""
    head = text[:4000].lstrip("\ufeff")
    for pattern, what, ffmpeg_reads in _OTHER_FORMATS:
        if pattern.search(head):
            how = f"ffmpeg -i {name} out.srt" if ffmpeg_reads else "export it as SRT from the subtitling software"
            return (f"{what}, not a format cuecast reads (SRT, WebVTT, EBU STL, TTML, SCC, ASS/SSA, MicroDVD); "
                    f"convert it to SRT ({how})")
    return None


@dataclass
class _Raw:
    index: int
    start: int | None
    end: int | None
    text: str
    line: int  # 1-based line of the timing line
    where_in_file: str = ""
    speakers: tuple[str, ...] = ()

    @property
    def where(self) -> str:
        return f"cue {self.index} ({self.where_in_file or f'line {self.line}'})"


def _is_timing(line: str) -> bool:
    return "-->" in line or bool(_ARROW.search(line) and re.search(r"\d:\d", line))


def _split_cues(lines: list[str], name: str, vtt: bool, warnings: list[str]) -> list[_Raw]:
    out: list[_Raw] = []
    n = len(lines)
    i = 0
    if vtt:
        i = 1
        while i < n and lines[i].strip() and not _is_timing(lines[i].strip()):
            i += 1  # the header's other lines (a first cue glued to the header is still a cue)
    pending: list[tuple[int, str]] = []  # lines of text with no timing line above them

    def orphan_flush():
        if pending:
            txt = " / ".join(t for _, t in pending)
            warnings.append(f"{name}: line {pending[0][0]}: text without a timing line, not cued: "
                            f"\"{_short(txt)}\"; add the cue's timing (00:00:01,000 --> 00:00:02,000)")
            pending.clear()

    count = 0
    while i < n:
        ln = lines[i].strip()
        if not ln:
            orphan_flush()
            i += 1
            continue
        if vtt and re.match(r"^(NOTE|STYLE|REGION)\b", ln):
            while i < n and lines[i].strip():
                i += 1
            continue
        if _is_timing(ln):
            count += 1
            # the cue number is the line above (SRT), or the cue identifier (WebVTT)
            index = count
            if pending and re.fullmatch(r"\d+", pending[-1][1]):
                index = int(pending[-1][1])
                pending.pop()
            elif pending and vtt and len(pending) == 1:
                pending.pop()  # a WebVTT cue identifier
            orphan_flush()
            parts = _ARROW.split(ln, maxsplit=1)
            left, right = parts[0], (parts[1] if len(parts) > 1 else "")
            start = _parse_time(left, vtt)
            end = _parse_time(right.strip().split()[0], vtt) if right.strip() else None
            if start is None and not vtt:
                start = _parse_time(left, True)
            if end is None and not vtt and right.strip():
                end = _parse_time(right.strip().split()[0], True)
            short = _SHORT_MS.search(ln)
            if short and (start is not None or end is not None):
                ms = short.group(2)
                warnings.append(f"{name}: line {i + 1}: \"{short.group(1)}\" has {len(ms)} digit(s) of milliseconds; "
                                f"read as {int(ms):03d} ms, as players and ffmpeg read it — if "
                                f"{ms.ljust(3, '0')} ms was meant, write {short.group(1)[:-len(ms)]}{ms.ljust(3, '0')}")
            body: list[str] = []
            j = i + 1
            while j < n and lines[j].strip():
                # a next cue glued on without a blank line: "12" then a timing line
                if _is_timing(lines[j].strip()) or (
                        re.fullmatch(r"\d+", lines[j].strip()) and j + 1 < n and _is_timing(lines[j + 1].strip())):
                    break
                body.append(lines[j].rstrip())
                j += 1
            if j < n and lines[j].strip():
                warnings.append(f"{name}: cue {index} (line {i + 1}): no blank line before the next cue "
                                f"(line {j + 1}); read as two cues")
            out.append(_Raw(index, start, end, "\n".join(body), i + 1))
            i = j
            continue
        pending.append((i + 1, ln))
        i += 1
    orphan_flush()
    return out


def _short(s: str, n: int = 60) -> str:
    s = " ".join(s.split())
    return s if len(s) <= n else s[: n - 1] + "…"


def _estimate_ms(text: str) -> int:
    return max(MIN_REPAIRED_MS, min(MAX_REPAIRED_MS, MS_PER_CHAR * len(text.strip())))


def _check(raw: list[_Raw], name: str, warnings: list[str]) -> list[Cue]:
    kept: list[_Raw] = []
    for r in raw:
        where = f"{name}: {r.where}"
        if r.start is None:
            if r.text.strip():
                warnings.append(f"{where}: the timing line cannot be read, not cued: \"{_short(r.text)}\"; "
                                f"write it as 00:00:01,000 --> 00:00:02,000")
            else:
                warnings.append(f"{where}: the timing line cannot be read and the cue is empty; skipped")
            continue
        if not r.text.strip():
            warnings.append(f"{where}: empty cue at {fmt_ms(r.start)}; skipped")
            continue
        kept.append(r)
    if not kept:
        raise SubtitleError(f"{name}: no usable cue ({len(raw)} timing lines, none with text and "
                            f"a readable time)")
    if any(b.start < a.start for a, b in zip(kept, kept[1:])):
        warnings.append(f"{name}: cues are not in time order; sorted by start time")
        kept.sort(key=lambda r: (r.start, r.line))
    out: list[Cue] = []
    for k, r in enumerate(kept):
        where = f"{name}: {r.where}"
        nxt = kept[k + 1].start if k + 1 < len(kept) else None
        end = r.end
        if end is None or end <= r.start:
            est = r.start + _estimate_ms(r.text)
            if nxt is not None and nxt > r.start:
                est = min(est, nxt)
            what = ("has no end time" if end is None else
                    "has zero duration" if end == r.start else
                    f"ends before it starts ({fmt_ms(r.start)} --> {fmt_ms(end)})")
            warnings.append(f"{where}: {what}; given {est - r.start} ms from its text length "
                            f"({fmt_ms(r.start)} --> {fmt_ms(est)})")
            end = est
        if out and out[-1].end_ms > r.start:
            prev = out[-1]
            if prev.start_ms >= r.start:
                warnings.append(f"{where}: starts with cue {prev.index} ({fmt_ms(r.start)}); "
                                f"the two are merged into one cue")
                out[-1] = replace(prev, end_ms=max(prev.end_ms, end), text=f"{prev.text}\n{r.text}",
                                  speakers=prev.speakers + r.speakers)
                continue
            warnings.append(f"{name}: {prev.where} overlaps cue {r.index} by "
                            f"{prev.end_ms - r.start} ms; it now ends at {fmt_ms(r.start)}")
            out[-1] = replace(prev, end_ms=r.start)
        out.append(Cue(r.index, r.start, end, r.text, r.line, r.speakers, r.where_in_file))
    return out
