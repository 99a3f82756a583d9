"""Benchmark of the synthesizer (paper §V): recognition on held-out sentences, joins, Fig. 10, speed.

Writes under results_dir/synth/: synth.json, synth.md, per_sentence.csv,
confusion.md, fig10_bonjour.png (also copied to docs/), and table3.md (the
dictionary's dikey counts, the paper's Table III).

- Held-out sentences: `codec.stream.corpus.sentences(N, seed, "test")` (not
  in corpus 3, checked), TEXT -> score as `cuecast synth TEXT` does it
  (front end, duration model, Table II phasing), synthesized at 120 Hz; the
  recognizer of `codec.cuer.recognize`, trained on the labelled targets of
  corpus 3 recordings (it never sees a synthesis), reads the synthesized
  markers at every key's target. Smoothed and raw concatenation.
- Joins: the largest marker speed and acceleration of each synthesis
  against the 99.9th percentiles of corpus 3 as the models reproduce it
  (the same differences at the same rate).
- Speed: CPU time of one synthesis of about a minute of speech on one core,
  parameters only and parameters + markers, at 120 and 25 fps.
"""

from __future__ import annotations

import csv
import json
import pathlib
import shutil
import time

import numpy as np

DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs"
N_SENTENCES = 60
SEED = 11


def _collapse(seq):
    out = []
    for v in seq:
        if not out or out[-1] != v:
            out.append(int(v))
    return out


def fig10(results: pathlib.Path, models, dic, rec) -> dict:
    """'Bonjour !' with [00-24] taken out of the dictionary, as in the paper: raw vs smoothed."""
    from cuecast.commands.synth import plot_chronograph, score_for_text
    from codec.synth import Synthesizer
    score = score_for_text("Bonjour !")
    d = dic.without([((0, 0), (4, 2))])
    syn = Synthesizer(models, d)
    out = {}
    panels = []
    keys = None
    for smooth, color, lw in ((False, "0.65", 2.6), (True, "k", 1.3)):
        tr = syn.synthesize(score, 120, smooth=smooth)
        keys = tr.keys
        m = tr.markers(models)
        ps, pp = rec.probabilities(m, stride=1)[:2]
        # the interval of the dikey [00-24]: rest target to 24's target
        a = int(round(keys[0].placement_target_ms * 120 / 1000))
        b = int(round(keys[1].placement_target_ms * 120 / 1000))
        c = int(round(keys[-1].placement_target_ms * 120 / 1000))
        name = "smoothed" if smooth else "raw"
        out[name] = {"placements_00_24": _collapse(pp[a:b + 1].argmax(1)),
                     "placements_all": _collapse(pp[a:c + 1].argmax(1)),
                     "shapes_all": _collapse(ps[a:c + 1].argmax(1)),
                     "replacements": [list(r) for r in tr.replacements]}
        panels.append({"tracks": tr, "ps": ps, "pp": pp, "label": name, "color": color, "lw": lw})
    out["keys"] = [f"{k.placement}{k.shape}" for k in keys]
    path = results / "fig10_bonjour.png"
    plot_chronograph(path, panels, "Bonjour ! — [00-24] missing, replaced by "
                     + ", ".join(u for w, u in panels[1]["tracks"].replacements if w == "00-24")
                     + f"; placements over [00-24]: raw {out['raw']['placements_00_24']}, "
                       f"smoothed {out['smoothed']['placements_00_24']}")
    shutil.copy(path, DOCS / "fig10_bonjour.png")
    return out


def corpus_tempo(dic, texts) -> int:
    """Tempo (percent of the duration model) that gives the corpus cuer's syllable rate."""
    from cuecast.commands.synth import score_for_text
    from codec import chart
    n = ms = 0
    for t in texts:
        s = score_for_text(t)
        n += sum(chart.is_vowel(p.symbol) for p in s.phonemes)
        ms += sum(p.end_ms - p.start_ms for p in s.phonemes)
    return int(round(100 * (1000.0 * n / ms) / dic.syllable_rate()))


def held_out(models, dic, rec, texts, tempo: int = 100):
    from cuecast.commands.synth import score_for_text
    from codec.synth import Synthesizer, evaluate
    syn = Synthesizer(models, dic)
    from codec.synth.kinematics import marker_kinematics
    rows = []
    conf = {m: {"shape": np.zeros((9, 9), int), "placement": np.zeros((6, 6), int)} for m in ("smoothed", "raw")}
    rest = {m: [0, 0] for m in conf}
    frames = {m: [0, 0, 0] for m in conf}          # frames, above p99.9 speed, above p99.9 acceleration
    p_s, p_a = dic.meta["corpus_speed_p999_mm_s"], dic.meta["corpus_accel_p999_mm_s2"]
    for i, text in enumerate(texts):
        score = score_for_text(text, tempo=tempo)
        for mode in ("smoothed", "raw"):
            tr = syn.synthesize(score, 120, smooth=mode == "smoothed")
            mk = tr.markers(models)
            intended, found, _, _ = evaluate.recognize_keys(tr, mk, rec)
            sp, ac = marker_kinematics(mk, 120)
            frames[mode][0] += len(sp)
            frames[mode][1] += int((sp > p_s).sum())
            frames[mode][2] += int((ac > p_a).sum())
            for (s_, p_), (rs, rp) in zip(intended, found):
                conf[mode]["shape"][rs, s_] += 1
                conf[mode]["placement"][rp, p_] += 1
            # rest between breath groups: the rest keys that are neither the first nor the last
            for j, (k, got) in enumerate(zip(tr.keys, found)):
                if k.kind == "rest" and 0 < j < len(tr.keys) - 1:
                    rest[mode][0] += 1
                    rest[mode][1] += int(got[1] == 0)
            n = max(1, len(intended))
            rows.append({"sentence": i, "text": text, "mode": mode, "keys": len(intended),
                         "shape_accuracy": sum(a[0] == b[0] for a, b in zip(intended, found)) / n,
                         "placement_accuracy": sum(a[1] == b[1] for a, b in zip(intended, found)) / n,
                         "max_speed_mm_s": float(sp.max()), "max_accel_mm_s2": float(ac.max()),
                         "replaced": len(tr.replacements), "dikeys": len(tr.dikeys),
                         "duration_s": tr.n_frames / 120})
    for mode in frames:
        f = frames[mode]
        rest[mode].append({"frames": f[0], "share_above_speed_p999": f[1] / f[0], "share_above_accel_p999": f[2] / f[0]})
    return rows, conf, rest


def corpus_sentence_maxima(models, dic, n: int = 60) -> dict:
    """Per-sentence largest marker speed and acceleration of corpus 3 as the models reproduce it."""
    from codec.synth.dictionary import STEP_MS
    from codec.synth.kinematics import marker_kinematics
    from codec.synth.warp import resample_grid
    sp, ac = [], []
    for tk in [t for t in dic.takes if t.has_hand][:n]:
        p = resample_grid(tk.params, np.arange(0, (len(tk.params) - 1) * STEP_MS + 1, 1000 / 120))
        s, a = marker_kinematics(models.generate(p), 120)
        sp.append(float(s.max())), ac.append(float(a.max()))
    return {"sentences": len(sp), "speed_mm_s_p10_p50_p90": np.percentile(sp, [10, 50, 90]).tolist(),
            "accel_mm_s2_p10_p50_p90": np.percentile(ac, [10, 50, 90]).tolist()}


def speed(models, dic, seconds: float = 60.0) -> dict:
    from codec.cuer.fitting import single_thread
    from codec.stream import corpus as scorpus
    from codec.synth import Synthesizer
    score = scorpus.french_score(seconds, seed=3)
    syn = Synthesizer(models, dic)
    syn.synthesize(score, 120)                       # warm the selection caches once, as a decoder would
    out = {}
    with single_thread():
        for fps in (120, 25):
            t0 = time.process_time()
            tr = syn.synthesize(score, fps)
            t1 = time.process_time()
            tr.markers(models)
            t2 = time.process_time()
            dur = tr.n_frames / fps
            out[f"{fps}fps"] = {"speech_s": dur, "params_cpu_s": t1 - t0, "params_x_realtime": dur / (t1 - t0),
                                "with_markers_cpu_s": t2 - t0, "with_markers_x_realtime": dur / (t2 - t0)}
    return out


def main(results_dir: pathlib.Path) -> None:
    from codec.cuer import models as cmodels
    from codec.synth import dictionary as D, evaluate
    out = results_dir / "synth"
    out.mkdir(parents=True, exist_ok=True)
    models = cmodels.load()
    dic = D.load()
    t0 = time.monotonic()
    rec = evaluate.recognizer()
    print(f"recognizer trained on corpus 3 sentences {evaluate.RECOGNIZER_SENTENCES[0]}-"
          f"{evaluate.RECOGNIZER_SENTENCES[-1]} ({time.monotonic() - t0:.0f} s)", flush=True)
    f10 = fig10(out, models, dic, rec)
    print("fig10", json.dumps(f10), flush=True)
    from codec.cuer import corpus
    from codec.stream import corpus as scorpus
    c3 = {x.text.strip().lower() for x in corpus.sentences()}
    one = [x for x in scorpus.sentences(N_SENTENCES, SEED, "test") if x.strip().lower() not in c3]
    # two sentences per text: the sentence pause lets the hand go back to rest between them
    texts = [f"{a} {b}" for a, b in zip(one[0::2], one[1::2])]
    tempo = corpus_tempo(dic, texts)
    sp = speed(models, dic)
    res = {"dictionary": {"sentences": len(dic.meta.get("sentences", [])), "dikeys": len(dic.dikeys),
                          "key_pairs": len(dic.by_keys), "diphones": len(dic.diphones),
                          "phoneme_pairs": len(dic.by_phones), "syllables_per_s": dic.syllable_rate()},
           "corpus_speed_p999_mm_s": dic.meta.get("corpus_speed_p999_mm_s"),
           "corpus_accel_p999_mm_s2": dic.meta.get("corpus_accel_p999_mm_s2"),
           "held_out_sentences": len(texts), "fig10": f10, "speed": sp, "tempi": {"corpus": tempo, "tv": 100}}
    res["corpus_sentence_max"] = corpus_sentence_maxima(models, dic)
    all_rows = []
    for tname, tp in (("corpus", tempo), ("tv", 100)):
        rows, conf, rest = held_out(models, dic, rec, texts, tp)
        for r_ in rows:
            r_["tempo"] = tname
        all_rows += rows
        for mode in ("smoothed", "raw"):
            rr = [r for r in rows if r["mode"] == mode]
            cs, cp = conf[mode]["shape"], conf[mode]["placement"]
            spd = np.array([r["max_speed_mm_s"] for r in rr])
            acc = np.array([r["max_accel_mm_s2"] for r in rr])
            res[f"{tname}_{mode}"] = {
                "tempo_percent": tp, "targets": int(cs.sum()),
                "shape_accuracy": float(np.trace(cs) / cs.sum()), "placement_accuracy": float(np.trace(cp) / cp.sum()),
                "rest_between_groups": rest[mode][1] / rest[mode][0] if rest[mode][0] else None,
                "rest_keys_between_groups": rest[mode][0],
                "max_speed_mm_s": float(spd.max()), "max_accel_mm_s2": float(acc.max()),
                "sentences_speed_within_p999": float(np.mean(spd <= res["corpus_speed_p999_mm_s"])),
                "sentences_accel_within_p999": float(np.mean(acc <= res["corpus_accel_p999_mm_s2"])),
                "median_max_speed_mm_s": float(np.median(spd)), "median_max_accel_mm_s2": float(np.median(acc)),
                **rest[mode][2],
                "shape_confusion": cs.tolist(), "placement_confusion": cp.tolist(),
            }
        print(tname, json.dumps({k: v for k, v in res[f"{tname}_smoothed"].items() if "confusion" not in k}), flush=True)
    (out / "synth.json").write_text(json.dumps(res, indent=1, ensure_ascii=False))
    with open(out / "per_sentence.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(all_rows[0]))
        w.writeheader()
        w.writerows(all_rows)
    pct = lambda v: "—" if v is None else f"{v:.1%}"
    lines = ["# Synthesizer (paper §V)", "",
             f"Held-out texts: {len(texts)}, each two sentences of `codec.stream.corpus.sentences({N_SENTENCES}, {SEED}, 'test')` "
             f"(none in corpus 3), TEXT -> score as `cuecast synth TEXT --tempo T` (duration model, Table II); "
             f"dictionary from {res['dictionary']['sentences']} sentences of corpus 3 "
             f"({res['dictionary']['dikeys']} dikeys, {res['dictionary']['key_pairs']} key pairs, "
             f"{res['dictionary']['diphones']} diphones); corpus cuer {res['dictionary']['syllables_per_s']:.2f} syllables/s. "
             f"Tempo 'corpus' = {tempo} % of the duration model (the corpus cuer's syllable rate), 'tv' = 100 %.", "",
             "| | corpus tempo, smoothed | corpus tempo, raw | TV tempo, smoothed | TV tempo, raw | target |",
             "|---|---|---|---|---|---|"]
    rows_md = (("shape recognized at targets", "shape_accuracy", pct, "≥ 98 %"),
               ("placement recognized at targets", "placement_accuracy", pct, "≥ 96 %"),
               ("rest recognized between breath groups", "rest_between_groups", pct, ""),
               ("largest marker speed (mm/s)", "max_speed_mm_s", lambda v: f"{v:.0f}",
                f"corpus p99.9 {res['corpus_speed_p999_mm_s']:.0f}"),
               ("largest marker acceleration (mm/s²)", "max_accel_mm_s2", lambda v: f"{v:.0f}",
                f"corpus p99.9 {res['corpus_accel_p999_mm_s2']:.0f}"),
               ("frames above the corpus p99.9 speed", "share_above_speed_p999", lambda v: f"{v:.2%}", "corpus: 0.10 %"),
               ("frames above the corpus p99.9 acceleration", "share_above_accel_p999", lambda v: f"{v:.2%}", "corpus: 0.10 %"),
               ("sentences within p99.9 speed", "sentences_speed_within_p999", lambda v: f"{v:.0%}", ""),
               ("sentences within p99.9 acceleration", "sentences_accel_within_p999", lambda v: f"{v:.0%}", ""))
    for label, key, fmt, target in rows_md:
        vals = [fmt(res[f"{t}_{m}"][key]) for t in ("corpus", "tv") for m in ("smoothed", "raw")]
        lines.append(f"| {label} | " + " | ".join(vals) + f" | {target} |")
    cm = res["corpus_sentence_max"]
    lines += ["", f"Corpus 3 sentences ({cm['sentences']}), largest per sentence (10th/50th/90th percentile): speed "
              + " / ".join(f"{v:.0f}" for v in cm["speed_mm_s_p10_p50_p90"]) + " mm/s, acceleration "
              + " / ".join(f"{v:.0f}" for v in cm["accel_mm_s2_p10_p50_p90"]) + " mm/s²; synthesized (median): "
              f"{res['corpus_smoothed']['median_max_speed_mm_s']:.0f} mm/s and {res['corpus_smoothed']['median_max_accel_mm_s2']:.0f} mm/s² at the corpus tempo."]
    lines += ["", f"Targets: {res['corpus_smoothed']['targets']} per condition; rest keys between breath groups: "
              f"{res['corpus_smoothed']['rest_keys_between_groups']} (corpus tempo), {res['tv_smoothed']['rest_keys_between_groups']} (TV tempo).",
              "", "Speed (one core, CPU time, about a minute of speech):", "",
              "| fps | parameters ×RT | parameters + markers ×RT |", "|---|---|---|"]
    for k, v in sp.items():
        lines.append(f"| {k} | {v['params_x_realtime']:.0f} | {v['with_markers_x_realtime']:.0f} |")
    lines += ["", "Fig. 10 ('Bonjour !', [00-24] removed from the dictionary): placements recognized over the "
              f"[00-24] interval: raw {f10['raw']['placements_00_24']}, smoothed {f10['smoothed']['placements_00_24']}; "
              f"over the word: raw {f10['raw']['placements_all']}, smoothed {f10['smoothed']['placements_all']}.", ""]
    (out / "synth.md").write_text("\n".join(lines), encoding="utf-8")
    cnt = dic.dikey_counts()
    t3 = ["# Dikeys in the dictionary (the paper's Table III)", "", "Shapes (row: previous, column: next)", "",
          "| | " + " | ".join(map(str, range(9))) + " |", "|" + "---|" * 10]
    t3 += [f"| {i} | " + " | ".join(map(str, row)) + " |" for i, row in enumerate(cnt["shape"].tolist())]
    t3 += ["", "Placements", "", "| | " + " | ".join(map(str, range(6))) + " |", "|" + "---|" * 7]
    t3 += [f"| {i} | " + " | ".join(map(str, row)) + " |" for i, row in enumerate(cnt["placement"].tolist())]
    (out / "table3.md").write_text("\n".join(t3) + "\n", encoding="utf-8")
    print("\n".join(lines))
