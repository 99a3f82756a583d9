"""The programme's audio for the page: decoded once, as WAV for playback and as waveform peaks.

input:  the programme (any media file ffmpeg reads), its audio track number;
output: ``Programme``: mono float32 samples at ``RATE`` (the aligner's rate,
        so the same decode times the cues), ``wav_bytes()`` (16-bit PCM WAV,
        what the page's <audio> plays) and ``peaks(n)`` (min/max per bucket,
        what the timeline draws).
"""

from __future__ import annotations

import io
import os
import wave
from dataclasses import dataclass

import numpy as np

from codec import mediaread, probe
from codec.errors import MediaError

from ..align import RATE

#: the most peak buckets one request may ask for
MAX_PEAKS = 200_000


@dataclass
class Programme:
    samples: np.ndarray     # float32, mono, in [-1, 1]
    sample_rate: int

    @classmethod
    def decode(cls, path: str | os.PathLike, stream: int = 0) -> "Programme":
        info = probe.probe(path)
        if not info.audio:
            raise MediaError(f"{path}: the programme has no audio track to review against")
        a = mediaread.read_audio(path, stream, sample_rate=RATE, channels=1, info=info)
        return cls(np.ascontiguousarray(a.samples.reshape(-1), np.float32), a.sample_rate)

    @property
    def duration_ms(self) -> int:
        return len(self.samples) * 1000 // self.sample_rate

    def wav_bytes(self) -> bytes:
        pcm = np.clip(np.round(self.samples * 32767.0), -32768, 32767).astype("<i2")
        buf = io.BytesIO()
        with wave.open(buf, "wb") as w:
            w.setnchannels(1)
            w.setsampwidth(2)
            w.setframerate(self.sample_rate)
            w.writeframes(pcm.tobytes())
        return buf.getvalue()

    def peaks(self, n: int) -> dict:
        """``n`` buckets over the whole programme: per bucket the min and max, in 1/1000 of full scale."""
        n = max(1, min(int(n), MAX_PEAKS, max(1, len(self.samples))))
        x = self.samples
        edges = (np.arange(n + 1, dtype=np.int64) * len(x)) // n
        lo = np.zeros(n, np.int32)
        hi = np.zeros(n, np.int32)
        if len(x):
            mins = np.minimum.reduceat(x, edges[:-1])
            maxs = np.maximum.reduceat(x, edges[:-1])
            lo = np.round(mins * 1000).astype(np.int32)
            hi = np.round(maxs * 1000).astype(np.int32)
        return {"n": n, "duration_ms": self.duration_ms, "min": lo.tolist(), "max": hi.tolist()}
