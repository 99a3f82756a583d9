"""Subtitle files as channels deliver them: broken, and in whatever encoding.

    python -m bench subtitles      # CUECAST_BENCH_SUBTITLES_TRIALS (default 1200)

Fuzz: a six-cue SRT damaged one to three ways at random (a blank line or an index deleted, a blank
line doubled, the arrow misspelt, commas for dots, an end time missing, a one-digit hour, lines
swapped, padding, tags, CRLF or CR line ends, a BOM, UTF-16, Windows-1252, zero-width spaces, no
final newline), read by the encoder's reader. A trial *loses text* when some cue's words are in
neither the cues read nor a warning: what the rule "never silently lost text" forbids.

Encodings: one-line files of accented French in five Western single-byte encodings, read without
being told the encoding (a file that only Latin-1 and Windows-1252 could have written reads right
under either).

Formats: a 40-cue programme (two speakers in colours, one or two rows a cue) written in every format
a broadcaster delivers (cuecast/material/subfiles.py: EBU STL, EBU-TT-D/IMSC, EBU-TT, SCC, SRT,
WebVTT, ASS, MicroDVD; and inside a transport stream as DVB teletext page 888, inside the picture as
CEA-608), clean and with each of the format's defects, read by cuecast and by the format's reference
parser: ttconv's own reader, ttconv's round trip (read, written as IMSC, read back by cuecast), and
ffmpeg's decoder (its demuxer and cc_dec / libzvbi, written out as SRT). Cues and words read; words
lost silently (in neither cuecast's cues nor its warnings).

Writes subtitles.md, subtitles.csv (one row per fuzz trial), subtitles_formats.csv, subtitles.json.
"""

from __future__ import annotations

import json
import os
import pathlib
import random
import re
import tempfile

from bench.tables import md_table, write_csv
from codec.errors import CuecastError
from encoder.subtitles import read_subtitles

LINES = ["Bonjour à tous et bienvenue.", "Ce soir, la météo est capricieuse.", "Le ministre a parlé hier.",
         "Les élèves sont partis en vacances.", "Il fera beau demain matin.", "Merci et à bientôt."]
DAMAGE = ["delete blank", "delete index", "double blank", "arrow", "dots", "no end", "one-digit hour", "swap",
          "padding", "tag", "crlf", "cr", "bom", "utf-16", "cp1252", "zero-width", "no final newline"]
ARROWS = ["->", "--->", " --> ", "-- >", "–>", "— >"]
TAGS = ["<i>", "{\\an8}", "<font color=red>", "- "]
SENTENCES = ["Où est la forêt ?", "C’est l’été.", "Ça coûte 5 €.", "Le cœur a ses raisons.", "Noël à Paris.",
             "Il était déjà là.", "« Bonjour », dit-il.", "L’œuvre est finie…", "Très bien, merci.", "Où ? Là !",
             "ÉTÉ", "Ah ça, c’est bête.", "Elle a reçu une lettre.", "Ils sont allés à l’école.", "Un naïf Noël."]
ENCODINGS = ["cp1252", "latin_1", "iso8859_15", "mac_roman", "cp850"]


def _srt() -> list[str]:
    out = []
    for i, text in enumerate(LINES):
        a, b = 1000 + 3000 * i, 3500 + 3000 * i
        out += [str(i + 1), f"00:00:{a // 1000:02d},{a % 1000:03d} --> 00:00:{b // 1000:02d},{b % 1000:03d}", text, ""]
    return out


def damaged(rng: random.Random) -> tuple[bytes, list[str]]:
    """A damaged SRT file's bytes and the damage done."""
    lines, done = _srt(), rng.sample(DAMAGE, rng.randint(1, 3))

    def pick(pred):
        idx = [i for i, x in enumerate(lines) if pred(x)]
        return rng.choice(idx) if idx else None
    for d in done:
        timing = pick(lambda x: "-->" in x)
        if d == "delete blank" and (i := pick(lambda x: not x.strip())) is not None:
            del lines[i]
        elif d == "delete index" and (i := pick(lambda x: re.fullmatch(r"\d+", x))) is not None:
            del lines[i]
        elif d == "double blank" and (i := pick(lambda x: not x.strip())) is not None:
            lines.insert(i, "")
        elif d == "arrow" and timing is not None:
            lines[timing] = lines[timing].replace("-->", rng.choice(ARROWS))
        elif d == "dots" and timing is not None:
            lines[timing] = lines[timing].replace(",", ".")
        elif d == "no end" and timing is not None:
            lines[timing] = lines[timing].split("-->")[0] + "-->"
        elif d == "one-digit hour" and timing is not None:
            lines[timing] = lines[timing].replace("00:00:", "0:00:", 1)
        elif d == "swap":
            i = rng.randrange(len(lines) - 1)
            lines[i], lines[i + 1] = lines[i + 1], lines[i]
        elif d == "padding":
            i = rng.randrange(len(lines))
            lines[i] = "  " + lines[i] + "   "
        elif d == "tag" and (i := pick(lambda x: x[:1].isalpha())) is not None:
            lines[i] = rng.choice(TAGS) + lines[i]
    text = "\n".join(lines)
    if "zero-width" in done:
        text = text.replace("Le ", "Le\u200b ")
    if "no final newline" in done:
        text = text.rstrip()
    if "crlf" in done:
        text = text.replace("\n", "\r\n")
    elif "cr" in done:
        text = text.replace("\n", "\r")
    if "utf-16" in done:
        return text.encode("utf-16"), done
    if "cp1252" in done:
        return text.replace("\u200b", "").encode("cp1252"), done
    return (b"\xef\xbb\xbf" if "bom" in done else b"") + text.encode("utf-8"), done


def _read(path: pathlib.Path) -> tuple[list[str], list[str], str]:
    try:
        cues, warnings = read_subtitles(path)
        return [c.text for c in cues], [str(w) for w in warnings], ""
    except CuecastError as e:
        return [], [], str(e)


def fuzz(trials: int, seed: int, work: pathlib.Path) -> list[dict]:
    rng = random.Random(seed)
    rows = []
    for n in range(trials):
        data, done = damaged(rng)
        p = work / "t.srt"
        p.write_bytes(data)
        texts, warnings, error = _read(p)
        said = " ".join(texts + warnings + [error]).replace("\u200b", "")
        lost = [x for x in LINES if x.split()[1] not in said]      # each line's second word is its own
        rows.append({"trial": n, "damage": "+".join(done), "cues_read": len(texts), "warnings": len(warnings),
                     "refused": bool(error), "lines_lost_silently": len(lost)})
    return rows


def encodings(work: pathlib.Path) -> list[dict]:
    rows = []
    for enc in ENCODINGS:
        for s in SENTENCES:
            try:
                data = f"1\n00:00:01,000 --> 00:00:02,000\n{s}\n".encode(enc)
            except UnicodeEncodeError:
                continue                                  # this encoding cannot write the sentence
            if data.isascii():
                continue
            p = work / "x.srt"
            p.write_bytes(data)
            texts, warnings, error = _read(p)
            got = texts[0] if texts else error
            rows.append({"encoding": enc, "sentence": s, "read": got, "right": got == s,
                         "warned": bool(warnings)})
    return rows


# --- every format, against its reference parser ------------------------------------------------

SPEAKERS = ("yellow", "cyan")


def programme_cues(n: int = 40, seed: int = 1):
    """n cues of two speakers: one or two rows, a reply in the other speaker's colour now and then."""
    from cuecast.material.subfiles import SubCue
    rng = random.Random(seed)
    # (no €: STL, teletext and CEA-608 have no euro sign; broadcasters write "euros")
    pool = LINES + [s.rstrip(".") + " ce matin." for s in LINES] + [s for s in SENTENCES if "€" not in s]
    out, t, who = [], 1000, 0
    short = [x for x in pool if len(x) <= 32]           # a CEA-608 row holds 32 characters, teletext's 34
    for _k in range(n):
        rows = [(SPEAKERS[who], rng.choice(short))]
        if rng.random() < 0.35:
            who = 1 - who
            rows.append((SPEAKERS[who], rng.choice(short)))
        elif rng.random() < 0.2:
            rows.append((SPEAKERS[who], rng.choice(short)))
        if rng.random() < 0.3:
            who = 1 - who
        d = rng.randint(1800, 3600)
        out.append(SubCue(t, t + d, tuple(rows)))
        t += d + rng.randint(200, 900)
    return out


def _words(text: str) -> list[str]:
    from encoder.textclean import clean_cue_text
    # œ folded: SCC and teletext have no œ and carry "oe" (the format's limit, not a reader's loss)
    return re.findall(r"[^\W\d_]+", clean_cue_text(text).text.lower().replace("œ", "oe"))


def _srt_blocks(text: str) -> list[str]:
    """The texts of an SRT file ffmpeg wrote (its own decoder's reading)."""
    out = []
    for block in re.split(r"\n\s*\n", text.replace("\r", "")):
        lines = block.strip().split("\n")
        if len(lines) >= 2 and "-->" in lines[1]:
            out.append("\n".join(lines[2:]))
    return out


def read_ffmpeg(path: str, fmt: str) -> list[str] | None:
    """ffmpeg's own reading of a file (its demuxer and decoder), as cue texts; None if it has no reader."""
    import subprocess
    from codec.media import ffmpeg_exe
    pre = {"microdvd": ["-sub_charenc", "CP1252"], "teletext": ["-fix_sub_duration", "-txt_format", "text",
                                                                  "-txt_page", "888"]}.get(fmt, [])
    if fmt in ("stl", "ttml", "ebu-tt"):
        return None                               # ffmpeg has no EBU STL or TTML demuxer
    src = ["-f", "lavfi", "-i", f"movie={path}[out0+subcc]"] if fmt == "cea608" else [*pre, "-i", path]
    r = subprocess.run([ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", *src, "-map", "0:s",
                        "-f", "srt", "-"], capture_output=True, text=True, errors="replace")
    return _srt_blocks(r.stdout) if r.returncode == 0 or r.stdout else []


def read_ttconv(path: str, fmt: str):
    """ttconv's own reader: (cue texts, the model) or None where ttconv has no reader."""
    import io
    import logging
    import xml.etree.ElementTree as et
    logging.getLogger("ttconv").setLevel(logging.CRITICAL)
    try:
        if fmt == "stl":
            from ttconv.stl import reader
            from ttconv.stl.config import STLReaderConfiguration
            doc = reader.to_model(open(path, "rb"), STLReaderConfiguration(program_start_tc="TCP"))
        elif fmt in ("ttml", "ebu-tt"):
            from ttconv.imsc import reader
            doc = reader.to_model(et.parse(path))
        elif fmt == "scc":
            from ttconv.scc import reader
            doc = reader.to_model(open(path, encoding="latin-1").read())
        elif fmt == "srt":
            from ttconv.srt import reader
            doc = reader.to_model(io.StringIO(open(path, encoding="utf-8", errors="replace").read()))
        elif fmt == "vtt":
            from ttconv.vtt import reader
            doc = reader.to_model(io.StringIO(open(path, encoding="utf-8", errors="replace").read()))
        else:
            return None
    except Exception:
        return [], None
    if doc is None:
        return [], None
    from encoder.subformats import _model_paras
    return [p.text for p in _model_paras(doc, None)], doc


def round_trip(doc, work: pathlib.Path) -> list[str]:
    """ttconv's model written as IMSC by ttconv, read back by cuecast."""
    from ttconv.imsc import writer
    p = work / "roundtrip.ttml"
    try:
        writer.from_model(doc).write(p, encoding="utf-8", xml_declaration=True)
        cues, _ = read_subtitles(p)
    except Exception:
        return []
    return [c.text for c in cues]


def _programme_file(fmt: str, cues, work: pathlib.Path, defects: tuple[str, ...]):
    """(path to read, what the file is) for the in-programme carriages; None otherwise."""
    from cuecast.material import broadcast
    from cuecast.material.programmes import sync_programme
    from codec.probe import probe
    end = cues[-1].end_ms + 1000
    src = work / ("prog.ts" if fmt == "teletext" else "prog.mp4")
    if not src.exists():
        sync_programme(src, duration_ms=end, size=(320, 180), second_audio=False, subtitles_track=False,
                       chapters=False)
    if fmt == "teletext":
        start = min(s.start_ms for s in probe(src).streams)
        broadcast.teletext_ts(cues, work / "ttx.ts", start_ms=start, end_ms=end)
        return broadcast.with_stream(src, work / "ttx.ts", work / "prog-teletext.ts")
    return broadcast.with_cea608(src, cues, work / "prog-cc.mp4")


def _cuecast_programme(path: str, fmt: str, work: pathlib.Path):
    from encoder import mux
    if fmt == "teletext":
        f = mux.extract_subtitles(path, work / "t.srt", 0, teletext_page=888)
    else:
        f = mux.extract_captions(path, work / "cc.ass")
    return read_subtitles(f)


def _row(fmt, defect, truth, cuecast, warnings, error, ttconv, trip, ffm):
    said = " ".join(" ".join(_words(t)) for t in cuecast) + " " + " ".join(warnings + [error]).lower()
    truth_words = [w for c in truth for w in _words(c.text)]
    got = [w for t in cuecast for w in _words(t)]
    lost = [] if error else [w for w in set(truth_words) if w not in said]    # a refusal is not silent
    n = lambda texts: None if texts is None else len(texts)
    nw = lambda texts: None if texts is None else sum(len(_words(t)) for t in texts)
    return {"format": fmt, "file": defect or "clean", "cues": len(truth), "words": len(truth_words),
            "cuecast_cues": len(cuecast), "cuecast_words": len(got), "warnings": len(warnings),
            "refused": bool(error), "words_lost_silently": len(lost),
            "ttconv_cues": n(ttconv), "ttconv_words": nw(ttconv),
            "round_trip_cues": n(trip), "round_trip_words": nw(trip),
            "ffmpeg_cues": n(ffm), "ffmpeg_words": nw(ffm)}


def formats(work: pathlib.Path) -> list[dict]:
    from cuecast.material.subfiles import DEFECTS, EXTENSIONS, write
    cues = programme_cues()
    rows = []
    for fmt in list(EXTENSIONS) + ["teletext", "cea608"]:
        for defect in (None, *DEFECTS.get(fmt, ())):
            d = (defect,) if defect else ()
            error, warnings, texts = "", [], []
            if fmt in EXTENSIONS:
                path = write(fmt, cues, work / f"f{EXTENSIONS[fmt]}", d).path
            else:
                path = _programme_file(fmt, cues, work, d)
            try:
                got, warnings = (_cuecast_programme(path, fmt, work) if fmt not in EXTENSIONS
                                 else read_subtitles(path))
                texts = [c.text for c in got]
            except CuecastError as e:
                error = str(e)
            tt = read_ttconv(path, fmt)
            ttconv_texts, doc = (tt if tt is not None else (None, None))
            trip = round_trip(doc, work) if doc is not None else None
            rows.append(_row(fmt, defect, cues, texts, [str(w) for w in warnings], error, ttconv_texts, trip,
                             read_ffmpeg(path, fmt)))
    return rows


def main(results_dir: pathlib.Path) -> None:
    results_dir = pathlib.Path(results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    trials = int(os.environ.get("CUECAST_BENCH_SUBTITLES_TRIALS", "1200"))
    with tempfile.TemporaryDirectory() as td:
        rows = fuzz(trials, 0, pathlib.Path(td))
        enc = encodings(pathlib.Path(td))
        fmts = formats(pathlib.Path(td))
    lost = [r for r in rows if r["lines_lost_silently"]]
    by_enc = []
    for e in ENCODINGS:
        mine = [r for r in enc if r["encoding"] == e]
        by_enc.append({"encoding": e, "files": len(mine), "read_right": sum(r["right"] for r in mine),
                       "wrong_but_warned": sum(not r["right"] and r["warned"] for r in mine)})
    summary = {"trials": trials, "trials_losing_text_silently": len(lost),
               "trials_refused": sum(r["refused"] for r in rows),
               "trials_with_warnings": sum(r["warnings"] > 0 for r in rows),
               "encoding_files": len(enc), "encoding_read_right": sum(r["right"] for r in enc),
               "by_encoding": by_enc, "wrong": [r for r in enc if not r["right"]],
               "format_files": len(fmts), "format_files_losing_words_silently":
                   sum(r["words_lost_silently"] > 0 for r in fmts), "formats": fmts}
    write_csv(results_dir / "subtitles.csv", rows)
    write_csv(results_dir / "subtitles_formats.csv", fmts)
    (results_dir / "subtitles.json").write_text(json.dumps(summary, indent=1, ensure_ascii=False), encoding="utf-8")
    md = ["# Subtitle files: damage and encodings", "", "`python -m bench subtitles` (bench/bench_subtitles.py).", "",
          f"**Fuzz:** {trials} damaged six-cue SRT files; **{len(lost)}** lost text silently (a line's words in "
          f"neither the cues read nor a warning); {summary['trials_with_warnings']} read with warnings, "
          f"{summary['trials_refused']} refused with an error.", "",
          f"**Encodings:** {summary['encoding_read_right']} of {len(enc)} one-line files read right, the "
          "encoding not given:", "", md_table(by_enc), ""]
    if summary["wrong"]:
        md += ["Read wrong:", "", md_table(summary["wrong"]), ""]
    md += [f"**Formats:** a {fmts[0]['cues']}-cue, {fmts[0]['words']}-word programme in every format, clean and "
           f"with each defect; {summary['format_files_losing_words_silently']} of {len(fmts)} files lost words "
           "silently. cuecast against ttconv's reader, ttconv's round trip (read, written as IMSC, read back by "
           "cuecast) and ffmpeg's decoder (empty: that parser has no reader for the format):", ""]
    for fmt in dict.fromkeys(r["format"] for r in fmts):
        md += [f"### {fmt}", "", md_table([{k: v for k, v in r.items() if k != "format"} for r in fmts
                                           if r["format"] == fmt]), ""]
    (results_dir / "subtitles.md").write_text("\n".join(md), encoding="utf-8")
    print(f"subtitles: {len(lost)} of {trials} damaged files lost text silently; encodings "
          f"{summary['encoding_read_right']}/{len(enc)} read right; formats: "
          f"{summary['format_files_losing_words_silently']} of {len(fmts)} files lost words silently", flush=True)
