"""Speed of the media plumbing on a one-hour programme.

What the main job needs: marking a one-hour programme with the audio carrier
alone (video stream copied) at 20x real time or better on one core, and
compositing the cuer at 25 fps or better. Measured here, without any marker
or renderer (their own benches time those):

- probe:      ``probe(scan=True)`` (every packet read, nothing decoded);
- audio pass: decode the first audio track through a pipe in one-second
              blocks, touch every sample, and write the programme back with
              the audio re-encoded like the input's (AAC 128 kbit/s stereo
              48 kHz) and every other stream copied — the encoder's whole
              media cost for the audio carrier;
- the same for MPEG-TS with MP2 at 192 kbit/s;
- composite:  a 30 % RGBA overlay drawn onto a 1280x720 H.264 programme and
              the picture re-encoded (x264 veryfast, one thread).

Speeds are programme time over wall time, and over the CPU time of this
process and its ffmpeg children together (the "one core" figure: the
machine is shared). The programme: 60 s of generated 1280x720 25 fps H.264
at about 2 Mbit/s with AAC music, looped (stream copy) to
CUECAST_BENCH_MUX_MINUTES minutes (default 60).

Writes mux.md, mux.csv, mux.json and mux.png under the results folder.
"""

from __future__ import annotations

import json
import os
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.tables import write_csv
from codec.media import run_ffmpeg
from codec.probe import probe
from codec.mediaread import audio_blocks
from cuecast.material.programmes import encode_programme
from codec.mediawrite import VideoSettings
from decoder.mux import composite, placement
from encoder.mux import write_programme

SR = 48000
FPS = 25


def _cpu() -> float:
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def _timed(fn):
    w0, c0 = time.monotonic(), _cpu()
    out = fn()
    return out, time.monotonic() - w0, _cpu() - c0


def _base_programme(path: Path, seconds: int = 60) -> None:
    from cuecast.material.music import music
    from cuecast.material.programmes import PROGRAMMES, pictures
    p = PROGRAMMES["journal"]
    audio = music(seconds * 1000, SR, "pop", seed=3).astype(np.float32)
    frames = (f for _, f in zip(range(seconds * FPS), pictures(p, [], (1280, 720))))
    encode_programme(path, frames, (1280, 720), FPS, [audio], SR, container="mp4", video_bitrate="2000k",
                     preset="ultrafast")


def _loop(src: Path, out: Path, minutes: int) -> None:
    run_ffmpeg(["-stream_loop", str(minutes - 1), "-i", str(src), "-map", "0", "-c", "copy",
                "-movflags", "+faststart", str(out)], "looping the bench programme")


def _audio_pass(src: Path, out: Path, info) -> int:
    a = info.audio_stream(0)

    def marked():
        for b in audio_blocks(src, a.sample_rate, info=info):
            yield b * np.float32(0.999)       # every sample touched, as a marker would

    r = write_programme(src, out, audio=marked(), info=info)
    return r.audio_samples


def main(results_dir: Path) -> None:
    results_dir = Path(results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    minutes = int(os.environ.get("CUECAST_BENCH_MUX_MINUTES", "60"))
    rows = []
    with tempfile.TemporaryDirectory(prefix="cuecast-bench-mux-") as td:
        td = Path(td)
        base = td / "base.mp4"
        _base_programme(base)
        hour = td / "hour.mp4"
        _loop(base, hour, minutes)
        info, w, c = _timed(lambda: probe(hour, scan=True))
        dur = info.duration_ms / 1000
        rows.append(("probe (scan every packet)", "mp4", dur, w, c))
        n, w, c = _timed(lambda: _audio_pass(hour, td / "marked.mp4", info))
        # (the loop's joins each drop an AAC priming frame: a few ms of audio per minute fewer than the index says)
        if n < (info.duration_ms - 2000 * minutes) * SR // 1000:
            raise RuntimeError(f"the audio pass wrote {n} samples for a {info.duration_ms} ms programme")
        rows.append(("audio pass: AAC 128k re-encoded, video copied", "mp4", dur, w, c))
        (td / "marked.mp4").unlink()
        # MPEG-TS with MP2
        ts = td / "hour.ts"
        run_ffmpeg(["-i", str(hour), "-map", "0:v", "-map", "0:a", "-c:v", "copy", "-c:a", "mp2", "-b:a", "192k",
                    "-f", "mpegts", str(ts)], "the MPEG-TS bench programme")
        hour.unlink()
        tinfo = probe(ts, scan=True)
        n, w, c = _timed(lambda: _audio_pass(ts, td / "marked.ts", tinfo))
        rows.append(("audio pass: MP2 192k re-encoded, video copied", "mpegts", tinfo.duration_ms / 1000, w, c))
        ts.unlink()
        (td / "marked.ts").unlink()
        # compositing, on the 60 s base programme
        binfo = probe(base, scan=True)
        place = placement(1280, 720, "bottom-right", "30%", aspect=0.8)
        frame = np.zeros((place.height, place.width, 4), np.uint8)
        frame[8:-8, 8:-8] = (230, 190, 160, 255)

        def overlay():
            for k in range(binfo.video_stream(0).frames or 1500):
                f = frame.copy()
                f[20:60, (k * 4) % (place.width - 40):(k * 4) % (place.width - 40) + 20] = (40, 40, 40, 255)
                yield f

        vs = VideoSettings(preset="veryfast", options=("-threads", "1"))
        _, w, c = _timed(lambda: composite(base, td / "cued.mp4", overlay(), place, info=binfo, video_settings=vs))
        rows.append(("composite: 30% overlay, 720p x264 veryfast 1 thread", "mp4", binfo.duration_ms / 1000, w, c))

    table = [{"step": s, "container": k, "programme_s": round(d, 1), "wall_s": round(w, 2), "cpu_s": round(c, 2),
              "x_real_time_wall": round(d / w, 1), "x_real_time_cpu": round(d / c, 1),
              "fps_wall": round(d * FPS / w, 1) if s.startswith("composite") else None,
              "fps_cpu": round(d * FPS / c, 1) if s.startswith("composite") else None}
             for s, k, d, w, c in rows]
    (results_dir / "mux.json").write_text(json.dumps({"minutes": minutes, "rows": table}, indent=1) + "\n")
    write_csv(results_dir / "mux.csv", table)
    md = [f"# Media plumbing speed ({minutes} min programme; composite on 60 s)", "",
          "| step | container | programme (s) | wall (s) | CPU (s) | × real time (wall) | × real time (CPU) "
          "| fps (wall) | fps (CPU) |",
          "|---|---|---|---|---|---|---|---|---|"]
    for r in table:
        md.append(f"| {r['step']} | {r['container']} | {r['programme_s']} | {r['wall_s']} | {r['cpu_s']} | "
                  f"{r['x_real_time_wall']} | {r['x_real_time_cpu']} | {r['fps_wall'] or ''} | {r['fps_cpu'] or ''} |")
    md += ["", "Targets: audio pass ≥ 20× real time on one core; composite ≥ 25 fps.",
           "Measured by `CUECAST_BENCH_MUX_MINUTES=60 .venv/bin/python -m bench mux`."]
    (results_dir / "mux.md").write_text("\n".join(md) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 3.5))
    labels = [r["step"].split(":")[0] + f" ({r['container']})" for r in table]
    y = np.arange(len(table))
    ax.barh(y - 0.2, [r["x_real_time_wall"] for r in table], 0.4, label="wall")
    ax.barh(y + 0.2, [r["x_real_time_cpu"] for r in table], 0.4, label="CPU (one core)")
    ax.axvline(20, color="k", ls="--", lw=1)
    ax.text(20, len(table) - 0.5, " 20×: audio pass target", va="top")
    ax.axvline(1, color="r", ls=":", lw=1)
    ax.text(1, len(table) - 0.5, " 1× (25 fps):\n composite target", va="top", color="r")
    ax.set_yticks(y, labels)
    ax.set_xscale("log")
    ax.set_xlabel("× real time")
    ax.legend(loc="center right")
    ax.set_title(f"cuecast media plumbing, {minutes} min programme")
    fig.tight_layout()
    fig.savefig(results_dir / "mux.png", dpi=120)
    plt.close(fig)
    for line in md:
        print(line)
