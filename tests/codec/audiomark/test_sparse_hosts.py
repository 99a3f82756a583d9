"""The carrier on a sparse host: a solo voice, dry, nothing between its words but 16-bit dither.

Format 1 (one 28-byte mode, a slot only when nearly all of it can carry bits and its quietest fifth is
loud) carried about 40 bit/s on such a voice (5 of 13 slots here): the key layer could not be
delivered. Format 2 chooses per slot the mode the sound carries and must give well over 100 bit/s
during speech, every frame read back after AAC at 96 kbit/s; and a decoder of format 2 still reads
format 1's marks.
"""

import numpy as np
import pytest
import soundfile as sf

from codec.audiomark import AudioModem, Params
from codec.media import run_ffmpeg
from cuecast.material.carrier_corpus import SR, build_piece

KEY = b"sparse host test key"


@pytest.fixture(scope="module")
def voice():
    return build_piece("solo-dry", -23.0, seconds=13.0, seed=4)


def _speech_bps(piece, cap) -> float:
    per = np.asarray(cap.per_second_bps)
    m = piece.speech_mask()
    secs = [s for s in range(len(per)) if m[s * SR:(s + 1) * SR].mean() >= 0.5]
    return float(per[secs].mean())


@pytest.mark.slow
def test_a_dry_solo_voice_carries_over_100_bit_s_during_speech_through_aac_96k(voice, tmp_path):
    m = AudioModem(SR, KEY)
    cap = m.capacity(voice.audio)
    assert _speech_bps(voice, cap) > 100
    rng = np.random.default_rng(1)
    frames = [(s, rng.bytes(b)) for s, b in zip(cap.slot_starts, cap.slot_bytes) if b]
    y = m.embed_frames(voice.audio, m.with_beacons(cap, frames))
    src, mid, out = tmp_path / "in.wav", tmp_path / "mid.m4a", tmp_path / "out.wav"
    sf.write(src, y, SR, subtype="PCM_16")
    run_ffmpeg(["-i", str(src), "-c:a", "aac", "-b:a", "96k", str(mid)], "test encode", timeout=120)
    run_ffmpeg(["-i", str(mid), "-ar", str(SR), str(out)], "test decode", timeout=120)
    z, _ = sf.read(out, always_2d=True)
    got = {f.payload for f in m.detect(z) if f.payload}
    assert got == {f for _, f in frames}


@pytest.mark.slow
def test_format_1_marks_are_still_read(voice):
    old = AudioModem(SR, KEY, Params(frame_format=1, speeds=(1.0,)))
    cap = old.capacity(voice.audio)
    frames = [(s, bytes([k]) * 28) for k, (s, u) in enumerate(zip(cap.slot_starts, cap.usable)) if u]
    assert frames
    y = old.embed_frames(voice.audio, frames)
    got = [(f.start_sample, f.payload, f.mode) for f in AudioModem(SR, KEY).detect(y) if f.payload]
    assert got == [(s, p, 0) for s, p in frames]
