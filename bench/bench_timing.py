"""Timing benchmark: phoneme-onset error of the audio aligner and of the duration model,
voice activity detectors compared, and the speed of scoring a 90-minute programme.

Test material: ``cuecast.material.timed`` (espeak-ng speech in other voices than the
aligner's, over music or noise beds, with its true phoneme times and shifted, merged,
condensed subtitles). Two conditions go further from what the test voices share with the
aligner's espeak-ng references: ``varied+room`` (piecewise tempo warps of 0.8-1.25x,
spectral tilt, a synthetic room) and ``AAC 96k`` (the mix through AAC at 96 kb/s and back,
read as ``cuecast score --media`` reads it).

Writes under ``results_dir``: ``timing.md``, ``timing.csv``, ``timing.json``,
``timing_errors.png``, ``vad.md``, ``vad.csv``.
"""

from __future__ import annotations

import json
import pathlib
import time

import numpy as np

from bench.tables import md_table, write_csv
from cuecast.material.timed import Programme, cue_errors, make_programme, onset_errors, score_programme


def _stats(e: np.ndarray) -> dict:
    if len(e) == 0:
        return {"n": 0, "median_ms": None, "p95_ms": None, "mean_ms": None, "within_50ms": None}
    return {"n": int(len(e)), "median_ms": round(float(np.median(e)), 1),
            "p95_ms": round(float(np.percentile(e, 95)), 1),
            "mean_ms": round(float(np.mean(e)), 1), "within_50ms": round(float(np.mean(e <= 50)), 3)}


CONDITIONS = [
    # name, bed, snr (None: drawn per programme), merge, condense, vary, AAC round trip, seeds
    ("music", "music", None, 0.3, 0.0, False, False, (101, 102, 103)),
    ("noise", "noise", None, 0.3, 0.0, False, False, (201, 202, 203)),
    ("clean", "none", None, 0.3, 0.0, False, False, (301,)),
    ("condensed", "music", None, 0.3, 0.6, False, False, (401, 402)),
    ("varied+room", "music", 10.0, 0.3, 0.0, True, False, (701, 702, 703)),
    ("AAC 96k", "music", None, 0.3, 0.0, False, True, (801, 802)),
    ("music 0 dB", "music", 0.0, 0.3, 0.0, False, False, (501, 502)),
    ("music 5 dB", "music", 5.0, 0.3, 0.0, False, False, (511, 512)),
    ("noise 5 dB", "noise", 5.0, 0.3, 0.0, False, False, (521, 522)),
]
#: the conditions pooled into the headline figure
POOLED = ("music", "noise", "clean", "condensed", "varied+room", "AAC 96k")
PROGRAMME_S = 60


def aac_round_trip(P: Programme, work: pathlib.Path) -> Programme:
    """The programme's audio through AAC at 96 kb/s stereo and back (16 kHz mono, as `--media` reads it)."""
    import soundfile as sf
    from codec.media import run_ffmpeg
    from encoder import timing as etiming
    wav, aac = work / "rt.wav", work / "rt.m4a"
    sf.write(wav, P.samples, P.sample_rate)
    run_ffmpeg(["-i", str(wav), "-ac", "2", "-c:a", "aac", "-b:a", "96k", str(aac)], "bench: AAC encode")
    x, sr = etiming.load_audio(str(aac))
    return Programme(x, sr, P.utterances, P.cues, P.bed, P.snr_db, dict(P.info, aac=True))


def accuracy(results_dir: pathlib.Path, work: pathlib.Path) -> tuple[list[dict], dict]:
    rows, pooled_a, pooled_d, hist = [], [], [], {}
    for name, bed, snr, merge, condense, vary, aac, seeds in CONDITIONS:
        ea_all, ed_all, n_cues, n_fb = [], [], 0, 0
        snrs = []
        for seed in seeds:
            P = make_programme(seed, PROGRAMME_S, bed=bed, snr_db=snr, merge_prob=merge,
                               condense_prob=condense, vary=vary)
            if aac:
                P = aac_round_trip(P, work)
            snrs.append(P.snr_db)
            sa, rep = score_programme(P, work, f"p{seed}")
            sd, _ = score_programme(P, work, f"p{seed}", audio=False)
            truth = P.truth()
            ea_all.append(onset_errors(truth, [(p.symbol, p.start_ms, p.end_ms) for p in sa.phonemes]))
            ed_all.append(onset_errors(truth, [(p.symbol, p.start_ms, p.end_ms) for p in sd.phonemes]))
            n_cues += len(rep.cues)
            n_fb += len(rep.cues) - rep.n_audio
        ea, ed = np.concatenate(ea_all), np.concatenate(ed_all)
        hist[name] = (ea, ed)
        if name in POOLED:
            pooled_a.append(ea)
            pooled_d.append(ed)
        a, d = _stats(ea), _stats(ed)
        rows.append({"condition": name, "bed": bed, "snr_db": round(float(np.mean(snrs)), 1),
                     "programmes": len(seeds), "cues": n_cues, "fallbacks": n_fb,
                     "audio_median_ms": a["median_ms"], "audio_p95_ms": a["p95_ms"],
                     "audio_within_50ms": a["within_50ms"],
                     "duration_median_ms": d["median_ms"], "duration_p95_ms": d["p95_ms"],
                     "phonemes": a["n"]})
        print(f"  {name:<12} audio median {a['median_ms']:.0f} p95 {a['p95_ms']:.0f} ms | "
              f"duration median {d['median_ms']:.0f} p95 {d['p95_ms']:.0f} ms | "
              f"{n_fb}/{n_cues} fallbacks", flush=True)
    pa, pd = np.concatenate(pooled_a), np.concatenate(pooled_d)
    headline = {"audio": _stats(pa), "duration": _stats(pd),
                "material": "conditions " + ", ".join(POOLED) + " pooled (SNR drawn 6-18 dB music, "
                            "8-22 dB noise; varied+room at 10 dB), 60 s programmes"}
    _plot_errors(results_dir / "timing_errors.png", hist)
    return rows, headline


def _plot_errors(path: pathlib.Path, hist: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for name, (ea, ed) in hist.items():
        for k, e in enumerate((ea, ed)):
            x = np.sort(e)
            ax[k].plot(x, np.arange(1, len(x) + 1) / max(1, len(x)), label=name)
    for k, t in enumerate(("audio alignment", "duration model (no audio)")):
        ax[k].set_xscale("symlog", linthresh=10)
        ax[k].set_xlabel("|phoneme onset error| (ms)")
        ax[k].set_title(t)
        ax[k].axvline(30, color="grey", lw=0.5)
        ax[k].axvline(80, color="grey", lw=0.5, ls="--")
        ax[k].grid(alpha=0.3)
    ax[0].set_ylabel("fraction of phonemes")
    ax[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def vad_compare(work: pathlib.Path) -> list[dict]:
    from encoder import vad
    rows = []
    for bed, seeds in (("music", (601, 602)), ("noise", (611, 612)), ("none", (621,))):
        progs = [make_programme(s, PROGRAMME_S, bed=bed) for s in seeds]
        for backend in ("silero", "webrtc", "energy"):
            det = vad.detector(backend)
            miss, fa, err, cpu, secs = [], [], [], 0.0, 0.0
            ea = []
            for P in progs:
                x16 = vad.to_16k(P.samples, P.sample_rate)
                t = time.process_time()
                p = det.probabilities(x16)
                cpu += time.process_time() - t
                secs += len(x16) / vad.RATE
                truth = np.zeros(len(p), bool)
                for u in P.utterances:
                    for _, a, b in u.phonemes:
                        truth[a // vad.FRAME_MS:b // vad.FRAME_MS] = True
                seg = vad.VadResult(p, vad.segments(p, det.threshold)).speech_mask()
                miss.append(np.mean(~seg[truth]))
                fa.append(np.mean(seg[~truth]))
                err.append(np.mean(seg != truth))
                sa, _ = score_programme(P, work, "vad", vad_backend=backend)
                ea.append(onset_errors(P.truth(), [(q.symbol, q.start_ms, q.end_ms) for q in sa.phonemes]))
            e = np.concatenate(ea)
            rows.append({"bed": bed, "vad": backend, "frame_error": round(float(np.mean(err)), 3),
                         "speech_missed": round(float(np.mean(miss)), 3),
                         "false_alarm": round(float(np.mean(fa)), 3),
                         "cpu_s_per_hour": round(cpu / secs * 3600, 1),
                         "align_median_ms": round(float(np.median(e)), 1),
                         "align_p95_ms": round(float(np.percentile(e, 95)), 1)})
            print(f"  vad {bed:<6} {backend:<7} frame error {rows[-1]['frame_error']:.3f} "
                  f"align p95 {rows[-1]['align_p95_ms']:.0f} ms", flush=True)
    return rows


def speed(work: pathlib.Path, minutes: int = 90) -> dict:
    """Score a generated programme of ``minutes`` (16 kHz audio, already decoded) on one core."""
    from encoder import frontend
    from encoder import timing as etiming
    from encoder.align import RATE
    t0 = time.monotonic()
    P = make_programme(900, minutes * 60, bed="music", sr=RATE, merge_prob=0.3)
    gen_s = time.monotonic() - t0
    path = work / "long.srt"
    path.write_text(P.srt(), encoding="utf-8")
    c0, w0 = time.process_time(), time.monotonic()
    an = frontend.analyze_subtitles(str(path))
    c1 = time.process_time()
    score, rep = etiming.score_analysis(an, P.samples, P.sample_rate)
    c2, w2 = time.process_time(), time.monotonic()
    e = onset_errors(P.truth(), [(p.symbol, p.start_ms, p.end_ms) for p in score.phonemes])
    # decoding: ffmpeg reads a 10-minute 48 kHz stereo AAC file and resamples it to 16 kHz mono
    dec = _decode_cost(work, P)
    return {"programme_min": minutes, "cues": len(an.cues), "phonemes": len(score.phonemes),
            "keys": len(score.keys), "aligned_to_audio": rep.n_audio,
            "frontend_cpu_s": round(c1 - c0, 1), "timing_cpu_s": round(c2 - c1, 1),
            "total_cpu_s": round(c2 - c0, 1), "total_wall_s": round(w2 - w0, 1),
            "generation_s": round(gen_s, 1), "onset_median_ms": round(float(np.median(e)), 1),
            "onset_p95_ms": round(float(np.percentile(e, 95)), 1),
            "decode_cpu_s_per_90min": dec}


def _decode_cost(work: pathlib.Path, P: Programme) -> float | None:
    from codec.media import run_ffmpeg
    from encoder import timing as etiming
    import soundfile as sf
    wav = work / "ten.wav"
    n = min(len(P.samples), 600 * P.sample_rate)
    sf.write(wav, P.samples[:n], P.sample_rate)
    aac = work / "ten.m4a"
    run_ffmpeg(["-i", str(wav), "-ac", "2", "-ar", "48000", "-c:a", "aac", "-b:a", "128k", str(aac)], "bench")
    import resource
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    c0 = time.process_time()
    x, _ = etiming.load_audio(str(aac))
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime) + (time.process_time() - c0)
    return round(cpu * (90 * 60) / (n / P.sample_rate), 1)


#: per voice source: (condition, bed, snr, vary, seed offset)
SOURCE_CONDITIONS = [("music 12 dB", "music", 12.0, False, 0), ("noise 10 dB", "noise", 10.0, False, 1),
                     ("room+music 10 dB", "music", 10.0, True, 2)]
#: a cue this far off (median onset error of its phonemes) must be flagged
CUE_OFF_MS = 250


def source_row(name: str, kind: str, held_out: bool, errs: list[np.ndarray], cues: list) -> dict:
    """One row of the per-source table: phoneme onsets pooled, cues counted."""
    e = np.concatenate(errs) if errs else np.zeros(0, np.int64)
    n = len(cues)
    off = [c for c in cues if c.median_ms is not None and c.median_ms > CUE_OFF_MS]
    multi = [c for c in cues if c.utterances > 1]
    e2 = np.concatenate([c.errors for c in multi]) if multi else np.zeros(0, np.int64)
    return {"source": name, "kind": kind, "held_out": held_out, "phonemes": int(len(e)),
            "median_ms": round(float(np.median(e)), 1) if len(e) else None,
            "p95_ms": round(float(np.percentile(e, 95)), 1) if len(e) else None,
            "within_30ms": round(float(np.mean(e <= 30)), 3) if len(e) else None,
            "within_80ms": round(float(np.mean(e <= 80)), 3) if len(e) else None,
            "cues": n, "aligned_on_audio": round(sum(c.aligned_on_audio for c in cues) / max(1, n), 3),
            "two_sentence_cues": len(multi), "two_speaker_cues": sum(c.speakers > 1 for c in cues),
            "two_sentence_median_ms": round(float(np.median(e2)), 1) if len(e2) else None,
            "cues_off_250ms": len(off), "off_unflagged": sum(c.aligned_on_audio for c in off)}


def by_source(work: pathlib.Path, names: list[str] | None = None, seconds: int = PROGRAMME_S,
              aligner: str | None = None) -> list[dict]:
    """The aligner on each voice source (``cuecast.material.voices``), under a bed, noise, a room."""
    from cuecast.material import human, voices
    srcs = dict(voices.sources())
    srcs.update(human.sources())
    rows = []
    for si, (name, src) in enumerate(srcs.items()):
        if names and name not in names:
            continue
        errs, cues, sub = [], [], []
        if name in human.DEBIAN_PACKAGES:
            human.ensure_installed(name)
        try:
            for cond, bed, snr, vary, k in SOURCE_CONDITIONS:
                P = make_programme(9000 + 10 * si + k, seconds, bed=bed, snr_db=snr, vary=vary, source=src)
                sa, _ = score_programme(P, work, f"src{si}{k}", aligner=aligner)
                ce = cue_errors(P, sa)
                e = [c.errors for c in ce]
                errs += e
                cues += ce
                sub.append(source_row(f"{name} / {cond}", src.kind, src.held_out, e, ce))
        except (voices.KokoroMissing, human.RecordingsMissing) as ex:
            print(f"  {name}: skipped ({ex})", flush=True)
            continue
        row = source_row(name, src.kind, src.held_out, errs, cues)
        rows.append(row)
        rows.extend(sub)
        print(f"  {name:<14} median {row['median_ms']} p95 {row['p95_ms']} ms, "
              f"{row['aligned_on_audio']:.0%} on audio, {row['off_unflagged']} cue(s) >250 ms unflagged", flush=True)
    return rows


def write_sources(results_dir: pathlib.Path, rows: list[dict], name: str = "timing_sources") -> None:
    write_csv(results_dir / f"{name}.csv", rows)
    (results_dir / f"{name}.json").write_text(json.dumps(rows, indent=1, ensure_ascii=False), encoding="utf-8")
    md = ["# Timing per voice source (`python -m bench timing`, bench/bench_timing.py)", "",
          "Each source: three 60 s programmes (music bed at 12 dB, pink noise at 10 dB, tempo warps + tilt "
          "+ a synthetic room + music at 10 dB), subtitles shifted by up to +-400 ms, 30 % of consecutive "
          "utterances merged into one cue (two sentences, often two speakers). A cue is off when the median "
          f"onset error of its phonemes exceeds {CUE_OFF_MS} ms; unflagged: off yet timed on the audio.", "",
          "Targets on every source but the aligner's own: median <= 30 ms, p95 <= 80 ms, >= 95 % of cues "
          "aligned on audio, no cue off unflagged.", "", md_table(rows), ""]
    (results_dir / f"{name}.md").write_text("\n".join(md), encoding="utf-8")


def main(results_dir: pathlib.Path) -> None:
    import tempfile
    results_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="bench-timing-") as tmp:
        work = pathlib.Path(tmp)
        print("accuracy (phoneme onsets against the test voice's espeak-ng events)", flush=True)
        rows, headline = accuracy(results_dir, work)
        print("voice sources", flush=True)
        srows = by_source(work)
        write_sources(results_dir, srows)
        print("voice activity detectors", flush=True)
        vrows = vad_compare(work)
        print("speed: a 90-minute programme", flush=True)
        sp = speed(work)
        print(f"  {sp}", flush=True)
    out = {"headline": headline, "conditions": rows, "sources": srows, "vad": vrows, "speed": sp}
    (results_dir / "timing.json").write_text(json.dumps(out, indent=1, ensure_ascii=False), encoding="utf-8")
    write_csv(results_dir / "timing.csv", rows)
    write_csv(results_dir / "vad.csv", vrows)
    a, d = headline["audio"], headline["duration"]
    md = ["# Timing: phoneme-onset error (`make bench`, bench/bench_timing.py)", "",
          f"Pooled: {headline['material']}.", "",
          "| method | phonemes | median (ms) | 95th pct (ms) | within 50 ms |", "|---|---|---|---|---|",
          f"| audio alignment | {a['n']} | {a['median_ms']:.0f} | {a['p95_ms']:.0f} | {a['within_50ms']:.1%} |",
          f"| duration model alone | {d['n']} | {d['median_ms']:.0f} | {d['p95_ms']:.0f} | {d['within_50ms']:.1%} |",
          "", "Targets: median <= 30 ms, 95th percentile <= 80 ms with audio alignment.", "",
          "## By condition", "", md_table(rows) + "\n",
          "## Speed", "",
          f"A {sp['programme_min']}-minute programme ({sp['cues']} cues, {sp['phonemes']} phonemes), "
          f"audio decoded at 16 kHz: front end {sp['frontend_cpu_s']} s + timing {sp['timing_cpu_s']} s "
          f"= **{sp['total_cpu_s']} s CPU** ({sp['total_wall_s']} s wall on a shared machine); "
          f"{sp['aligned_to_audio']} of {sp['cues']} cues aligned, onset median {sp['onset_median_ms']:.0f} ms, "
          f"p95 {sp['onset_p95_ms']:.0f} ms. Decoding the audio from 48 kHz stereo AAC with ffmpeg "
          f"(`cuecast score --media`) adds about {sp['decode_cpu_s_per_90min']} s CPU "
          f"(measured on 10 minutes).", "",
          "![errors](timing_errors.png)", ""]
    (results_dir / "timing.md").write_text("\n".join(md), encoding="utf-8")
    (results_dir / "vad.md").write_text("# Voice activity detectors (bench/bench_timing.py)\n\n"
                                        "Frame error against the phonemes' true extent (10 ms frames, after "
                                        "segmenting), and the alignment error with each detector.\n\n"
                                        + md_table(vrows) + "\n", encoding="utf-8")


if __name__ == "__main__":
    import argparse
    import tempfile
    ap = argparse.ArgumentParser(prog="python -m bench.bench_timing",
                                 description="the timing bench, or one part of it")
    ap.add_argument("part", choices=("all", "sources"), nargs="?", default="all")
    ap.add_argument("--source", action="append", help="only this voice source (repeatable)")
    ap.add_argument("--seconds", type=int, default=PROGRAMME_S, help="length of each programme")
    from encoder.align import METHODS
    ap.add_argument("--aligner", choices=METHODS, default=None, help="the aligner to measure (default: the default)")
    ap.add_argument("--out", default="timing_sources", help="name of the tables written under bench/results")
    a = ap.parse_args()
    out_dir = pathlib.Path(__file__).resolve().parent / "results"
    out_dir.mkdir(exist_ok=True)
    if a.part == "all":
        main(out_dir)
    else:
        with tempfile.TemporaryDirectory(prefix="bench-timing-") as tmp:
            write_sources(out_dir, by_source(pathlib.Path(tmp), a.source, a.seconds, a.aligner), a.out)
        print((out_dir / f"{a.out}.md").read_text(encoding="utf-8"))
