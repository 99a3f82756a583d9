"""`cuecast cues`: French text or a subtitle file -> LPC keys (the front end alone)."""

from __future__ import annotations

import argparse
import sys

from cuecast.cli import Command
from cuecast.cliutil import Progress, add_json, print_json

KEY_FIELDS = ("shape", "placement", "phonemes", "word", "kind", "position", "group", "word_index")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("text", nargs="?", metavar="TEXT", help="French text to cue (or use --subs)")
    p.add_argument("--subs", metavar="FILE", help="a subtitle file instead of TEXT (SRT, WebVTT, EBU STL, TTML, SCC, ASS/SSA, MicroDVD)")
    p.add_argument("--lexicon", metavar="FILE",
                   help="a TSV of word<TAB>phonemes that overrides espeak-ng and the starter lexicon")
    p.add_argument("--encoding", metavar="NAME",
                   help="the subtitle file's encoding, when detection gets it wrong (e.g. cp1252)")
    p.add_argument("--flags", action="store_true",
                   help="also list the words the front end was unsure of (numbers, names, liaisons...)")
    add_json(p)


def _key_json(k) -> dict:
    d = k.to_json()
    return {f: d[f] for f in KEY_FIELDS}


def _key_cell(k) -> str:
    if k.kind == "rest":
        return "—"
    return f"{k.shape}{'/'}{k.placement}"


def _table(keys) -> list[str]:
    rows = [f"  {'key':>5}  {'kind':<4}  {'phonemes':<10} word"]
    for k in keys:
        if k.kind == "rest":
            rows.append(f"  {'0/0':>5}  rest")
            continue
        rows.append(f"  {k.shape}/{k.placement:<3}  {k.kind:<4}  {' '.join(k.phonemes):<10} {k.word}")
    return rows


def _fmt(ms: int) -> str:
    """mm:ss.mmm, with the hours in front from an hour on (h:mm:ss.mmm)."""
    h, rest = divmod(ms // 1000, 3600)
    m, s = divmod(rest, 60)
    return (f"{h}:" if h else "") + f"{m:02d}:{s:02d}.{ms % 1000:03d}"


def run(args: argparse.Namespace) -> int:
    from codec.errors import InputError
    from encoder import frontend

    if bool(args.text) == bool(args.subs):
        raise InputError("give either TEXT or --subs FILE (see `cuecast cues --help`)")
    if args.text is not None and args.text.lower().endswith((".srt", ".vtt")) and " " not in args.text:
        raise InputError(f"{args.text!r} looks like a subtitle file, not French text: "
                         f"use `cuecast cues --subs {args.text}`")
    if args.text is not None:
        groups = frontend.analyze_text(args.text, args.lexicon)
        keys = frontend.keys_for(groups)
        if args.json:
            out = {"keys": [_key_json(k) for k in keys]}
            if args.flags:
                out["flags"] = [f for g in groups for f in g.flags]
            print_json(out)
            return 0
        for g in groups:
            print(f"{g.text}{g.pause_after}  /" + " ".join("".join(w.phonemes) for w in g.words) + "/")
        print("\n".join(_table(keys)))
        if args.flags:
            for f in (f for g in groups for f in g.flags):
                print(f"  ? {f['word']}: {f['reason']}" + (f" -> {f['as']}" if "as" in f else ""))
        return 0

    with Progress(None, f"cues {args.subs}", unit=" groups") as prog:
        def step(done: int, total: int) -> None:
            prog.total = total
            prog.update(done - prog.done)
        an = frontend.analyze_subtitles(args.subs, args.lexicon, encoding=args.encoding, progress=step)
    if args.json:
        out = {"cues": [{"index": c.index, "start_ms": c.start_ms, "end_ms": c.end_ms, "text": c.text,
                         "keys": [_key_json(k) for k in c.keys], "joins_next": c.joins_next,
                         "events": [vars(e).copy() for e in c.events]} for c in an.cues],
               "warnings": an.warnings}
        if args.flags:
            out["flags"] = an.flags()
        print_json(out)
        return 0
    for w in an.warnings:
        print(f"warning: {w}", file=sys.stderr)
    n_keys = 0
    for c in an.cues:
        join = "  (runs on into the next cue)" if c.joins_next else ""
        print(f"#{c.index}  {_fmt(c.start_ms)} → {_fmt(c.end_ms)}  {c.text}{join}")
        for e in c.events:
            print(f"  [{e.kind}] {e.text}")
        if c.keys:
            print("   " + " ".join("·" if k.kind == "rest" else f"{k.shape}/{k.placement}" for k in c.keys))
        n_keys += sum(1 for k in c.keys if k.kind != "rest")
    print(f"{len(an.cues)} cues, {n_keys} keys, {len(an.warnings)} warnings")
    if args.flags:
        for f in an.flags():
            print(f"  ? cue {f['cue']}: {f['word']}: {f['reason']}" + (f" -> {f['as']}" if "as" in f else ""))
    return 0


COMMANDS = [Command(
    name="cues", help="French text or subtitles -> LPC keys (shape/placement)",
    description="Run the text front end: clean-up, normalisation, phonetization (espeak-ng fr-fr\n"
                "and the lexicon) and the chart's rules. Keys are shape/placement: shape 1-8,\n"
                "placement 1 side, 2 mouth, 3 chin, 4 cheek, 5 throat; 0/0 is the rest key.\n\n"
                "examples:\n  cuecast cues \"Bonjour à tous\"\n  cuecast cues --json --subs samples/journal.srt",
    add_arguments=add_arguments, run=run, side="encoder")]
