"""`encode --capture`: a motion capture of a cuer as the programme's cuer.

    python -m bench capture      # CUECAST_BENCH_CAPTURE_ROUNDTRIP=0 skips the programme round trip

Captures the reference cuer writes (cuecast/material/capture.py) of corpus-3 sentences of the test
split (the recognizer and the models train on 0-67; the parameters of the key finder were set on
sentences 140-143 and the journal sample: these are others), at 100 and 120 Hz and at 60 Hz, with
four markers never captured and label swaps at 0.25 and 1 a second. For each:

- the models fitted at 25 frames a second (the P layer's rate): mean marker error against the
  cuer's true markers (dropped ones included);
- the P layer (encode --capture's settings): bit/s and the mean marker error it adds;
- keys at the given targets (the paper's measure: the recognizer's classes at the frames the
  cuer was told to hold), and keys found end to end (holds found, their shapes and placements, keys
  missed and extra).

Then the journal sample (36 s) with its subtitles and a capture of the reference cuer cueing them:
`cuecast encode --capture --carriers band`, `cuecast decode --c3d`: keys decoded against the keys
the cuer was given, the drawn cuer against its true markers.

Writes capture.md, capture.csv, capture.json.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.tables import md_table, write_csv

#: (name, sentences, rate Hz, label swaps a second, seed)
CAPTURES = [
    ("100 Hz", [200, 201, 202, 203, 204, 205], 100, 0.25, 31),
    ("120 Hz", [206, 207, 208, 209, 210, 211], 120, 0.25, 32),
    ("60 Hz", [212, 213, 214, 215, 216, 217], 60, 0.25, 33),
    ("100 Hz, swaps x4", [218, 219, 220, 221, 222, 223], 100, 1.0, 34),
]


def at_targets(cap, models, rec) -> tuple[float, float, int]:
    ps, pp, _ = rec.probabilities(cap.markers, models, max(1, round(cap.rate_hz / 60)))
    n = ok_s = ok_p = 0
    for k in cap.given_keys:
        i = int(round(k.placement_target_ms * cap.rate_hz / 1000))
        j = int(round(k.shape_target_ms * cap.rate_hz / 1000))
        if k.kind == "rest" or not (0 <= i < len(pp) and 0 <= j < len(ps)):
            continue
        n += 1
        ok_s += int(ps[j].argmax() == k.shape)
        ok_p += int(pp[i].argmax() == k.placement)
    return ok_s / max(1, n), ok_p / max(1, n), n


def p_layer(track, models, fps: int) -> tuple[float, float]:
    from codec.stream import packet, player
    from codec.stream.player import PConfig
    from codec.stream.scheduler import MAX_P_PAYLOAD
    from encoder.pipeline import CAPTURE_P_QUALITY, CAPTURE_P_WINDOW_MS
    cfg = PConfig(fps=fps, window_frames=CAPTURE_P_WINDOW_MS * fps // 1000, quality=CAPTURE_P_QUALITY)
    enc = player.encode_track(track, cfg, MAX_P_PAYLOAD)
    dec = player.decode_track(enc, len(track))
    bps = player.rate_bps([p for _, p in enc], len(track), fps, packet.OVERHEAD)
    return bps, float(np.linalg.norm(models.generate(dec) - models.generate(track), axis=-1).mean())


def one(spec, work: Path, models, rec) -> dict:
    from cuecast.material.capture import reference_capture, sentence_score
    from encoder import capture
    name, sentences, rate, swaps, seed = spec
    path = reference_capture(sentence_score(sentences, seed=seed), work / f"cap{seed}.c3d", rate_hz=rate,
                             seed=seed, swap_rate_per_s=swaps)
    c0 = time.process_time()
    cap = capture.read_capture(path)
    track, fit = capture.p_track(cap, models, 25, cap.duration_ms * 25 // 1000)
    c1 = time.process_time()
    keys = capture.recognize_keys(cap, models, rec)
    c2 = time.process_time()
    idx = np.clip(np.rint(np.arange(len(track)) * cap.rate_hz / 25).astype(int), 0, len(cap.markers) - 1)
    fit_err = float(np.nanmean(np.linalg.norm(models.generate(track) - cap.truth["markers"][idx], axis=-1)))
    bps, q_err = p_layer(track, models, 25)
    s_t, p_t, n_t = at_targets(cap, models, rec)
    ag = capture.compare(cap.given_keys, keys)
    secs = cap.duration_ms / 1000
    return {"capture": name, "seconds": round(secs, 1), "rate_hz": rate, "swaps_per_s": swaps,
            "markers_missing": len(cap.missing), "fit_error_mm": round(fit_err, 3),
            "rejected_share": round(fit.rejected_share, 4), "P_bps": round(bps), "P_error_mm": round(q_err, 3),
            "targets": n_t, "shapes_at_targets": round(s_t, 4), "placements_at_targets": round(p_t, 4),
            "keys_given": ag.reference_keys, "keys_found": ag.matched, "shapes_right": round(ag.shape_share, 4),
            "placements_right": round(ag.placement_share, 4), "missed": ag.missed, "extra": ag.extra,
            "fit_cpu_x_realtime": round(secs / max(1e-9, c1 - c0), 1),
            "recognize_cpu_x_realtime": round(secs / max(1e-9, c2 - c1), 1)}


def roundtrip(work: Path) -> dict:
    """The journal sample, its subtitles, and the reference cuer's capture of them: encode, decode."""
    from bench.bench_mainjob import _cli
    from codec.cuer import c3d_io
    from codec.score import Score
    from cuecast.material.capture import reference_capture
    from cuecast.material.programmes import build
    from encoder import capture
    s = build("journal", work, size=(640, 360))
    sent = work / "sent.json"
    _cli(["encode", str(s.media), "--subs", str(s.srt), "-o", str(work / "plain.mp4"), "--score", str(sent)])
    cap_path = reference_capture(Score.load(sent), work / "interpreter.c3d", rate_hz=100, seed=41)
    out, got, drawn = work / "cued.mp4", work / "got.json", work / "drawn.c3d"
    enc, _, enc_cpu = _cli(["encode", str(s.media), "--subs", str(s.srt), "--capture", str(cap_path),
                            "-o", str(out), "--video-preset", "veryfast"])
    dec, _, dec_cpu = _cli(["decode", str(out), "--score", str(got), "--c3d", str(drawn)])
    cap = capture.read_capture(cap_path)
    ag = capture.compare(cap.given_keys, Score.load(got).keys)
    m, _, rate = c3d_io.read(drawn)
    idx = np.clip(np.rint(np.arange(len(m)) * cap.rate_hz / rate).astype(int), 0, len(cap.markers) - 1)
    err = np.linalg.norm(m - cap.truth["markers"][idx], axis=-1)
    v = enc["layers"]["video"]
    return {"programme": "journal (36 s, 640x360)", "capture_vs_subtitles": enc["capture"]["against_subtitles"],
            "decoded_keys_vs_given": ag.to_json(), "cuer_from": dec["cuer_from"],
            "drawn_vs_true_markers_mm": round(float(np.nanmean(err)), 3),
            "drawn_vs_true_p95_mm": round(float(np.nanpercentile(err, 95)), 3),
            "P_bps_with_parity": v["P"]["bits_per_s"], "K_bps_video": v["K"]["bits_per_s"],
            "K_bps_audio": enc["layers"]["audio"]["K"]["bits_per_s"], "P_lost": (dec["P"] or {}).get("lost"),
            "K_lost": dec["K"]["lost"], "encode_cpu_s": round(enc_cpu, 1), "decode_cpu_s": round(dec_cpu, 1)}


def main(results_dir: Path) -> None:
    from codec.cuer import models as cmodels
    from codec.cuer import recognize
    results_dir = Path(results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    models, rec = cmodels.load(), recognize.load()
    rows = []
    with tempfile.TemporaryDirectory(prefix="cuecast-capture-") as td:
        for spec in CAPTURES:
            rows.append(one(spec, Path(td), models, rec))
            r = rows[-1]
            print(f"  {r['capture']}: at targets {100 * r['shapes_at_targets']:.1f} / "
                  f"{100 * r['placements_at_targets']:.1f} %, found {r['keys_found']}/{r['keys_given']} "
                  f"({100 * r['shapes_right']:.1f} / {100 * r['placements_right']:.1f} %, {r['extra']} extra), "
                  f"P {r['P_bps']} bit/s at {r['P_error_mm']} mm", flush=True)
        rt = roundtrip(Path(td)) if os.environ.get("CUECAST_BENCH_CAPTURE_ROUNDTRIP", "1") != "0" else None
    write_csv(results_dir / "capture.csv", rows)
    (results_dir / "capture.json").write_text(json.dumps({"captures": rows, "roundtrip": rt}, indent=1,
                                                         ensure_ascii=False), encoding="utf-8")
    md = ["# Motion capture as the cuer (`encode --capture`)", "", "`python -m bench capture` "
          "(bench/bench_capture.py).", "", md_table(rows), ""]
    if rt:
        md += ["Round trip:", "", "```", json.dumps(rt, indent=1, ensure_ascii=False), "```", ""]
    (results_dir / "capture.md").write_text("\n".join(md), encoding="utf-8")
    if rt:
        print(f"  round trip: {json.dumps(rt, ensure_ascii=False)}", flush=True)
