"""The renderer: speed on one core (models included) and legibility to an independent detector.

    python -m bench render            (or: make bench)
    python -m bench.bench_render --legibility     (the legibility sweep alone, about 4 min)
    python -m bench.bench_render --speed          (the speed measurement alone)
    python -m bench.bench_render --fine           (the cheek's 8 keys under 9 small camera turns per condition)
    python -m bench.bench_render --fine --placement 3   (the same at the chin: legibility_fine_p3.md)

Writes under ``bench/results/render/``:
- ``speed.md/.csv/.json``: frames per second and ms per frame at 360x360 (and
  720x720), one core (the process pinned to one CPU, Mesa's llvmpipe without
  worker threads), for each anti-aliasing method; the frame is the whole
  decoder path: 29 parameters -> the trained models' 113 markers -> joint
  centres and face rig -> GL drawing -> RGBA in memory. CPU time (the
  machine is shared: wall time is reported too);
- ``legibility.md/.csv/.json`` and ``legibility.png``: each hand shape at each
  placement (8 x 5 keys) drawn at 360x360 under several viewpoints and
  lightings, read back by mediapipe (hands + face mesh, its own venv, no
  access to the models) through ``bench/legibility_detect.py``; recognition
  rates of shape, placement and key, confusion matrices;
- ``legibility_sheet.png``: what the detector was shown, with what it read;
- ``legibility_fine.md/.json`` (``--fine``): the 8 shapes at the cheek, where the
  misses were, under each condition and 9 small camera turns around it.
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent

#: viewpoint and lighting changes of the legibility sweep: (name, yaw deg, pitch deg, key light dir, exposure)
CONDITIONS = (
    ("front", 0.0, 4.0, (-0.45, 0.55, 0.70), 1.00),
    ("yaw+8 warm key right", 8.0, 4.0, (0.50, 0.50, 0.70), 1.00),
    ("yaw-8 dimmer", -8.0, 2.0, (-0.45, 0.55, 0.70), 0.85),
    ("from above, light from below", 3.0, 10.0, (-0.2, -0.35, 0.9), 1.05),
    ("from below, brighter", -4.0, -3.0, (-0.6, 0.7, 0.4), 1.15),
)


# --------------------------------------------------------------------------
# speed

def _speed_child(out_path: str) -> None:
    """Runs in a fresh process pinned to one CPU (the GL driver reads LP_NUM_THREADS at load)."""
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1]})
    from codec.cuer import models
    from lab.cuer import performer
    from decoder.render.hand import MarkerSkeleton
    from decoder.render.renderer import Renderer
    rng = np.random.default_rng(5)
    from codec.chart import split_phonemes
    perf = performer.perform([split_phonemes("bɔ̃ʒuʁ"), split_phonemes("ilfɛboʒuʁdɥi")], rng)
    idx = np.arange(0, perf.n_frames, 120 // 25)          # 25 fps
    m = models.load()
    params = m.fit(perf.markers[idx])                     # what the stream's P layer carries
    from decoder.render.cpu import CpuRenderer
    rows = []
    configs = [("gl", (360, 360), "fxaa"), ("gl", (360, 360), "msaa"), ("gl", (360, 360), "none"),
               ("gl", (720, 720), "fxaa"), ("gl", (720, 720), "msaa"), ("cpu", (360, 360), "ssaa4"),
               ("cpu", (360, 360), "none")]
    for backend, size, aa in configs:
        if backend == "gl":
            r = Renderer(size, aa=aa)
        else:
            r = CpuRenderer(size, supersample=2 if aa == "ssaa4" else 1)
        if True:  # noqa: SIM108 (one block per configuration)
            r._skeleton = MarkerSkeleton()
            r.render_markers(m.generate(params[0]))       # warm-up
            parts = {"models": 0.0, "skeleton": 0.0, "face_rig": 0.0, "draw": 0.0}
            wall0, cpu0 = time.perf_counter(), time.process_time()
            for p in (params if backend == "gl" else params[::3]):
                c0 = time.process_time()
                mk = m.generate(p)
                c1 = time.process_time()
                pts = r._skeleton(mk[:50])
                c2 = time.process_time()
                r.render(mk[50:], pts)
                c3 = time.process_time()
                parts["models"] += c1 - c0
                parts["skeleton"] += c2 - c1
                parts["draw"] += c3 - c2
            cpu = time.process_time() - cpu0
            wall = time.perf_counter() - wall0
            # the face rig's share of the drawing step, measured alone
            t0 = time.process_time()
            for p in params[:40]:
                r.rig(m.generate(p)[50:])
            n = len(params) if backend == "gl" else len(params[::3])
            parts["face_rig"] = (time.process_time() - t0) / min(40, len(params)) * n
            parts["draw"] -= parts["face_rig"]
            rows.append({"backend": backend, "size": f"{size[0]}x{size[1]}", "aa": aa, "frames": n,
                         "cpu_ms_per_frame": round(1000 * cpu / n, 2), "fps_cpu": round(n / cpu, 1),
                         "wall_ms_per_frame": round(1000 * wall / n, 2), "fps_wall": round(n / wall, 1),
                         **{f"{k}_ms": round(1000 * v / n, 2) for k, v in parts.items()}})
    from decoder.render.gl import describe
    json.dump({"rows": rows, "gl": describe()}, open(out_path, "w"), indent=1)


def speed(results: pathlib.Path) -> dict:
    with tempfile.TemporaryDirectory() as td:
        out = os.path.join(td, "speed.json")
        env = dict(os.environ, LP_NUM_THREADS="0", PYTHONPATH=str(ROOT))
        subprocess.run([sys.executable, "-c", f"import bench.bench_render as b; b._speed_child({out!r})"],
                       check=True, env=env, cwd=str(ROOT), timeout=1200)
        res = json.load(open(out))
    rows = res["rows"]
    cols = list(rows[0])
    with open(results / "speed.csv", "w") as f:
        f.write(",".join(cols) + "\n")
        for r in rows:
            f.write(",".join(str(r[c]) for c in cols) + "\n")
    with open(results / "speed.md", "w") as f:
        f.write(f"# Renderer speed, one core ({res['gl'].get('renderer', res['gl'])})\n\n")
        f.write("Whole decoder frame: 29 parameters -> models (113 markers) -> hand skeleton -> face rig "
                "-> drawing (gl: moderngl/EGL; cpu: the numpy + Pillow fallback) -> RGBA. CPU time per frame (the process is pinned to one CPU, llvmpipe without "
                "threads); wall time on this shared machine for reference.\n\n")
        f.write("| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n")
        for r in rows:
            f.write("| " + " | ".join(str(r[c]) for c in cols) + " |\n")
    json.dump(res, open(results / "speed.json", "w"), indent=1)
    return res


# --------------------------------------------------------------------------
# legibility

def detector_python() -> str | None:
    """The mediapipe venv's python (made by legibility_env.sh), or None if it cannot be made."""
    try:
        r = subprocess.run(["bash", str(HERE / "legibility_env.sh")], capture_output=True, text=True,
                           cwd=str(ROOT), timeout=1800)
    except (OSError, subprocess.TimeoutExpired):
        return None
    if r.returncode != 0:
        sys.stderr.write(r.stderr[-2000:])
        return None
    return str(ROOT / r.stdout.strip().splitlines()[-1])


def legibility_images(folder: pathlib.Path, conditions=CONDITIONS, size=(360, 360),
                      keys=tuple((s, p) for s in range(1, 9) for p in range(1, 6))) -> list[dict]:
    """Draw every key (shape, placement) under every condition; returns the manifest entries."""
    from PIL import Image
    from decoder.render import sheets
    from decoder.render.renderer import Renderer, composite
    from decoder.render.scene import Camera, Lights
    r = Renderer(size)
    items = []
    for ci, (name, yaw, pitch, key, expo) in enumerate(conditions):
        cam = Camera(yaw_deg=yaw, pitch_deg=pitch)
        li = Lights(key_dir=key, exposure=expo)
        for s, p in keys:
            img = composite(sheets.key_picture(r, s, p, camera=cam, lights=li))
            path = folder / f"c{ci}_k{s}{p}.png"
            Image.fromarray(img).save(path)
            items.append({"id": f"c{ci}_k{s}{p}", "path": str(path), "shape": s, "placement": p,
                          "condition": name})
    return items


#: the fine sweep: each condition again, the camera turned by these few degrees (yaw, pitch)
FINE_OFFSETS = tuple((dy, dp) for dy in (-1.5, 0.0, 1.5) for dp in (-1.0, 0.0, 1.0))


def legibility_fine(results: pathlib.Path, placement: int = 4) -> dict | None:
    """The 8 shapes at one placement (the cheek, where every miss of the main sweep was) under each
    condition and 9 small camera turns around it (``FINE_OFFSETS``): how steady the reading is.

    Writes ``legibility_fine.md/.json``: keys right out of 9 views, per shape and condition."""
    py = detector_python()
    if py is None:
        (results / f"legibility_fine{'' if placement == 4 else f'_p{placement}'}.md").write_text(
            "legibility (fine): skipped, no mediapipe environment\n")
        return None
    conds = [(f"{name}|{dy:+.1f}|{dp:+.1f}", yaw + dy, pitch + dp, key, expo)
             for name, yaw, pitch, key, expo in CONDITIONS for dy, dp in FINE_OFFSETS]
    with tempfile.TemporaryDirectory() as td:
        folder = pathlib.Path(td)
        items = legibility_images(folder, conds, keys=[(s, placement) for s in range(1, 9)])
        man, out = folder / "manifest.json", folder / "out.json"
        json.dump({"images": items}, open(man, "w"))
        subprocess.run([py, str(HERE / "legibility_detect.py"), str(man), str(out)], check=True,
                       capture_output=True, timeout=3600)
        got = {r["id"]: r for r in json.load(open(out))["results"]}
    table = {c[0]: {s: 0 for s in range(1, 9)} for c in CONDITIONS}
    for it in items:
        g = got[it["id"]]
        if g["shape"] == it["shape"] and g["placement"] == it["placement"]:
            table[it["condition"].split("|")[0]][it["shape"]] += 1
    n = len(FINE_OFFSETS)
    total = sum(sum(v.values()) for v in table.values())
    stem = "legibility_fine" if placement == 4 else f"legibility_fine_p{placement}"
    with open(results / f"{stem}.md", "w") as f:
        f.write(f"# Legibility, fine sweep: the 8 shapes at placement {placement}, each condition and {n} "
                f"small camera turns (yaw -1.5/0/+1.5 deg x pitch -1/0/+1 deg)\n\n")
        f.write("Keys read right out of " + str(n) + " views.\n\n| condition | " +
                " | ".join(f"shape {s}" for s in range(1, 9)) + " | all |\n|" + "---|" * 10 + "\n")
        for c, v in table.items():
            f.write(f"| {c} | " + " | ".join(str(v[s]) for s in range(1, 9)) +
                    f" | {sum(v.values())}/{8 * n} |\n")
        f.write("| **all** | " + " | ".join(str(sum(table[c][s] for c in table)) for s in range(1, 9)) +
                f" | **{total}/{len(items)}** |\n")
    res = {"placement": placement, "offsets": FINE_OFFSETS, "right": table, "total": total, "views": len(items)}
    json.dump(res, open(results / f"{stem}.json", "w"), indent=1)
    return res


def legibility(results: pathlib.Path, conditions=CONDITIONS) -> dict | None:
    py = detector_python()
    if py is None:
        msg = "legibility: skipped, the mediapipe environment could not be made (bench/legibility_env.sh)"
        print(msg)
        (results / "legibility.md").write_text(msg + "\n")
        return None
    with tempfile.TemporaryDirectory() as td:
        folder = pathlib.Path(td)
        items = legibility_images(folder, conditions)
        man = folder / "manifest.json"
        json.dump({"images": items}, open(man, "w"))
        out = folder / "out.json"
        subprocess.run([py, str(HERE / "legibility_detect.py"), str(man), str(out)], check=True,
                       capture_output=True, timeout=1800)
        got = {r["id"]: r for r in json.load(open(out))["results"]}
        _sheet(items, got, results / "legibility_sheet.png", condition=0)
    rows = []
    for it in items:
        g = got[it["id"]]
        rows.append({"id": it["id"], "condition": it["condition"], "shape": it["shape"], "placement": it["placement"],
                     "hand_found": g["hand_found"], "face_found": g["face_found"],
                     "shape_read": g["shape"], "placement_read": g["placement"]})
    return _report(rows, results, conditions)


def _sheet(items, got, path, condition=0):
    from PIL import Image, ImageDraw
    sel = [it for it in items if it["id"].startswith(f"c{condition}_")]
    cells = []
    for it in sel:
        im = Image.open(it["path"]).convert("RGB").resize((180, 180))
        d = ImageDraw.Draw(im)
        g = got[it["id"]]
        ok = g["shape"] == it["shape"] and g["placement"] == it["placement"]
        txt = f"{it['shape']}{it['placement']} -> {g['shape'] or '-'}{g['placement'] or '-'}"
        d.rectangle([0, 0, 179, 16], fill=(255, 255, 255))
        d.text((4, 2), txt, fill=(0, 120, 0) if ok else (200, 0, 0))
        cells.append(np.asarray(im))
    rows = [np.concatenate(cells[i:i + 5], 1) for i in range(0, len(cells), 5)]
    Image.fromarray(np.concatenate(rows, 0)).save(path)


def _report(rows, results: pathlib.Path, conditions) -> dict:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    by_cond = {}
    for c, *_ in conditions:
        rr = [r for r in rows if r["condition"] == c]
        by_cond[c] = {"keys": len(rr),
                      "hand_found": sum(r["hand_found"] for r in rr),
                      "shape_ok": sum(r["shape_read"] == r["shape"] for r in rr),
                      "placement_ok": sum(r["placement_read"] == r["placement"] for r in rr),
                      "key_ok": sum(r["shape_read"] == r["shape"] and r["placement_read"] == r["placement"] for r in rr)}
    tot = {k: sum(v[k] for v in by_cond.values()) for k in ("keys", "hand_found", "shape_ok", "placement_ok", "key_ok")}
    conf_s = np.zeros((8, 9), int)       # last column: not read
    conf_p = np.zeros((5, 6), int)
    for r in rows:
        conf_s[r["shape"] - 1, (r["shape_read"] or 9) - 1] += 1
        conf_p[r["placement"] - 1, (r["placement_read"] or 6) - 1] += 1
    with open(results / "legibility.csv", "w") as f:
        cols = list(rows[0])
        f.write(",".join(cols) + "\n")
        for r in rows:
            f.write(",".join(f'"{r[c]}"' if c == "condition" else str(r[c]) for c in cols) + "\n")
    with open(results / "legibility.md", "w") as f:
        f.write("# Legibility: keys read back from the pictures by mediapipe (hands + face mesh)\n\n")
        f.write("8 shapes x 5 placements at 360x360 per condition; the detector sees only the PNG "
                "(`bench/legibility_detect.py`, its own venv).\n\n")
        f.write("| condition | keys | hand found | shape right | placement right | key right |\n|---|---|---|---|---|---|\n")
        for c, v in list(by_cond.items()) + [("all", tot)]:
            f.write(f"| {c} | {v['keys']} | {v['hand_found']} | {v['shape_ok']} | {v['placement_ok']} | {v['key_ok']} |\n")
        f.write("\nShape confusion (rows: drawn 1-8; columns: read 1-8, then not read)\n\n")
        f.write("| | " + " | ".join([str(i) for i in range(1, 9)] + ["-"]) + " |\n|" + "---|" * 10 + "\n")
        for i in range(8):
            f.write(f"| {i + 1} | " + " | ".join(str(v) for v in conf_s[i]) + " |\n")
        f.write("\nPlacement confusion (rows: drawn; columns: read, then not read)\n\n")
        f.write("| | side | mouth | chin | cheek | throat | - |\n|---|---|---|---|---|---|---|\n")
        for i, name in enumerate(("side", "mouth", "chin", "cheek", "throat")):
            f.write(f"| {name} | " + " | ".join(str(v) for v in conf_p[i]) + " |\n")
    out = {"by_condition": by_cond, "total": tot, "shape_confusion": conf_s.tolist(),
           "placement_confusion": conf_p.tolist()}
    json.dump(out, open(results / "legibility.json", "w"), indent=1)
    fig, ax = plt.subplots(1, 3, figsize=(13, 4))
    names = list(by_cond)
    x = np.arange(len(names))
    for k, (key, lab) in enumerate((("shape_ok", "shape"), ("placement_ok", "placement"), ("key_ok", "key"))):
        ax[0].bar(x + 0.27 * (k - 1), [100 * by_cond[c][key] / by_cond[c]["keys"] for c in names], 0.27, label=lab)
    ax[0].set_xticks(x, [c.split()[0] for c in names], rotation=20)
    ax[0].set_ylabel("% right")
    ax[0].set_ylim(0, 105)
    ax[0].legend(fontsize=8)
    ax[0].set_title("read back by mediapipe")
    ax[1].imshow(conf_s, cmap="Blues")
    ax[1].set_xticks(range(9), [str(i) for i in range(1, 9)] + ["-"])
    ax[1].set_yticks(range(8), [str(i) for i in range(1, 9)])
    ax[1].set_title("shapes (drawn x read)")
    ax[2].imshow(conf_p, cmap="Greens")
    ax[2].set_xticks(range(6), ["side", "mouth", "chin", "cheek", "throat", "-"], rotation=30)
    ax[2].set_yticks(range(5), ["side", "mouth", "chin", "cheek", "throat"])
    ax[2].set_title("placements (drawn x read)")
    for a, m in ((ax[1], conf_s), (ax[2], conf_p)):
        for (i, j), v in np.ndenumerate(m):
            if v:
                a.text(j, i, str(v), ha="center", va="center", fontsize=7)
    fig.tight_layout()
    fig.savefig(results / "legibility.png", dpi=110)
    plt.close(fig)
    return out


def main(results_dir: pathlib.Path, parts=("speed", "still", "legibility"), fine_placement: int = 4,
         tv_set: str = "heldout", window: bool = False) -> None:
    """``make bench``: speed, the still-render sweep and the programmes as viewers see them
    (``--fine`` adds the fine sweep, ~8 min)."""
    results = pathlib.Path(results_dir) / "render"
    results.mkdir(parents=True, exist_ok=True)
    if "speed" in parts:
        s = speed(results)
        for r in s["rows"]:
            print(f"render {r['backend']} {r['size']} {r['aa']}: {r['cpu_ms_per_frame']} ms/frame CPU ({r['fps_cpu']} fps), "
                  f"wall {r['wall_ms_per_frame']} ms")
    leg = legibility(results) if "still" in parts else None
    if leg is not None:
        t = leg["total"]
        print(f"legibility, still renders: shape {t['shape_ok']}/{t['keys']}, placement {t['placement_ok']}/{t['keys']}, "
              f"key {t['key_ok']}/{t['keys']}")
    fine = legibility_fine(results, fine_placement) if "fine" in parts else None
    if fine is not None:
        print(f"legibility, fine sweep at placement {fine_placement}: {fine['total']}/{fine['views']} keys right")
    if "legibility" in parts:
        from bench import legibility_tv
        tv = legibility_tv.run(results, legibility_tv.SETS[tv_set], window=window)
        if tv is not None:
            for br, b in tv["bitrates"].items():
                f = b["figures"]
                print(f"legibility, {tv_set} programmes at {br}: shapes {100 * f['shape_share']:.1f} %, placements "
                      f"{100 * f['placement_share']:.1f} % of {f['keys']} keys; bilabials below every close vowel "
                      f"{f['lips']['below_every_close_vowel']}/{f['lips']['bilabials']}")


if __name__ == "__main__":
    import argparse
    ap = argparse.ArgumentParser(prog="python -m bench.bench_render", description=__doc__.split("\n")[0])
    ap.add_argument("--legibility", action="store_true",
                    help="only the programmes as viewers see them: held-out programmes encoded, transcoded to 2 "
                         "and 1 Mbit/s H.264, decoded at the default corner, read at every key target "
                         "(bench/legibility_tv.py; legibility_tv_heldout.md)")
    ap.add_argument("--tuning", action="store_true",
                    help="with --legibility: the tuning programmes instead of the held-out ones")
    ap.add_argument("--window", action="store_true",
                    help="with --legibility: also read the frames within +-80 ms of each target")
    ap.add_argument("--still", action="store_true",
                    help="only the still-render sweep: 8 shapes x 5 placements x 5 views at 360x360 (legibility.md)")
    ap.add_argument("--speed", action="store_true", help="only the speed measurement")
    ap.add_argument("--fine", action="store_true",
                    help="the fine legibility sweep: the cheek's 8 keys under 9 small camera turns per condition")
    ap.add_argument("--placement", type=int, default=4, choices=range(1, 6),
                    help="the placement of the fine sweep (default 4, the cheek; others write "
                         "legibility_fine_p<N>.md/.json)")
    a = ap.parse_args()
    chosen = tuple(n for n in ("speed", "still", "legibility", "fine") if getattr(a, n)) or \
        ("speed", "still", "legibility")
    main(ROOT / "bench" / "results", chosen, a.placement, "tuning" if a.tuning else "heldout", a.window)
