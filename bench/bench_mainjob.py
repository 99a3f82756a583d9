"""The main job: `cuecast encode` and `cuecast decode` on every sample, through a broadcast transcode.

Writes under ``results_dir``: mainjob_roundtrip.{md,csv,json}, mainjob_speed.{md,json},
mainjob_roundtrip.png, and mainjob_frame.png (a frame of a cued programme).

1. Round trip, every sample programme (``cuecast.material.programmes``; built
   at ``CUECAST_BENCH_MAINJOB_SIZE``, default 640x360, under
   ``results_dir/mainjob-material``): encode with both carriers (x264
   veryfast), transcode the whole marked file with ffmpeg to AAC 128 kbit/s
   and H.264 2 Mbit/s, decode; and the audio carrier alone (audio transcoded
   to AAC 128k, picture copied), decoded from the K layer. Measured: share of
   the sent keys decoded identically (in order), gesture-time errors, packets
   good/repaired/lost per layer, cues undelivered.
2. Speed: encoding with the audio carrier alone a programme of
   ``CUECAST_BENCH_MAINJOB_MINUTES`` minutes (default 60: the journal sample
   looped by stream copy, its subtitles repeated), picture copied — CPU time
   of the process and its ffmpeg children (one core's worth) and wall time;
   the long programme's K layer decoded back (keys compared). Decoding with
   rendering: one sample, the whole decode (carrier extraction, models,
   drawing, compositing with x264 veryfast) pinned to one CPU.
"""

from __future__ import annotations

import difflib
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from bench.tables import md_table, write_csv

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
FIELDS = ("shape_onset_ms", "shape_target_ms", "shape_offset_ms",
          "placement_onset_ms", "placement_target_ms", "placement_offset_ms")


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _ffmpeg(*args) -> None:
    from codec.media import ffmpeg_exe
    subprocess.run([ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", *args], check=True)


def _cli(args: list[str], cpu: int | None = None) -> tuple[dict, float, float]:
    """Run `cuecast ... --json` in a child (pinned to one CPU if asked): (report, wall s, CPU s)."""
    pre = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1",
               LP_NUM_THREADS="1")
    c0, t0 = _cpu_children(), time.monotonic()
    r = subprocess.run([PY, "-m", "cuecast.cli", "-q", *args, "--json"], capture_output=True, text=True,
                       preexec_fn=pre, env=env, cwd=str(ROOT))
    wall, cpu_s = time.monotonic() - t0, _cpu_children() - c0
    # encode exits 4 when some cues are undelivered (its report counts them, and so does this bench)
    if r.returncode not in ((0, 4) if args[0] == "encode" else (0,)):
        raise RuntimeError(f"cuecast {' '.join(args)}: {r.stderr.strip()[-800:]}")
    return json.loads(r.stdout), wall, cpu_s


def agreement(sent, got) -> dict:
    a = [(k.shape, k.placement, k.kind) for k in sent.keys]
    b = [(k.shape, k.placement, k.kind) for k in got.keys]
    sm = difflib.SequenceMatcher(a=a, b=b, autojunk=False)
    errs = []
    n = 0
    for bl in sm.get_matching_blocks():
        for i in range(bl.size):
            x, y = sent.keys[bl.a + i], got.keys[bl.b + i]
            errs += [abs(getattr(x, f) - getattr(y, f)) for f in FIELDS]
            n += 1
    e = np.array(errs or [0])
    return {"keys_sent": len(a), "keys_decoded": len(b), "keys_equal": n,
            "keys_equal_share": round(n / max(1, len(a)), 4),
            "time_err_mean_ms": round(float(e.mean()), 2), "time_err_p95_ms": float(np.percentile(e, 95)),
            "time_err_max_ms": int(e.max()), "within_40ms_share": round(float((e <= 40).mean()), 4)}


def _material(folder: Path, size) -> list:
    from cuecast.material.programmes import PROGRAMMES, build
    out = []
    for name, p in PROGRAMMES.items():
        media = folder / f"{name}.{p.container}"
        srt = folder / f"{name}.srt"
        if not (media.is_file() and srt.is_file()):
            print(f"  building {name} at {size[0]}x{size[1]}", flush=True)
            build(name, folder, size=size)
        out.append((name, media, srt))
    return out


def roundtrip(material, work: Path) -> list[dict]:
    from codec.score import Score
    rows = []
    for name, media, srt in material:
        print(f"  round trip {name}", flush=True)
        for carriers in ("audio,video", "audio"):
            tag = carriers.replace(",", "+")
            marked = work / f"{name}.{tag}.cs.mp4"
            sent_p, got_p = work / f"{name}.{tag}.sent.json", work / f"{name}.{tag}.got.json"
            enc, enc_wall, enc_cpu = _cli(["encode", str(media), "--subs", str(srt), "-o", str(marked),
                                           "--carriers", carriers, "--video-preset", "veryfast",
                                           "--score", str(sent_p)])
            tx = work / f"{name}.{tag}.tx.mp4"
            vargs = ["-c:v", "libx264", "-b:v", "2M", "-preset", "veryfast"] if carriers != "audio" else \
                ["-c:v", "copy"]
            _ffmpeg("-i", str(marked), "-map", "0:v:0", "-map", "0:a:0", "-c:a", "aac", "-b:a", "128k",
                    *vargs, str(tx))
            args = ["decode", str(tx), "--score", str(got_p)]
            if carriers != "audio":
                args += ["-o", str(work / f"{name}.{tag}.cued.mp4")]
            dec, dec_wall, dec_cpu = _cli(args)
            ag = agreement(Score.load(sent_p), Score.load(got_p))
            a = enc["layers"]["audio"]
            row = {"sample": name, "carriers": carriers, "duration_s": round(enc["duration_ms"] / 1000, 1),
                   "cues": enc["cues"], **ag,
                   "audio_capacity_bps": a["capacity_bps"], "audio_K_bps": a["K"]["bits_per_s"],
                   "audio_K_late": a["K"]["late"], "audio_K_never_sent": a["K"]["never_sent"],
                   "video_P_bps": enc["layers"].get("video", {}).get("P", {}).get("bits_per_s"),
                   "cues_undelivered": len(enc["cues_undelivered"]),
                   "K_good": dec["K"]["good"], "K_repaired": dec["K"]["repaired"], "K_lost": dec["K"]["lost"],
                   "P_good": (dec["P"] or {}).get("good"), "P_lost": (dec["P"] or {}).get("lost"),
                   "audio_frames_found": dec["carriers"]["audio"]["frames"],
                   "audio_frames_sent": a["frames_sent"],
                   "layers_seen": "+".join(dec["layers_seen"]), "gaps": len(dec["gaps_ms"]),
                   "encode_wall_s": round(enc_wall, 1), "encode_cpu_s": round(enc_cpu, 1),
                   "decode_wall_s": round(dec_wall, 1), "decode_cpu_s": round(dec_cpu, 1)}
            rows.append(row)
            print(f"    {tag}: keys {ag['keys_equal']}/{ag['keys_sent']}, max time error {ag['time_err_max_ms']} ms, "
                  f"K lost {row['K_lost']}", flush=True)
    return rows


def _long_programme(media: Path, srt: Path, minutes: int, work: Path) -> tuple[Path, Path]:
    from codec.probe import probe
    from encoder.subtitles import read_subtitles
    one = probe(media, scan=True).duration_ms
    n = max(1, -(-minutes * 60000 // one))
    out = work / f"long{minutes}.mp4"
    if not out.is_file():
        _ffmpeg("-stream_loop", str(n - 1), "-i", str(media), "-map", "0", "-c", "copy", str(out))
    period = probe(out, scan=True).duration_ms / n
    cues, _ = read_subtitles(str(srt))
    lines = []
    k = 1
    for i in range(n):
        for c in cues:
            a, b = int(c.start_ms + i * period), int(c.end_ms + i * period)
            lines.append(f"{k}\n{_t(a)} --> {_t(b)}\n{c.text}\n")
            k += 1
    long_srt = work / f"long{minutes}.srt"
    long_srt.write_text("\n".join(lines), encoding="utf-8")
    return out, long_srt


def _t(ms: int) -> str:
    return f"{ms // 3600000:02d}:{ms // 60000 % 60:02d}:{ms // 1000 % 60:02d},{ms % 1000:03d}"


def speed(material, work: Path, minutes: int) -> dict:
    from codec.score import Score
    res = {}
    name, media, srt = next(m for m in material if m[0] == "journal")
    long_media, long_srt = _long_programme(media, srt, minutes, work)
    marked = work / f"long{minutes}.cs.mp4"
    print(f"  encoding {minutes} min, audio carrier alone, one CPU", flush=True)
    enc, wall, cpu = _cli(["encode", str(long_media), "--subs", str(long_srt), "-o", str(marked),
                           "--score", str(work / "long.sent.json")], cpu=0)
    dur = enc["duration_ms"] / 1000
    res["encode_audio_only"] = {"programme_min": round(dur / 60, 1), "wall_s": round(wall, 1),
                                "cpu_s": round(cpu, 1), "x_realtime_cpu": round(dur / cpu, 1),
                                "x_realtime_wall": round(dur / wall, 1), "stages_s": enc["seconds"],
                                "cues": enc["cues"], "keys": enc["keys"],
                                "cues_undelivered": len(enc["cues_undelivered"])}
    print(f"    {dur / cpu:.1f}x real time (CPU), {dur / wall:.1f}x (wall)", flush=True)
    print("  decoding its K layer back", flush=True)
    dec, dwall, dcpu = _cli(["decode", str(marked), "--score", str(work / "long.got.json"),
                             "--carriers", "audio"], cpu=1)
    res["decode_long_k_only"] = {"wall_s": round(dwall, 1), "cpu_s": round(dcpu, 1),
                                 "x_realtime_cpu": round(dur / dcpu, 1),
                                 **agreement(Score.load(work / "long.sent.json"), Score.load(work / "long.got.json"))}
    # decoding with rendering, one CPU
    marked_s = work / "journal.audio+video.cs.mp4"
    if marked_s.is_file():
        print("  decoding journal with rendering, one CPU", flush=True)
        dec, dwall, dcpu = _cli(["decode", str(marked_s), "-o", str(work / "journal.speed.cued.mp4")], cpu=1)
        frames = dec["overlay"]["frames"]
        res["decode_render"] = {"sample": "journal", "frames": frames, "wall_s": round(dwall, 1),
                                "cpu_s": round(dcpu, 1), "fps_wall": round(frames / dwall, 1),
                                "fps_cpu": round(frames / dcpu, 1), "overlay": dec["overlay"],
                                "stages_s": dec["seconds"]}
        print(f"    {frames / dwall:.1f} fps wall, {frames / dcpu:.1f} fps CPU", flush=True)
    return res


def _plot(rows: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    labels = [f"{r['sample']}\n{r['carriers']}" for r in rows]
    x = np.arange(len(rows))
    ax[0].bar(x, [100 * r["keys_equal_share"] for r in rows], color="tab:blue")
    ax[0].axhline(99.5, color="k", ls="--", lw=1, label="target 99.5 %")
    ax[0].set_ylim(min(90, min(100 * r["keys_equal_share"] for r in rows) - 2), 100.5)
    ax[0].set_ylabel("keys decoded equal (%)")
    ax[0].set_xticks(x, labels, fontsize=7)
    ax[0].legend(fontsize=8)
    ax[1].bar(x, [r["time_err_max_ms"] for r in rows], color="tab:orange", label="max")
    ax[1].bar(x, [r["time_err_p95_ms"] for r in rows], color="tab:green", label="p95")
    ax[1].axhline(40, color="k", ls="--", lw=1, label="target 40 ms")
    ax[1].set_ylabel("gesture time error (ms)")
    ax[1].set_xticks(x, labels, fontsize=7)
    ax[1].legend(fontsize=8)
    fig.suptitle("cuecast encode -> AAC 128k + H.264 2M -> cuecast decode")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(results_dir: Path) -> None:
    results_dir = Path(results_dir)
    size = tuple(int(v) for v in os.environ.get("CUECAST_BENCH_MAINJOB_SIZE", "640x360").split("x"))
    minutes = int(os.environ.get("CUECAST_BENCH_MAINJOB_MINUTES", "60"))
    only = os.environ.get("CUECAST_BENCH_MAINJOB_ONLY", "roundtrip,speed").split(",")   # either or both
    mat_dir = results_dir / "mainjob-material"
    work = results_dir / "mainjob-work"
    mat_dir.mkdir(parents=True, exist_ok=True)
    work.mkdir(parents=True, exist_ok=True)
    material = _material(mat_dir, size)
    prev = results_dir / "mainjob.json"
    summary = json.loads(prev.read_text()) if prev.is_file() else {}     # a partial run keeps the rest
    summary["size"] = list(size)
    if "roundtrip" in only:
        rows = roundtrip(material, work)
        summary["roundtrip"] = rows
        cols = ["sample", "carriers", "duration_s", "cues", "keys_sent", "keys_equal", "keys_equal_share",
                "time_err_p95_ms", "time_err_max_ms", "audio_capacity_bps", "audio_K_bps", "video_P_bps",
                "cues_undelivered", "K_good", "K_repaired", "K_lost", "P_lost", "layers_seen",
                "encode_wall_s", "decode_wall_s"]
        (results_dir / "mainjob_roundtrip.md").write_text(
            "# Main job: round trip through AAC 128 kbit/s + H.264 2 Mbit/s\n\n"
            f"Samples at {size[0]}x{size[1]}. `audio,video`: both carriers, the whole file transcoded; "
            "`audio`: the audio carrier alone, audio transcoded, picture copied, cuer resynthesized from K.\n\n"
            + md_table(rows, cols) + "\n\nCommand: `.venv/bin/python -m bench mainjob`\n")
        write_csv(results_dir / "mainjob_roundtrip.csv", rows)
        _plot(rows, results_dir / "mainjob_roundtrip.png")
        cued = work / "journal.audio+video.cued.mp4"
        if cued.is_file():
            from cuecast.demo import contact_sheet
            got = json.loads((work / "journal.audio+video.got.json").read_text())
            ts = [k["placement_target_ms"] for k in got["keys"] if k["kind"] != "rest"]
            contact_sheet(cued, results_dir / "mainjob_frame.png", [ts[len(ts) // 3]], cols=1, width=size[0])
    if "speed" in only:
        summary["speed"] = speed(material, work, minutes)
        sp = summary["speed"]
        lines = ["# Main job: speed\n", "| what | programme | wall | CPU (one core) | x real time (CPU) |",
                 "|---|---|---|---|---|"]
        e = sp["encode_audio_only"]
        lines.append(f"| encode, audio carrier alone, picture copied | {e['programme_min']} min | {e['wall_s']} s "
                     f"| {e['cpu_s']} s | **{e['x_realtime_cpu']}x** |")
        d = sp["decode_long_k_only"]
        lines.append(f"| decode the same, K layer only (keys equal {d['keys_equal_share']}) | "
                     f"{e['programme_min']} min | {d['wall_s']} s | {d['cpu_s']} s | {d['x_realtime_cpu']}x |")
        if "decode_render" in sp:
            r = sp["decode_render"]
            lines.append(f"| decode with rendering + composite (x264 veryfast), one CPU | journal, {r['frames']} "
                         f"frames | {r['wall_s']} s ({r['fps_wall']} fps) | {r['cpu_s']} s | "
                         f"**{r['fps_cpu']} fps** |")
        lines.append(f"\nEncode stages (s): {json.dumps(e['stages_s'])}\n")
        lines.append("CPU = the cuecast process and its ffmpeg children (`getrusage`), pinned to one CPU "
                     "(`sched_setaffinity`), BLAS on one thread. Command: "
                     f"`CUECAST_BENCH_MAINJOB_MINUTES={minutes} .venv/bin/python -m bench mainjob`\n")
        (results_dir / "mainjob_speed.md").write_text("\n".join(lines))
    (results_dir / "mainjob.json").write_text(json.dumps(summary, indent=1, default=str))


if __name__ == "__main__":
    main(ROOT / "bench" / "results")
