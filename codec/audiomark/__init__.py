"""The audio watermark modem (see docs/audiomark.md).

    from codec.audiomark import AudioModem
    m = AudioModem(sample_rate=48000, key=b"...")
    marked = m.embed(audio, payload)          # audio (n, ch) float
    for f in m.detect(marked): f.start_sample, f.payload, f.sync_score, f.error_estimate
    m.capacity(audio)                          # CapacityProfile
"""

from .modem import AudioModem, CapacityProfile, DetectedFrame
from .params import FORMAT, TUNING, FrameFormat, MaskMode, Params

__all__ = ["AudioModem", "CapacityProfile", "DetectedFrame", "FORMAT", "FrameFormat", "MaskMode", "Params", "TUNING"]
