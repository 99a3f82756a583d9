"""The batch manifest: which programmes to encode, with which subtitles and options.

input:  a CSV file (a header line, then one programme per line) or JSON lines
        (one object per line; blank lines and lines starting with ``#`` skipped),
        with the fields
            programme       the programme file (required)
            subtitles       its SRT/WebVTT file; empty: the programme's own subtitle track
            name            the programme's name in the report (default: the file's stem)
            output          the marked file, relative to the output folder
                            (default NAME.cs + the programme's extension)
            carriers        audio | audio,video (default audio)
            timing          gibert2005 | attina (default gibert2005)
            window_ms       K-layer window (default encoder.pipeline.WINDOW_MS)
            video_preset    x264 preset for the marked picture (video carrier)
            audio_track, subtitle_track   which tracks (default 0)
        relative paths are relative to the manifest's folder;
output: ``Entry`` values (frozen, JSON-able), or an ``InputError`` naming the
        manifest, the line and what to do. Files are not opened here: a missing
        programme fails that programme only (the batch goes on).
"""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path, PurePosixPath

from codec.errors import InputError
from codec.score import DEFAULT_TIMING, TIMINGS

FIELDS = ("programme", "subtitles", "name", "output", "carriers", "timing", "window_ms", "video_preset",
          "audio_track", "subtitle_track")
#: the options that change the output (recorded in the sidecar: a change means encode again)
OPTION_FIELDS = ("carriers", "timing", "window_ms", "video_preset", "audio_track", "subtitle_track")


@dataclass(frozen=True)
class Entry:
    """One programme of the batch."""

    line: int                        # line of the manifest (1 = the first line of the file)
    name: str
    programme: str                   # absolute path
    subtitles: str | None            # absolute path, or None: the programme's own subtitle track
    output: str                      # relative to the output folder (POSIX separators)
    options: dict = field(default_factory=dict)   # the OPTION_FIELDS, normalized

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> "Entry":
        return cls(**d)


def _int(v, what: str, where: str, lo: int, hi: int) -> int:
    try:
        n = int(str(v).strip())
    except ValueError:
        raise InputError(f"{where}: {what} {v!r} is not a whole number") from None
    if not lo <= n <= hi:
        raise InputError(f"{where}: {what} {n} is out of range ({lo}..{hi})")
    return n


def _entry(raw: dict, line: int, base: Path, where: str) -> Entry:
    from encoder.pipeline import CARRIERS, WINDOW_MS
    unknown = sorted(k for k in raw if k not in FIELDS)
    if unknown:
        raise InputError(f"{where}: unknown field {', '.join(map(repr, unknown))}; the fields are "
                         f"{', '.join(FIELDS)}")
    val = {k: ("" if v is None else str(v).strip()) for k, v in raw.items()}
    if not val.get("programme"):
        raise InputError(f"{where}: no programme; every line needs the programme's file")
    prog = Path(os.path.expanduser(val["programme"]))
    prog = prog if prog.is_absolute() else base / prog
    subs = val.get("subtitles") or None
    if subs is not None:
        subs = Path(os.path.expanduser(subs))
        subs = str(subs if subs.is_absolute() else base / subs)
    name = val.get("name") or prog.stem
    if "/" in name or "\\" in name or name in (".", ".."):
        raise InputError(f"{where}: name {name!r} must not contain a path separator")
    out = val.get("output") or f"{name}.cs{prog.suffix or '.mp4'}"
    po = PurePosixPath(out.replace("\\", "/"))
    if po.is_absolute() or ".." in po.parts or not po.suffix:
        raise InputError(f"{where}: output {out!r} must be a file name (with its extension) inside the "
                         f"output folder")
    carriers = tuple(c.strip() for c in (val.get("carriers") or "audio").replace(";", ",").split(",")
                     if c.strip())
    if not carriers or any(c not in CARRIERS for c in carriers) or "audio" not in carriers:
        raise InputError(f"{where}: carriers {val.get('carriers')!r}: give audio or audio,video")
    timing = val.get("timing") or DEFAULT_TIMING
    if timing not in TIMINGS:
        raise InputError(f"{where}: timing {timing!r}: give {' or '.join(TIMINGS)}")
    opts = {
        "carriers": ",".join(c for c in CARRIERS if c in carriers),
        "timing": timing,
        "window_ms": _int(val.get("window_ms") or WINDOW_MS, "window_ms", where, 100, 10000),
        "video_preset": val.get("video_preset") or None,
        "audio_track": _int(val.get("audio_track") or 0, "audio_track", where, 0, 63),
        "subtitle_track": _int(val.get("subtitle_track") or 0, "subtitle_track", where, 0, 63),
    }
    return Entry(line, name, str(prog), subs, str(po), opts)


def parse(text: str, path: str | os.PathLike = "manifest", base: str | os.PathLike | None = None) -> list[Entry]:
    """Manifest text -> entries; JSON lines when the first meaningful line starts with ``{``, else CSV."""
    path = Path(path)
    base = Path(base) if base is not None else path.resolve().parent
    text = text.lstrip("\ufeff")
    lines = text.splitlines()
    first = next((s.strip() for s in lines if s.strip() and not s.strip().startswith("#")), "")
    entries: list[Entry] = []
    if first.startswith("{"):
        for i, s in enumerate(lines, 1):
            s = s.strip()
            if not s or s.startswith("#"):
                continue
            where = f"{path} line {i}"
            try:
                raw = json.loads(s)
            except json.JSONDecodeError as e:
                raise InputError(f"{where}: not a JSON object ({e.msg} at column {e.colno}); "
                                 f"one object per line, e.g. {{\"programme\": \"a.mp4\", \"subtitles\": \"a.srt\"}}") \
                    from None
            if not isinstance(raw, dict):
                raise InputError(f"{where}: not a JSON object; one object per line")
            entries.append(_entry(raw, i, base, where))
    else:
        # comment lines are blanked (not removed) so that line numbers stay the file's
        body = "\n".join("" if s.lstrip().startswith("#") else s for s in lines)
        rd = csv.reader(io.StringIO(body))
        header = None
        for row in rd:
            i = rd.line_num
            if not row or not any(c.strip() for c in row):
                continue
            if header is None:
                header = [c.strip().lower() for c in row]
                if "programme" not in header:
                    raise InputError(f"{path} line {i}: the first line must name the columns, with at least "
                                     f"programme (and subtitles); found {','.join(header)}")
                bad = [c for c in header if c not in FIELDS]
                if bad:
                    raise InputError(f"{path} line {i}: unknown column {', '.join(map(repr, bad))}; the columns "
                                     f"are {', '.join(FIELDS)}")
                continue
            where = f"{path} line {i}"
            if len(row) > len(header):
                raise InputError(f"{where}: {len(row)} values for {len(header)} columns (quote a value with a "
                                 f"comma in it)")
            entries.append(_entry(dict(zip(header, row)), i, base, where))
    if not entries:
        raise InputError(f"{path}: no programme in the manifest; give a CSV with a header line "
                         f"(programme,subtitles,...) or JSON lines")
    seen_name: dict[str, int] = {}
    seen_out: dict[str, int] = {}
    for e in entries:
        if e.name in seen_name:
            raise InputError(f"{path} line {e.line}: the name {e.name!r} is already used on line "
                             f"{seen_name[e.name]}; give each programme its own name")
        key = e.output.lower()
        if key in seen_out:
            raise InputError(f"{path} line {e.line}: the output {e.output!r} is already written by line "
                             f"{seen_out[key]}; give each programme its own output")
        seen_name[e.name] = e.line
        seen_out[key] = e.line
    return entries


def read(path: str | os.PathLike) -> list[Entry]:
    """Read the manifest file at PATH (UTF-8)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such manifest file") from None
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: not UTF-8 text (byte {e.start}); save the manifest as UTF-8") from None
    except OSError as e:
        raise InputError(f"{path}: cannot read the manifest ({e.strerror})") from None
    return parse(text, path)
