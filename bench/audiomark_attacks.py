"""The broadcast chain the audio mark must survive, as functions (n, ch) float -> (n', ch') float.

Codecs run through ffmpeg (``codec.media``); the rest is numpy. Every
attack returns audio at the rate it was given (``resample`` goes away and
back), and a name for tables.
"""

from __future__ import annotations

import os
import tempfile
from typing import Callable

import numpy as np
import soundfile as sf

from codec.media import run_ffmpeg

Attack = Callable[[np.ndarray, int, np.random.Generator], np.ndarray]


def _through(x: np.ndarray, sr: int, enc_args: list[str], ext: str, dec_args: list[str] | None = None,
             channels: int | None = None) -> np.ndarray:
    with tempfile.TemporaryDirectory(prefix="cuecast-attack-") as d:
        src, mid, out = (os.path.join(d, n) for n in ("in.wav", "mid." + ext, "out.wav"))
        sf.write(src, np.clip(x, -1, 1), sr, subtype="FLOAT")
        run_ffmpeg(["-i", src, *enc_args, mid], f"attack encode ({' '.join(enc_args)})", timeout=600)
        ch = ["-ac", str(channels)] if channels else []
        run_ffmpeg(["-i", mid, *(dec_args or []), *ch, "-ar", str(sr), "-c:a", "pcm_f32le", out],
                   "attack decode", timeout=600)
        y, _ = sf.read(out, dtype="float64", always_2d=True)
    return y


def codec(enc: str, bitrate: str, ext: str, extra: tuple[str, ...] = ()) -> Attack:
    def f(x, sr, rng):
        return _through(x, sr, ["-c:a", enc, "-b:a", bitrate, *extra], ext, channels=x.shape[1])
    return f


def resample(via: int) -> Attack:
    def f(x, sr, rng):
        return _through(x, sr, ["-af", f"aresample={via}", "-c:a", "pcm_f32le"], "wav", channels=x.shape[1])
    return f


def gain(db: float) -> Attack:
    def f(x, sr, rng):  # a broadcast chain clips at full scale and carries 16 bits
        y = np.clip(x * 10 ** (db / 20), -1, 1 - 1 / 32768)
        return np.round(y * 32768) / 32768
    return f


def loudnorm(x, sr, rng):
    return _through(x, sr, ["-af", "loudnorm=I=-23:TP=-2:LRA=7", "-ar", str(sr), "-c:a", "pcm_f32le"], "wav",
                    channels=x.shape[1])


def mono(x, sr, rng):
    return _through(x, sr, ["-ac", "1", "-c:a", "pcm_f32le"], "wav")


def noise(snr_db: float) -> Attack:
    def f(x, sr, rng):
        p = float(np.mean(x ** 2))
        return x + rng.standard_normal(x.shape) * np.sqrt(p * 10 ** (-snr_db / 10))
    return f


def cut(x, sr, rng):
    return x[int(rng.integers(1, 3 * sr)):]


def tandem(*attacks: Attack) -> Attack:
    def f(x, sr, rng):
        for a in attacks:
            x = a(x, sr, rng)
        return x
    return f


def none(x, sr, rng):
    return x


def speed(factor: float) -> Attack:
    """Played faster by ``factor`` (pitch and tempo together: 25/24 is film shown at 25 fps)."""
    def f(x, sr, rng):
        return _through(x, sr, ["-af", f"asetrate={sr * factor:.6f},aresample={sr}", "-c:a", "pcm_f32le"], "wav",
                        channels=x.shape[1])
    return f


def tempo(factor: float) -> Attack:
    """Tempo changed by ``factor`` with the pitch kept (ffmpeg's atempo, a WSOLA time stretch)."""
    def f(x, sr, rng):
        return _through(x, sr, ["-af", f"atempo={factor}", "-c:a", "pcm_f32le"], "wav", channels=x.shape[1])
    return f


def carrier_chain() -> dict[str, Attack]:
    """Issue 19's list: the codecs a programme meets on air, and the speed changes some channels apply."""
    return {
        "none": none,
        "aac-128k": codec("aac", "128k", "m4a"),
        "aac-96k": codec("aac", "96k", "m4a"),
        "mp2-192k": codec("mp2", "192k", "mp2"),
        "ac3-192k": codec("ac3", "192k", "ac3"),
        "eac3-192k": codec("eac3", "192k", "eac3"),
        "opus-64k": codec("libopus", "64k", "opus"),
        "speed+4%": speed(25 / 24),
        "tempo+1%": tempo(1.01),
        "tempo-1%": tempo(0.99),
    }


def broadcast_chain() -> dict[str, Attack]:
    """The issue's list, in order (HE-AAC is absent: this ffmpeg has no libfdk_aac)."""
    aac128 = codec("aac", "128k", "m4a")
    mp2 = codec("mp2", "192k", "mp2")
    return {
        "none": none,
        "aac-128k": aac128,
        "aac-96k": codec("aac", "96k", "m4a"),
        "mp2-192k": mp2,
        "ac3-192k": codec("ac3", "192k", "ac3"),
        "mp3-128k": codec("libmp3lame", "128k", "mp3"),
        "resample-44.1k": resample(44100),
        "gain-10dB": gain(-10.0),
        "gain+6dB": gain(6.0),
        "loudnorm-r128": loudnorm,
        "mono": mono,
        "noise-30dB": noise(30.0),
        "cut-start": cut,
        "aac-128k+mp2-192k": tandem(aac128, mp2),
    }


def has_encoder(name: str) -> bool:
    import subprocess
    from codec.media import ffmpeg_exe
    r = subprocess.run([ffmpeg_exe(), "-hide_banner", "-encoders"], capture_output=True, text=True)
    return any(line.split()[1:2] == [name] for line in r.stdout.splitlines() if line.strip())
