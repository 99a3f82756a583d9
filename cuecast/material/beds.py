"""Music beds for the sample programmes: generated, stereo, deterministic.

input:  a length in samples, a sample rate, a style and a seed;
output: float32 (n, 2) samples peaking near -6 dBFS: a chord progression on
        soft pads with a bass line, and (style "pulse") a light beat with a
        hi-hat — the kind of bed a news programme or a magazine runs under
        its speech. Nothing here is random at play time: the same arguments
        give the same samples.
"""

from __future__ import annotations

import numpy as np

#: chord roots (semitones above A2 = 110 Hz) and qualities of the progressions
PROGRESSIONS = {
    "news": [(0, "m"), (8, ""), (3, ""), (10, "")],        # Am F C G
    "warm": [(3, ""), (10, ""), (0, "m"), (8, "")],        # C G Am F
    "calm": [(5, "m7"), (10, "7"), (3, "maj7"), (8, "maj7")],
}
_INTERVALS = {"": (0, 4, 7), "m": (0, 3, 7), "7": (0, 4, 7, 10), "m7": (0, 3, 7, 10), "maj7": (0, 4, 7, 11)}


def _tone(f: float, n: int, sr: int, harmonics: int, rng: np.random.Generator) -> np.ndarray:
    t = np.arange(n) / sr
    y = np.zeros(n)
    for h in range(1, harmonics + 1):
        detune = 1 + rng.normal(0, 0.0015)
        y += np.sin(2 * np.pi * f * h * detune * t + rng.uniform(0, 2 * np.pi)) / h ** 1.6
    return y


def _envelope(n: int, sr: int, attack: float, release: float) -> np.ndarray:
    e = np.ones(n)
    a = min(n, int(attack * sr))
    r = min(n - a, int(release * sr))
    if a:
        e[:a] = np.linspace(0, 1, a)
    if r:
        e[n - r:] = np.linspace(1, 0, r)
    return e


def bed(n: int, sample_rate: int = 48000, style: str = "news", seed: int = 1, tempo: float = 96.0,
        pulse: bool = True) -> np.ndarray:
    """A music bed of n samples (float32, (n, 2))."""
    rng = np.random.default_rng(seed)
    prog = PROGRESSIONS[style]
    beat = int(round(60 / tempo * sample_rate))
    bar = 4 * beat
    out = np.zeros((n, 2))
    pos = 0
    k = 0
    while pos < n:
        root, qual = prog[k % len(prog)]
        m = min(bar, n - pos)
        for j, iv in enumerate(_INTERVALS[qual]):
            f = 220.0 * 2 ** ((root + iv) / 12)
            y = _tone(f, bar, sample_rate, 6, rng) * _envelope(bar, sample_rate, 0.35, 0.5) * 0.10
            pan = 0.3 + 0.4 * (j / max(1, len(_INTERVALS[qual]) - 1))
            out[pos:pos + m, 0] += y[:m] * (1 - pan)
            out[pos:pos + m, 1] += y[:m] * pan
        # bass: root on beats 1 and 3
        for b in (0, 2):
            s = pos + b * beat
            if s >= n:
                break
            L = min(2 * beat, n - s)
            y = _tone(110.0 * 2 ** (root / 12) / 2, 2 * beat, sample_rate, 4, rng)
            y *= np.exp(-np.arange(2 * beat) / (0.6 * sample_rate)) * 0.22
            out[s:s + L] += y[:L, None]
        if pulse:
            for b in range(8):                       # hi-hat on the eighths, kick on 1 and 3
                s = pos + b * beat // 2
                if s >= n:
                    break
                L = min(int(0.05 * sample_rate), n - s)
                hh = rng.normal(0, 1, L) * np.exp(-np.arange(L) / (0.012 * sample_rate))
                hh = np.diff(hh, prepend=0) * (0.05 if b % 2 else 0.03)
                out[s:s + L, 0] += hh * 0.8
                out[s:s + L, 1] += hh
                if b in (0, 4):
                    L2 = min(int(0.25 * sample_rate), n - s)
                    tt = np.arange(L2) / sample_rate
                    kick = np.sin(2 * np.pi * (50 * tt + 60 * (1 - np.exp(-tt * 30)) / 30)) * np.exp(-tt * 14) * 0.35
                    out[s:s + L2] += kick[:, None]
        pos += bar
        k += 1
    peak = np.max(np.abs(out)) or 1.0
    return (out * (0.5 / peak)).astype(np.float32)
