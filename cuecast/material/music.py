"""Generated music and speech-over-music material for the audio mark's tests and benches.

input:  a duration (ms), a sample rate, a style and a seed;
output: float (n, 2) stereo at broadcast level (about -23 LUFS programme
        loudness, EBU R128), deterministic for given arguments.

Styles of music (each a different difficulty for a watermark):
    "pop"      pads, bass, plucked chords, drums, reverb
    "ambient"  sustained tonal pads only, long reverb (tonal: least masking)
    "piano"    sparse decaying notes with gaps (transients, near silences)
    "rock"     distorted chords and heavy drums (noisy, dense)
``speech_over_music`` puts French espeak-ng speech (``encoder.speech``) over
a bed 12..20 dB below it with pauses; ``speech_and_silence`` is speech with
digital silence between sentences; ``white_noise`` adds noise at an SNR.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, fftconvolve, sosfilt

STYLES = ("pop", "ambient", "piano", "rock")
TARGET_LUFS = -23.0

SENTENCES = (
    "Bonjour à tous, et bienvenue dans notre journal du soir.",
    "Le gouvernement a présenté ce matin son projet de loi sur l'énergie.",
    "Dans les Alpes, la neige est tombée en abondance cette nuit.",
    "Les supporters ont envahi la place pour fêter la victoire de leur équipe.",
    "Il fera beau demain sur la moitié nord du pays, avec quelques nuages en Bretagne.",
    "Une exposition consacrée aux impressionnistes ouvre ses portes à Lyon.",
    "Les prix de l'immobilier continuent de baisser dans les grandes villes.",
    "Après la pause, nous retrouverons notre invité pour parler de cinéma.",
    "Les pêcheurs de Boulogne s'inquiètent de la baisse des quotas.",
    "Chaque année, des milliers de bénévoles nettoient les plages du littoral.",
    "Vous écoutez France Info, il est vingt heures et quart.",
    "Le musée du Louvre a battu son record de fréquentation.",
)


def _loudness(x: np.ndarray, sr: int) -> float:
    try:
        import pyloudnorm
        return float(pyloudnorm.Meter(sr).integrated_loudness(x))
    except ImportError:  # rough fallback: mean square in dBFS, -0.691 as BS.1770
        return float(-0.691 + 10 * np.log10(np.mean(x ** 2) * x.shape[1] + 1e-12))


def to_loudness(x: np.ndarray, sr: int, lufs: float = TARGET_LUFS) -> np.ndarray:
    l = _loudness(x, sr)
    if not np.isfinite(l):
        return x
    return x * 10 ** ((lufs - l) / 20)


def _env(n: int, sr: int, a_ms: float, d_ms: float) -> np.ndarray:
    t = np.arange(n) / sr
    a = np.minimum(1.0, t / max(a_ms / 1000, 1e-4))
    return a * np.exp(-t / max(d_ms / 1000, 1e-4))


def _note(f: float, n: int, sr: int, rng, partials: int = 12, decay_ms: float = 800.0, bright: float = 1.0,
          a_ms: float = 5.0) -> np.ndarray:
    t = np.arange(n) / sr
    y = np.zeros(n)
    for h in range(1, partials + 1):
        fh = f * h * (1 + 0.0004 * h * h)  # slight inharmonicity
        if fh > sr / 2 - 1000:
            break
        amp = (1.0 / h ** (1.2 / bright)) * rng.uniform(0.6, 1.0)
        y += amp * np.sin(2 * np.pi * fh * t + rng.uniform(0, 2 * np.pi)) * np.exp(-t * h / (decay_ms / 1000))
    return y * np.minimum(1.0, t / (a_ms / 1000))


def _pad(freqs, n: int, sr: int, rng, harmonics: int = 10) -> np.ndarray:
    t = np.arange(n) / sr
    y = np.zeros(n)
    for f in freqs:
        for det in (-0.003, 0.0, 0.0031):
            for h in range(1, harmonics + 1):
                fh = f * h * (1 + det)
                if fh > 9000:
                    break
                vib = 0.002 * np.sin(2 * np.pi * rng.uniform(4, 6) * t)
                y += np.sin(2 * np.pi * fh * t * (1 + vib) + rng.uniform(0, 6.28)) / h ** 1.5
    fade = min(n // 4, int(0.3 * sr))
    w = np.ones(n)
    w[:fade] = np.linspace(0, 1, fade)
    w[-fade:] = np.linspace(1, 0, fade)
    return y * w


def _drum(kind: str, sr: int, rng) -> np.ndarray:
    n = int(0.4 * sr)
    t = np.arange(n) / sr
    if kind == "kick":
        f = 45 + 90 * np.exp(-t / 0.04)
        return np.sin(2 * np.pi * np.cumsum(f) / sr) * np.exp(-t / 0.15)
    noise = rng.standard_normal(n)
    if kind == "snare":
        sos = butter(2, [800, 8000], btype="band", fs=sr, output="sos")
        return 0.6 * sosfilt(sos, noise) * np.exp(-t / 0.08) + 0.4 * np.sin(2 * np.pi * 190 * t) * np.exp(-t / 0.05)
    sos = butter(4, 7000, btype="high", fs=sr, output="sos")
    return 0.5 * sosfilt(sos, noise) * np.exp(-t / 0.02)


def _reverb(x: np.ndarray, sr: int, rng, seconds: float, mix: float) -> np.ndarray:
    n = int(seconds * sr)
    t = np.arange(n) / sr
    out = np.empty((len(x), 2))
    for ch in range(2):
        ir = rng.standard_normal(n) * np.exp(-t * 6.9 / seconds)
        ir /= np.sqrt(np.sum(ir ** 2))
        out[:, ch] = (1 - mix) * x[:, ch] + mix * fftconvolve(x[:, ch], ir)[:len(x)]
    return out


def _place(dst: np.ndarray, sig: np.ndarray, at: int, pan: float, gain: float) -> None:
    m = min(len(sig), len(dst) - at)
    if m <= 0 or at < 0:
        return
    l, r = np.cos((pan + 1) * np.pi / 4), np.sin((pan + 1) * np.pi / 4)
    dst[at:at + m, 0] += gain * l * sig[:m]
    dst[at:at + m, 1] += gain * r * sig[:m]


def music(duration_ms: int, sample_rate: int = 48000, style: str = "pop", seed: int = 0,
          lufs: float = TARGET_LUFS) -> np.ndarray:
    """Generated stereo music (n, 2) float64 at `lufs` (integrated loudness)."""
    if style not in STYLES:
        raise ValueError(f"unknown style {style!r}; one of {', '.join(STYLES)}")
    sr = sample_rate
    rng = np.random.default_rng([seed, STYLES.index(style)])
    n = duration_ms * sr // 1000
    x = np.zeros((n, 2))
    bpm = rng.uniform(72, 132)
    beat = int(sr * 60 / bpm)
    root = 110.0 * 2 ** (rng.integers(-3, 6) / 12)
    prog = [[0, 4, 7], [7, 11, 14], [9, 12, 16], [5, 9, 12], [2, 5, 9], [4, 7, 11]]
    order = rng.permutation(len(prog))[:4]
    bar = 4 * beat
    for b0 in range(0, n, bar):
        chord = prog[order[(b0 // bar) % 4]]
        freqs = [root * 2 ** (c / 12) for c in chord]
        m = min(bar + beat, n - b0)
        if style in ("pop", "ambient"):
            _place(x, _pad(freqs, m, sr, rng, 10 if style == "pop" else 14), b0, rng.uniform(-0.5, 0.5),
                   0.25 if style == "pop" else 0.35)
        if style in ("pop", "rock"):
            for k in range(4):
                at = b0 + k * beat
                if at < n:
                    _place(x, _note(freqs[0] / 2, min(beat, n - at), sr, rng, 6, 400, 0.8), at, 0.0, 0.6)
        if style in ("pop", "piano"):
            steps = 8 if style == "pop" else int(rng.integers(3, 9))
            for k in range(steps):
                at = b0 + k * bar // steps + int(rng.integers(0, beat // 8))
                if at >= n or (style == "piano" and rng.random() < 0.25):
                    continue
                f = freqs[k % 3] * 2 ** int(rng.integers(0, 3))
                _place(x, _note(f, min(2 * beat, n - at), sr, rng, 14, rng.uniform(300, 1500), 1.3),
                       at, rng.uniform(-0.8, 0.8), 0.35 * rng.uniform(0.5, 1.0))
        if style == "rock":
            m = min(bar, n - b0)
            t = np.arange(m) / sr
            g = sum(np.sign(np.sin(2 * np.pi * f * t * 2 + rng.uniform(0, 6))) * 0.3 for f in freqs)
            g = np.tanh(3 * g) * 0.25
            sos = butter(2, 4500, fs=sr, output="sos")
            _place(x, sosfilt(sos, g), b0, -0.4, 1.0)
            _place(x, sosfilt(sos, np.roll(g, 37)), b0, 0.4, 1.0)
        if style in ("pop", "rock"):
            for k in range(8):
                at = b0 + k * beat // 2
                if at >= n:
                    continue
                if k % 4 == 0:
                    _place(x, _drum("kick", sr, rng), at, 0.0, 0.9)
                if k % 4 == 2:
                    _place(x, _drum("snare", sr, rng), at, 0.1, 0.6 if style == "pop" else 0.9)
                _place(x, _drum("hat", sr, rng), at, 0.3, 0.3 * rng.uniform(0.5, 1))
    x = _reverb(x, sr, rng, {"ambient": 2.5, "piano": 1.2}.get(style, 0.8), {"ambient": 0.45}.get(style, 0.2))
    return to_loudness(x, sr, lufs)


def speech_track(duration_ms: int, sample_rate: int = 48000, seed: int = 0, pause_ms=(250, 1200),
                 silence_ms=(0, 0)) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Mono French speech (espeak-ng, varied voices and rates) filling duration_ms, and its (start, end) samples.

    Pauses between sentences are drawn from pause_ms; every third gap is
    lengthened by a draw from silence_ms.
    """
    from encoder.speech import synthesize
    sr = sample_rate
    rng = np.random.default_rng([seed, 77])
    n = duration_ms * sr // 1000
    y = np.zeros(n)
    spans = []
    at = int(rng.integers(0, sr // 2))
    i = 0
    voices = ("fr", "fr+f2", "fr+m3", "fr-be", "fr+f4")
    while at < n:
        text = SENTENCES[int(rng.integers(0, len(SENTENCES)))]
        sp = synthesize(text, voice=voices[int(rng.integers(0, len(voices)))], rate=int(rng.integers(140, 190)),
                        pitch=int(rng.integers(35, 65)), sample_rate=sr)
        s = sp.samples.astype(np.float64)
        m = min(len(s), n - at)
        y[at:at + m] += s[:m]
        spans.append((at, at + m))
        at += m + int(rng.integers(pause_ms[0], pause_ms[1] + 1)) * sr // 1000
        i += 1
        if i % 3 == 0 and silence_ms[1] > 0:
            at += int(rng.integers(silence_ms[0], silence_ms[1] + 1)) * sr // 1000
    return y, spans


def speech_over_music(duration_ms: int, sample_rate: int = 48000, style: str = "pop", seed: int = 0,
                      bed_db: float | None = None, lufs: float = TARGET_LUFS) -> np.ndarray:
    """Speech over a music bed 12..20 dB below it (drawn), stereo (n, 2) at `lufs`."""
    sr = sample_rate
    rng = np.random.default_rng([seed, 5])
    sp, _ = speech_track(duration_ms, sr, seed)
    bed = music(duration_ms, sr, style, seed + 1000, lufs=TARGET_LUFS)
    sp2 = np.stack([sp, sp], axis=1)
    sp2 = to_loudness(sp2, sr, TARGET_LUFS)
    rel = bed_db if bed_db is not None else -rng.uniform(12, 20)
    x = sp2 + bed * 10 ** (rel / 20)
    return to_loudness(x, sr, lufs)


def speech_and_silence(duration_ms: int, sample_rate: int = 48000, seed: int = 0,
                       lufs: float = TARGET_LUFS) -> np.ndarray:
    """Speech with digital silence between sentences (and some 1-3 s silences), stereo (n, 2)."""
    sp, _ = speech_track(duration_ms, sample_rate, seed, pause_ms=(300, 900), silence_ms=(1000, 3000))
    x = np.stack([sp, sp], axis=1)
    return to_loudness(x, sample_rate, lufs)


def white_noise(x: np.ndarray, snr_db: float, seed: int = 0) -> np.ndarray:
    """x plus white Gaussian noise at snr_db below the signal's mean power (all channels)."""
    rng = np.random.default_rng([seed, 99])
    p = float(np.mean(np.asarray(x, dtype=np.float64) ** 2))
    return x + rng.standard_normal(np.shape(x)) * np.sqrt(p * 10 ** (-snr_db / 10))
