"""Picture carrier benchmark: visibility, robustness, false packets, speed.

`python -m bench picture` (about an hour at 1080p on an idle 2-core machine; at
load 20 the 540p run of visibility and robustness took 40 min) writes
under ``bench/results/``:

- ``picture_visibility.{md,json}``: per scene (natural-looking generated
  pictures: textured, flat, dark, moving, a flat slate; ``bench/picture_material.py``)
  the mark's cost side by side with what H.264 at 2 Mbit/s costs on the same
  picture, in one run: VMAF (the bundled ffmpeg's libvmaf, model
  vmaf_v0.6.1), PSNR and SSIM against the original; and flicker: the mean
  absolute frame-to-frame difference of the mark alone against the picture's
  own (their ratio; below 1 the mark moves less than the picture). Target:
  VMAF cost < 1/10 of H.264 2 Mbit/s's, ratio < 1, the slate unchanged.
- ``picture_robustness.{md,csv,json}``: packets lost after each attack (H.264
  2 and 1 Mbit/s, HEVC 1 Mbit/s, MPEG-2 6 Mbit/s, 1080 → 720 → 1080,
  letterbox, pillarbox, crops of 1 and 2 % per edge scaled back, 50 → 25 fps,
  deinterlace), and packets read with a wrong key; target ≤ 1 % lost, 0 wrong.
  Every attack runs after the marking encode (libx264 at 8 Mbit/s, the
  programme as a broadcaster hands it on); x264/x265 at ``-preset veryfast``.
- ``picture_false.{md,json}``: packets found in an hour of unmarked generated
  video (90 000 frames at 256×144: the receiver reads 32 × 18 cell means, which a
  small picture gives as well as a large one) and with a wrong key.
- ``picture_speed.{md,json}``: embedding and detection per 1080p frame, CPU time
  of one core, the modem alone (ffmpeg not counted).
- ``picture_geometry.{md,json}``: the receiver's resync alone (crop 2 % per edge,
  letterbox, pillarbox, 720p; re-encoded at CRF 12 so only the geometry is in the way).

Set ``CUECAST_BENCH_PICTURE_SECONDS`` (default 20) for the length of each scene
and ``CUECAST_BENCH_PICTURE_FALSE_FRAMES`` (default 90000) for the unmarked run.
"""

from __future__ import annotations

import itertools
import json
import os
import pathlib
import re
import subprocess
import tempfile
import time

import numpy as np

from bench import picture_material as M
from bench.tables import write_csv
from codec.media import ffmpeg_exe, run_ffmpeg
from codec.videomark import picture as PC
from codec.videomark.io import read_frames

KEY = b"bench-picture-key-0123456789"
WRONG_KEY = b"bench-picture-other-key-98765"
SECONDS = int(os.environ.get("CUECAST_BENCH_PICTURE_SECONDS", "20"))
FALSE_FRAMES = int(os.environ.get("CUECAST_BENCH_PICTURE_FALSE_FRAMES", "90000"))
#: the picture size: 1080p by default; CUECAST_BENCH_PICTURE_HEIGHT=540 runs at 960x540 with every
#: bit rate scaled by the pixel count (the codec's bits per carrier cell as at 1080p), a quarter of
#: the work for a loaded machine
H = int(os.environ.get("CUECAST_BENCH_PICTURE_HEIGHT", "1080"))
W = H * 16 // 9
SCALE = W * H / (1920 * 1080)


def _rate(mbit: float) -> str:
    """A 1080p bit rate scaled to the bench's picture size, in bit/s."""
    return str(int(mbit * 1e6 * SCALE))


def _px(x: int, full: int = 1080) -> int:
    """A 1080p pixel measure at the bench's height, even."""
    return int(round(x * H / full / 2)) * 2


MARKING = ["-c:v", "libx264", "-preset", "veryfast", "-b:v", _rate(8), "-maxrate", _rate(12), "-bufsize", _rate(16)]
X264 = ["-c:v", "libx264", "-preset", "veryfast"]

#: name, source rate, [(video filter or None, encoder options)]
ATTACKS = [
    ("H.264 2 Mbit/s", 25, [(None, X264 + ["-b:v", _rate(2)])]),
    ("H.264 1 Mbit/s", 25, [(None, X264 + ["-b:v", _rate(1)])]),
    ("HEVC 1 Mbit/s", 25, [(None, ["-c:v", "libx265", "-preset", "veryfast", "-b:v", _rate(1),
                                   "-x265-params", "log-level=error"])]),
    ("MPEG-2 6 Mbit/s", 25, [(None, ["-c:v", "mpeg2video", "-b:v", _rate(6), "-maxrate", _rate(9),
                                     "-bufsize", _rate(4)])]),
    ("1080 → 720 → 1080 (4 Mbit/s each)", 25, [(f"scale={_px(1280)}:{_px(720)}", X264 + ["-b:v", _rate(4)]),
                                                (f"scale={W}:{H}", X264 + ["-b:v", _rate(4)])]),
    ("letterbox 16:9 in 4:3 (4 Mbit/s)", 25, [(f"scale={_px(1440)}:{_px(810)},pad={_px(1440)}:{H}:0:{_px(135)}",
                                               X264 + ["-b:v", _rate(4)])]),
    ("pillarbox 4:3 in 16:9 (4 Mbit/s)", 25, [(f"scale={_px(1440)}:{H},pad={W}:{H}:{_px(240)}:0",
                                               X264 + ["-b:v", _rate(4)])]),
    ("crop 1 % per edge, scaled back (4 Mbit/s)", 25,
     [(f"crop={W - 2 * _px(19)}:{H - 2 * _px(11)}:{_px(19)}:{_px(11)},scale={W}:{H}", X264 + ["-b:v", _rate(4)])]),
    ("crop 2 % per edge, scaled back (4 Mbit/s)", 25,
     [(f"crop={W - 2 * _px(38)}:{H - 2 * _px(22)}:{_px(38)}:{_px(22)},scale={W}:{H}", X264 + ["-b:v", _rate(4)])]),
    ("50 → 25 fps (4 Mbit/s)", 50, [("fps=25", X264 + ["-b:v", _rate(4)])]),
    ("deinterlace (bwdif, 4 Mbit/s)", 25, [("setfield=tff,bwdif=mode=send_frame:parity=tff", X264 + ["-b:v", _rate(4)])]),
]
SCENES = ("textured", "flat", "dark", "moving", "slate")


def _payloads(n: int) -> list[bytes]:
    g = np.random.default_rng(2027)
    return [g.bytes(PC.PAYLOAD_BYTES) for _ in range(n)]


def _pipe_out(path, fps: int, args):
    cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-y", "-f", "rawvideo",
           "-pix_fmt", "yuv420p", "-s", f"{W}x{H}", "-r", str(fps), "-i", "-", *args, "-pix_fmt", "yuv420p", str(path)]
    return subprocess.Popen(cmd, stdin=subprocess.PIPE)


def mark_scene(work: pathlib.Path, kind: str, fps: int, payloads) -> dict:
    """Write the original (lossless), the marked picture (lossless, for visibility) and the marked
    programme (the marking encode); returns paths, packets sent, flicker figures, modem CPU time."""
    n = SECONDS * fps
    modem = PC.PictureModem(W, H, fps, 1, KEY)
    paths = {k: work / f"{kind}{fps}_{k}.mkv" for k in ("orig", "marked")}
    paths["programme"] = work / f"{kind}{fps}_programme.mp4"
    outs = {"orig": _pipe_out(paths["orig"], fps, ["-c:v", "ffv1"]),
            "marked": _pipe_out(paths["marked"], fps, ["-c:v", "ffv1"]),
            "programme": _pipe_out(paths["programme"], fps, MARKING)}
    cpu = 0.0
    prev_y = prev_m = None
    d_pic, d_mark = [], []
    n_packets = 0
    per = modem.packet_frames()
    src = M.frames(kind, W, H, n, seed=11 + fps)
    for k in range(0, -(-n // per)):
        chunk = list(itertools.islice(src, per))
        t = time.process_time()
        marked_y = modem.embed_packet([c[0] for c in chunk], payloads[k], k)
        cpu += time.process_time() - t
        n_packets += len(chunk) == per
        for (y, u, v), y2 in zip(chunk, marked_y):
            mark = y2.astype(np.int16) - y
            if prev_y is not None:
                d_pic.append(float(np.abs(y.astype(np.int16) - prev_y).mean()))
                d_mark.append(float(np.abs(mark - prev_m).mean()))
            prev_y, prev_m = y.astype(np.int16), mark
            for name, img in (("orig", y), ("marked", y2), ("programme", y2)):
                outs[name].stdin.write(img.tobytes() + u.tobytes() + v.tobytes())
    for p in outs.values():
        p.stdin.close()
        p.wait()
    return {"paths": paths, "packets": n_packets, "frames": n, "embed_cpu_s": cpu,
            "flicker_mark": float(np.mean(d_mark)) if d_mark else 0.0,
            "flicker_picture": float(np.mean(d_pic)) if d_pic else 0.0}


def _quality(ref, dist) -> dict:
    """VMAF, PSNR, SSIM of dist against ref (libvmaf's pooled mean)."""
    r = subprocess.run([ffmpeg_exe(), "-hide_banner", "-nostdin", "-i", str(dist), "-i", str(ref), "-lavfi",
                        "[0:v]setpts=PTS-STARTPTS[d];[1:v]setpts=PTS-STARTPTS[r];"
                        "[d][r]libvmaf=feature=name=psnr|name=float_ssim:n_threads=1", "-f", "null", "-"],
                       capture_output=True, text=True)
    out = {}
    m = re.search(r"VMAF score: ([0-9.]+)", r.stderr)
    out["vmaf"] = float(m.group(1)) if m else None
    for name, pat in (("psnr", r"psnr_y[^0-9]*([0-9.]+)"), ("ssim", r"float_ssim[^0-9]*([0-9.]+)")):
        m = re.search(pat, r.stderr)
        out[name] = float(m.group(1)) if m else None
    if out["psnr"] is None or out["ssim"] is None:          # libvmaf logs no features: psnr/ssim filters
        r2 = subprocess.run([ffmpeg_exe(), "-hide_banner", "-nostdin", "-i", str(dist), "-i", str(ref), "-lavfi",
                             "[0:v][1:v]psnr;[0:v][1:v]ssim", "-f", "null", "-"], capture_output=True, text=True)
        m = re.search(r"PSNR y:([0-9.inf]+)", r2.stderr)
        out["psnr"] = (float("inf") if m and m.group(1) == "inf" else float(m.group(1))) if m else None
        m = re.search(r"SSIM Y:([0-9.]+)", r2.stderr)
        out["ssim"] = float(m.group(1)) if m else None
    return out


def visibility(results, work, marked) -> list[dict]:
    rows = []
    for kind in SCENES:
        s = marked[(kind, 25)]
        h264 = work / f"{kind}_h264_2M.mp4"
        run_ffmpeg(["-i", str(s["paths"]["orig"]), *X264, "-b:v", _rate(2), "-pix_fmt", "yuv420p", str(h264)],
                   "h264 2M")
        qm, qh = _quality(s["paths"]["orig"], s["paths"]["marked"]), _quality(s["paths"]["orig"], h264)
        qo = _quality(s["paths"]["orig"], s["paths"]["orig"])
        cost_m = (qo["vmaf"] - qm["vmaf"]) if qm["vmaf"] is not None else None
        cost_h = (qo["vmaf"] - qh["vmaf"]) if qh["vmaf"] is not None else None
        rows.append({"scene": kind, "vmaf_original": qo["vmaf"], "vmaf_marked": qm["vmaf"], "vmaf_h264_2M": qh["vmaf"],
                     "vmaf_cost_mark": None if cost_m is None else round(cost_m, 3),
                     "vmaf_cost_h264_2M": None if cost_h is None else round(cost_h, 3),
                     "cost_ratio": round(cost_m / cost_h, 3) if cost_m is not None and cost_h and cost_h > 0 else None,
                     "psnr_marked": qm["psnr"], "psnr_h264_2M": qh["psnr"],
                     "ssim_marked": qm["ssim"], "ssim_h264_2M": qh["ssim"],
                     "flicker_mark": round(s["flicker_mark"], 4), "flicker_picture": round(s["flicker_picture"], 4),
                     "flicker_ratio": round(s["flicker_mark"] / s["flicker_picture"], 3) if s["flicker_picture"] else None})
        print(f"  visibility {kind}: {rows[-1]}", flush=True)
    (results / "picture_visibility.json").write_text(json.dumps(rows, indent=1))
    md = ["# Picture carrier: visibility (the mark alone against H.264 2 Mbit/s on the same picture)", "",
          "| scene | VMAF cost of the mark | VMAF cost of H.264 2 Mbit/s | ratio (target < 0.1) | PSNR marked / 2M (dB) | "
          "SSIM marked / 2M | flicker: mark / picture (mean abs. frame difference) |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['scene']} | {r['vmaf_cost_mark']} | {r['vmaf_cost_h264_2M']} | {r['cost_ratio']} | "
                  f"{r['psnr_marked']} / {r['psnr_h264_2M']} | {r['ssim_marked']} / {r['ssim_h264_2M']} | "
                  f"{r['flicker_mark']} / {r['flicker_picture']} |")
    md += ["", f"{SECONDS} s per scene at {W}x{H}, 25 fps (bit rates scaled by {SCALE:.3g} from 1080p); VMAF cost = VMAF(original, original) − VMAF(original, X).",
           "", "Command: `.venv/bin/python -m bench picture`"]
    (results / "picture_visibility.md").write_text("\n".join(md) + "\n")
    return rows


def read_packets(path, key, fps: int) -> tuple[list, int, float]:
    rx = PC.PictureReceiver(PC.PictureModem(W, H, fps, 1, key))
    got, cpu, n = [], 0.0, 0
    for y, _u, _v in read_frames(path):
        t = time.process_time()
        got += rx.push(np.ascontiguousarray(y))
        cpu += time.process_time() - t
        n += 1
    return got, n, cpu


def robustness(results, work, marked, payloads) -> list[dict]:
    rows = []
    for name, fps, steps in [("none (the marking encode, 8 Mbit/s)", 25, [])] + ATTACKS:
        for kind in SCENES:
            if (kind, fps) not in marked:
                continue
            s = marked[(kind, fps)]
            path = s["paths"]["programme"]
            for j, (vf, enc) in enumerate(steps):
                nxt = work / f"att_{len(rows)}_{j}.mp4"
                run_ffmpeg(["-i", str(path), *(["-vf", vf] if vf else []), *enc, "-pix_fmt", "yuv420p", str(nxt)],
                           f"attack {name}")
                path = nxt
            got, frames, _ = read_packets(path, KEY, 25 if steps and fps == 50 else fps)
            ok = {p.counter for p in got if p.counter < len(payloads) and p.payload == payloads[p.counter]}
            wrong = sum(1 for p in got if not (p.counter < len(payloads) and p.payload == payloads[p.counter]))
            wk, _, _ = read_packets(path, WRONG_KEY, 25 if steps and fps == 50 else fps)
            sent = s["packets"]
            rows.append({"attack": name, "scene": kind, "frames": frames, "packets_sent": sent,
                         "packets_found": len(ok), "loss_pct": round(100 * (1 - len(ok) / sent), 1) if sent else None,
                         "wrong_packets": wrong, "wrong_key_packets": len(wk)})
            print(f"  {name} / {kind}: {len(ok)}/{sent}, wrong {wrong}, wrong key {len(wk)}", flush=True)
    write_csv(results / "picture_robustness.csv", rows, list(rows[0]))
    (results / "picture_robustness.json").write_text(json.dumps(rows, indent=1))
    md = ["# Picture carrier: packets lost after the chain", "",
          f"Natural-looking generated scenes, {SECONDS} s each at {W}x{H} (the bit rates named for 1080p, scaled by "
          f"{SCALE:.3g}; {PC.PAYLOAD_BYTES}-byte packets, one per "
          f"{PC.FRAMES_PER_PACKET} frames). The slate carries nothing by design (no texture to hide a mark in): "
          "its loss is 100 % and is left out of the totals.", "",
          "| attack | textured | flat | dark | moving | slate | lost (all but the slate) | wrong | wrong key |",
          "|---|---|---|---|---|---|---|---|---|"]
    for name in dict.fromkeys(r["attack"] for r in rows):
        rs = [r for r in rows if r["attack"] == name]
        by = {r["scene"]: f"{r['packets_found']}/{r['packets_sent']}" for r in rs}
        ns = [r for r in rs if r["scene"] != "slate"]
        sent, found = sum(r["packets_sent"] for r in ns), sum(r["packets_found"] for r in ns)
        md.append(f"| {name} | " + " | ".join(by.get(k, "") for k in SCENES) +
                  f" | {100 * (1 - found / sent):.1f} % | {sum(r['wrong_packets'] for r in rs)} | "
                  f"{sum(r['wrong_key_packets'] for r in rs)} |")
    md += ["", "Command: `.venv/bin/python -m bench picture`"]
    (results / "picture_robustness.md").write_text("\n".join(md) + "\n")
    return rows


def false_packets(results, work) -> dict:
    """An hour of unmarked pictures (small: the receiver reads cell means) with the bench key."""
    w, h = 256, 144
    rx = PC.PictureReceiver(PC.PictureModem(w, h, 25, 1, KEY))
    found = frames = 0
    per = 1500
    t0 = time.monotonic()
    for c in range(0, FALSE_FRAMES, per):
        kind = SCENES[(c // per) % 4]                  # textured, flat, dark, moving in turn
        p = work / "unmarked.mp4"
        cmd = [ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-y", "-f", "rawvideo",
               "-pix_fmt", "yuv420p", "-s", f"{w}x{h}", "-r", "25", "-i", "-", "-c:v", "libx264", "-preset",
               "ultrafast", "-crf", "23", str(p)]
        enc = subprocess.Popen(cmd, stdin=subprocess.PIPE)
        for y, u, v in M.frames(kind, w, h, min(per, FALSE_FRAMES - c), seed=1000 + c):
            enc.stdin.write(y.tobytes() + u.tobytes() + v.tobytes())
        enc.stdin.close()
        enc.wait()
        for y, _u, _v in read_frames(p):
            frames += 1
            found += len(rx.push(np.ascontiguousarray(y)))
        if (c // per) % 10 == 0:
            print(f"  unmarked: {frames} frames, {found} false packets", flush=True)
    out = {"unmarked_frames": frames, "unmarked_false_packets": found, "decodes_tried": rx.decodes,
           "size": f"{w}x{h}", "seconds": round(time.monotonic() - t0, 1)}
    (results / "picture_false.json").write_text(json.dumps(out, indent=1))
    (results / "picture_false.md").write_text(
        "# Picture carrier: false packets\n\n| test | frames | Viterbi decodes tried | false packets |\n|---|---|---|---|\n"
        f"| unmarked generated video ({frames / 25 / 60:.0f} min at 25 fps, {w}x{h}, x264 CRF 23) | {frames} | "
        f"{rx.decodes} | {found} |\n\nWrong-key reads of every attacked file: `picture_robustness.md`.\n\n"
        "Command: `.venv/bin/python -m bench picture`\n")
    return out


def speed(results) -> dict:
    """1080p25, one core, the modem alone: 3 packets (75 frames) of the textured scene embedded, then
    detected (the first 50 frames with the geometry search, the rest locked)."""
    fr = [y for (y, _u, _v), _ in zip(M.frames("textured", 1920, 1080, 75, seed=5), range(75))]
    modem = PC.PictureModem(1920, 1080, 25, 1, KEY)
    pays = _payloads(3)
    t = time.process_time()
    marked = []
    for k in range(3):
        marked += modem.embed_packet(fr[25 * k:25 * (k + 1)], pays[k], k)
    emb = (time.process_time() - t) / len(fr)
    rx = PC.PictureReceiver(PC.PictureModem(1920, 1080, 25, 1, KEY))
    t = time.process_time()
    got = [p for y in marked[:50] for p in rx.push(y)]
    search = (time.process_time() - t) / 50
    t = time.process_time()
    got += [p for y in marked[50:] for p in rx.push(y)]
    locked = (time.process_time() - t) / 25
    out = {"embed_ms_per_1080p_frame": round(emb * 1e3, 2), "embed_x_realtime": round(0.04 / emb, 2),
           "detect_ms_per_1080p_frame": round(locked * 1e3, 2), "detect_x_realtime": round(0.04 / locked, 2),
           "detect_search_ms_per_frame": round(search * 1e3, 2), "packets_read": len(got),
           "load_average": round(os.getloadavg()[0], 1),
           "note": "CPU time of this process (numpy, one thread), the modem alone; the search runs on the "
                   "first 2 packets' frames only"}
    (results / "picture_speed.json").write_text(json.dumps(out, indent=1))
    (results / "picture_speed.md").write_text(
        "# Picture carrier: speed at 1080p25 (one core, the modem alone)\n\n| step | ms per frame | × real time "
        "(target) |\n|---|---|---|\n"
        f"| embed | {out['embed_ms_per_1080p_frame']} | {out['embed_x_realtime']} (≥ 50) |\n"
        f"| detect, locked | {out['detect_ms_per_1080p_frame']} | {out['detect_x_realtime']} (≥ 25) |\n"
        f"| detect, first 50 frames (81 crop hypotheses) | {out['detect_search_ms_per_frame']} | |\n\n"
        f"{out['note']}; load average {out['load_average']} on the shared 2-core machine.\n\n"
        "Command: `.venv/bin/python -m bench picture`\n")
    return out


def geometry(results) -> dict:
    """The receiver's resync alone: 3 packets of the textured scene at 1080p, stored losslessly, then
    cropped 2 % per edge and scaled back, letterboxed, pillarboxed, scaled to 720p — each re-encoded
    at libx264 CRF 12, so that only the geometry is in the way."""
    fr = list(M.frames("textured", 1920, 1080, 75, seed=3))
    modem = PC.PictureModem(1920, 1080, 25, 1, KEY)
    pays = _payloads(3)
    marked = []
    for k in range(3):
        marked += modem.embed_packet([f[0] for f in fr[25 * k:25 * (k + 1)]], pays[k], k)
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-picture-geo-") as d:
        src = pathlib.Path(d) / "marked.mkv"
        enc = subprocess.Popen([ffmpeg_exe(), "-hide_banner", "-nostdin", "-loglevel", "error", "-y", "-f", "rawvideo",
                                "-pix_fmt", "yuv420p", "-s", "1920x1080", "-r", "25", "-i", "-", "-c:v", "ffv1",
                                str(src)], stdin=subprocess.PIPE)
        for y2, (_y, u, v) in zip(marked, fr):
            enc.stdin.write(y2.tobytes() + u.tobytes() + v.tobytes())
        enc.stdin.close()
        enc.wait()
        for name, vf in (("crop 2 % per edge, scaled back", "crop=1844:1038:38:21,scale=1920:1080"),
                         ("letterbox 16:9 in 4:3", "scale=1440:810,pad=1440:1080:0:136"),
                         ("pillarbox 4:3 in 16:9", "scale=1440:1080,pad=1920:1080:240:0"),
                         ("1080p → 720p", "scale=1280:720")):
            out = pathlib.Path(d) / "attacked.mp4"
            run_ffmpeg(["-i", str(src), "-vf", vf, *X264, "-crf", "12", "-pix_fmt", "yuv420p", str(out)], name)
            ys = [np.ascontiguousarray(y) for y, _u, _v in read_frames(out)]
            h, w = ys[0].shape
            rx = PC.PictureReceiver(PC.PictureModem(w, h, 25, 1, KEY))
            got = [p for y in ys for p in rx.push(y)]
            ok = sum(p.payload == pays[p.counter] for p in got if p.counter < 3)
            rows.append({"attack": name, "read_at": f"{w}x{h}", "packets_sent": 3, "packets_found": ok,
                         "box": [round(b, 4) for b in rx.box] if rx.box else None})
            print(f"  geometry {name}: {ok}/3, box {rows[-1]['box']}", flush=True)
    (results / "picture_geometry.json").write_text(json.dumps(rows, indent=1))
    md = ["# Picture carrier: geometric resync alone (1080p textured, re-encoded at CRF 12)", "",
          "| attack | read at | packets | grid found (x0, x1, y0, y1 of the frame) |", "|---|---|---|---|"]
    md += [f"| {r['attack']} | {r['read_at']} | {r['packets_found']}/3 | {r['box']} |" for r in rows]
    md += ["", "Command: `CUECAST_BENCH_PICTURE_PARTS=geometry .venv/bin/python -m bench picture`"]
    (results / "picture_geometry.md").write_text("\n".join(md) + "\n")
    return {"rows": rows}


#: the parts run (CUECAST_BENCH_PICTURE_PARTS, comma-separated): all by default
PARTS = tuple(os.environ.get("CUECAST_BENCH_PICTURE_PARTS", "visibility,speed,geometry,robustness,false").split(","))


def main(results_dir: pathlib.Path) -> None:
    results_dir.mkdir(parents=True, exist_ok=True)
    payloads = _payloads(SECONDS * 50)
    with tempfile.TemporaryDirectory(prefix="bench-picture-") as d:
        work = pathlib.Path(d)
        marked = {}
        if {"visibility", "robustness"} & set(PARTS):
            marked = {(k, 25): mark_scene(work, k, 25, payloads) for k in SCENES}
            print("  marked", flush=True)
        if "visibility" in PARTS:
            visibility(results_dir, work, marked)
        if "speed" in PARTS:
            speed(results_dir)
        if "geometry" in PARTS:
            geometry(results_dir)
        if "robustness" in PARTS:
            # 50 fps sources only for the 50 -> 25 fps attack
            marked.update({(k, 50): mark_scene(work, k, 50, payloads) for k in SCENES if k != "slate"})
            robustness(results_dir, work, marked, payloads)
        if "false" in PARTS:
            false_packets(results_dir, work)
