"""The acoustic model's training material: espeak-ng's training voices (``cuecast.material.voices``
``espeak-train``: none of the test voices, none of the aligner's DTW references) reading the
reference cuer's corpus 3 sentences (none of the bench's sentences), made unlike espeak-ng.

Per utterance: a rate (110-230 words/min) and a pitch (10-90), then resampled by 0.82-1.22 (the
vocal tract and the pitch move together, as from a child's to a large man's), a piecewise tempo
warp (0.8-1.25x), a spectral tilt, jitter of the level. Per programme (40 s): utterances 0.15-1.5 s
apart, a synthetic room (half of them, RT60 0.3-0.7 s), a music or pink-noise bed at 0-25 dB or
none, and a quarter through a telephone channel (300-3400 Hz, 8 kHz, mu-law). Labels: the chart
phoneme of each 10 ms frame from espeak-ng's events (carried through the resampling and the warp),
non-speech (``encoder.acoustic.SIL``) elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from encoder import acoustic

SR = 16000


@dataclass
class Piece:
    feats: np.ndarray   # (frames, N_MELS), normalized
    labels: np.ndarray  # (frames,) class index


def sentences() -> list[str]:
    from lab.cuer.corpus import sentences as c3
    return [s.text for s in c3()]


def _espeak(text: str, voice: str, rng: np.random.Generator) -> tuple[np.ndarray, list[tuple[str, int, int]]]:
    from encoder import speech
    sp = speech.synthesize(text, voice=voice, rate=int(rng.integers(110, 231)), pitch=int(rng.integers(10, 91)),
                           sample_rate=SR)
    ph = sp.spoken()
    if not ph:
        return np.zeros(0, np.float32), []
    a0, b0 = ph[0][1], ph[-1][2]
    return sp.samples[a0:b0], [(s, a - a0, b - a0) for s, a, b in ph]


def _utterance(x: np.ndarray, ph: list[tuple[str, int, int]],
               rng: np.random.Generator) -> tuple[np.ndarray, list[tuple[str, int, int]]]:
    """One utterance made unlike itself: formants and pitch moved, tempo warped, tilted, a level."""
    from cuecast.material.timed import tempo_warp, tilt
    from scipy.signal import resample_poly
    # formant and pitch shift: play the samples at another rate (resample by up/down)
    f = float(rng.uniform(0.82, 1.22))
    up, down = 100, int(round(100 * f))
    x = resample_poly(x, up, down).astype(np.float32)
    ph = [(s, a * up // down, b * up // down) for s, a, b in ph]
    x, fwd = tempo_warp(x, rng)
    ph = [(s, int(fwd(a)), int(fwd(b))) for s, a, b in ph]
    x = tilt(x, rng) * np.float32(10 ** (rng.uniform(-6, 3) / 20))
    return x.astype(np.float32), ph


def _telephone(x: np.ndarray) -> np.ndarray:
    from scipy.signal import butter, resample_poly, sosfilt
    sos = butter(6, [300, 3400], btype="band", fs=SR, output="sos")
    y = resample_poly(sosfilt(sos, x), 1, 2)
    mu = 255.0
    peak = np.max(np.abs(y)) + 1e-9
    q = np.sign(y / peak) * np.log1p(mu * np.abs(y / peak)) / np.log1p(mu)
    q = np.round(q * 127) / 127
    y = np.sign(q) * (np.expm1(np.abs(q) * np.log1p(mu)) / mu) * peak
    return resample_poly(y, 2, 1).astype(np.float32)


def programme(seed: int, voices: list[str], texts: list[str], seconds: float = 40.0,
              recorded: list | None = None, recorded_share: float = 0.0) -> Piece:
    """One augmented training programme (see the module doc).

    ``recorded``: labelled recordings (``human_corpus.Labelled``), said in ``recorded_share`` of the
    utterances instead of espeak-ng."""
    from cuecast.material.timed import music_bed, noise_bed, room
    rng = np.random.default_rng(seed)
    n = int(seconds * SR)
    track = np.zeros(n, np.float32)
    lab = np.full(n // acoustic.HOP, acoustic.CLASSES.index(acoustic.SIL), np.int64)
    index = {c: k for k, c in enumerate(acoustic.CLASSES)}
    pos = int(rng.uniform(0.2, 1.0) * SR)
    while True:
        if recorded and rng.random() < recorded_share:
            r = recorded[int(rng.integers(len(recorded)))]
            x, ph = _utterance(r.samples, r.phonemes, rng)
        else:
            x, ph = _utterance(*_espeak(texts[int(rng.integers(len(texts)))], voices[int(rng.integers(len(voices)))],
                                        rng), rng)
        if not ph:
            continue
        if pos + len(x) > n - SR // 4:
            break
        track[pos:pos + len(x)] += x
        for s, a, b in ph:
            lab[(pos + a) // acoustic.HOP:(pos + b) // acoustic.HOP] = index[s]
        pos += len(x) + int(rng.uniform(0.15, 1.5) * SR)
    if rng.random() < 0.5:
        track = room(track, rng, SR)
    rms = float(np.sqrt(np.mean(track[lab.repeat(acoustic.HOP)[:n] != index[acoustic.SIL]] ** 2)) + 1e-9) \
        if len(lab) else 1.0
    track *= np.float32(0.07 / rms)
    kind = rng.choice(["music", "noise", "none"], p=[0.45, 0.35, 0.2])
    if kind != "none":
        bed = music_bed(n, rng, SR) if kind == "music" else noise_bed(n, rng, SR)
        snr = rng.uniform(0, 25)
        bed *= np.float32(0.07 / (np.sqrt(np.mean(bed ** 2)) + 1e-9) / 10 ** (snr / 20))
        track = track + bed
    if rng.random() < 0.25:
        track = _telephone(track)
    track += np.float32(1e-4) * rng.standard_normal(n).astype(np.float32)  # a recording's floor
    f = acoustic.features(np.clip(track, -1, 1))
    m = min(len(f), len(lab))
    return Piece(f[:m], lab[:m])


def save(path: str, pieces: list[Piece]) -> None:
    np.savez_compressed(path, **{f"f{k}": p.feats for k, p in enumerate(pieces)},
                        **{f"y{k}": p.labels for k, p in enumerate(pieces)})


def load(path: str) -> list[Piece]:
    z = np.load(path)
    n = len([k for k in z.files if k.startswith("f")])
    return [Piece(z[f"f{k}"], z[f"y{k}"]) for k in range(n)]
