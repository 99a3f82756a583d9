"""Video carrier benchmark: robustness, false packets, speed.

`python -m bench videomark` writes under ``bench/results/``:

- ``videomark_robustness.{md,csv,json}`` and ``videomark_robustness.png``:
  packet loss after each attack of the broadcast chain (libx264 at 2 and
  4 Mbit/s for 720p and 1080p, CRF 28, 1080p → 720p → 1080p, 50 → 25 fps,
  a second H.264 generation), on generated hard content (moving gradients,
  grain, captions, bright and dark tops, one-pixel stripes under the band,
  scene cuts every 2 s, fades). Every attack runs libx264 ``-preset veryfast``
  (worse pictures per bit than the slower presets broadcasters use).
- ``videomark_false.{md,json}``: false packets over an hour of unmarked
  generated video (only the top 64 lines of a 1920-wide picture are generated
  and encoded: the detector reads nothing else), with a wrong key, and with
  random bands that carry the right run-in (the CRC and Reed–Solomon alone).
- ``videomark_speed.{md,json}``: embedding and detection per 1080p frame
  (the modem alone, one core) and the whole file jobs with ffmpeg's decoding
  and encoding.
- ``videomark_band.png``: the top of a frame: source, marked, after the
  hardest attack.

It runs about 45 minutes on the shared 2-core machine (load ≈ 14): 5 sources
of 20 s, 26 attacked files, and the hour of unmarked video (≈ 14 min).
"""

from __future__ import annotations

import json
import os
import pathlib
import tempfile
import time

import numpy as np

from bench.tables import write_csv
from codec.media import run_ffmpeg
from codec.videomark import PAYLOAD_BYTES, VideoModem, embed_file, probe, scan_file, synth
from codec.videomark.io import read_frames

KEY = b"bench-videomark-key-0123456789"
WRONG_KEY = b"bench-videomark-other-key-9876"
SECONDS = 20                       # per source clip
SOURCE_BITRATE = {1080: "8M", 720: "5M"}
PRESET = "veryfast"
FALSE_HOUR_FRAMES = 90_000         # one hour at 25 fps
FALSE_CHUNKS = 6
GATE_BYPASS_FRAMES = 20_000
HARDEST = "1080p H.264 2 Mbit/s, second generation 2 Mbit/s"   # shown in the band picture, timed in speed()


def _payloads(n: int) -> list[bytes]:
    g = np.random.default_rng(2026)
    return [g.bytes(PAYLOAD_BYTES) for _ in range(n)]


def _x264(src, dst, *rc, vf=None, fps=None):
    args = ["-i", str(src)]
    if vf:
        args += ["-vf", vf]
    if fps:
        args += ["-r", str(fps)]
    run_ffmpeg(args + ["-c:v", "libx264", "-preset", PRESET, *rc, "-pix_fmt", "yuv420p", "-c:a", "copy",
                       str(dst)], f"attack {dst}")
    return dst


# name, source, steps: each step (video filter or None, rate control options)
ATTACKS = [
    ("720p H.264 2 Mbit/s", "720p25", [(None, ["-b:v", "2M"])]),
    ("720p H.264 4 Mbit/s", "720p25", [(None, ["-b:v", "4M"])]),
    ("720p H.264 CRF 28", "720p25", [(None, ["-crf", "28"])]),
    ("720p H.264 2 Mbit/s, second generation 2 Mbit/s", "720p25", [(None, ["-b:v", "2M"]), (None, ["-b:v", "2M"])]),
    ("1080p H.264 2 Mbit/s", "1080p25", [(None, ["-b:v", "2M"])]),
    ("1080p H.264 4 Mbit/s", "1080p25", [(None, ["-b:v", "4M"])]),
    ("1080p H.264 CRF 28", "1080p25", [(None, ["-crf", "28"])]),
    ("1080p H.264 2 Mbit/s, second generation 2 Mbit/s", "1080p25", [(None, ["-b:v", "2M"]), (None, ["-b:v", "2M"])]),
    ("1080p → 720p (4 Mbit/s) → 1080p (4 Mbit/s)", "1080p25",
     [("scale=1280:720", ["-b:v", "4M"]), ("scale=1920:1080", ["-b:v", "4M"])]),
    ("1080p → 720p at 2 Mbit/s (read at 720p)", "1080p25", [("scale=1280:720", ["-b:v", "2M"])]),
    ("1080p50 → 25 fps, 4 Mbit/s", "1080p50", [("fps=25", ["-b:v", "4M"])]),
    ("1080p50 → 25 fps, 2 Mbit/s", "1080p50", [("fps=25", ["-b:v", "2M"])]),
]

# the other broadcast frame rates, and attacks harsher than the chain (to show the margin)
EXTRA = [
    ("1080p → 720p (bilinear, 2 Mbit/s) → 1080p (lanczos, 2 Mbit/s)", "1080p25",
     [("scale=1280:720:flags=bilinear", ["-b:v", "2M"]), ("scale=1920:1080:flags=lanczos", ["-b:v", "2M"])]),
    ("720p30 H.264 2 Mbit/s", "720p30", [(None, ["-b:v", "2M"])]),
    ("720p60 → 30 fps, 2 Mbit/s", "720p60", [("fps=30", ["-b:v", "2M"])]),
    ("stress: 720p H.264 1 Mbit/s", "720p25", [(None, ["-b:v", "1M"])]),
    ("stress: 1080p H.264 1 Mbit/s", "1080p25", [(None, ["-b:v", "1M"])]),
    ("stress: 1080p H.264 CRF 35", "1080p25", [(None, ["-crf", "35"])]),
    ("stress: 1080p → 1024x576 at 1.5 Mbit/s", "1080p25", [("scale=1024:576", ["-b:v", "1500k"])]),
    ("stress: 720p 2 Mbit/s, three generations", "720p25", [(None, ["-b:v", "2M"])] * 3),
]

SOURCES = {"720p25": (1280, 720, 25), "1080p25": (1920, 1080, 25), "1080p50": (1920, 1080, 50),
           "720p30": (1280, 720, 30), "720p60": (1280, 720, 60)}


def _score(path, payloads, key=KEY):
    got, wrong, conf, errs, frames = set(), 0, [], [], 0
    for _i, p in scan_file(path, key):
        frames += 1
        if p is None:
            continue
        if p.counter < len(payloads) and p.payload == payloads[p.counter]:
            got.add(p.counter)
            conf.append(p.confidence)
            errs.append(p.byte_errors)
        else:
            wrong += 1
    return frames, got, wrong, conf, errs


def robustness(results: pathlib.Path, work: pathlib.Path) -> list[dict]:
    payloads = _payloads(SECONDS * 50)
    marked, expected, embed_reports = {}, {}, {}
    for name, (w, h, fps) in SOURCES.items():
        src = work / f"src_{name}.mp4"
        synth.write_video(src, w, h, fps, 1, SECONDS, seed=len(name) + fps,
                          encoder_args=("-c:v", "libx264", "-preset", PRESET, "-b:v", SOURCE_BITRATE[h]))
        mk = work / f"marked_{name}.mp4"
        rep = embed_file(src, mk, lambda k: payloads[k], key=KEY, preset=PRESET)
        marked[name], embed_reports[name] = mk, rep
        expected[name] = rep.packets
    rows, attacked = [], {}
    plan = [("none (the marked file itself)", s, [], "marked") for s in SOURCES]
    plan += [(*a, "chain") for a in ATTACKS]
    for a in EXTRA:
        part = "stress" if a[0].startswith("stress") else "rates" if ("fps" in a[0] or "p30" in a[0]) else "scalers"
        plan.append((*a, part))
    for name, srcname, steps, part in plan:
        path = marked[srcname]
        for j, (vf, rc) in enumerate(steps):
            path = _x264(path, work / f"att_{len(rows)}_{j}.mp4", *rc, vf=vf)
        attacked[name] = path
        info = probe(path)
        frames, got, wrong, conf, errs = _score(path, payloads)
        wk = sum(1 for _ in filter(None, (p for _i, p in scan_file(path, WRONG_KEY, info))))
        exp = expected[srcname]
        rows.append({
            "attack": name, "part": part, "source": srcname, "read_at": f"{info.width}x{info.height}@{info.fps_num}/{info.fps_den}",
            "frames": frames, "packets_sent": exp, "packets_found": len(got),
            "loss_pct": round(100 * (1 - len(got) / exp), 2), "wrong_packets": wrong, "wrong_key_packets": wk,
            "mean_confidence": round(float(np.mean(conf)), 3) if conf else None,
            "max_byte_errors": int(max(errs)) if errs else None,
            "payload_kbit_s": round(embed_reports[srcname].bitrate_bps / 1000, 1),
            "attacked_kbit_s_video": round((info.bit_rate or 0) / 1000),
        })
        print(f"  {name}: loss {rows[-1]['loss_pct']} % ({len(got)}/{exp}), wrong {wrong}, wrong key {wk}", flush=True)
    keys = list(rows[0])
    write_csv(results / "videomark_robustness.csv", rows, keys)
    (results / "videomark_robustness.json").write_text(json.dumps(rows, indent=1))
    md = ["# Video carrier: packet loss after the broadcast chain", "",
          f"Generated hard content, {SECONDS} s per source (1080p25 and 720p25 from libx264 at 8 and 5 Mbit/s, "
          f"1080p50 at 8 Mbit/s), marked by `embed_file` (re-encoded once like the source); attacks with "
          f"libx264 `-preset {PRESET}`. Payload {PAYLOAD_BYTES} bytes per packet; at 50 fps each packet is "
          "repeated on 2 frames. Loss = packets sent that no frame returned intact.", "",
          "| attack | source | read at | frames | sent | found | loss % | wrong | wrong key | mean conf. | max byte err. | payload kbit/s |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    titles = {"marked": "**The marked files**", "chain": "**The chain the carrier must survive**",
              "rates": "**30 and 60 fps**", "scalers": "**Other scalers**", "stress": "**Harsher than the chain (margin)**"}
    part = None
    for r in rows:
        if r["part"] != part:
            part = r["part"]
            md.append(f"| {titles[part]} | | | | | | | | | | | |")
        md.append(f"| {r['attack']} | {r['source']} | {r['read_at']} | {r['frames']} | {r['packets_sent']} | "
                  f"{r['packets_found']} | {r['loss_pct']} | {r['wrong_packets']} | {r['wrong_key_packets']} | "
                  f"{r['mean_confidence']} | {r['max_byte_errors']} | {r['payload_kbit_s']} |")
    md += ["", "Command: `.venv/bin/python -m bench videomark`"]
    (results / "videomark_robustness.md").write_text("\n".join(md) + "\n")
    _plot_loss(results, rows)
    _plot_band(results, work, marked, attacked.get(HARDEST))
    return rows, attacked


def _plot_loss(results, rows):
    """Loss per attack, and the margin: the worst codeword's byte errors (RS fixes 8, or 16 with erasures)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = rows[::-1]
    names = [f"{r['attack']}  [{r['source']}]" for r in rows]
    loss = [r["loss_pct"] for r in rows]
    worst = [r["max_byte_errors"] or 0 for r in rows]
    fig, (a1, a2) = plt.subplots(1, 2, sharey=True, figsize=(12, 0.32 * len(rows) + 1.5),
                                 gridspec_kw={"width_ratios": [1, 1]})
    yy = np.arange(len(rows))
    a1.barh(yy, loss, color=["tab:red" if v > 1 else "tab:green" for v in loss])
    a1.axvline(1.0, color="k", ls="--", lw=0.8)
    a1.set_xlim(0, max(2.0, max(loss) * 1.2))
    a1.set_xlabel("packet loss (%) — target ≤ 1 %")
    a1.set_yticks(yy, names, fontsize=7)
    for i, v in enumerate(loss):
        a1.text(v + 0.02, i, f"{v:.2f}", va="center", fontsize=7)
    a2.barh(yy, worst, color="tab:blue")
    a2.axvline(8, color="tab:orange", ls="--", lw=0.8, label="RS limit, errors only (8)")
    a2.axvline(16, color="tab:red", ls="--", lw=0.8, label="limit with erasures (16)")
    a2.set_xlim(0, 17)
    a2.set_xlabel("worst frame: codeword bytes corrected (of 56)")
    a2.legend(fontsize=7, loc="lower right")
    fig.suptitle("Video carrier after the broadcast chain (generated hard content, libx264 veryfast)", fontsize=10)
    fig.tight_layout()
    fig.savefig(results / "videomark_robustness.png", dpi=110)
    plt.close(fig)


def _plot_band(results, work, marked, hardest):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    src, mk = work / "src_1080p25.mp4", marked["1080p25"]
    paths = [("source", src), ("marked", mk)] + ([("after 2 Mbit/s twice", hardest)] if hardest else [])
    fig, axes = plt.subplots(len(paths), 1, figsize=(10, 1.3 * len(paths)))
    for ax, (label, p) in zip(np.atleast_1d(axes), paths):
        for i, (y_i, _u, _v) in enumerate(read_frames(p, top_lines=48)):
            y = y_i                                 # frame 30 (or the last before it)
            if i == 30:
                break
        ax.imshow(y[:48, :480], cmap="gray", vmin=0, vmax=255, aspect="auto", interpolation="nearest")
        ax.set_title(f"{label}: top 48 lines, left quarter of frame 30", fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(results / "videomark_band.png", dpi=110)
    plt.close(fig)


def false_packets(results: pathlib.Path, work: pathlib.Path) -> dict:
    modem = VideoModem(1920, 1080, 25, 1, KEY)
    per = FALSE_HOUR_FRAMES // FALSE_CHUNKS
    total = found = 0
    t0 = time.perf_counter()
    for c in range(FALSE_CHUNKS):
        p = work / f"unmarked_{c}.mp4"
        synth.write_video(p, 1920, 64, 25, 1, per / 25, seed=100 + c, audio=False,
                          encoder_args=("-c:v", "libx264", "-preset", "ultrafast", "-crf", "28"))
        for y, _u, _v in read_frames(p):
            total += 1
            found += modem.detect_frame(y) is not None
        p.unlink()
        print(f"  unmarked chunk {c + 1}/{FALSE_CHUNKS}: {total} frames, {found} false packets", flush=True)
    hour_s = time.perf_counter() - t0
    # the CRC and RS alone: random data behind this key's run-in (the gate passes every frame)
    g = np.random.default_rng(7)
    other = VideoModem(1920, 1080, 25, 1, WRONG_KEY)
    y = np.full((modem.band_lines + 2, 1920), 128, np.uint8)
    bypass_found = 0
    for i in range(GATE_BYPASS_FRAMES):
        bits = np.concatenate([modem._runin, g.integers(0, 2, (2, 224), dtype=np.uint8)], axis=1)
        other_pkt = other.packet_bits(g.bytes(32), i)          # or a real packet of another key
        if i % 2:
            bits[:, 16:] = other_pkt[:, 16:]
        y[:modem.embed_lines] = np.where(bits[modem._line_row][:, modem._col_sym], 235, 16)[:modem.embed_lines]
        bypass_found += modem.detect_frame(y) is not None
    out = {"unmarked_frames": total, "unmarked_seconds_of_video": total / 25, "unmarked_false_packets": found,
           "unmarked_note": "top 64 lines of 1920-wide generated video, libx264 ultrafast CRF 28, read as 1080p",
           "gate_bypass_frames": GATE_BYPASS_FRAMES, "gate_bypass_false_packets": bypass_found,
           "gate_bypass_note": "right run-in, data random or another key's packet: Reed–Solomon + keyed CRC-32 alone",
           "seconds": round(hour_s, 1)}
    (results / "videomark_false.json").write_text(json.dumps(out, indent=1))
    md = ["# Video carrier: false packets", "",
          "| test | frames | false packets |", "|---|---|---|",
          f"| unmarked generated video ({total / 25 / 60:.0f} min at 25 fps; {out['unmarked_note']}) | {total} | {found} |",
          f"| right run-in, random data or another key's packet (the RS + keyed CRC-32 alone) | {GATE_BYPASS_FRAMES} | {bypass_found} |",
          "", "Wrong-key reads of every attacked file are in `videomark_robustness.md` (column *wrong key*).",
          "", "Command: `.venv/bin/python -m bench videomark`"]
    (results / "videomark_false.md").write_text("\n".join(md) + "\n")
    return out


def speed(results: pathlib.Path, work: pathlib.Path, attacked: dict) -> dict:
    modem = VideoModem(1920, 1080, 25, 1, KEY)
    fr = [y.copy() for (y, _u, _v), _ in zip(synth.frames(1920, 1080, 50, 25, seed=3), range(50))]
    pay = _payloads(50)
    # CPU time of this process (the machine is shared: wall time would count other people's jobs)
    t = time.process_time()
    for i, y in enumerate(fr):
        modem.embed_frame(y, pay[i], counter=i, inplace=True)
    emb = (time.process_time() - t) / len(fr)
    att = attacked.get(HARDEST)  # detection with corrections to make
    ys = [y.copy() for (y, _u, _v), _ in zip(read_frames(att, top_lines=modem.band_lines + 2), range(200))] \
        if att else fr
    t = time.process_time()
    for y in ys:
        modem.detect_frame(y)
    det = (time.process_time() - t) / len(ys)
    unm = [y for y, _u, _v in synth.frames(1920, 64, 200, 25, seed=9)]
    t = time.process_time()
    for y in unm:
        modem.detect_frame(y)
    det_un = (time.process_time() - t) / len(unm)
    # whole-file jobs, ffmpeg included
    src = work / "src_1080p25.mp4"
    rep = embed_file(src, work / "speed_marked.mp4", b"".join(_payloads(8)), key=KEY, preset=PRESET)
    stats: dict = {}
    t = time.perf_counter()
    n = sum(1 for _ in scan_file(work / "speed_marked.mp4", KEY, stats=stats))
    det_wall = time.perf_counter() - t
    frame_s = 1 / 25
    out = {"embed_ms_per_1080p_frame": round(emb * 1e3, 3), "embed_x_realtime_25fps": round(frame_s / emb, 1),
           "detect_ms_per_1080p_frame_attacked": round(det * 1e3, 3), "detect_x_realtime_25fps": round(frame_s / det, 1),
           "detect_ms_per_unmarked_frame": round(det_un * 1e3, 3),
           "embed_file_seconds_per_second_of_1080p25": round(rep.wall_seconds / (rep.duration_ms / 1000), 3),
           "embed_file_modem_share": round(rep.modem_seconds / rep.wall_seconds, 3),
           "detect_file_seconds_per_second_of_1080p25": round(det_wall / (n / 25), 3),
           "detect_file_modem_share": round(stats.get("modem_seconds", 0) / det_wall, 3),
           "ffmpeg_encoder": f"libx264 -preset {PRESET} (2 threads shared)", "cpu_count": os.cpu_count()}
    (results / "videomark_speed.json").write_text(json.dumps(out, indent=1))
    md = ["# Video carrier: speed at 1080p25", "",
          "| step | time | × real time |", "|---|---|---|",
          f"| embed one 1080p frame (modem only, one core) | {out['embed_ms_per_1080p_frame']} ms | {out['embed_x_realtime_25fps']} |",
          f"| detect one 1080p frame after 2 Mbit/s twice (modem only) | {out['detect_ms_per_1080p_frame_attacked']} ms | {out['detect_x_realtime_25fps']} |",
          f"| detect one unmarked frame (modem only) | {out['detect_ms_per_unmarked_frame']} ms | {round(frame_s / det_un, 1)} |",
          f"| embed_file, ffmpeg decode + libx264 {PRESET} encode included | {out['embed_file_seconds_per_second_of_1080p25']} s per s | "
          f"{round(1 / out['embed_file_seconds_per_second_of_1080p25'], 2)} (modem {100 * out['embed_file_modem_share']:.1f} % of it) |",
          f"| detect_file, ffmpeg decode included | {out['detect_file_seconds_per_second_of_1080p25']} s per s | "
          f"{round(1 / out['detect_file_seconds_per_second_of_1080p25'], 2)} (modem {100 * out['detect_file_modem_share']:.1f} % of it) |",
          "", "Modem rows: CPU time of the benchmark process on one core (numpy, no threads). File rows: wall "
          f"time on a shared 2-core machine (load average {os.getloadavg()[0]:.1f} at the end), so ffmpeg's share "
          "is an upper bound.", "", "Command: `.venv/bin/python -m bench videomark`"]
    (results / "videomark_speed.md").write_text("\n".join(md) + "\n")
    return out


def main(results_dir: pathlib.Path) -> None:
    results_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="bench-videomark-") as d:
        work = pathlib.Path(d)
        _rows, attacked = robustness(results_dir, work)
        speed(results_dir, work, attacked)
        false_packets(results_dir, work)
