"""Draw a recording for labelling its phoneme onsets by hand (``cuecast.material.human``).

`python -m lab.human_labels SOURCE FILE -o page.png [--from MS] [--to MS]`: the recording's
spectrogram (5 ms hop, 0-4 or 0-8 kHz) over panels of 800 ms, its waveform, a 10 ms grid (50 ms
lines numbered), and its transcription with each phoneme's index -- what the onsets in
``cuecast/material/data/human_onsets.tsv`` were read from. `--check` draws the onsets written
there over it, to be checked again.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def draw(source: str, file: str, out: str, t0: int = 0, t1: int | None = None, check: bool = False) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cuecast.material import human
    rec = next(r for r in human.recordings(source) if r.file == file)
    x, sr = human.load(rec)
    ph = human.transcription(rec.text)
    dur = len(x) * 1000 // sr
    t1 = dur if t1 is None else min(t1, dur)
    panel = 800
    n = max(1, -(-(t1 - t0) // panel))
    fig, axes = plt.subplots(2 * n, 1, figsize=(20, 4.2 * n), gridspec_kw={"height_ratios": [3, 1] * n})
    lab = human.labels().get((source, file), {}) if check else {}
    title = f"{source}/{file}: {rec.text}\n" + "  ".join(f"{k}:{p}" for k, p in enumerate(ph))
    for i in range(n):
        a, b = t0 + i * panel, min(t1, t0 + (i + 1) * panel)
        seg = x[a * sr // 1000:b * sr // 1000]
        ax, aw = axes[2 * i], axes[2 * i + 1]
        if len(seg) > 256:
            from scipy.signal import spectrogram
            nf = int(sr * 0.012)
            f, _, S = spectrogram(seg, fs=sr, nperseg=nf, noverlap=nf - sr // 400, nfft=1024)
            db = 10 * np.log10(S + 1e-12)
            ax.imshow(db, origin="lower", aspect="auto", cmap="gray_r", extent=(a, b, 0, f[-1]),
                      vmin=db.max() - 65, vmax=db.max() - 5)
        ax.set_ylim(0, min(8000, sr / 2))
        aw.plot(np.linspace(a, b, len(seg)), seg, lw=0.5, color="k")
        for axx in (ax, aw):
            axx.set_xlim(a, a + panel)
            for t in range(a - a % 10, b + 1, 10):
                axx.axvline(t, color="r" if t % 50 == 0 else "0.8", lw=0.6 if t % 50 == 0 else 0.3)
        for t in range(a - a % 50, b + 1, 50):
            ax.text(t + 1, min(8000, sr / 2) * 0.93, str(t), color="r", fontsize=8)
        for k, (s, ms) in lab.items():
            if a <= ms < b:
                ax.axvline(ms, color="b", lw=1.2)
                ax.text(ms + 2, min(8000, sr / 2) * 0.8, f"{k}:{s}", color="b", fontsize=11)
    axes[0].set_title(title, fontsize=11, loc="left")
    fig.tight_layout()
    fig.savefig(out, dpi=60)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lab.human_labels", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("source", choices=("asterisk-fr", "ktuberling-fr"))
    ap.add_argument("file")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--from", dest="t0", type=int, default=0)
    ap.add_argument("--to", dest="t1", type=int, default=None)
    ap.add_argument("--check", action="store_true")
    a = ap.parse_args(argv)
    draw(a.source, a.file, a.output, a.t0, a.t1, a.check)
    return 0


if __name__ == "__main__":
    sys.exit(main())
