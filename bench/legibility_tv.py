"""Legibility of the cuer as viewers see it: held-out programmes at TV tempo, broadcast, decoded, read back.

    python -m bench.bench_render --legibility            (this, on the held-out programmes)
    python -m bench.bench_render --legibility --tuning   (the same on the tuning programmes)

What is measured, step by step (every step is the product's own command):

1. Material (``make_material``): French speech by espeak-ng at TV tempo
   (rates 175-200 words per minute: about the duration model's 5.9 syllables
   per second while speaking) over a generated music bed, on a moving textured
   1280x720 picture at 25 fps, with its SRT (times off by up to +-400 ms, cues
   merged). The *held-out* programmes use voices and texts that nothing was
   tuned on (``HELDOUT``); the *tuning* programmes (``TUNING``) others. No
   voice is the aligner's reference (``encoder.align.REFERENCE_VOICES``).
2. ``cuecast encode --carriers audio,video`` (the timing aligned on the
   programme's audio), then the whole marked file transcoded by ffmpeg as a
   broadcaster would: libx264 at 2 Mbit/s and at 1 Mbit/s, AAC 128k.
3. ``cuecast decode`` at the default corner and size (``--score`` keeps the
   decoded score), which draws the cuer into the picture and re-encodes it
   like its input.
4. At each speech key's shape target and placement target (the decoded
   score's times), the frame on screen is taken from the decoded programme,
   the cuer's box cut out (``report.overlay.placement``, plus a margin), and
   read by the independent detector (``bench/legibility_detect.py``:
   mediapipe 0.10.21 hands + face mesh in its own venv, a classifier from the
   chart whose thresholds were set on still renders only; it never sees the
   models, the score or this motion). Its lips reading (the inner-lip gap
   and the mouth's width, in eye-corner distances) is taken at the middle of
   every phoneme of [p b m], of the close vowels [i y u] and of the rounded
   [u o y] and spread [i e a] vowels.

Figures: shapes right at the shape targets, placements right at the
placement targets (over every speech key), confusions, the best frame
within +-80 ms (``--window``), and the lips: the share of bilabials whose
gap is below the gap of every close vowel of the same programme, and the
AUC close vowel vs bilabial.
"""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
PY = sys.executable
SR = 48000
FPS = 25
SIZE = (1280, 720)
BITRATES = ("2M", "1M")
#: frames read around each target by ``window`` (25 fps: +-2 frames = +-80 ms)
WINDOW_FRAMES = 2
#: the box read is the overlay's plus this share of its size on each side (the detector sees some programme)
BOX_MARGIN = 0.06
BILABIALS = ("p", "b", "m")
CLOSE_VOWELS = ("i", "y", "u")
ROUNDED = ("u", "o", "y")
SPREAD = ("i", "e", "a")


@dataclass(frozen=True)
class Set:
    """A set of programmes: voices, texts (``lab.stream.corpus.sentences`` split and seed), seeds."""
    name: str
    voices: tuple[str, ...]
    split: str
    text_seed: int
    seeds: tuple[int, ...]
    duration_s: int = 40


#: nothing is tuned on these (voices, texts and seeds apart from TUNING's)
HELDOUT = Set("heldout", ("fr+f4", "fr-ch+f1", "fr-be+f3", "fr+m2", "fr+m6"), "test", 211, (301, 302, 303))
#: what drawing and motion may be tuned on
TUNING = Set("tuning", ("fr+f2", "fr-be+m3", "fr+m5", "fr-ch+m7", "fr-be+f5"), "train", 17, (101, 102))
SETS = {s.name: s for s in (HELDOUT, TUNING)}


# --------------------------------------------------------------------------
# material

@dataclass
class Material:
    name: str
    media: str
    srt: str
    duration_ms: int
    voices: list[str]
    syllables_per_s: float
    utterances: int


def _speech(seed: int, s: Set) -> tuple[np.ndarray, list]:
    """A speech track at TV tempo and its utterances (timed.Utterance), sentences of the set's texts."""
    from lab.stream import corpus
    from cuecast.material.timed import Utterance
    from encoder import speech
    rng = np.random.default_rng(seed)
    texts = corpus.sentences(40, s.text_seed + seed, s.split)
    n = s.duration_s * SR
    track = np.zeros(n, np.float32)
    utts, pos, k = [], int(rng.uniform(0.8, 1.5) * SR), 0
    while k < len(texts):
        voice = s.voices[int(rng.integers(len(s.voices)))]
        rate = int(rng.integers(175, 201))
        sp = speech.synthesize(texts[k], voice=voice, rate=rate, pitch=int(rng.integers(30, 70)), sample_rate=SR)
        k += 1
        ph = sp.spoken()
        if not ph:
            continue
        a0, b0 = ph[0][1], ph[-1][2]
        x = sp.samples[a0:b0]
        if pos + len(x) > n - SR:
            break
        track[pos:pos + len(x)] += x
        phon = [(sym, (pos + a - a0) * 1000 // SR, (pos + b - a0) * 1000 // SR) for sym, a, b in ph]
        utts.append(Utterance(texts[k - 1], voice, rate, phon[0][1], phon[-1][2], phon))
        pos += len(x) + int(rng.uniform(0.4, 1.6) * SR)
    return track, utts


def make_material(folder: pathlib.Path, s: Set, seed: int) -> Material:
    """Write ``<set>-<seed>.mp4`` and ``.srt`` into folder (skipped when there)."""
    from cuecast.material import programmes as P
    from cuecast.material import timed
    name = f"{s.name}-{seed}"
    media, srt, meta = folder / f"{name}.mp4", folder / f"{name}.srt", folder / f"{name}.json"
    if media.is_file() and srt.is_file() and meta.is_file():
        return Material(**json.loads(meta.read_text()))
    rng = np.random.default_rng(seed + 7)
    track, utts = _speech(seed, s)
    active = np.concatenate([track[u.start_ms * SR // 1000:u.end_ms * SR // 1000] for u in utts])
    track *= 10 ** (-23 / 20) / (float(np.sqrt(np.mean(active.astype(np.float64) ** 2))) + 1e-9)
    bed = timed.music_bed(len(track), rng, SR)
    bed *= 10 ** (-23 / 20) / (float(np.sqrt(np.mean(bed.astype(np.float64) ** 2))) + 1e-9) / 10 ** (14 / 20)
    mix = np.clip(track + bed, -1, 1).astype(np.float32)
    cues = timed.make_cues(utts, rng, 400, 0.3, 0.0, s.duration_s * 1000)
    prog = timed.Programme(mix, SR, utts, cues, "music", 14.0)
    srt.write_text(prog.srt(), encoding="utf-8")
    pic = P.Programme(name=name, title=name, description="legibility", duration_ms=s.duration_s * 1000, lines=(),
                      seed=seed, palette=((30, 45, 80), (150, 130, 110)))
    P.encode_programme(media, P.pictures(pic, [], SIZE, FPS), SIZE, FPS, [np.stack([mix, mix], 1)], SR,
                       video_bitrate="6M")
    vowels = sum(sym in _VOWELS for u in utts for sym, _, _ in u.phonemes)
    speaking = sum(u.end_ms - u.start_ms for u in utts) / 1000
    m = Material(name, str(media), str(srt), s.duration_s * 1000, sorted({u.voice for u in utts}),
                 round(vowels / speaking, 2), len(utts))
    meta.write_text(json.dumps(asdict(m)))
    return m


_VOWELS = set("a e i o u y ɛ ɔ ø œ ə ɑ̃ ɔ̃ ɛ̃ œ̃".split())


# --------------------------------------------------------------------------
# the chain: encode, transcode, decode

def _cli(args: list[str]) -> dict:
    r = subprocess.run([PY, "-m", "cuecast.cli", "-q", *args, "--json"], capture_output=True, text=True,
                       cwd=str(ROOT))
    if r.returncode != 0:
        raise RuntimeError(f"cuecast {' '.join(args)}: {r.stderr.strip()[-800:]}")
    return json.loads(r.stdout)


def _ffmpeg(*args) -> None:
    from codec.media import ffmpeg_exe
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", *args], check=True)


def chain(m: Material, work: pathlib.Path, bitrates=BITRATES, decode_args=()) -> dict:
    """encode -> transcode at each bitrate -> decode; {bitrate: {"cued", "score", "placement"}} (cached)."""
    marked = work / f"{m.name}.cs.mp4"
    if not marked.is_file():
        _cli(["encode", m.media, "--subs", m.srt, "-o", str(marked), "--carriers", "audio,video",
              "--score", str(work / f"{m.name}.sent.json")])
    out = {}
    for br in bitrates:
        tx = work / f"{m.name}.{br}.mp4"
        if not tx.is_file():
            _ffmpeg("-i", str(marked), "-map", "0:v:0", "-map", "0:a:0", "-c:v", "libx264", "-b:v", br,
                    "-maxrate", br, "-bufsize", br, "-preset", "veryfast", "-c:a", "aac", "-b:a", "128k", str(tx))
        cued, got = work / f"{m.name}.{br}.cued.mp4", work / f"{m.name}.{br}.got.json"
        rep_p = work / f"{m.name}.{br}.decode.json"
        if not (cued.is_file() and rep_p.is_file()):
            rep = _cli(["decode", str(tx), "-o", str(cued), "--score", str(got), *decode_args])
            rep_p.write_text(json.dumps(rep))
        rep = json.loads(rep_p.read_text())
        out[br] = {"cued": str(cued), "score": str(got), "placement": rep["overlay"]["placement"],
                   "cuer_from": rep["cuer_from"], "render_fps": rep["overlay"].get("render_fps")}
    return out


# --------------------------------------------------------------------------
# what to read, and the frames

@dataclass
class Target:
    key: int
    shape: int
    placement: int
    kind: str
    shape_ms: int
    placement_ms: int


def targets(score) -> list[Target]:
    return [Target(i, k.shape, k.placement, k.kind, k.shape_target_ms, k.placement_target_ms)
            for i, k in enumerate(score.keys) if k.kind != "rest"]


def lip_times(score) -> list[tuple[str, int]]:
    from codec import chart
    out = []
    for p in score.phonemes:
        s = chart.normalize(p.symbol)
        if s in BILABIALS + CLOSE_VOWELS + ROUNDED + SPREAD:
            out.append((s, (p.start_ms + p.end_ms) // 2))
    return out


def frames_at(video: str, times_ms: dict[str, int], box: dict, folder: pathlib.Path) -> dict[str, str]:
    """Crops of the frame on screen at each time (the last frame shown at or before it) -> PNG paths.

    times_ms: {id: programme ms}; ids on the same frame share its file. Programme time is the
    audio's clock (``decoder.pipeline``)."""
    import av
    from PIL import Image
    want = sorted((t, i) for i, t in times_ms.items())
    mx, my = int(round(box["width"] * BOX_MARGIN)), int(round(box["height"] * BOX_MARGIN))
    paths: dict[str, str] = {}
    with av.open(video) as c:
        vs = c.streams.video[0]
        au = c.streams.audio[0] if c.streams.audio else None
        a0 = float(au.start_time * au.time_base) if au is not None and au.start_time is not None else 0.0
        j, prev, k = 0, None, -1

        def take(img, k):
            p = folder / f"f{k:05d}.png"
            if not p.is_file():
                Image.fromarray(img).save(p)
            return str(p)
        for k, f in enumerate(c.decode(vs)):
            t = (float(f.pts * vs.time_base) - a0) * 1000.0
            while j < len(want) and want[j][0] < t - 0.5 and prev is not None:
                paths[want[j][1]] = take(prev, k - 1)
                j += 1
            if j >= len(want):
                break
            img = f.to_ndarray(format="rgb24")
            h, w = img.shape[:2]
            x0, y0 = max(0, box["x"] - mx), max(0, box["y"] - my)
            x1, y1 = min(w, box["x"] + box["width"] + mx), min(h, box["y"] + box["height"] + my)
            prev = img[y0:y1, x0:x1]
        while j < len(want) and prev is not None:
            paths[want[j][1]] = take(prev, k)
            j += 1
    return paths


# --------------------------------------------------------------------------
# reading and figures

def detect(items: list[dict], py: str, folder: pathlib.Path) -> dict[str, dict]:
    man, out = folder / "manifest.json", folder / "out.json"
    json.dump({"images": items}, open(man, "w"))
    subprocess.run([py, str(HERE / "legibility_detect.py"), str(man), str(out)], check=True,
                   capture_output=True, timeout=7200)
    return {r["id"]: r for r in json.load(open(out))["results"]}


@dataclass
class Reading:
    """What the detector read in one decoded programme."""
    programme: str
    bitrate: str
    targets: list[dict] = field(default_factory=list)     # per speech key: drawn and read
    lips: list[dict] = field(default_factory=list)        # per phoneme read: symbol, gap, width


def read_programme(name: str, run: dict, py: str, folder: pathlib.Path, window: bool = False) -> Reading:
    from codec.score import Score
    score = Score.load(run["score"])
    tg = targets(score)
    lips = lip_times(score)
    step = 1000 // FPS
    offs = range(-WINDOW_FRAMES, WINDOW_FRAMES + 1) if window else (0,)
    times = {}
    for t in tg:
        for o in offs:
            times[f"k{t.key}s{o:+d}"] = t.shape_ms + o * step
            times[f"k{t.key}p{o:+d}"] = t.placement_ms + o * step
    for j, (_sym, ms) in enumerate(lips):
        times[f"l{j}"] = ms
    sub = folder / f"{name}-{run['bitrate']}"
    if sub.exists():
        import shutil
        shutil.rmtree(sub)
    sub.mkdir(parents=True)
    paths = frames_at(run["cued"], times, run["placement"], sub)
    files = sorted(set(paths.values()))
    read = detect([{"id": p, "path": p} for p in files], py, sub)
    got = {i: read[p] for i, p in paths.items()}
    r = Reading(name, run["bitrate"])
    for t in tg:
        row = {"key": t.key, "shape": t.shape, "placement": t.placement, "kind": t.kind,
               "shape_ms": t.shape_ms, "placement_ms": t.placement_ms}
        gs, gp = got.get(f"k{t.key}s+0", {}), got.get(f"k{t.key}p+0", {})
        row.update(shape_read=gs.get("shape"), placement_read=gp.get("placement"),
                   hand_found=bool(gs.get("hand_found")))
        if window:
            row["shape_any"] = any(got.get(f"k{t.key}s{o:+d}", {}).get("shape") == t.shape for o in offs)
            row["placement_any"] = any(got.get(f"k{t.key}p{o:+d}", {}).get("placement") == t.placement
                                       for o in offs)
        r.targets.append(row)
    for j, (sym, ms) in enumerate(lips):
        g = got.get(f"l{j}", {})
        if g.get("lips"):
            r.lips.append({"symbol": sym, "ms": ms, **g["lips"]})
    return r


def _auc(neg: list[float], pos: list[float]) -> float | None:
    """P(a value of `neg` > a value of `pos`) (ties half): 1 = every bilabial below every close vowel."""
    if not neg or not pos:
        return None
    a, b = np.asarray(neg)[:, None], np.asarray(pos)[None, :]
    return float(np.mean((a > b) + 0.5 * (a == b)))


def lip_figures(readings: list[Reading]) -> dict:
    closed_below, n_bil, round_auc = 0, 0, []
    allc, allb = [], []
    for r in readings:
        cl = [x["gap"] for x in r.lips if x["symbol"] in CLOSE_VOWELS]
        bl = [x["gap"] for x in r.lips if x["symbol"] in BILABIALS]
        allc += cl
        allb += bl
        if cl:
            m = min(cl)
            closed_below += sum(g < m for g in bl)
            n_bil += len(bl)
        rw = [x["width"] for x in r.lips if x["symbol"] in ROUNDED]
        sw = [x["width"] for x in r.lips if x["symbol"] in SPREAD]
        if rw and sw:
            round_auc.append(_auc(sw, rw))
    return {"bilabials": n_bil, "below_every_close_vowel": closed_below,
            "below_every_close_vowel_share": round(closed_below / n_bil, 4) if n_bil else None,
            "auc_close_vowel_vs_bilabial": round(_auc(allc, allb), 3) if allb and allc else None,
            "gap_bilabial_median": round(float(np.median(allb)), 4) if allb else None,
            "gap_close_vowel_median": round(float(np.median(allc)), 4) if allc else None,
            "auc_spread_vs_rounded_width": round(float(np.mean(round_auc)), 3) if round_auc else None}


def figures(readings: list[Reading]) -> dict:
    rows = [t for r in readings for t in r.targets]
    n = len(rows)
    out = {"keys": n, "programmes": len(readings),
           "shape_ok": sum(t["shape_read"] == t["shape"] for t in rows),
           "placement_ok": sum(t["placement_read"] == t["placement"] for t in rows),
           "hand_found": sum(t["hand_found"] for t in rows)}
    out["shape_share"] = round(out["shape_ok"] / n, 4) if n else None
    out["placement_share"] = round(out["placement_ok"] / n, 4) if n else None
    if rows and "shape_any" in rows[0]:
        out["shape_within_80ms"] = round(sum(t["shape_any"] for t in rows) / n, 4)
        out["placement_within_80ms"] = round(sum(t["placement_any"] for t in rows) / n, 4)
    conf_s = np.zeros((8, 9), int)
    conf_p = np.zeros((5, 6), int)
    for t in rows:
        conf_s[t["shape"] - 1, (t["shape_read"] or 9) - 1] += 1
        conf_p[t["placement"] - 1, (t["placement_read"] or 6) - 1] += 1
    out["confusion_shapes"] = conf_s.tolist()
    out["confusion_placements"] = conf_p.tolist()
    per_shape = {}
    for s in range(1, 9):
        rr = [t for t in rows if t["shape"] == s]
        per_shape[s] = [sum(t["shape_read"] == s for t in rr), len(rr)]
    out["per_shape"] = per_shape
    out["lips"] = lip_figures(readings)
    return out


def run(results: pathlib.Path, s: Set = HELDOUT, bitrates=BITRATES, window: bool = False,
        work: pathlib.Path | None = None, tag: str = "", decode_args=(), reuse: bool = False) -> dict | None:
    """The whole measurement on one set; writes ``legibility_tv[_tag].{md,json}`` under results."""
    from bench.bench_render import detector_python
    py = detector_python()
    if py is None:
        (results / "legibility_tv.md").write_text("skipped: no mediapipe environment (bench/legibility_env.sh)\n")
        return None
    work = work or (results / "legibility-work" / s.name)
    work.mkdir(parents=True, exist_ok=True)
    runs_dir = work / (tag or "current")
    if runs_dir.exists() and not reuse:          # encoded and decoded by this code, not an earlier one
        import shutil
        shutil.rmtree(runs_dir)
    runs_dir.mkdir(exist_ok=True)
    t0 = time.monotonic()
    mats = []
    for seed in s.seeds:
        print(f"  material {s.name}-{seed}", flush=True)
        mats.append(make_material(work, s, seed))
    runs = {}
    for m in mats:
        print(f"  encode, transcode, decode {m.name}", flush=True)
        for br, r in chain(m, runs_dir, bitrates, decode_args).items():
            runs[(m.name, br)] = {**r, "bitrate": br}
    by_br = {}
    for br in bitrates:
        readings = []
        for m in mats:
            print(f"  reading {m.name} at {br}", flush=True)
            readings.append(read_programme(m.name, runs[(m.name, br)], py, runs_dir / "frames", window))
        by_br[br] = {"figures": figures(readings), "readings": [asdict(r) for r in readings]}
    res = {"set": asdict(s), "tag": tag, "materials": [asdict(m) for m in mats],
           "cuer_from": sorted({r["cuer_from"] for r in runs.values()}),
           "box": next(iter(runs.values()))["placement"], "bitrates": by_br,
           "seconds": round(time.monotonic() - t0, 1), "detector": _detector_version()}
    stem = f"legibility_tv_{s.name}" + (f"_{tag}" if tag else "")
    json.dump(res, open(results / f"{stem}.json", "w"), indent=1)
    (results / f"{stem}.md").write_text(markdown(res))
    return res


def _detector_version() -> str:
    r = subprocess.run(["git", "log", "-1", "--format=%h", "--", "bench/legibility_detect.py"],
                       capture_output=True, text=True, cwd=str(ROOT))
    return r.stdout.strip()


def markdown(res: dict) -> str:
    s = res["set"]
    box = res["box"]
    lines = [f"# Legibility as viewers see it: {s['name']} programmes",
             "",
             f"{len(res['materials'])} programmes of {s['duration_s']} s (voices {', '.join(s['voices'])}; "
             f"texts `corpus.sentences` split {s['split']}), encoded with `--carriers audio,video`, "
             f"transcoded (libx264, AAC 128k), decoded at the default corner ({box['width']}x{box['height']} px "
             f"box on 1280x720), cuer from {', '.join(res['cuer_from'])}; read at each speech key's targets by "
             f"the independent detector (bench/legibility_detect.py at {res['detector']}).",
             "",
             "| programme | voices | syllables/s |", "|---|---|---|"]
    lines += [f"| {m['name']} | {', '.join(m['voices'])} | {m['syllables_per_s']} |" for m in res["materials"]]
    lines += ["", "| H.264 | keys | hand found | shapes right | placements right | best frame ±80 ms (shape / "
              "placement) | bilabial gap below every close vowel | AUC close vowel vs bilabial | AUC rounded "
              "width |", "|---|---|---|---|---|---|---|---|---|"]
    for br, b in res["bitrates"].items():
        f = b["figures"]
        lp = f["lips"]
        win = (f"{100 * f['shape_within_80ms']:.1f} / {100 * f['placement_within_80ms']:.1f} %"
               if "shape_within_80ms" in f else "—")
        below = (f"{lp['below_every_close_vowel']}/{lp['bilabials']} "
                 f"({100 * lp['below_every_close_vowel_share']:.1f} %)" if lp["bilabials"] else "—")
        lines.append(f"| {br} | {f['keys']} | {f['hand_found']} | **{100 * f['shape_share']:.1f} %** | "
                     f"**{100 * f['placement_share']:.1f} %** | {win} | {below} | "
                     f"{lp['auc_close_vowel_vs_bilabial']} | {lp['auc_spread_vs_rounded_width']} |")
    for br, b in res["bitrates"].items():
        f = b["figures"]
        lines += ["", f"Shapes at {br} (drawn: rows 1-8; read: columns 1-8, - not read); per shape right/drawn: "
                  + ", ".join(f"{k}: {v[0]}/{v[1]}" for k, v in f["per_shape"].items()), "",
                  "| | " + " | ".join(map(str, range(1, 9))) + " | - |", "|---" * 10 + "|"]
        for i, row in enumerate(f["confusion_shapes"]):
            lines.append(f"| {i + 1} | " + " | ".join(str(v) if v else "" for v in row) + " |")
        lines += ["", f"Placements at {br}:", "", "| | side | mouth | chin | cheek | throat | - |",
                  "|---" * 7 + "|"]
        for i, row in enumerate(f["confusion_placements"]):
            lines.append(f"| {i + 1} | " + " | ".join(str(v) if v else "" for v in row) + " |")
    return "\n".join(lines) + "\n"
