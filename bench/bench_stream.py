"""Stream benchmark: K-layer bit rate and round trip, packet loss and bursts, join time,
MAC cost, the live decoder on slotted carriers, and a 10^6-input fuzz of the parser
(the P layer's rate-distortion is ``bench_stream_p``).

Writes under results_dir: stream.md (all tables), stream.json, stream_*.csv and
stream_k_rate.png, stream_loss.png, stream_live.png.

    python -m bench stream                 (CUECAST_BENCH_QUICK=1: a short run)
"""

from __future__ import annotations

import json
import os
import pathlib
import random
import tempfile
import time
import tracemalloc

import numpy as np

from bench.tables import cell, md_table, write_csv
from codec import chart
from codec.score import syllables_per_second
from codec.stream import klayer, packet, reassembly, scheduler
from lab.stream import corpus, fuzz
from cuecast.material.programmes import srt_time

QUICK = bool(os.environ.get("CUECAST_BENCH_QUICK"))
HOUR_S = 600 if QUICK else 3600
FUZZ_N = 20_000 if QUICK else 1_000_000
AUDIO_BPS = 240      # the audio carrier's payload (issue 3 aims at >= 200 bit/s)
VIDEO_BPS = 4000     # the video carrier's (issue 9: >= 4 kbit/s)


def log(*a):
    print("  [stream]", *a, flush=True)


# --- material --------------------------------------------------------------------------

def subtitle_hour(seconds: int, seed: int, path: pathlib.Path) -> None:
    """An SRT of generated French subtitles (test split): 1-2 lines, 1.5-6 s, gaps, sound cues."""
    rng = np.random.default_rng(seed)
    sents = corpus.sentences(int(seconds / 2.2) + 10, seed, "test")
    t, i, lines = 800, 0, []
    for s in sents:
        if t > seconds * 1000:
            break
        if rng.random() < 0.04:
            d = int(rng.integers(2000, 8000))
            lines += [str(len(lines) // 4 + 1), f"{srt_time(t)} --> {srt_time(t + d)}", "[Musique]", ""]
            t += d + int(rng.integers(200, 900))
        n_syl = max(3, len(s) // 3)
        d = int(n_syl / rng.uniform(4.5, 7.0) * 1000)
        lines += [str(len(lines) // 4 + 1), f"{srt_time(t)} --> {srt_time(t + d)}", s, ""]
        t += d + int(rng.integers(0, 1200))
        i += 1
    path.write_text("\n".join(lines), encoding="utf-8")


def real_pipeline_score(srt: pathlib.Path):
    """The encoder's own scoring (front end, duration model, phasing), when available."""
    try:
        from encoder import timing
    except Exception as e:  # the encoder is another package; the stream does not need it
        log(f"encoder.timing unavailable ({e}); using lab.stream.corpus timing")
        return None
    return timing.score_subtitles(str(srt))[0]


# --- K layer -----------------------------------------------------------------------------

def k_round_trip(score, window_ms: int = klayer.DEFAULT_WINDOW_MS) -> dict:
    t0 = time.monotonic()
    wins = klayer.split_score(score, window_ms)
    pls = [klayer.encode(w) for w in wins]
    t1 = time.monotonic()
    dec = [klayer.decode(p, w.t_ms, w.timing) for p, w in zip(pls, wins)]
    out = klayer.join_windows(dec)
    t2 = time.monotonic()
    exact_ph = [(p.symbol, p.group) for p in out.phonemes] == [(p.symbol, p.group) for p in score.phonemes]
    exact_k = [klayer._ident(k) for k in out.keys] == [klayer._ident(k) for k in score.keys]
    terr = 0
    for a, b in zip(score.phonemes, out.phonemes):
        terr = max(terr, abs(a.start_ms - b.start_ms), abs(a.end_ms - b.end_ms))
    for a, b in zip(score.keys, out.keys):
        terr = max(terr, *(abs(getattr(a, f) - getattr(b, f)) for f in klayer.FIELDS))
    dur = score.duration_ms / 1000
    n_syl = sum(1 for p in score.phonemes if chart.is_vowel(p.symbol))
    bits = 8 * sum(len(p) for p in pls)
    return {"seconds": round(dur, 1), "phonemes": len(score.phonemes), "keys": len(score.keys),
            "windows": len(wins), "k_bits_per_s": bits / dur, "bits_per_syllable": bits / max(1, n_syl),
            "syllables_per_s": syllables_per_second(score),
            "exact_phonemes": exact_ph, "exact_keys": exact_k, "max_time_error_ms": terr,
            "encode_x_realtime": dur / max(1e-9, t1 - t0), "decode_x_realtime": dur / max(1e-9, t2 - t1)}


def k_chunks(score, chunk_ms: int = 60000) -> list[tuple[float, float]]:
    """(syllables/s, bit/s) per chunk of programme, for the rate plot."""
    wins = klayer.split_score(score)
    sizes = [(w.t_ms, 8 * len(klayer.encode(w))) for w in wins]
    out = []
    for a in range(0, score.duration_ms, chunk_ms):
        ph = [p for p in score.phonemes if a <= p.start_ms < a + chunk_ms]
        if len(ph) < 50:
            continue
        bits = sum(b for t, b in sizes if a <= t < a + chunk_ms)
        sub = type(score)(phonemes=ph)
        out.append((syllables_per_second(sub), bits * 1000 / chunk_ms))
    return out


# --- loss ----------------------------------------------------------------------------------

def loss_run(outs, drop, seed: int) -> dict:
    rnd = random.Random(seed)
    keep = [o for o in outs if not drop(o, rnd)]
    r = reassembly.Reassembler()
    for o in keep:
        r.push(o.data, o.end_ms)
    r.score()
    rep = r.report
    n = sum(o.pkt.ptype == packet.T_K for o in outs)
    dropped = sum(o.pkt.ptype == packet.T_K for o in outs) - sum(o.pkt.ptype == packet.T_K for o in keep)
    return {"data_packets": n, "dropped": dropped, "dropped_all": len(outs) - len(keep), "good": rep.good,
            "repaired": rep.repaired, "repaired_in_time": rep.repaired - rep.repaired_late, "lost": rep.lost,
            "residual_loss_pct": 100.0 * rep.lost / max(1, n)}


def bursts(outs, burst_ms: int, every_ms: int, seed: int):
    rng = np.random.default_rng(seed)
    end = max(o.end_ms for o in outs)
    starts, t = [], 0
    while t < end:
        t += int(rng.exponential(every_ms))
        starts.append(t)
    st = np.array(starts)

    def hit(o, _rnd):
        i = np.searchsorted(st, o.end_ms)  # bursts starting before the packet ends
        return i > 0 and st[i - 1] + burst_ms > o.start_ms

    return hit


# --- fuzz -----------------------------------------------------------------------------------

def run_fuzz(n: int) -> dict:
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st
    seeds = fuzz.seed_packets()
    stats = {"inputs": 0, "max_ms": 0.0, "errors": [], "slowest": b""}
    batch = 100

    def timed(b: bytes) -> None:
        t = time.perf_counter()
        try:
            fuzz.one(b)
        except Exception as e:  # anything but StreamError escaping is a bug: record it
            if len(stats["errors"]) < 20:
                stats["errors"].append(f"{type(e).__name__}: {e} on {b[:40].hex()}")
        dt = 1000 * (time.perf_counter() - t)
        if dt > stats["max_ms"]:
            stats["max_ms"], stats["slowest"] = dt, b
        stats["inputs"] += 1

    common = dict(deadline=None, database=None, suppress_health_check=list(HealthCheck), derandomize=True)

    @settings(max_examples=max(1, int(0.70 * n) // batch), **common)
    @given(st.lists(st.binary(max_size=300), min_size=batch, max_size=batch))
    def raw(bs):
        for b in bs:
            timed(b)

    @settings(max_examples=max(1, int(0.25 * n) // batch), **common)
    @given(st.lists(st.tuples(st.integers(0, 7), st.integers(0, 3), st.binary(max_size=255)),
                    min_size=batch, max_size=batch))
    def framed(bs):
        for t, f, p in bs:
            timed(fuzz.framed(t, f, p))

    @settings(max_examples=max(1, int(0.05 * n) // batch), **common)
    @given(st.lists(st.tuples(st.integers(0, len(seeds) - 1),
                              st.lists(st.tuples(st.integers(0, 300), st.integers(0, 255)), min_size=1, max_size=6)),
                    min_size=batch, max_size=batch))
    def mutated(bs):
        for si, muts in bs:
            b = bytearray(seeds[si])
            for i, v in muts:
                b[i % len(b)] = v
            timed(fuzz.refresh_crc(bytes(b)))

    t0 = time.monotonic()
    for fn in (raw, framed, mutated):
        fn()
        log(f"fuzz {fn.__name__}: {stats['inputs']} inputs so far, {time.monotonic() - t0:.0f} s")
    # bounded allocation: peak traced memory per input over a sample of every kind
    rnd = random.Random(1)
    peak = 0
    tracemalloc.start()
    for i in range(3000):
        k = i % 3
        if k == 0:
            b = bytes(rnd.randrange(256) for _ in range(rnd.randrange(300)))
        elif k == 1:
            b = fuzz.framed(rnd.randrange(8), rnd.randrange(4), bytes(rnd.randrange(256) for _ in range(255)))
        else:
            bb = bytearray(rnd.choice(seeds))
            bb[rnd.randrange(len(bb))] = rnd.randrange(256)
            b = fuzz.refresh_crc(bytes(bb))
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        try:
            fuzz.one(b)
        except Exception:
            pass
        peak = max(peak, tracemalloc.get_traced_memory()[1] - base)
    tracemalloc.stop()
    # the slowest input once more, alone: a wall-clock outlier under load is not a slow input
    retimed = []
    for _ in range(3):
        t = time.perf_counter()
        try:
            fuzz.one(stats["slowest"])
        except Exception:
            pass
        retimed.append(1000 * (time.perf_counter() - t))
    return {"inputs": stats["inputs"], "seconds": round(time.monotonic() - t0, 1),
            "max_ms_per_input": round(stats["max_ms"], 2), "slowest_retimed_ms": round(min(retimed), 2),
            "slowest_input_hex": stats["slowest"][:300].hex(), "unexpected_exceptions": stats["errors"],
            "peak_alloc_bytes": peak, "alloc_bound_bytes": fuzz.MAX_ALLOC}


# --- P layer ---------------------------------------------------------------------------------

# --- main -----------------------------------------------------------------------------------

# --- the live decoder on a slotted carrier: joining, repairs in time (real capacity profile) -----

LIVE_S = 300 if QUICK else 900
#: the lock model: the modem decodes the first usable frame that starts this long after tuning in ...
LOCK_EPS_MS = 130
#: ... and misses it (locks one frame later) this often; calibrated on audiomark_lock.md (median
#: 1.57 s = 0.13 s + half a 0.96 s frame on average + one frame; about 5 % of starts beyond 2 s)
LOCK_MISS = 0.05
SOM_PIECES = ("som-pop", "som-ambient", "som-piano", "som-rock")
VIDEO_SLOT = (40, 32)        # a 25 fps picture: 32 bytes a frame (issue 9: 6.4 kbit/s)


def audio_slots(duration_ms: int) -> tuple[list, dict]:
    """Usable slots of the audio carrier over ``duration_ms``: the modem's capacity profile
    (``AudioModem.capacity``) of the speech-over-music bench pieces, one after the other, repeated."""
    from bench import bench_audiomark as ba
    from codec.audiomark import AudioModem
    from encoder.pipeline import Slot
    here = pathlib.Path(__file__).resolve().parent
    material = ba._material(here / "results" / "audiomark-material")
    m = AudioModem(ba.SR, ba.KEY)
    profs, info = [], {}
    for name in SOM_PIECES:
        c = m.capacity(material[name])
        profs.append((name, c))
        info[name] = {"usable": int(sum(c.usable)), "slots": len(c.usable), "mean_bps": round(c.mean_bps, 1)}
    slots, t0 = [], 0
    while t0 < duration_ms + 60000:
        for _name, c in profs:
            for s, u in zip(c.slot_starts, c.usable):
                if u:
                    a = t0 + s * 1000 // c.sample_rate
                    slots.append(Slot(a, t0 + (s + c.frame_samples) * 1000 // c.sample_rate, c.payload_bytes))
            t0 += c.duration_samples * 1000 // c.sample_rate
    cap = 8 * sum(s.capacity for s in slots) * 1000 / max(1, t0)
    info["_mean_bps"] = round(cap, 1)
    return slots, info


def _speech_of(score) -> list[tuple[int, int]]:
    grp: dict[int, list] = {}
    for p in score.phonemes:
        grp.setdefault(p.group, []).append(p)
    return [(v[0].start_ms, v[-1].end_ms) for v in grp.values()]


def lock_quantiles(measured: dict | None) -> list[tuple[float, float]] | None:
    """A quantile function (u, s) through the modem's measured lock (median, p95, max of
    ``audiomark.json``, the clean and AAC rows pooled), from one frame (0.96 s) at u = 0."""
    if not measured:
        return None
    rows = [v for v in measured.values() if isinstance(v, dict) and "median_s" in v]
    if not rows:
        return None
    med = float(np.mean([r["median_s"] for r in rows]))
    p95 = float(np.mean([r["p95_s"] for r in rows]))
    mx = float(max(r["max_s"] for r in rows))
    return [(0.0, min(0.96, med)), (0.5, med), (0.95, p95), (1.0, mx)]


def live_join(placed, slots, windows, speech, lock: bool, step_ms: int = 97, seed: int = 1,
              lock_q: list[tuple[float, float]] | None = None) -> dict:
    """A decoder tuning in at tau, every ``step_ms`` of speech: it decodes the carrier's frames from
    the first it locks on (``lock``: the modem's lock model; else the first slot starting at tau), and
    cues from the first K window it holds whole, at max(arrival, window time), provided that is
    before the window's end. A packet begun in a frame before the lock is lost to it."""
    starts = np.array([s.start_ms for s in slots])
    slot_ends = np.array([s.end_ms for s in slots])
    ends = sorted(w.t_ms for w in windows)
    wend = dict(zip(ends, ends[1:] + [ends[-1] + 3000]))
    data = sorted((p.first_slot, p.arrival_ms, p.out.window_ms) for p in placed
                  if p.arrival_ms is not None and p.out.pkt.ptype == packet.T_K)
    fs = np.array([d[0] for d in data])
    ready = np.array([max(a, t) if a < wend.get(t, t + 3000) else np.inf for _, a, t in data], float)
    best = np.minimum.accumulate(ready[::-1])[::-1] if len(ready) else ready
    sp = sorted(speech)
    sa, sb = np.array([a for a, _ in sp]), np.array([b for _, b in sp])
    cum = np.concatenate([[0], np.cumsum(sb - sa)])

    def speech_before(t):
        i = int(np.searchsorted(sa, t, "right"))
        return 0.0 if i == 0 else float(cum[i - 1] + min(t, sb[i - 1]) - sa[i - 1])

    rnd = random.Random(seed)
    wait, share, locks, missed, missed_share = [], [], [], [], []
    for a, b in sp:
        for tau in range(a, b, step_ms):
            if lock and lock_q:        # the measured lock: the first frame ending that long after tau
                u = rnd.random()
                d = float(np.interp(u, [q[0] for q in lock_q], [q[1] for q in lock_q])) * 1000
                i = int(np.searchsorted(slot_ends, tau + d - 480))      # the frame ending nearest then
                i = max(i, int(np.searchsorted(starts, tau)))               # ... and heard whole
            else:
                i = int(np.searchsorted(starts, tau + (LOCK_EPS_MS if lock else 0)))
                if lock and rnd.random() < LOCK_MISS:
                    i += 1
            if i >= len(slots):
                continue
            lam = slots[i].end_ms if lock else tau
            j = int(np.searchsorted(fs, i))
            if j >= len(best) or not np.isfinite(best[j]):
                continue
            c = float(best[j])
            wait.append(c - tau)
            share.append(c - lam)
            locks.append(lam - tau)
            missed.append(speech_before(c) - speech_before(tau))
            missed_share.append(speech_before(c) - speech_before(lam))

    def st(x):
        x = np.array(x, float)
        return (float(x.mean()), float(np.percentile(x, 95)), float(x.max())) if len(x) else (0.0, 0.0, 0.0)
    return {"joins": len(wait), "wait": st(wait), "stream_wait": st(share), "lock": st(locks),
            "speech_missed": st(missed), "stream_speech_missed": st(missed_share)}


def live_loss(placed, slots, mode: str, seed: int) -> dict:
    """Packets lost (``random``: 5 % of them; ``burst``: every frame a 300 ms burst overlaps, one burst
    every 10 s on average, each packet lost with any of its frames); reassembled in arrival order:
    for every K window whose first copy was lost, restored (by parity or a repeated copy) before its
    window's time, later, or never."""
    rnd = random.Random(seed)
    if mode == "random":
        lost_ids = {id(p) for p in placed if rnd.random() < 0.05}
    else:
        rng = np.random.default_rng(seed)
        end, t, st = slots[-1].end_ms, 0, []
        while t < end:
            t += int(rng.exponential(10000))
            st.append(t)
        st = np.array(st)
        bad = set()
        for k, s in enumerate(slots):
            i = int(np.searchsorted(st, s.end_ms))
            if i > 0 and st[i - 1] + 300 > s.start_ms:
                bad.add(k)
        lost_ids = {id(p) for p in placed if p.arrival_ms is not None
                    and any(k in bad for k in range(p.first_slot, p.last_slot + 1))}
    got = sorted((p for p in placed if p.arrival_ms is not None and id(p) not in lost_ids),
                 key=lambda p: p.arrival_ms)
    r = reassembly.Reassembler()
    avail: dict[int, int] = {}
    for p in got:
        for u, _ in r.push(p.out.data, p.arrival_ms):
            avail.setdefault(u, p.arrival_ms)
    firsts = sorted((p for p in placed if p.out.pkt.ptype == packet.T_K and not p.out.repeat),
                    key=lambda p: p.out.window_ms)
    n = len(firsts)
    dropped = [(i, p) for i, p in enumerate(firsts) if p.arrival_ms is None or id(p) in lost_ids]
    restored = [(i, p) for i, p in dropped if i in avail]
    in_time = sum(avail[i] <= p.out.window_ms for i, p in restored)
    return {"data_packets": n, "dropped": len(dropped), "restored": len(restored), "restored_in_time": in_time,
            "lost": len(dropped) - len(restored),
            "uncued_live": len(dropped) - in_time}


def live_configs():
    SC = scheduler.StreamConfig
    audio = [
        ("session 1 default: window 1250, FEC 8+2 after each group", SC(parity_spread=False), None),
        ("default: window 1250, FEC 8+2 spread", SC(), None),
        ("encoder window 2000, FEC 8+2 after each group (session 1)", SC(window_ms=2000, parity_spread=False), None),
        ("encoder window 2000, FEC 8+2 spread (encoder default)", SC(window_ms=2000), None),
        ("window 1250, no FEC", SC(fec_m=0), None),
        ("in-time FEC: window 1250, look-ahead 3000, 4+1, repair lead 0", SC(lookahead_ms=3000, fec_k=4, fec_m=1,
                                                                            repair_lead_ms=0), None),
        ("repeated K: window 3000, look-ahead 3000, copy due at the window, no RS",
         SC(window_ms=3000, lookahead_ms=3000, fec_m=0, repeat_lead_ms=0), None),
        ("repeated K: window 2000, look-ahead 2000, copy due at the window, no RS",
         SC(window_ms=2000, lookahead_ms=2000, fec_m=0, repeat_lead_ms=0), None),
        ("window 2000, look-ahead 4000, no RS, spare-byte K copies due at the window",
         SC(window_ms=2000, lookahead_ms=4000, fec_m=0), 0),
    ]
    return audio


def live_section(results_dir: pathlib.Path, plt=None) -> tuple[list[str], dict]:
    """Join and repair timing on the audio carrier's real capacity profile and placement, and on the
    video carrier. Writes stream_live.{md,csv,json,png}; returns the Markdown lines and the results."""
    from encoder.pipeline import Slot
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as td:
        srt = pathlib.Path(td) / "live.srt"
        subtitle_hour(LIVE_S, 17, srt)
        sc = real_pipeline_score(srt) or corpus.french_score(LIVE_S, seed=17, split="test")
    speech = _speech_of(sc)
    dur = sc.duration_ms / 1000
    a_slots, a_info = audio_slots(sc.duration_ms)
    log(f"live: {dur:.0f} s of programme, audio capacity {a_info['_mean_bps']} bit/s "
        "(" + ", ".join(f"{k} {v['mean_bps']}" for k, v in a_info.items() if not k.startswith("_")) + ")")
    carriers = {"audio": a_slots,
                "video": [Slot(i * VIDEO_SLOT[0], (i + 1) * VIDEO_SLOT[0], VIDEO_SLOT[1])
                          for i in range(sc.duration_ms // VIDEO_SLOT[0] + 2000)],
                "audio, 10x the bytes per frame (a bound)": [Slot(s.start_ms, s.end_ms, 10 * s.capacity)
                                                             for s in a_slots]}
    lock_meas = {}
    try:
        lock_meas = json.loads((results_dir / "audiomark.json").read_text())["lock"]
    except Exception:
        pass
    lock_q = lock_quantiles(lock_meas)
    rows = []
    runs = [("audio", name, cfg, rep) for name, cfg, rep in live_configs()]
    runs += [("audio, 10x the bytes per frame (a bound)", "repeated K: window 1250, copy due at the window",
              scheduler.StreamConfig(fec_m=0, repeat_lead_ms=0), None),
             ("video", "default: window 1250, FEC 8+2 spread", scheduler.StreamConfig(), None),
             ("video", "encoder window 2000, FEC 8+2 spread", scheduler.StreamConfig(window_ms=2000), None),
             ("video", "encoder window 2000, FEC 8+2 spread + spare-byte K copies due at the window",
              scheduler.StreamConfig(window_ms=2000), 0)]
    for carrier, name, cfg, rep in runs:
        slots = carriers[carrier]
        wins = klayer.split_score(sc, cfg.window_ms)
        outs = scheduler.protect(packet.T_K, scheduler.k_packets(wins), cfg)
        frames, placed = scheduler.place_slots(outs, slots, rep)    # the encoder's own placement
        sent = [p for p in placed if p.arrival_ms is not None]
        bits = 8 * sum(len(p.out.data) for p in sent) / dur
        cap = 8 * sum(s.capacity for s in slots if s.end_ms <= sc.duration_ms) / dur
        firsts = [p for p in placed if p.out.pkt.ptype == packet.T_K and not p.out.repeat]
        row = {"carrier": carrier, "setting": name, "bit_s": round(bits, 1), "load_pct": round(100 * bits / cap, 1),
               "k_copies": sum(p.out.repeat for p in placed),
               "late": sum(p.arrival_ms is None or p.arrival_ms > p.out.deadline_ms for p in firsts),
               "after_window_time": sum(p.arrival_ms is None or p.arrival_ms > p.out.window_ms for p in firsts)}
        lock = carrier.startswith("audio")
        j = live_join(placed, slots, wins, speech, lock)
        for k in ("wait", "stream_wait", "lock", "speech_missed", "stream_speech_missed"):
            for q, v in zip(("mean", "p95", "max"), j[k]):
                row[f"{k}_{q}_s"] = round(v / 1000, 2)
        if lock and lock_q:
            jm = live_join(placed, slots, wins, speech, lock, lock_q=lock_q)
            for k in ("lock", "speech_missed"):
                for q, v in zip(("mean", "p95", "max"), jm[k]):
                    row[f"mlock_{k}_{q}_s"] = round(v / 1000, 2)
        row["joins"] = j["joins"]
        for mode in ("random", "burst"):
            agg = None
            for seed in range(3 if QUICK else 5):
                x = live_loss(placed, slots, mode, seed)
                agg = x if agg is None else {k: agg[k] + x[k] for k in x}
            for k, v in agg.items():
                row[f"{mode}_{k}"] = v
            row[f"{mode}_in_time_pct"] = round(100 * agg["restored_in_time"] / max(1, agg["restored"]), 1)
            row[f"{mode}_uncued_pct"] = round(100 * agg["uncued_live"] / max(1, agg["data_packets"]), 2)
            row[f"{mode}_lost_pct"] = round(100 * agg["lost"] / max(1, agg["data_packets"]), 2)
        rows.append(row)
        log(f"live {carrier} | {name}: {bits:.0f} bit/s ({row['load_pct']} %), speech missed after tuning in "
            f"{row['speech_missed_mean_s']}/{row['speech_missed_p95_s']}/{row['speech_missed_max_s']} s "
            f"(stream's part {row['stream_speech_missed_mean_s']}/{row['stream_speech_missed_p95_s']}), "
            f"repairs in time {row['random_in_time_pct']} % / {row['burst_in_time_pct']} %")
    modem = "unknown"
    try:
        import subprocess
        root = pathlib.Path(__file__).resolve().parent.parent
        modem = subprocess.run(["git", "log", "-1", "--format=%h", "--", "codec/audiomark"], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.strip() or "unknown"
        if subprocess.run(["git", "diff", "--quiet", "--", "codec/audiomark"], cwd=root, timeout=10).returncode:
            modem += " (with uncommitted changes)"
    except Exception:
        pass
    res = {"modem_commit": modem, "programme_s": round(dur, 1), "syllables_per_s": round(syllables_per_second(sc), 2),
           "audio_capacity": a_info, "lock_model": {"eps_ms": LOCK_EPS_MS, "miss": LOCK_MISS},
           "lock_measured": lock_meas, "lock_quantiles": lock_q, "rows": rows, "seconds": round(time.monotonic() - t0, 1)}
    write_csv(results_dir / "stream_live.csv", rows)
    (results_dir / "stream_live.json").write_text(json.dumps(res, indent=1), encoding="utf-8")
    md = live_markdown(res)
    (results_dir / "stream_live.md").write_text("\n".join(md) + "\n", encoding="utf-8")
    if plt is not None:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for r in rows:
            mk = "o" if r["carrier"] == "audio" else ("s" if r["carrier"] == "video" else "^")
            ax.scatter(r["speech_missed_p95_s"], r["random_uncued_pct"], marker=mk)
            ax.annotate(r["setting"][:38], (r["speech_missed_p95_s"], r["random_uncued_pct"]), fontsize=5)
        ax.axvline(3.0, color="r", lw=0.8, ls="--")
        ax.set_xlabel("speech missed after tuning in, p95 (s, modem lock included on audio)")
        ax.set_ylabel("K windows uncued live at 5 % packet loss (%)")
        ax.set_title("Live decoder: joining against in-time repair (o audio, s video, ^ bound)", fontsize=9)
        fig.tight_layout()
        fig.savefig(results_dir / "stream_live.png", dpi=130)
        plt.close(fig)
    return md, res


def live_markdown(res: dict) -> list[str]:
    rows = res["rows"]
    lm = res.get("lock_measured") or {}
    meas = "; ".join(f"{k}: median {v['median_s']} s, p95 {v['p95_s']} s, max {v['max_s']} s" for k, v in lm.items())
    cap = res["audio_capacity"]
    md = ["## The live decoder: joining and repairs in time (slotted carriers)", "",
          f"{res['programme_s']:.0f} s of generated subtitles ({res['syllables_per_s']} syllables/s), encoder "
          f"timing. Audio carrier (modem of commit {res.get('modem_commit')}): the modem's capacity profile (`AudioModem.capacity`) of the four speech-over-"
          f"music bench pieces in turn ({cap['_mean_bps']} bit/s on average, quiet slots carrying nothing: "
          + ", ".join(f"{k} {v['mean_bps']}" for k, v in cap.items() if not k.startswith("_")) +
          "), packets placed by the encoder's own rule (`scheduler.place_slots`). Video carrier: 32 bytes every 40 ms.", "",
          f"Joining: a decoder tunes in every 97 ms of speech. On audio it decodes frames from the first it "
          f"locks on — lock model: the first usable frame starting {res['lock_model']['eps_ms']} ms after "
          f"tuning in, {100 * res['lock_model']['miss']:.0f} % of the time the next one (modelled lock below; "
          f"measured, `audiomark_lock.md`: {meas or 'n/a'}); a packet begun before that frame is lost to "
          "it. It cues from the first K window it holds whole (at max(arrival, window time), before the "
          "window's end). 'Speech missed' counts speech only (a wait across a pause is not missed cueing); "
          "'wait' is wall clock. 'Stream' columns start at the lock (the stream's part alone).", ""]
    md.append(md_table(rows, ["carrier", "setting", "bit_s", "load_pct", "lock_mean_s", "lock_p95_s",
                              "speech_missed_mean_s", "speech_missed_p95_s", "speech_missed_max_s",
                              "stream_speech_missed_mean_s", "stream_speech_missed_p95_s",
                              "stream_speech_missed_max_s", "wait_mean_s", "wait_p95_s", "stream_wait_mean_s"], fmt=_cell))
    lq = res.get("lock_quantiles") or []
    md += ["", "The same joins with the lock drawn from the modem's measured lock instead (quantile function "
           "through " + ", ".join(f"({u:g}, {v:.2f} s)" for u, v in lq) + "; the decoder starts from the usable "
           "frame ending nearest that moment, heard whole):", ""]
    md.append(md_table([r for r in rows if "mlock_lock_mean_s" in r],
                       ["carrier", "setting", "mlock_lock_mean_s", "mlock_lock_p95_s", "mlock_lock_max_s",
                        "mlock_speech_missed_mean_s", "mlock_speech_missed_p95_s", "mlock_speech_missed_max_s"], fmt=_cell))
    md += ["", "Loss on the same placements, live: 5 % of packets dropped at random, or every frame a 300 ms "
           "burst overlaps (one burst per 10 s on average; a packet is lost with any of its frames); "
           f"sums over {3 if QUICK else 5} seeds. 'restored' = K windows whose first copy was lost and that the "
           "FEC (or a repeated copy) gave back; 'in time' = before the window's programme time; 'uncued live' "
           "= lost or restored too late, in % of the K windows.", ""]
    lrows = []
    for r in rows:
        for mode, cond in (("random", "5 % random"), ("burst", "300 ms bursts, one per 10 s")):
            lrows.append({"carrier": r["carrier"], "setting": r["setting"], "condition": cond,
                          "data_packets": r[f"{mode}_data_packets"], "dropped": r[f"{mode}_dropped"],
                          "restored": r[f"{mode}_restored"], "restored_in_time": r[f"{mode}_restored_in_time"],
                          "in_time_pct": r[f"{mode}_in_time_pct"], "lost_pct": r[f"{mode}_lost_pct"],
                          "uncued_live_pct": r[f"{mode}_uncued_pct"]})
    md.append(md_table(lrows, ["carrier", "setting", "condition", "data_packets", "dropped", "restored",
                               "restored_in_time", "in_time_pct", "lost_pct", "uncued_live_pct"], fmt=_cell))
    md += ["", "Plot: `stream_live.png`; every figure: `stream_live.csv`, `stream_live.json`.", ""]
    return md


def _cell(v) -> str:
    return f"{v:.1f}" if isinstance(v, float) else cell(v)


def main(results_dir: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results_dir = pathlib.Path(results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    res: dict = {"quick": QUICK}
    md = ["# Stream benchmark", "", f"`python -m bench stream` ({'quick run' if QUICK else 'full run'}). "
          f"Carriers modelled at {AUDIO_BPS} bit/s (audio) and {VIDEO_BPS} bit/s (video).", ""]

    # --- material
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as td:
        srt = pathlib.Path(td) / "hour.srt"
        subtitle_hour(HOUR_S, 31, srt)
        hour_real = real_pipeline_score(srt)
    log(f"material: generated subtitles scored in {time.monotonic() - t0:.0f} s")
    hour_syn = corpus.french_score(HOUR_S, seed=41, split="test")
    hour_att = corpus.french_score(HOUR_S // 6, seed=42, split="test", timing="attina")
    samples = []
    here = pathlib.Path(__file__).resolve().parent.parent / "samples"
    for p in sorted(here.glob("*.srt")):
        sc = real_pipeline_score(p)
        if sc is not None:
            samples.append((p.name, sc))

    # --- K layer
    krows = []
    for name, sc in ([("generated subtitles, encoder timing (duration model)", hour_real)] if hour_real else []) + \
            [("generated subtitles, noisy synthetic timing, gibert2005", hour_syn),
             ("generated subtitles, noisy synthetic timing, attina", hour_att)] + \
            [(f"sample {n} (encoder timing)", s) for n, s in samples]:
        r = k_round_trip(sc)
        r["material"] = name
        krows.append(r)
        log(f"K {name}: {r['k_bits_per_s']:.1f} bit/s at {r['syllables_per_s']:.2f} syl/s, "
            f"exact {r['exact_keys'] and r['exact_phonemes']}, max time error {r['max_time_error_ms']} ms")
    res["k_layer"] = krows
    write_csv(results_dir / "stream_k.csv", krows)
    md += ["## K layer: bit rate and round trip", "",
           "Payload bits of the K packets over programme time (pauses and gaps included); "
           "round trip score -> packets -> score.", ""]
    md.append(md_table(krows, ["material", "seconds", "syllables_per_s", "k_bits_per_s", "bits_per_syllable",
                               "exact_keys", "exact_phonemes", "max_time_error_ms", "encode_x_realtime"], fmt=_cell))
    md.append("")

    # rate against syllable rate
    pts = k_chunks(hour_real or hour_syn)
    fast = corpus.french_score(min(HOUR_S, 900), seed=43, split="test", syl_rate=(6.5, 8.0))
    slow = corpus.french_score(min(HOUR_S, 900), seed=44, split="test", syl_rate=(3.0, 4.5))
    pts_syn = k_chunks(hour_syn) + k_chunks(fast) + k_chunks(slow)
    fig, ax = plt.subplots(figsize=(6, 4))
    if hour_real:
        ax.scatter(*zip(*pts), s=12, label="encoder timing (duration model)")
    ax.scatter(*zip(*pts_syn), s=12, marker="x", label="noisy synthetic timing, 3-8 syl/s")
    ax.axhline(100, color="r", lw=0.8, ls="--", label="100 bit/s target")
    ax.set_xlabel("syllables per second (per minute of programme)")
    ax.set_ylabel("K layer payload (bit/s)")
    ax.legend(fontsize=8)
    ax.set_title("K layer bit rate against speaking rate")
    fig.tight_layout()
    fig.savefig(results_dir / "stream_k_rate.png", dpi=120)
    plt.close(fig)

    # --- on-air rate, MAC cost, loss, bursts
    src = hour_real or hour_syn
    part = type(src)(timing=src.timing, duration_ms=min(src.duration_ms, 900000),
                     phonemes=[p for p in src.phonemes if p.end_ms < 900000],
                     keys=[k for k in src.keys if max(k.shape_offset_ms, k.placement_offset_ms) < 900000
                           and (k.first_phoneme < 0 or src.phonemes[k.first_phoneme].end_ms < 900000)],
                     events=[e for e in src.events if e.end_ms < 900000])
    dur = part.duration_ms / 1000
    configs = [(8, 2, 1), (8, 1, 2), (4, 1, 1), (8, 0, 1)]
    air, lrows = [], []
    key = b"bench-broadcaster-key-0123456789"
    for k, m, D in configs:
        for carrier, bps in (("audio", AUDIO_BPS), ("video", VIDEO_BPS)):
            cfg = scheduler.StreamConfig(fec_k=k, fec_m=m, interleave=D)
            outs = scheduler.build(part, cfg, bps)
            bits = {t: 8 * sum(len(o.data) for o in outs if o.pkt.ptype == t) / dur for t in packet.TYPE_NAMES}
            mac_outs = scheduler.build(part, scheduler.StreamConfig(fec_k=k, fec_m=m, interleave=D, mac_key=key), bps)
            mac_bits = 8 * sum(len(o.data) for o in mac_outs) / dur - sum(bits.values())
            if carrier == "audio":
                air.append({"fec": f"{k}+{m}, interleave {D}", "k_packets_bit_s": bits[packet.T_K],
                            "parity_bit_s": bits[packet.T_PARITY], "total_bit_s": sum(bits.values()),
                            "mac_extra_bit_s": mac_bits,
                            "late_packets_audio": sum(o.late for o in outs)})
            for cond, drop in (("5 % random", lambda o, rnd: rnd.random() < 0.05),
                               ("300 ms bursts, one per 10 s", None)):
                reps = []
                for seed in range(3 if QUICK else 5):
                    d = drop if drop is not None else bursts(outs, 300, 10000, seed)
                    reps.append(loss_run(outs, d, seed))
                row = {"fec": f"{k}+{m}, interleave {D}", "carrier": f"{carrier} {bps} bit/s", "condition": cond}
                for f in ("data_packets", "dropped", "dropped_all", "good", "repaired", "repaired_in_time", "lost"):
                    row[f] = int(sum(r[f] for r in reps))
                row["residual_loss_pct"] = 100.0 * row["lost"] / max(1, row["data_packets"])
                row["dropped_pct"] = 100.0 * row["dropped"] / max(1, row["data_packets"])
                lrows.append(row)
                log(f"loss {row['fec']} {carrier} {cond}: dropped {row['dropped_pct']:.1f} % -> lost "
                    f"{row['residual_loss_pct']:.2f} %, repaired {row['repaired']} ({row['repaired_in_time']} in time)")
    res["on_air"] = air
    res["loss"] = lrows
    write_csv(results_dir / "stream_air.csv", air)
    write_csv(results_dir / "stream_loss.csv", lrows)
    md += ["## On air (first 15 min of the generated subtitles)", "",
           "Packets: 7 bytes of header and CRC each; parity packets carry RS parity over each FEC group; "
           "the MAC (BLAKE2b, 8-byte tag) rides in the parity packets (in a MAC packet without FEC).", ""]
    md.append(md_table(air, ["fec", "k_packets_bit_s", "parity_bit_s", "total_bit_s", "mac_extra_bit_s",
                             "late_packets_audio"], fmt=_cell))
    md += ["", "## Packet loss and bursts", "",
           "Data packets dropped (random, or every packet a 300 ms burst overlaps on the carrier), what the "
           "FEC restored (and how many before their window's time), and what was lost and reported. "
           f"Sums over {3 if QUICK else 5} seeds.", ""]
    md.append(md_table(lrows, ["fec", "carrier", "condition", "data_packets", "dropped_pct", "repaired",
                               "repaired_in_time", "lost", "residual_loss_pct"], fmt=_cell))
    md.append("")
    fig, ax = plt.subplots(figsize=(7, 4))
    labels = [f"{r['fec']}\n{r['carrier'].split()[0]}, {r['condition'].split(',')[0]}" for r in lrows]
    ax.bar(range(len(lrows)), [r["dropped_pct"] for r in lrows], label="dropped", color="#bbb")
    ax.bar(range(len(lrows)), [r["residual_loss_pct"] for r in lrows], label="lost after FEC", color="#c33")
    ax.set_xticks(range(len(lrows)))
    ax.set_xticklabels(labels, rotation=90, fontsize=6)
    ax.set_ylabel("% of K data packets")
    ax.legend()
    fig.tight_layout()
    fig.savefig(results_dir / "stream_loss.png", dpi=120)
    plt.close(fig)

    # --- join time
    speech = []
    grp: dict[int, list] = {}
    for p in part.phonemes:
        grp.setdefault(p.group, []).append(p)
    speech = [(v[0].start_ms, v[-1].end_ms) for v in grp.values()]
    jrows = []
    for bps in (AUDIO_BPS, 300, 400, 1000, VIDEO_BPS):
        j = scheduler.join_times(scheduler.build(part, scheduler.StreamConfig(), bps), speech)
        jrows.append({"carrier_bit_s": bps, "wait_mean_ms": j.mean_ms, "wait_p95_ms": j.p95_ms,
                      "speech_missed_mean_ms": j.speech_missed_mean_ms,
                      "speech_missed_p95_ms": j.speech_missed_p95_ms,
                      "speech_missed_max_ms": j.speech_missed_max_ms, "joins": j.n})
    res["join"] = jrows
    write_csv(results_dir / "stream_join.csv", jrows)
    md += ["## Joining mid-stream", "",
           f"Default settings (window {klayer.DEFAULT_WINDOW_MS} ms, look-ahead 1000 ms, FEC 8+2) on a "
           "constant-rate carrier, no modem lock (the slotted carriers with the lock: next section). A decoder "
           "joins at a random moment of speech and cues from the first window it receives whole; "
           "'speech missed' is the speech time until then (pauses not counted).", ""]
    md.append(md_table(jrows, ["carrier_bit_s", "wait_mean_ms", "wait_p95_ms", "speech_missed_mean_ms",
                               "speech_missed_p95_ms", "speech_missed_max_ms"], fmt=_cell))
    md.append("")

    # --- the live decoder on slotted carriers (real audio capacity profile, modem lock)
    lmd, lres = live_section(results_dir, plt)
    res["live"] = lres
    md += lmd

    md += ["The P layer's rate-distortion is `python -m bench stream_p` (`stream_p.md`).", ""]

    # --- fuzz
    log(f"fuzz: {FUZZ_N} inputs")
    fz = run_fuzz(FUZZ_N)
    res["fuzz"] = fz
    md += ["## Parser fuzz", "",
           f"{fz['inputs']} inputs (hypothesis: 70 % any bytes, 25 % well-framed packets with any payload, "
           f"5 % mutated real packets with their CRC fixed) in {fz['seconds']} s; "
           f"slowest input {fz['max_ms_per_input']} ms wall clock on a shared machine "
           f"({fz['slowest_retimed_ms']} ms when run again alone); peak allocation per input {fz['peak_alloc_bytes']} bytes "
           f"(bound {fz['alloc_bound_bytes']}); exceptions other than StreamError: "
           f"{len(fz['unexpected_exceptions'])}.", ""]
    for e in fz["unexpected_exceptions"]:
        md.append(f"- {e}")

    (results_dir / "stream.json").write_text(json.dumps(res, indent=1, default=str), encoding="utf-8")
    (results_dir / "stream.md").write_text("\n".join(md) + "\n", encoding="utf-8")
    log(f"wrote {results_dir / 'stream.md'}")


if __name__ == "__main__":
    import sys
    here = pathlib.Path(__file__).resolve().parent / "results"
    if sys.argv[1:] == ["live"]:           # the live-decoder section alone: python -m bench.bench_stream live
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        live_section(here, plt)
    else:
        main(here)
