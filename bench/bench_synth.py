"""Benchmark of the synthesizer (paper §V): recognition on held-out sentences, joins, Fig. 10, speed.

Writes under results_dir/synth/: synth.json, synth.md, per_sentence.csv,
fig10_bonjour.png (also copied to docs/), and table3.md (the
dictionary's dikey counts, the paper's Table III).

- Held-out sentences: `lab.stream.corpus.sentences(N, seed, "test")` (not
  in corpus 3, checked), TEXT -> score as `cuecast synth TEXT` does it
  (front end, duration model, Table II phasing), synthesized at 120 Hz; the
  recognizer of `codec.cuer.recognize`, trained on the labelled targets of
  corpus 3 recordings (it never sees a synthesis), reads the synthesized
  markers at every key's target. The synthesizer as shipped (smoothed,
  kinematic limit), without the limit, without the limit and the spread
  warp, and the raw concatenation.
- Joins: the largest marker speed and acceleration of each synthesis
  against the 99.9th percentiles of corpus 3 as recorded (pooled over all
  the frames of its 238 sentences, stored in the dictionary's meta: the same
  central differences at 120 Hz), and against the stricter percentiles of
  the dictionary's own motion; where the frames above them fall (near a
  join, in a compressed dikey, inside a unit).
- Speed: CPU time of one synthesis of about 100 s of speech on one core,
  parameters only and parameters + markers, at 120 and 25 fps.
"""

from __future__ import annotations

import json
import pathlib
import shutil
import time

import numpy as np

from bench.tables import write_csv

DOCS = pathlib.Path(__file__).resolve().parent.parent / "docs"
N_SENTENCES = 60
SEED = 11


def _collapse(seq):
    out = []
    for v in seq:
        if not out or out[-1] != v:
            out.append(int(v))
    return out


def real_transits(rec, sentences=range(24, 96)) -> tuple[dict, list]:
    """What the real cuer is read passing between two successive placements: corpus 3 recordings
    (not the recognizer's training sentences), read as gestures between the labelled targets."""
    from lab.cuer import corpus
    from lab.synth import evaluate
    readings, examples = [], []
    for i, r in zip(sentences, corpus.corpus3(sentences)):
        pp = rec.probabilities(r.markers, stride=1)[1].argmax(1)
        for a, b in zip(r.keys, r.keys[1:]):
            fa, fb = int(round(a.placement_target_ms * 120 / 1000)), int(round(b.placement_target_ms * 120 / 1000))
            rd = evaluate.reading(pp[fa:fb + 1], 120)
            readings.append((a.placement, b.placement, rd))
            if a.placement == 0 and b.placement == 2:
                examples.append({"sentence": i, "reading": rd})
    return evaluate.transits(readings), examples


def fig10(results: pathlib.Path, models, dic, rec) -> dict:
    """'Bonjour !' with [00-24] taken out of the dictionary, as in the paper: raw vs smoothed.

    Read as the paper reads its Fig. 10: the placements (and shapes) the recognizer finds frame
    by frame, and the sequence of gestures that makes (evaluate.reading: a class found for less
    than MIN_GESTURE_MS is a transit), over the whole word, against the intended keys."""
    from cuecast.commands.synth import plot_chronograph, score_for_text
    from codec.synth import Synthesizer
    from lab.synth import evaluate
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
        a = int(round(keys[0].placement_target_ms * 120 / 1000))
        b = int(round(keys[1].placement_target_ms * 120 / 1000))
        c = int(round(keys[-1].placement_target_ms * 120 / 1000))
        name = "smoothed" if smooth else "raw"
        out[name] = {"placements_00_24_framewise": _collapse(pp[a:b + 1].argmax(1)),
                     "placements_framewise": _collapse(pp[a:c + 1].argmax(1)),
                     "placements_read": evaluate.reading(pp[a:c + 1].argmax(1), 120),
                     "shapes_read": evaluate.reading(ps[a:c + 1].argmax(1), 120),
                     "replacements": [list(r) for r in tr.replacements]}
        panels.append({"tracks": tr, "ps": ps, "pp": pp, "label": f"{name}: reads {out[name]['placements_read']}",
                       "color": color, "lw": lw})
    out["keys"] = [f"{k.placement}{k.shape}" for k in keys]
    out["placements_intended"] = _collapse([k.placement for k in keys])
    out["shapes_intended"] = _collapse([k.shape for k in keys])
    out["min_gesture_ms"] = evaluate.MIN_GESTURE_MS
    allowed, examples = real_transits(rec)
    out["real_cuer_transits"] = {f"{a}-{b}": sorted(v) for (a, b), v in sorted(allowed.items())
                                 if (a, b) in zip(out["placements_intended"], out["placements_intended"][1:])}
    out["real_cuer_00_to_2"] = examples
    for name in ("raw", "smoothed"):
        out[name]["placements_right"] = evaluate.reads_as(out[name]["placements_read"], out["placements_intended"],
                                                          allowed)
        out[name]["placements_exact"] = out[name]["placements_read"] == out["placements_intended"]
    path = results / "fig10_bonjour.png"
    plot_chronograph(path, panels, "Bonjour ! — [00-24] missing, replaced by "
                     + ", ".join(u for w, u in panels[1]["tracks"].replacements if w == "00-24")
                     + f"; intended placements {out['placements_intended']}",
                     span_ms=(keys[0].placement_target_ms, keys[1].placement_target_ms))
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


#: (name, synthesize(smooth=...), Synthesizer options)
MODES = (("smoothed", True, {}),
         ("smoothed, no hold", True, {"hold": False}),
         ("smoothed, no limit", True, {"limit": False}),
         ("smoothed, no limit, no spread", True, {"limit": False, "spread": False}),
         ("raw", False, {}))
#: a dikey the score gives less than this between its two targets is short (shorter than any
#: recorded dikey but a handful: the score is faster than the corpus cuer ever moved)
SHORT_MS = 100
#: a frame this close to a dikey's target (a join) counts as a join's
JOIN_MS = 25
#: a dikey squeezed at least this much (unit duration / score span) is compressed
COMPRESSED = 1.25
WHERE = ("short span", "join", "compressed", "unit")


def _where(tracks, frames) -> dict:
    """Where frames fall: in a dikey the score gives less than SHORT_MS, else near a join, else
    inside a compressed dikey, else elsewhere inside a unit."""
    out = {k: 0 for k in WHERE}
    spans = tracks.dikey_spans
    if not spans:
        return out
    tg = np.array([spans[0][0]] + [b for _, b, _ in spans], float)
    for f in np.asarray(frames).tolist():
        t = f * 1000.0 / tracks.fps
        j = int(np.clip(np.searchsorted(tg, t) - 1, 0, len(spans) - 1))
        a, b, u = spans[j]
        if b - a < SHORT_MS:
            out["short span"] += 1
        elif np.min(np.abs(tg - t)) <= JOIN_MS:
            out["join"] += 1
        else:
            out["compressed" if u / max(b - a, 1) >= COMPRESSED else "unit"] += 1
    return out


def held_out(models, dic, rec, texts, tempo: int = 100):
    from cuecast.commands.synth import score_for_text
    from codec.synth import Synthesizer
    from lab.synth import evaluate
    from codec.synth.kinematics import marker_kinematics
    from codec.synth.synthesizer import TRAVEL_MARKERS
    from decoder.render.seen import seen_shape_markers
    syns = {name: Synthesizer(models, dic, **opts) for name, _, opts in MODES}
    p_s, p_a = dic.meta["corpus_speed_p999_mm_s"], dic.meta["corpus_accel_p999_mm_s2"]
    rows = []
    agg = {name: {"shape": np.zeros((9, 9), int), "placement": np.zeros((6, 6), int), "rest": [0, 0],
                  "frames": 0, "above_speed": 0, "above_accel": 0,
                  "where_speed": {k: 0 for k in WHERE}, "where_accel": {k: 0 for k in WHERE},
                  "limited_frames": 0, "cpu_s": 0.0, "speech_s": 0.0, "seen": [0, 0]} for name, _, _ in MODES}
    for i, text in enumerate(texts):
        score = score_for_text(text, tempo=tempo)
        for name, smooth, _ in MODES:
            syn = syns[name]
            t0 = time.process_time()
            tr = syn.synthesize(score, 120, smooth=smooth)
            agg[name]["cpu_s"] += time.process_time() - t0
            agg[name]["speech_s"] += tr.n_frames / 120
            mk = tr.markers(models)
            intended, found, _, _ = evaluate.recognize_keys(tr, mk, rec)
            sp, ac = marker_kinematics(mk, 120)
            tsp, tac = marker_kinematics(mk[:, TRAVEL_MARKERS], 120)
            g = agg[name]
            # what the picture shows at each speech key's shape target (decoder.render.seen)
            for k in tr.keys:
                if k.kind != "rest":
                    j = min(tr.n_frames - 1, int(round(k.shape_target_ms * 120 / 1000)))
                    g["seen"][0] += 1
                    g["seen"][1] += int(seen_shape_markers(mk[j]).shape == k.shape)
            g["frames"] += len(sp)
            g["above_speed"] += int((sp > p_s).sum())
            g["above_accel"] += int((ac > p_a).sum())
            for k, v in _where(tr, np.nonzero(sp > p_s)[0]).items():
                g["where_speed"][k] += v
            for k, v in _where(tr, np.nonzero(ac > p_a)[0]).items():
                g["where_accel"][k] += v
            if name == "smoothed" and syn.last_limit is not None:
                g["limited_frames"] += syn.last_limit.frames_smoothed
            for (s_, p_), (rs, rp) in zip(intended, found):
                g["shape"][rs, s_] += 1
                g["placement"][rp, p_] += 1
            # rest between breath groups: the rest keys that are neither the first nor the last
            for j, (k, got) in enumerate(zip(tr.keys, found)):
                if k.kind == "rest" and 0 < j < len(tr.keys) - 1:
                    g["rest"][0] += 1
                    g["rest"][1] += int(got[1] == 0)
            n = max(1, len(intended))
            rows.append({"sentence": i, "text": text, "mode": name, "keys": len(intended),
                         "shape_accuracy": sum(a[0] == b[0] for a, b in zip(intended, found)) / n,
                         "placement_accuracy": sum(a[1] == b[1] for a, b in zip(intended, found)) / n,
                         "max_speed_mm_s": float(sp.max()), "max_accel_mm_s2": float(ac.max()),
                         "max_travel_speed_mm_s": float(tsp.max()), "max_travel_accel_mm_s2": float(tac.max()),
                         "replaced": len(tr.replacements), "dikeys": len(tr.dikeys),
                         "duration_s": tr.n_frames / 120})
    return rows, agg


def corpus_sentence_maxima(models, dic, n: int = 60) -> dict:
    """Per-sentence largest marker speed and acceleration of corpus 3: as recorded (the yardstick's
    own sentences), and as the models reproduce the dictionary's fitted tracks (the units)."""
    from lab.cuer import corpus
    from codec.synth.dictionary import STEP_MS
    from codec.synth.kinematics import marker_kinematics
    from codec.synth.warp import resample_grid
    out = {}
    rs, ra, us, ua = [], [], [], []
    for i, rec in enumerate(corpus.corpus3(range(n))):
        s, a = marker_kinematics(rec.markers, 120)
        rs.append(float(np.max(s[np.isfinite(s)]))), ra.append(float(np.max(a[np.isfinite(a)])))
        tk = dic.takes[i]
        p = resample_grid(tk.params, np.arange(0, (len(tk.params) - 1) * STEP_MS + 1, 1000 / 120))
        s, a = marker_kinematics(models.generate(p), 120)
        us.append(float(s.max())), ua.append(float(a.max()))
    for name, s, a, ps, pa in (("recorded", rs, ra, "corpus_speed_p999_mm_s", "corpus_accel_p999_mm_s2"),
                               ("units", us, ua, "units_speed_p999_mm_s", "units_accel_p999_mm_s2")):
        out[name] = {"sentences": len(s), "speed_mm_s_p10_p50_p90": np.percentile(s, [10, 50, 90]).tolist(),
                     "accel_mm_s2_p10_p50_p90": np.percentile(a, [10, 50, 90]).tolist(),
                     "sentences_speed_within_p999": float(np.mean(np.array(s) <= dic.meta[ps])),
                     "sentences_accel_within_p999": float(np.mean(np.array(a) <= dic.meta[pa]))}
    return out


SPEED_S = 100


def speed(models, dic, seconds: float = SPEED_S) -> dict:
    from codec.cuer.fitting import single_thread
    from lab.stream import corpus as scorpus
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
    from codec.synth import dictionary as D
    from lab.synth import evaluate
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
    from lab.cuer import corpus
    from lab.stream import corpus as scorpus
    c3 = {x.text.strip().lower() for x in corpus.sentences()}
    one = [x for x in scorpus.sentences(N_SENTENCES, SEED, "test") if x.strip().lower() not in c3]
    # two sentences per text: the sentence pause lets the hand go back to rest between them
    texts = [f"{a} {b}" for a, b in zip(one[0::2], one[1::2])]
    tempo = corpus_tempo(dic, texts)
    sp = speed(models, dic)
    meta = dic.meta
    res = {"dictionary": {"sentences": len(meta.get("sentences", [])), "dikeys": len(dic.dikeys),
                          "key_pairs": len(dic.by_keys), "diphones": len(dic.diphones),
                          "phoneme_pairs": len(dic.by_phones), "syllables_per_s": dic.syllable_rate()},
           "yardstick": {k: meta.get(k) for k in ("corpus_speed_p999_mm_s", "corpus_accel_p999_mm_s2",
                                                   "corpus_speed_max_mm_s", "corpus_accel_max_mm_s2",
                                                   "corpus_frames", "corpus_sentences", "corpus_kinematics",
                                                   "units_speed_p999_mm_s", "units_accel_p999_mm_s2")},
           "held_out_sentences": len(texts), "fig10": f10, "speed": sp, "tempi": {"corpus": tempo, "tv": 100}}
    res["corpus_sentence_max"] = corpus_sentence_maxima(models, dic)
    p_s, p_a = meta["corpus_speed_p999_mm_s"], meta["corpus_accel_p999_mm_s2"]
    u_s, u_a = meta["units_speed_p999_mm_s"], meta["units_accel_p999_mm_s2"]
    all_rows = []
    for tname, tp in (("corpus", tempo), ("tv", 100)):
        rows, agg = held_out(models, dic, rec, texts, tp)
        for r_ in rows:
            r_["tempo"] = tname
        all_rows += rows
        for name, _, _ in MODES:
            rr = [r for r in rows if r["mode"] == name]
            g = agg[name]
            cs, cp = g["shape"], g["placement"]
            spd = np.array([r["max_speed_mm_s"] for r in rr])
            acc = np.array([r["max_accel_mm_s2"] for r in rr])
            tspd = np.array([r["max_travel_speed_mm_s"] for r in rr])
            tacc = np.array([r["max_travel_accel_mm_s2"] for r in rr])
            res[f"{tname}_{name}"] = {
                "shape_seen_accuracy": g["seen"][1] / g["seen"][0] if g["seen"][0] else None,
                "sentences_travel_within_p999": float(np.mean((tspd <= p_s) & (tacc <= p_a))),
                "tempo_percent": tp, "targets": int(cs.sum()),
                "shape_accuracy": float(np.trace(cs) / cs.sum()), "placement_accuracy": float(np.trace(cp) / cp.sum()),
                "rest_between_groups": g["rest"][1] / g["rest"][0] if g["rest"][0] else None,
                "rest_keys_between_groups": g["rest"][0],
                "max_speed_mm_s": float(spd.max()), "max_accel_mm_s2": float(acc.max()),
                "sentences_speed_within_p999": float(np.mean(spd <= p_s)),
                "sentences_accel_within_p999": float(np.mean(acc <= p_a)),
                "sentences_speed_within_units_p999": float(np.mean(spd <= u_s)),
                "sentences_accel_within_units_p999": float(np.mean(acc <= u_a)),
                "median_max_speed_mm_s": float(np.median(spd)), "median_max_accel_mm_s2": float(np.median(acc)),
                "frames": g["frames"], "share_above_speed_p999": g["above_speed"] / g["frames"],
                "share_above_accel_p999": g["above_accel"] / g["frames"],
                "frames_above_speed_where": g["where_speed"], "frames_above_accel_where": g["where_accel"],
                "share_frames_limited": g["limited_frames"] / g["frames"],
                "params_x_realtime": g["speech_s"] / max(g["cpu_s"], 1e-9),
                "shape_confusion": cs.tolist(), "placement_confusion": cp.tolist(),
            }
            print(tname, name, json.dumps({k: v for k, v in res[f"{tname}_{name}"].items() if "confusion" not in k}),
                  flush=True)
    (out / "synth.json").write_text(json.dumps(res, indent=1, ensure_ascii=False))
    write_csv(out / "per_sentence.csv", all_rows)
    (out / "synth.md").write_text(markdown(res, texts, tempo), encoding="utf-8")
    cnt = dic.dikey_counts()
    t3 = ["# Dikeys in the dictionary (the paper's Table III)", "", "Shapes (row: previous, column: next)", "",
          "| | " + " | ".join(map(str, range(9))) + " |", "|" + "---|" * 10]
    t3 += [f"| {i} | " + " | ".join(map(str, row)) + " |" for i, row in enumerate(cnt["shape"].tolist())]
    t3 += ["", "Placements", "", "| | " + " | ".join(map(str, range(6))) + " |", "|" + "---|" * 7]
    t3 += [f"| {i} | " + " | ".join(map(str, row)) + " |" for i, row in enumerate(cnt["placement"].tolist())]
    (out / "table3.md").write_text("\n".join(t3) + "\n", encoding="utf-8")
    print((out / "synth.md").read_text(encoding="utf-8"))


def markdown(res: dict, texts, tempo: int) -> str:
    pct = lambda v: "—" if v is None else f"{v:.1%}"
    y = res["yardstick"]
    lines = ["# Synthesizer (paper §V)", "",
             f"Held-out texts: {len(texts)}, each two sentences of `lab.stream.corpus.sentences({N_SENTENCES}, {SEED}, 'test')` "
             f"(none in corpus 3), TEXT -> score as `cuecast synth TEXT --tempo T` (duration model, Table II); "
             f"dictionary from {res['dictionary']['sentences']} sentences of corpus 3 "
             f"({res['dictionary']['dikeys']} dikeys, {res['dictionary']['key_pairs']} key pairs, "
             f"{res['dictionary']['diphones']} diphones); corpus cuer {res['dictionary']['syllables_per_s']:.2f} syllables/s. "
             f"Tempo 'corpus' = {tempo} % of the duration model (the corpus cuer's syllable rate), 'TV' = 100 %.", "",
             f"Yardstick (\"no join is visible\"): the 99.9th percentile of the per-frame largest marker speed and "
             f"acceleration of corpus 3 **as recorded** (noise, gaps, mislabelled frames), pooled over the "
             f"{y['corpus_frames']} frames of all {y['corpus_sentences']} sentences, central differences at 120 Hz, "
             f"the largest over the visible markers: **{y['corpus_speed_p999_mm_s']:.0f} mm/s, "
             f"{y['corpus_accel_p999_mm_s2']:.0f} mm/s²** (the synthesis: the same differences of its 113 markers at "
             f"120 Hz). Stricter, the dictionary's own motion (the fitted, cleaned tracks through the models): "
             f"{y['units_speed_p999_mm_s']:.0f} mm/s, {y['units_accel_p999_mm_s2']:.0f} mm/s².", "",
             "| tempo | synthesis | shape at targets | shape seen (decoder.render.seen) | placement at targets "
             "| rest between groups | largest speed (mm/s) "
             "| largest acceleration (mm/s²) | sentences within p99.9 speed | within p99.9 acceleration "
             "| hand's travel and head within p99.9 (speed and acc.) "
             "| frames above p99.9 speed / acc. | within the units' p99.9 (speed / acc.) | ×RT (parameters) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for t in ("corpus", "tv"):
        for name, _, _ in MODES:
            r = res[f"{t}_{name}"]
            lines.append(f"| {'corpus' if t == 'corpus' else 'TV'} | {name} | {pct(r['shape_accuracy'])} | "
                         f"{pct(r['shape_seen_accuracy'])} | "
                         f"{pct(r['placement_accuracy'])} | {pct(r['rest_between_groups'])} | {r['max_speed_mm_s']:.0f} | "
                         f"{r['max_accel_mm_s2']:.0f} | {r['sentences_speed_within_p999']:.0%} | "
                         f"{r['sentences_accel_within_p999']:.0%} | {r['sentences_travel_within_p999']:.0%} | "
                         f"{r['share_above_speed_p999']:.2%} / "
                         f"{r['share_above_accel_p999']:.2%} | {r['sentences_speed_within_units_p999']:.0%} / "
                         f"{r['sentences_accel_within_units_p999']:.0%} | {r['params_x_realtime']:.0f} |")
    lines += ["", "Targets: ≥ 98 % shapes, ≥ 96 % placements, every sentence within the p99.9 speed and acceleration.", "",
              "Where the frames above the yardstick fall (speed / acceleration; short span: in a dikey the score "
              f"gives less than {SHORT_MS} ms between its targets; join: within {JOIN_MS} ms of a dikey's target; "
              f"compressed: inside a dikey squeezed ≥ {COMPRESSED}× by the score):", "",
              "| tempo | synthesis | short span | join | compressed dikey | inside a unit |", "|---|---|---|---|---|---|"]
    for t in ("corpus", "tv"):
        for name, _, _ in MODES:
            r = res[f"{t}_{name}"]
            ws, wa = r["frames_above_speed_where"], r["frames_above_accel_where"]
            lines.append(f"| {'corpus' if t == 'corpus' else 'TV'} | {name} | " + " | ".join(
                f"{ws[k]} / {wa[k]}" for k in WHERE) + " |")
    lim = {t: res[f"{t}_smoothed"]["share_frames_limited"] for t in ("corpus", "tv")}
    lines += ["", f"Frames the kinematic limit smoothed (undershoot): {lim['corpus']:.1%} at the corpus tempo, "
              f"{lim['tv']:.1%} at the TV tempo."]
    cm = res["corpus_sentence_max"]
    for name, label in (("recorded", "as recorded"), ("units", "the units (fitted tracks through the models)")):
        c = cm[name]
        lines += ["", f"Corpus 3 sentences 0-{c['sentences'] - 1}, {label}: largest per sentence (10th/50th/90th "
                  "percentile) speed " + " / ".join(f"{v:.0f}" for v in c["speed_mm_s_p10_p50_p90"])
                  + " mm/s, acceleration " + " / ".join(f"{v:.0f}" for v in c["accel_mm_s2_p10_p50_p90"])
                  + f" mm/s²; sentences within their own pooled p99.9: {c['sentences_speed_within_p999']:.0%} "
                    f"(speed), {c['sentences_accel_within_p999']:.0%} (acceleration)."]
    sp = res["speed"]
    lines += ["", f"Speed (one core, CPU time, `lab.stream.corpus.french_score({SPEED_S}, seed=3)`, "
              f"{sp['120fps']['speech_s']:.0f} s of speech, the selection's caches warmed by one synthesis):", "",
              "| fps | parameters ×RT | parameters + markers ×RT |", "|---|---|---|"]
    for k, v in sp.items():
        lines.append(f"| {k} | {v['params_x_realtime']:.0f} | {v['with_markers_x_realtime']:.0f} |")
    f10 = res["fig10"]
    lines += ["", f"Fig. 10 ('Bonjour !', [00-24] removed from the dictionary; keys {' '.join(f10['keys'])}, intended "
              f"placements {f10['placements_intended']}): read as gestures (a class found for less than "
              f"{f10['min_gesture_ms']} ms is a transit): raw {f10['raw']['placements_read']}, smoothed "
              f"{f10['smoothed']['placements_read']}; frame by frame: raw {f10['raw']['placements_framewise']}, "
              f"smoothed {f10['smoothed']['placements_framewise']}. The real cuer's approaches from rest to the mouth "
              "in corpus 3 read " + "; ".join(f"{e['reading']} (sentence {e['sentence']})" for e in f10["real_cuer_00_to_2"])
              + f"; transits the real cuer is read making between the intended placements: {f10['real_cuer_transits']}. "
              f"Right sequence (the intended one, with only the real cuer's transits): raw "
              f"{'yes' if f10['raw']['placements_right'] else 'no'}, smoothed {'yes' if f10['smoothed']['placements_right'] else 'no'}.", ""]
    return "\n".join(lines)
