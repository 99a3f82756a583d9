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

Writes subtitles.md, subtitles.csv (one row per fuzz trial), subtitles.json.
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


def main(results_dir: pathlib.Path) -> None:
    results_dir = pathlib.Path(results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    trials = int(os.environ.get("CUECAST_BENCH_SUBTITLES_TRIALS", "1200"))
    with tempfile.TemporaryDirectory() as td:
        rows = fuzz(trials, 0, pathlib.Path(td))
        enc = encodings(pathlib.Path(td))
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
               "by_encoding": by_enc, "wrong": [r for r in enc if not r["right"]]}
    write_csv(results_dir / "subtitles.csv", rows)
    (results_dir / "subtitles.json").write_text(json.dumps(summary, indent=1, ensure_ascii=False), encoding="utf-8")
    md = ["# Subtitle files: damage and encodings", "", "`python -m bench subtitles` (bench/bench_subtitles.py).", "",
          f"**Fuzz:** {trials} damaged six-cue SRT files; **{len(lost)}** lost text silently (a line's words in "
          f"neither the cues read nor a warning); {summary['trials_with_warnings']} read with warnings, "
          f"{summary['trials_refused']} refused with an error.", "",
          f"**Encodings:** {summary['encoding_read_right']} of {len(enc)} one-line files read right, the "
          "encoding not given:", "", md_table(by_enc), ""]
    if summary["wrong"]:
        md += ["Read wrong:", "", md_table(summary["wrong"]), ""]
    (results_dir / "subtitles.md").write_text("\n".join(md), encoding="utf-8")
    print(f"subtitles: {len(lost)} of {trials} damaged files lost text silently; encodings "
          f"{summary['encoding_read_right']}/{len(enc)} read right", flush=True)
