"""`cuecast synth`: text or a gestural score -> the virtual cuer's motion (paper §V).

    cuecast synth TEXT|--score score.json [-o out.c3d] [--json] [--png chronograph.png]
    cuecast synth build [--sentences N] [--key FILE] [--out FILE]

The first form synthesizes (dikeys for the hand and head, diphones for the
lips, anticipatory smoothing), writes the markers as C3D, and with --json
reports what the recognizer (codec.cuer.recognize) finds on the synthesized
markers at each key's target, and the largest marker speed and
acceleration. The second rebuilds the unit dictionary
(``codec/data/synth/units.npz``) from corpora 2 and 3 of the reference cuer.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys

from codec.errors import InputError
from codec.score import DEFAULT_TIMING
from cuecast.cli import Command
from cuecast.cliutil import Progress, add_json, print_json


def add_arguments(p: argparse.ArgumentParser) -> None:
    from codec.score import TIMINGS
    p.add_argument("text", nargs="*", metavar="TEXT",
                   help="French text to cue (quote it), or the word `build` to rebuild the dictionary")
    p.add_argument("--score", metavar="FILE", help="a gestural score (cuecast score -o ...) instead of TEXT")
    p.add_argument("-o", "--output", metavar="FILE", help="write the synthesized markers (.c3d, 113 markers)")
    p.add_argument("--png", metavar="FILE", help="write a chronograph: recognized keys and hand/face parameters")
    p.add_argument("--fps", type=int, default=120, help="frame rate of the output (default 120; 25/30/50/60 for video)")
    p.add_argument("--timing", choices=TIMINGS, default=DEFAULT_TIMING,
                   help="phasing of the hand for TEXT (default: the paper's Table II)")
    p.add_argument("--tempo", type=int, default=100, metavar="PCT",
                   help="for TEXT: durations in percent of the duration model's (default 100; 180 is about "
                        "the reference cuer's cued-speech tempo)")
    p.add_argument("--raw", action="store_true", help="no anticipatory smoothing (raw concatenation)")
    p.add_argument("--no-limit", action="store_true",
                   help="no kinematic limit (by default the hand undershoots where the score would make the "
                        "markers faster than the corpus cuer's 99.9th percentile)")
    p.add_argument("--no-hold", action="store_true",
                   help="no held targets (by default each key's shape is fully formed and held at its target, "
                        "the lips shut on [p b m] and rounded on [u o y]; codec/synth/targets.py)")
    p.add_argument("--dictionary", metavar="FILE", help="unit dictionary (default: the shipped one)")
    b = p.add_argument_group("cuecast synth build")
    b.add_argument("--sentences", type=int, default=None, help="corpus 3 sentences to build from (default: all 238)")
    b.add_argument("--key", metavar="FILE", help="random key of the reference cuer's corpora (default: the public test key)")
    b.add_argument("--out", metavar="FILE", help="where to write the dictionary (default: the package's)")
    add_json(p)


def seen_report(tracks, models) -> dict:
    """What the picture shows at each key's shape target (``decoder.render.seen``: the digits out as a viewer
    sees the hand drawn), beside the markers' recognizer."""
    from decoder.render.seen import seen_shape_markers
    keys = [k for k in tracks.keys if k.kind != "rest"]
    idx = [min(tracks.n_frames - 1, (k.shape_target_ms * tracks.fps + 500) // 1000) for k in keys]
    m = models.generate(tracks.params[idx]) if idx else []
    got = [seen_shape_markers(x).shape for x in m]
    return {"keys_seen": got,
            "shape_seen_accuracy": sum(g == k.shape for g, k in zip(got, keys)) / max(1, len(keys))}


def score_for_text(text: str, timing: str = DEFAULT_TIMING, start_ms: int = 600, tempo: int = 100):
    """TEXT -> gestural score without audio (`encoder.timing.score_text`)."""
    from encoder.timing import score_text
    return score_text(text, timing, start_ms, tempo)


def plot_chronograph(path, panels, title: str = "", span_ms=None) -> None:
    """panels: list of dicts {"tracks": Tracks (120 Hz), "ps": (T, 9), "pp": (T, 6), "label": str, "color": str};
    top: recognized shape and placement (argmax) per frame; below: hand motion, hand shape and face
    parameters; the score's targets as dotted lines."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(5, 1, figsize=(10, 9), sharex=True, gridspec_kw={"height_ratios": [1, 1, 1.3, 1.3, 1]})
    for pnl in panels:
        tr = pnl["tracks"]
        t = tr.times_ms
        kw = dict(color=pnl.get("color", "k"), lw=pnl.get("lw", 1.4), label=pnl.get("label", ""))
        ax[0].step(t, pnl["ps"].argmax(1), where="mid", **kw)
        ax[1].step(t, pnl["pp"].argmax(1), where="mid", **kw)
        for j in range(3):
            ax[2].plot(t, tr.params[:, j], **dict(kw, label=kw["label"] if j == 0 else ""))
        for j in range(5, 8):
            ax[3].plot(t, tr.params[:, j], **dict(kw, label=""))
        for j in range(22, 24):
            ax[4].plot(t, tr.params[:, j], **dict(kw, label=""))
    keys = panels[0]["tracks"].keys
    if span_ms is not None:             # the interval on the score the figure is about (the paper's dotted box)
        for a in ax[:2]:
            a.axvspan(span_ms[0], span_ms[1], color="0.9", zorder=0)
    for a in ax:
        for k in keys:
            a.axvline(k.placement_target_ms, color="0.6", ls=":", lw=0.8)
    for k in keys:
        ax[0].text(k.placement_target_ms, 8.6, f"{k.placement}{k.shape}", ha="center", fontsize=8)
    ax[0].set_ylabel("shape"), ax[0].set_ylim(-0.5, 9.2), ax[0].set_yticks(range(9))
    ax[1].set_ylabel("placement"), ax[1].set_ylim(-0.5, 5.5), ax[1].set_yticks(range(6))
    ax[2].set_ylabel("pmH 1-3"), ax[3].set_ylabel("paH 1-3"), ax[4].set_ylabel("paF 1-2")
    ax[4].set_xlabel("time (ms)")
    ax[0].legend(loc="upper right", fontsize=8)
    if title:
        ax[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _build(args) -> int:
    from codec import rng
    from codec.synth import dictionary as D
    from lab.cuer import corpus
    from lab.synth import build
    key = rng.load_key(args.key)
    n = len(corpus.sentences()) if args.sentences is None else args.sentences
    if not 1 <= n <= len(corpus.sentences()):
        raise InputError(f"--sentences {n}: corpus 3 has {len(corpus.sentences())} sentences; give 1 to that")
    out = pathlib.Path(args.out) if args.out else D.default_path()
    if not out.parent.is_dir():
        raise InputError(f"{out}: the folder {out.parent} does not exist")
    with Progress(n, "fitting corpus 3") as pr:
        d = build.build_reference(key, range(n), progress=pr.update, out=out)
    counts = d.dikey_counts()
    res = {"dictionary": str(out), "sentences": n, "takes": len(d.takes), "dikeys": len(d.dikeys),
           "key_pairs": len(d.by_keys), "diphones": len(d.diphones), "phoneme_pairs": len(d.by_phones),
           "shape_dikeys": counts["shape"].tolist(), "placement_dikeys": counts["placement"].tolist(),
           **{k: v for k, v in d.meta.items() if k.startswith("corpus_")}}
    if args.json:
        print_json(res)
    else:
        print(f"{out}: {res['dikeys']} dikeys ({res['key_pairs']} key pairs), {res['diphones']} diphones "
              f"({res['phoneme_pairs']} phoneme pairs) from {n} sentences")
    return 0


def run(args: argparse.Namespace) -> int:
    if args.text == ["build"] and args.score is None:
        return _build(args)
    from codec.cuer import models as cmodels
    from codec.score import Score
    from codec.synth import Synthesizer, dictionary as D
    if args.score and args.text:
        raise InputError("give TEXT or --score, not both")
    if not args.score and not args.text:
        raise InputError("nothing to synthesize: give a French TEXT or --score score.json")
    if args.fps <= 0 or args.fps > 1000:
        raise InputError(f"--fps {args.fps}: give a frame rate between 1 and 1000")
    for opt, path in (("-o", args.output), ("--png", args.png)):
        if path and not os.path.isdir(os.path.dirname(os.path.abspath(path))):
            raise InputError(f"{opt} {path}: the folder {os.path.dirname(os.path.abspath(path))} does not exist")
    if args.score:
        if not os.path.isfile(args.score):
            raise InputError(f"{args.score}: no such score file")
        score = Score.load(args.score)
    else:
        if not 20 <= args.tempo <= 500:
            raise InputError(f"--tempo {args.tempo}: give a percentage between 20 and 500")
        score = score_for_text(" ".join(args.text), args.timing, tempo=args.tempo)
    if not score.keys:
        raise InputError(f"{args.score or 'TEXT'}: the score has no keys to synthesize")
    models = cmodels.load()
    dic = D.load(args.dictionary)
    syn = Synthesizer(models, dic, limit=not args.no_limit, hold=not args.no_hold)
    need_eval = args.json or args.png
    with Progress(None, "synthesizing"):
        tracks = syn.synthesize(score, args.fps, smooth=not args.raw)
        ev = syn.synthesize(score, 120, smooth=not args.raw) if need_eval and args.fps != 120 else tracks
    res = {"frames": tracks.n_frames, "fps": tracks.fps, "duration_ms": int(tracks.times_ms[-1]),
           "keys": sum(k.kind != "rest" for k in tracks.keys), "dikeys_replaced": [list(r) for r in tracks.replacements]}
    if args.output:
        from codec.cuer import c3d_io
        from codec.cuer.markers import MARKERS
        try:
            c3d_io.write(args.output, tracks.markers(models).astype("float32"), MARKERS, tracks.fps)
        except OSError as e:
            raise InputError(f"{args.output}: cannot write the C3D file ({e.strerror})") from None
        res["output"] = args.output
    if need_eval:
        from lab.synth import evaluate
        with Progress(None, "training the recognizer on corpus 3 targets"):
            rec = evaluate.recognizer()
        res.update(evaluate.report(ev, models, rec, dic.meta))
        res.update(seen_report(ev, models))
        if syn.last_limit is not None and not args.raw:
            lim = syn.last_limit
            res["kinematic_limit"] = {"frames_smoothed": lim.frames_smoothed, "max_level": lim.max_level,
                                      "within": lim.within}
        if args.png:
            markers = ev.markers(models)
            ps, pp = rec.probabilities(markers, stride=1)[:2]
            plot_chronograph(args.png, [{"tracks": ev, "ps": ps, "pp": pp, "label": "raw" if args.raw else "smoothed"}],
                             " ".join(args.text) if args.text else args.score)
            res["png"] = args.png
    if args.json:
        print_json(res)
        return 0
    print(f"{res['keys']} keys, {res['frames']} frames at {res['fps']} fps"
          + (f" -> {args.output}" if args.output else "")
          + (f"; {len(res['dikeys_replaced'])} dikeys replaced" if res["dikeys_replaced"] else ""))
    if need_eval:
        print(f"recognized at the targets: shape {res['shape_accuracy']:.1%}, placement {res['placement_accuracy']:.1%}; "
              f"max speed {res['max_speed_mm_s']:.0f} mm/s, max acceleration {res['max_accel_mm_s2']:.0f} mm/s2",
              file=sys.stdout)
    return 0


COMMANDS = [Command(
    name="synth", help="text or a gestural score -> the virtual cuer's motion (dikey/diphone synthesis)",
    description="Synthesize cued speech: dikeys (hand and head) and diphones (lips) from the\n"
                "reference cuer's corpus, warped onto the score's times, smoothed by the\n"
                "anticipatory procedure (Gibert, Bailly et al. 2005, Fig. 10).\n\n"
                "examples:\n  cuecast synth \"Bonjour !\" --json --png bonjour.png\n"
                "  cuecast synth --score prog.score.json --fps 25 -o prog.c3d\n"
                "  cuecast synth build            # rebuild codec/data/synth/units.npz (corpora 2 and 3)",
    add_arguments=add_arguments, run=run, side="any")]
