"""Audio watermark modem: robustness matrix, quality, false packets, lock time, speed, capacity.

Material (generated, ``cuecast.material.music``; cached as WAV under
``results_dir/audiomark-material``): French espeak-ng speech over music beds
of four styles (pop, ambient, piano, rock; 12-20 dB under the speech, pauses
between sentences), a speech-and-silence stretch (digital silence between
sentences), and music alone (ambient, rock), all at -23 LUFS, 48 kHz stereo.

Robustness: every usable frame slot carries a random 28-byte payload (the
other slots a beacon, a frame of zero bytes, which is not counted); each
attack of ``bench.audiomark_attacks.broadcast_chain`` (ffmpeg's encoders)
is applied; a frame is counted found when its payload comes back. Frame loss
= 1 - found / embedded (after a cut, only frames wholly after the cut
count). Raw BER is the detector's own estimate (the share of coded bits the
Viterbi decoder overruled, over found frames). False frames = payloads not
embedded.

Quality: ViSQOL (audio mode, visqol-python) marked vs original and AAC
128k vs original on 10 s excerpts; the noise-to-mask ratio of the mark
(marked - original) per critical band and frame, two masking models
(psychoacoustic model 2 and Johnston), long and short blocks; the same NMR
of AAC 128k's coding noise for scale; segmental SNR.

False packets: the detector run on unmarked audio (the material's own
pieces, varied by gain, reversal, resampling, mixing, plus coloured noise,
tone clusters and hum), ``CUECAST_BENCH_FALSE_HOURS`` hours of it (default
10), and on marked audio with a wrong key.

Trade-off: for every operating point of ``POINTS`` (the margin the mark may
exceed the model-2 threshold by, and its lattice step), capacity, the share
of masked band-frames and the frame loss after AAC 128k, AAC 96k, white
noise at 30 dB SNR and the tandem, on the speech-over-music pieces; the
whole matrix and ViSQOL for the default point.

Environment: CUECAST_BENCH_FALSE_HOURS (float), CUECAST_BENCH_AUDIOMARK_POINTS
(comma list of trade-off points, default all of POINTS), CUECAST_BENCH_LOCK_STARTS
(starts per signal in the lock test, default 100), CUECAST_BENCH_AUDIOMARK_PARTS (comma list of
capacity, tradeoff, robustness, quality, lock, speed, false; default all; a partial run updates
audiomark.json in place, so two processes can share the work), CUECAST_BENCH_AUDIOMARK_QUALITY_POINTS
(points of the quality table, default "default,margin12"; ViSQOL is the slow part).

Writes: audiomark_robustness.{md,csv,json}, audiomark_quality.{md,csv}, audiomark_tradeoff.{md,csv,png},
audiomark_false.md, audiomark_lock.md, audiomark_speed.md,
audiomark_capacity.{md,json,png}, audiomark_loss.png, audiomark.json.
"""

from __future__ import annotations

import csv
import json
import os
import pathlib
import time

import numpy as np
import soundfile as sf

from bench import audiomark_attacks as A
from bench.tables import md_table, write_csv
from codec.audiomark import AudioModem, Params
from codec.audiomark.psycho import nmr, segmental_snr

SR = 48000
KEY = b"bench key for the audio mark, not secret"
WRONG_KEY = b"another broadcaster's key"

SOM_MS = 45000
PIECES = [("som-pop", "som", "pop", 1), ("som-ambient", "som", "ambient", 2), ("som-piano", "som", "piano", 3),
          ("som-rock", "som", "rock", 4), ("speech-silence", "silence", None, 5),
          ("music-ambient", "music", "ambient", 6), ("music-rock", "music", "rock", 7)]

#: operating points of the trade-off: the mark capped at the meter's model-2 threshold + margin
#: (mask_margin_db), the lattice step (strength_db) set for that margin; the default is the first
#: design (fixed strength re the spread energy, lowered only before onsets)
def _point(margin: float, strength: float) -> Params:
    return Params(mask_mode="model2", mask_margin_db=margin, strength_db=strength, sync_strength_db=strength,
                  usable_share=0.6, frame_format=1, speeds=(1.0,))


POINTS = {
    "default": Params(),            # = session 1's design (with beacons): the point that meets the loss targets
    "margin0": _point(0.0, -27.0),
    "margin6": _point(6.0, -22.0),
    "margin9": _point(9.0, -19.0),
    "margin10": _point(10.0, -18.0),
    "margin12": _point(12.0, -17.0),
}
TRADEOFF_ATTACKS = ("aac-128k", "aac-96k", "noise-30dB", "aac-128k+mp2-192k")


def _material(cache: pathlib.Path) -> dict[str, np.ndarray]:
    from cuecast.material import music as mu
    cache.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, kind, style, seed in PIECES:
        path = cache / f"{name}.wav"
        if path.exists():
            x, _ = sf.read(path, dtype="float64", always_2d=True)
        else:
            if kind == "som":
                x = mu.speech_over_music(SOM_MS, SR, style, seed)
            elif kind == "silence":
                x = mu.speech_and_silence(SOM_MS, SR, seed)
            else:
                x = mu.music(30000, SR, style, seed)
            sf.write(path, x, SR, subtype="FLOAT")
        out[name] = x
    return out


def _embed_random(m: AudioModem, x: np.ndarray, seed: int):
    cap = m.capacity(x)
    rng = np.random.default_rng(seed)
    slots = [s for s, u in zip(cap.slot_starts, cap.usable) if u]
    frames = [(s, rng.bytes(m.params.payload_bytes)) for s in slots]
    # beacons (zero-byte frames) in the other slots, as the product sends them
    y = m.embed_frames(x, m.with_beacons(cap, frames))
    return y, frames, cap


# ------------------------------------------------------------------ robustness

def robustness(material, point: str, params: Params, attacks: dict, pieces: list[str]) -> list[dict]:
    m = AudioModem(SR, KEY, params)
    rows = []
    marked = {}
    for i, name in enumerate(pieces):
        marked[name] = _embed_random(m, material[name], 100 + i)
    for an, att in attacks.items():
        emb = found = false = 0
        errs, dur = [], 0.0
        for i, name in enumerate(pieces):
            y, frames, cap = marked[name]
            rng = np.random.default_rng(1000 + i)
            z = att(y, SR, rng)
            cut = len(y) - len(z) if an == "cut-start" else 0
            det = m.detect(z)
            want = {pl for s, pl in frames if s >= cut}
            allp = {pl for _, pl in frames}
            got = {f.payload for f in det if f.payload}       # beacons (zero bytes) are not payload
            emb += len(want)
            found += len(want & got)
            false += len(got - allp)
            errs += [f.error_estimate for f in det if f.payload and f.payload in allp]
            dur += len(z) / SR
        loss = 1 - found / emb if emb else float("nan")
        rows.append({"point": point, "attack": an, "embedded_frames": emb, "found_frames": found,
                     "frame_loss_pct": round(100 * loss, 2), "false_frames": false,
                     "raw_ber_est_pct": round(100 * float(np.mean(errs)), 2) if errs else None,
                     "payload_bps_embedded": round(8 * params.payload_bytes * emb / dur, 1),
                     "payload_bps_delivered": round(8 * params.payload_bytes * found / dur, 1)})
        print(f"  {point:8s} {an:20s} loss {rows[-1]['frame_loss_pct']:6.2f} %  "
              f"ber~{rows[-1]['raw_ber_est_pct']} %  false {false}", flush=True)
    return rows


# ------------------------------------------------------------------ quality

def quality(material, point: str, params: Params, pieces: list[str], excerpt_s: int = 10) -> list[dict]:
    m = AudioModem(SR, KEY, params)
    try:
        from visqol import VisqolApi
        api = VisqolApi()
        api.create(mode="audio")
    except Exception as e:  # visqol-python is a dev extra
        print(f"  ViSQOL unavailable ({e})")
        api = None
    aac = A.codec("aac", "128k", "m4a")
    aac96 = A.codec("aac", "96k", "m4a")
    rows = []
    for i, name in enumerate(pieces):
        x = material[name]
        y, frames, _ = _embed_random(m, x, 200 + i)
        z = aac(x, SR, None)[:len(x)]
        z96 = aac96(x, SR, None)[:len(x)]
        xm, ym, zm = x.mean(axis=1), y.mean(axis=1), z.mean(axis=1)
        row = {"point": point, "piece": name}
        for model in ("model2", "johnston"):
            r = nmr(xm, ym - xm, SR, model)
            ra = nmr(xm, zm - xm, SR, model)
            row[f"mark_masked_{model}_pct"] = round(100 * r.masked_share, 2)
            row[f"mark_masked_short_{model}_pct"] = round(100 * r.masked_share_short, 2)
            row[f"mark_p99_nmr_{model}_db"] = round(r.worst_db, 1)
            row[f"aac128_masked_{model}_pct"] = round(100 * ra.masked_share, 2)
            if model == "model2":
                row["aac128_masked_short_model2_pct"] = round(100 * ra.masked_share_short, 2)
                row["aac96_masked_model2_pct"] = round(100 * nmr(xm, z96.mean(axis=1) - xm, SR, model).masked_share, 2)
        row["segsnr_mark_db"], row["segsnr_mark_median_db"] = (round(v, 1) for v in segmental_snr(xm, ym, SR))
        row["segsnr_aac128_db"] = round(segmental_snr(xm, zm, SR)[0], 1)
        silent = np.abs(xm) == 0
        row["added_to_silence_max"] = float(np.max(np.abs(ym - xm)[silent])) if silent.any() else None
        if api is not None:
            a, b = 5 * SR, (5 + excerpt_s) * SR
            row["visqol_mark"] = round(float(api.measure_from_arrays(xm[a:b], ym[a:b], SR).moslqo), 3)
            row["visqol_aac128"] = round(float(api.measure_from_arrays(xm[a:b], zm[a:b], SR).moslqo), 3)
        rows.append(row)
        print(f"  {point:8s} {name:16s} " + " ".join(f"{k}={v}" for k, v in row.items()
                                                     if k.startswith(("visqol", "mark_masked_model2", "segsnr_mark_db"))),
              flush=True)
    return rows


# ------------------------------------------------------------------ trade-off

def tradeoff(material, points: list[str], attacks: dict, pieces: list[str], write=None) -> list[dict]:
    rows = []
    for point in points:
        params = POINTS[point]
        m = AudioModem(SR, KEY, params)
        t0 = time.process_time()
        marked = {name: _embed_random(m, material[name], 100 + i) for i, name in enumerate(pieces)}
        t_emb = time.process_time() - t0
        dur = sum(len(material[n]) for n in pieces) / SR
        row = {"point": point, "mask_margin_db": params.mask_margin_db if params.mask_mode == "model2" else None,
               "strength_db": params.strength_db, "mode": params.mask_mode,
               "payload_bps": round(8 * params.payload_bytes * sum(len(marked[n][1]) for n in pieces) / dur, 1)}
        long_, short_ = [], []
        for name in pieces:
            x, (y, _, _) = material[name], marked[name]
            xm = x.mean(axis=1)
            r = nmr(xm, y.mean(axis=1) - xm, SR)
            long_.append(100 * r.masked_share)
            short_.append(100 * r.masked_share_short)
        row["masked_pct_mean"] = round(float(np.mean(long_)), 2)
        row["masked_pct_worst"] = round(float(np.min(long_)), 2)
        row["masked_short_pct_mean"] = round(float(np.mean(short_)), 2)
        for an in TRADEOFF_ATTACKS:
            emb = found = 0
            for i, name in enumerate(pieces):
                y, frames, _ = marked[name]
                z = attacks[an](y, SR, np.random.default_rng(1000 + i))
                got = {f.payload for f in m.detect(z) if f.payload}
                want = {pl for _, pl in frames}
                emb += len(want)
                found += len(want & got)
            row[f"loss_{an}_pct"] = round(100 * (1 - found / emb), 2) if emb else None
        row["embed_x_realtime"] = round(dur / t_emb, 1)
        rows.append(row)
        print("  tradeoff " + " ".join(f"{k}={v}" for k, v in row.items()), flush=True)
        if write:
            write(rows)
    return rows


# ------------------------------------------------------------------ false packets

def _unmarked_stream(material, hours: float, seed: int = 0):
    """Yield (name, 60 s stereo signal) of varied unmarked audio until `hours` are reached."""
    from scipy.signal import lfilter, resample_poly
    rng = np.random.default_rng(seed)
    base = list(material.values())
    n = 60 * SR
    total = int(hours * 3600 / 60)
    for i in range(total):
        kind = i % 6
        if kind == 0:    # a piece, gain and offset
            x = np.roll(base[rng.integers(len(base))], int(rng.integers(0, SR * 20)), axis=0)
            x = x * 10 ** (rng.uniform(-15, 6) / 20)
        elif kind == 1:  # reversed piece
            x = base[rng.integers(len(base))][::-1].copy()
        elif kind == 2:  # resampled (pitch and tempo changed)
            up = int(rng.integers(90, 111))
            x = resample_poly(base[rng.integers(len(base))], up, 100, axis=0)
        elif kind == 3:  # two pieces mixed
            a, b = rng.integers(len(base), size=2)
            k = min(len(base[a]), len(base[b]))
            x = 0.7 * base[a][:k] + 0.7 * np.roll(base[b][:k], int(rng.integers(0, SR * 10)), axis=0)
        elif kind == 4:  # coloured noise
            w = rng.standard_normal((n, 2))
            p = rng.uniform(0.0, 0.99)
            x = lfilter([1.0], [1.0, -p], w, axis=0)
            x *= 0.05 / np.std(x)
        else:            # tone clusters with vibrato and hum
            t = np.arange(n) / SR
            x1 = sum(np.sin(2 * np.pi * f * t + 3 * np.sin(2 * np.pi * rng.uniform(0.1, 6) * t))
                     for f in rng.uniform(60, 5000, int(rng.integers(1, 12))))
            x1 = 0.05 * x1 + 0.01 * np.sin(2 * np.pi * 50 * t)
            x = np.stack([x1, x1 * rng.uniform(0.5, 1)], axis=1)
        while len(x) < n:
            x = np.concatenate([x, x[:n - len(x)]])
        yield f"unmarked-{i}-k{kind}", x[:n]


def false_packets(material, params: Params, hours: float) -> dict:
    m = AudioModem(SR, KEY, params)
    t0 = time.process_time()
    n_sig = dur = false = 0
    for _name, x in _unmarked_stream(material, hours):
        found = m.detect(x)
        false += len(found)
        n_sig += 1
        dur += len(x) / SR
    cpu = time.process_time() - t0
    # a wrong key on marked audio
    other = AudioModem(SR, WRONG_KEY, params)
    wrong = wdur = 0
    for name in list(material)[:4]:
        y, _, _ = _embed_random(other, material[name], 7)
        wrong += len(m.detect(y))
        wdur += len(y) / SR
    return {"unmarked_hours": round(dur / 3600, 3), "unmarked_signals": n_sig, "false_frames": false,
            "detect_cpu_s": round(cpu, 1), "search_speed_x_realtime": round(dur / cpu, 1),
            "wrong_key_hours": round(wdur / 3600, 3), "wrong_key_false_frames": wrong}


# ------------------------------------------------------------------ lock and speed

def lock_time(material, params: Params, pieces, n_starts: int = 100) -> dict:
    """From random starts: time to the end of the first frame decoded (beacon or data) and of the first data frame."""
    m = AudioModem(SR, KEY, params)
    rng = np.random.default_rng(9)
    aac = A.codec("aac", "128k", "m4a")
    res = {}
    per = -(-n_starts // len(pieces))
    for label, attack in (("clean", None), ("aac-128k", aac)):
        times, data_times = [], []
        misses = 0
        for i, name in enumerate(pieces):
            y, frames, _ = _embed_random(m, material[name], 300 + i)
            z = attack(y, SR, None) if attack else y
            for _ in range(per):
                s = int(rng.integers(0, len(z) - 6 * SR))
                det = m.detect(z[s:s + 6 * SR])
                if not det:
                    misses += 1
                    times.append(np.inf)
                    data_times.append(np.inf)
                    continue
                times.append((det[0].start_sample + params.frame_samples) / SR)
                d = [f for f in det if f.payload]
                data_times.append((d[0].start_sample + params.frame_samples) / SR if d else np.inf)
        t, td = np.array(times), np.array(data_times)
        res[label] = {"starts": len(t), "no_lock_in_6s": misses,
                      "median_s": round(float(np.median(t)), 3), "p95_s": round(float(np.percentile(t, 95)), 3),
                      "max_s": round(float(t.max()), 3), "within_2s_pct": round(100 * float(np.mean(t <= 2.0)), 1),
                      "first_data_median_s": round(float(np.median(td)), 3),
                      "first_data_max_s": round(float(td.max()), 3),
                      "first_data_within_2s_pct": round(100 * float(np.mean(td <= 2.0)), 1)}
    return res


def speed(material, params: Params, name: str) -> dict:
    m = AudioModem(SR, KEY, params)
    x = material[name]
    dur = len(x) / SR
    t0 = time.process_time()
    y, frames, _ = _embed_random(m, x, 1)
    t_emb = time.process_time() - t0
    t0 = time.process_time()
    m.detect(y)
    t_det = time.process_time() - t0
    t0 = time.process_time()
    m.detect(x)
    t_unm = time.process_time() - t0
    return {"piece": name, "seconds": dur, "embed_x_realtime": round(dur / t_emb, 1),
            "detect_marked_x_realtime": round(dur / t_det, 1), "detect_unmarked_x_realtime": round(dur / t_unm, 1),
            "note": "CPU time of this process (process_time), i.e. at most one core's worth"}


# ------------------------------------------------------------------ capacity

def capacity(material, params: Params) -> dict:
    m = AudioModem(SR, KEY, params)
    out = {}
    for name, x in material.items():
        c = m.capacity(x)
        out[name] = {"mean_bps": round(c.mean_bps, 1), "usable": int(sum(c.usable)), "frames": len(c.usable),
                     "zero_stretches_ms": c.zero_stretches_ms(), "per_second_bps": c.per_second_bps}
    return out


# ------------------------------------------------------------------ writing

def _num(v: str):
    """A CSV cell back to a number where it is one."""
    if v == "":
        return None
    try:
        return int(v)
    except ValueError:
        try:
            return float(v)
        except ValueError:
            return v


def _dump(results_dir: pathlib.Path, summary: dict) -> None:
    """Write audiomark.json, keeping the keys another (partial) run wrote meanwhile."""
    path = results_dir / "audiomark.json"
    try:
        merged = json.loads(path.read_text()) if path.exists() else {}
    except ValueError:
        merged = {}
    merged.update(summary)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    with open(tmp, "w") as f:
        json.dump(merged, f, indent=1, default=float)
    os.replace(tmp, path)


def main(results_dir: pathlib.Path) -> None:
    results_dir = pathlib.Path(results_dir)
    hours = float(os.environ.get("CUECAST_BENCH_FALSE_HOURS", "10"))
    points = [p for p in os.environ.get("CUECAST_BENCH_AUDIOMARK_POINTS", ",".join(POINTS)).split(",") if p]
    n_starts = int(os.environ.get("CUECAST_BENCH_LOCK_STARTS", "100"))
    t0 = time.monotonic()
    material = _material(results_dir / "audiomark-material")
    som = [n for n in material if n.startswith("som-")]
    print(f"material ready ({time.monotonic() - t0:.0f} s)", flush=True)
    parts = os.environ.get("CUECAST_BENCH_AUDIOMARK_PARTS",
                           "capacity,tradeoff,robustness,quality,lock,speed,false,corpus")
    parts = set(parts.split(","))
    summary = {}
    summary["commit_params"] = {p: POINTS[p].__dict__ for p in POINTS}

    if "capacity" in parts:
        cap = capacity(material, POINTS["default"])
        summary["capacity"] = {k: {kk: vv for kk, vv in v.items() if kk != "per_second_bps"} for k, v in cap.items()}
        som_bps = float(np.mean([cap[n]["mean_bps"] for n in som]))
        summary["capacity_speech_over_music_mean_bps"] = round(som_bps, 1)
        with open(results_dir / "audiomark_capacity.json", "w") as f:
            json.dump(cap, f, indent=1)
        lines = ["# Audio mark: capacity profile (default point)\n",
                 f"Mean over the speech-over-music pieces: **{som_bps:.1f} bit/s**.\n",
                 md_table([{"piece": k, **{kk: vv for kk, vv in v.items() if kk != 'per_second_bps'}}
                           for k, v in cap.items()], ["piece", "mean_bps", "usable", "frames", "zero_stretches_ms"]) + "\n"]
        (results_dir / "audiomark_capacity.md").write_text("\n".join(lines))
        try:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
            fig, ax = plt.subplots(len(cap), 1, figsize=(9, 1.3 * len(cap)), sharex=True)
            for a, (k, v) in zip(np.atleast_1d(ax), cap.items()):
                a.step(np.arange(len(v["per_second_bps"])), v["per_second_bps"], where="post")
                a.set_ylabel(k, rotation=0, ha="right", fontsize=8)
                a.set_ylim(0, 260)
            np.atleast_1d(ax)[-1].set_xlabel("s")
            fig.suptitle("payload bit/s each second")
            fig.tight_layout()
            fig.savefig(results_dir / "audiomark_capacity.png", dpi=100)
            plt.close(fig)
        except Exception as e:
            print(f"  no capacity plot ({e})")

    if "tradeoff" in parts:
        attacks = A.broadcast_chain()
        tcols = ["point", "mode", "mask_margin_db", "strength_db", "payload_bps", "masked_pct_mean", "masked_pct_worst",
                 "masked_short_pct_mean"] + [f"loss_{a}_pct" for a in TRADEOFF_ATTACKS] + ["embed_x_realtime"]

        # rows of other points from an earlier (partial) run are kept, in POINTS order
        earlier = []
        if (results_dir / "audiomark_tradeoff.csv").exists():
            with open(results_dir / "audiomark_tradeoff.csv") as f:
                earlier = [{k: _num(v) for k, v in r.items()} for r in csv.DictReader(f) if r["point"] not in points]

        def write(rows):
            order = list(POINTS)
            trade = sorted(earlier + rows, key=lambda r: order.index(r["point"]) if r["point"] in order else 99)
            summary["tradeoff"] = trade
            write_csv(results_dir / "audiomark_tradeoff.csv", trade)
            (results_dir / "audiomark_tradeoff.md").write_text(
                "# Audio mark: masking against robustness\n\nSpeech over music, 4 pieces x 45 s, random payloads in "
                "every usable frame (beacons in the others). masked: share of long (1024) band-frames where the mark "
                "is under the host's model-2 threshold (mean and worst piece), short: 256 blocks. Targets: masked "
                ">= 99 %, loss <= 1 % after each single attack, <= 5 % after the tandem, >= 200 bit/s. "
                "`python -m bench audiomark`.\n\n" + md_table(trade, tcols) + "\n")
            _dump(results_dir, summary)

        tradeoff(material, points, attacks, som, write)
        trade = summary["tradeoff"]
        try:
            import matplotlib.pyplot as plt
            fig, ax = plt.subplots(figsize=(6, 4))
            for r in trade:
                ax.scatter(r["masked_pct_mean"], max(r["loss_aac-96k_pct"] or 0, 0.05), c="C0")
                ax.scatter(r["masked_pct_mean"], max(r["loss_aac-128k+mp2-192k_pct"] or 0, 0.05), c="C1", marker="s")
                ax.annotate(r["point"], (r["masked_pct_mean"], max(r["loss_aac-96k_pct"] or 0, 0.05)), fontsize=7)
            ax.set_yscale("log")
            ax.axhline(1.0, color="k", lw=0.8, ls="--")
            ax.axvline(99.0, color="k", lw=0.8, ls=":")
            ax.set_xlabel("band-frames masked (model 2, long blocks) %")
            ax.set_ylabel("frame loss % (circles AAC 96k, squares tandem)")
            fig.tight_layout()
            fig.savefig(results_dir / "audiomark_tradeoff.png", dpi=100)
            plt.close(fig)
        except Exception as e:
            print(f"  no trade-off plot ({e})")
    if "robustness" in parts:
        attacks = A.broadcast_chain()
        points = ["default"]
        rob = []
        for p in points:
            rob += robustness(material, p, POINTS[p], attacks, som)
        side = {k: attacks[k] for k in ("none", "aac-96k", "aac-128k+mp2-192k", "noise-30dB", "mono")}
        rob_other = []
        for name in ("speech-silence", "music-ambient", "music-rock"):
            for r in robustness(material, "default", POINTS["default"], side, [name]):
                rob_other.append({"piece": name, **r})
        write_csv(results_dir / "audiomark_robustness.csv", rob + rob_other)
        with open(results_dir / "audiomark_robustness.json", "w") as f:
            json.dump({"speech_over_music": rob, "other": rob_other}, f, indent=1)
        cols = ["point", "attack", "payload_bps_embedded", "payload_bps_delivered", "frame_loss_pct",
                "raw_ber_est_pct", "false_frames", "embedded_frames"]
        md = ["# Audio mark: robustness matrix\n",
              f"Speech over music, {len(som)} pieces x {SOM_MS // 1000} s, random payloads in every usable frame; "
              "HE-AAC is absent (this ffmpeg has no libfdk_aac). `python -m bench audiomark`.\n",
              md_table(rob, cols) + "\n", "\n## Other material (default point)\n",
              md_table(rob_other, ["piece"] + cols) + "\n"]
        (results_dir / "audiomark_robustness.md").write_text("\n".join(md))
        summary["robustness"] = rob
        summary["robustness_other"] = rob_other
        _dump(results_dir, summary)
        try:
            import matplotlib.pyplot as plt
            fig, ax = plt.subplots(figsize=(10, 4))
            names = list(attacks)
            w = 0.8 / len(points)
            for j, p in enumerate(points):
                vals = [next(r["frame_loss_pct"] for r in rob if r["point"] == p and r["attack"] == a) for a in names]
                ax.bar(np.arange(len(names)) + j * w, vals, w, label=p)
            ax.axhline(1.0, color="k", lw=0.8, ls="--")
            ax.set_xticks(np.arange(len(names)) + w / 2, names, rotation=40, ha="right", fontsize=8)
            ax.set_ylabel("frame loss %")
            ax.legend()
            fig.tight_layout()
            fig.savefig(results_dir / "audiomark_loss.png", dpi=100)
            plt.close(fig)
        except Exception as e:
            print(f"  no loss plot ({e})")

    if "quality" in parts:
        qual = []
        for p in os.environ.get("CUECAST_BENCH_AUDIOMARK_QUALITY_POINTS", "default,margin12").split(","):
            qual += quality(material, p, POINTS[p], som + ["speech-silence", "music-ambient", "music-rock"])
        write_csv(results_dir / "audiomark_quality.csv", qual)
        qcols = ["point", "piece", "visqol_mark", "visqol_aac128", "mark_masked_model2_pct",
                 "mark_masked_short_model2_pct", "mark_p99_nmr_model2_db", "aac128_masked_model2_pct",
                 "aac128_masked_short_model2_pct", "aac96_masked_model2_pct",
                 "mark_masked_johnston_pct", "aac128_masked_johnston_pct", "segsnr_mark_db", "segsnr_aac128_db",
                 "added_to_silence_max"]
        (results_dir / "audiomark_quality.md").write_text(
            "# Audio mark: quality\n\nViSQOL audio mode on 10 s excerpts (5-15 s); NMR: share of band-frames "
            "(25 critical bands x frames where the host is not silent) with the mark below the masking threshold, "
            "long (1024) and short (256) blocks; the same for AAC 128k's coding noise.\n\n" + md_table(qual, qcols) + "\n")
        summary["quality"] = qual
        _dump(results_dir, summary)

    if "lock" in parts:
        lock = lock_time(material, POINTS["default"], som, n_starts)
        summary["lock"] = lock
        (results_dir / "audiomark_lock.md").write_text(
            "# Audio mark: lock time from an arbitrary start\n\nTime from the start of a 6 s excerpt at a random "
            "position (speech over music, default point) to the end of the first frame decoded (a beacon or a data "
            "frame: the receiver is locked), and to the end of the first frame that carries payload.\n\n"
            + md_table([{"signal": k, **v} for k, v in lock.items()],
                       ["signal", "starts", "no_lock_in_6s", "median_s", "p95_s", "max_s", "within_2s_pct",
                        "first_data_median_s", "first_data_max_s", "first_data_within_2s_pct"]) + "\n")

    if "speed" in parts:
        sp = [{"point": p, **speed(material, POINTS[p], "som-pop")} for p in ("default", "margin12")]
        summary["speed"] = sp
        _dump(results_dir, summary)
        (results_dir / "audiomark_speed.md").write_text(
            "# Audio mark: speed (one process, CPU time)\n\nEmbedding includes the capacity analysis "
            "(`capacity()` then `embed_frames()`, as the encoder runs them); margin12 is the model-2-capped mark "
            "(the caps cost most of its time).\n\n" + md_table(sp, list(sp[0])) + "\n")

    if "false" in parts:
        fp = false_packets(material, POINTS["default"], hours)
        summary["false_packets"] = fp
        (results_dir / "audiomark_false.md").write_text(
            "# Audio mark: false packets\n\n" + md_table([fp], list(fp)) + "\n")
        _dump(results_dir, summary)
    if "corpus" in parts:
        corpus_part(results_dir, summary)
    if "keys" in parts:
        keys_part(results_dir, summary)
    print(f"audiomark bench done in {time.monotonic() - t0:.0f} s", flush=True)


# ------------------------------------------------------------------ the held-out-style corpus (issue 19)

#: today's modem as it was before format 2 (one 28-byte mode, the slot rules of format 1, no speed search)
BASELINE = Params(frame_format=1, speeds=(1.0,))


def _corpus(results_dir: pathlib.Path, seconds: float):
    """The corpus's pieces (generated, cached as WAV with their speech spans and cues in JSON)."""
    from cuecast.material import carrier_corpus as C
    cache = results_dir / "audiomark-corpus"
    cache.mkdir(parents=True, exist_ok=True)
    out = []
    for kind in C.KINDS:
        for lv in C.LEVELS:
            name = f"{kind}{int(lv)}"
            wav, meta = cache / f"{name}.wav", cache / f"{name}.json"
            if wav.exists() and meta.exists():
                x, _ = sf.read(wav, dtype="float64", always_2d=True)
                j = json.loads(meta.read_text())
                out.append(C.Piece(name, kind, lv, x, [tuple(s) for s in j["speech_spans"]],
                                   [C.Cue(**c) for c in j["cues"]]))
                continue
            pc = C.build_piece(kind, lv, seconds)
            sf.write(wav, pc.audio, C.SR, subtype="FLOAT")
            meta.write_text(json.dumps({"speech_spans": pc.speech_spans, "cues": [c.__dict__ for c in pc.cues]}))
            out.append(pc)
    return out + _recorded_pieces(cache)


def _recorded_pieces(cache: pathlib.Path) -> list:
    """Recorded speech (and speech over recorded music) from Debian packages, when the shared module is there."""
    try:
        from bench.audiomark_recorded import recorded_pieces
    except ImportError:
        return []
    return recorded_pieces(cache)


def corpus_part(results_dir: pathlib.Path, summary: dict) -> None:
    """Per piece: capacity (mean, and per second of speech min / median) and frame loss after issue 19's
    attacks, for today's modem (format 1) and the default (format 2)."""
    from bench.audiomark_measure import capacity_row, loss_rows, embed_random
    seconds = float(os.environ.get("CUECAST_BENCH_CORPUS_SECONDS", "40"))
    pieces = _corpus(results_dir, seconds)
    only = os.environ.get("CUECAST_BENCH_CORPUS_ONLY")
    if only:
        pieces = [p for p in pieces if p.name in only.split(",")]
    attacks = A.carrier_chain()
    rows_cap, rows_loss = [], []
    for label, params in (("format 1 (before)", BASELINE), ("format 2 (default)", POINTS["default"])):
        m = AudioModem(SR, KEY, params)
        for i, pc in enumerate(pieces):
            t = time.process_time()
            c = capacity_row(m, pc)
            y, frames = embed_random(m, pc.audio, 500 + i)
            t_emb = time.process_time() - t
            lr = loss_rows(m, pc, attacks, 500 + i, marked=(y, frames))
            rows_cap.append({"modem": label, **c, "embed_x_realtime": round(pc.seconds / max(t_emb, 1e-6), 1)})
            rows_loss += [{"modem": label, **r} for r in lr]
            print(f"  {label:20s} {pc.name:14s} {c['mean_bps']:6.1f} bit/s, speech min/median "
                  f"{c['speech_bps_min']:.0f}/{c['speech_bps_median']:.0f}; "
                  + " ".join(f"{r['attack']}:{r['loss_pct']}%" for r in lr), flush=True)
    write_csv(results_dir / "audiomark_corpus_capacity.csv", rows_cap)
    write_csv(results_dir / "audiomark_corpus_loss.csv", rows_loss)
    wide = {}
    for r in rows_loss:
        wide.setdefault((r["modem"], r["piece"]), {"modem": r["modem"], "piece": r["piece"], "frames": r["frames"]})
        wide[(r["modem"], r["piece"])][r["attack"]] = r["loss_pct"]
        wide[(r["modem"], r["piece"])]["false"] = wide[(r["modem"], r["piece"])].get("false", 0) + r["false"]
    md = ["# Audio mark on the held-out-style corpus (issue 19)\n",
          "Generated pieces (`cuecast/material/carrier_corpus.py`; voices, rates, texts and music seeds nothing was "
          "tuned on) and recorded ones where available, 48 kHz stereo. Capacity: `AudioModem.capacity` "
          "(what `cuecast mark capacity --json` prints); during speech: the bit/s of the seconds that are at "
          "least half speech, min and median. Loss: share of the embedded frames (random payloads in every "
          "slot that carries bytes, beacons elsewhere) not found after each attack. "
          "`CUECAST_BENCH_AUDIOMARK_PARTS=corpus python -m bench audiomark`.\n",
          "## Capacity\n", md_table(rows_cap, ["modem", "piece", "mean_bps", "speech_bps_min", "speech_bps_median",
                                                "speech_bps_mean", "slots", "slots_carrying", "embed_x_realtime"]),
          "\n## Frame loss (%)\n", md_table(list(wide.values()), ["modem", "piece", "frames"] + list(attacks)
                                            + ["false"]) + "\n"]
    (results_dir / "audiomark_corpus.md").write_text("\n".join(md))
    summary["corpus_capacity"] = rows_cap
    summary["corpus_loss"] = rows_loss
    _dump(results_dir, summary)


def keys_part(results_dir: pathlib.Path, summary: dict) -> None:
    """Every corpus piece through the whole chain at the encoder's defaults (audio carrier alone):
    `cuecast encode` of the piece and its subtitles, then AAC 128k and 96k, then the decoder; keys
    decoded equal to the keys sent (shape, placement, kind, in order, every time within 10 ms) and the
    cues the encoder could not deliver in time."""
    import tempfile
    from bench.audiomark_measure import key_agreement
    from decoder.pipeline import DecodeOptions, decode
    from encoder.pipeline import EncodeOptions, encode
    pieces = _corpus(results_dir, float(os.environ.get("CUECAST_BENCH_CORPUS_SECONDS", "40")))
    only = os.environ.get("CUECAST_BENCH_CORPUS_ONLY")
    if only:
        pieces = [p for p in pieces if p.name in only.split(",")]
    attacks = {"aac-128k": A.codec("aac", "128k", "m4a"), "aac-96k": A.codec("aac", "96k", "m4a")}
    rows = []
    for pc in pieces:
        with tempfile.TemporaryDirectory(prefix="cuecast-keys-") as td:
            td = pathlib.Path(td)
            src, subs, out = td / "prog.wav", td / "prog.srt", td / "marked.wav"
            sf.write(src, pc.audio, SR, subtype="PCM_16")
            subs.write_text(pc.srt(), encoding="utf-8")
            report, sent = encode(src, out, subs, EncodeOptions(key=KEY))
            rep = report.to_json()
            y, _ = sf.read(out, dtype="float64", always_2d=True)
            row = {"piece": pc.name, "cues": rep["cues"], "speech_keys": rep["speech_keys"],
                   "capacity_bps": rep["layers"]["audio"]["capacity_bps"],
                   "k_bps": rep["layers"]["audio"]["K"]["bits_per_s"], "k_window_ms": rep["k_window_ms"],
                   "cues_undelivered": len(rep["cues_undelivered"]),
                   "full_scale_samples_in": int(np.sum(np.abs(pc.audio) >= 32767 / 32768)),
                   "full_scale_samples_out": int(np.sum(np.abs(y) >= 32767 / 32768))}
            for an, att in attacks.items():
                z = att(y, SR, None)
                zp = td / f"{an}.wav"
                sf.write(zp, z, SR, subtype="PCM_16")
                drep, got = decode(zp, None, DecodeOptions(key=KEY, carriers=("audio",), render=False))
                share, n, worst = key_agreement(sent, got)
                row[f"keys_{an}_pct"] = round(100 * share, 2)
                row[f"worst_ms_{an}"] = worst
            rows.append(row)
            print("  keys " + " ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    write_csv(results_dir / "audiomark_keys.csv", rows)
    (results_dir / "audiomark_keys.md").write_text(
        "# The key layer through the whole chain, audio carrier alone (issue 19)\n\n"
        "`encoder.pipeline.encode` at its defaults on each corpus piece and its subtitles, AAC 128k / 96k "
        "(ffmpeg), `decoder.pipeline.decode`; keys: share of the speech keys sent decoded identically, in "
        "order (shape, placement, kind), with every gesture time within 10 ms. "
        "`CUECAST_BENCH_AUDIOMARK_PARTS=keys python -m bench audiomark`.\n\n" + md_table(rows, list(rows[0])) + "\n")
    summary["keys"] = rows
    _dump(results_dir, summary)
