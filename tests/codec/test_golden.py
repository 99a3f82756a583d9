"""Golden vectors: what goes on air, and what both sides compute from it, byte for byte.

Each test computes one thing of the format from fixed inputs (a score written out below, a payload,
a key) and compares a SHA-256 digest (first 16 hex digits) with the one recorded here. The encoder
and the decoder run this same code, so a digest that changes means the bytes on air, or what a
set-top box draws from them, changed: marks or streams made before no longer read the same. That is
a format break, never a refactoring's side effect: bump the format version of the part concerned
(docs/stream.md, docs/audiomark.md, codec/videomark/params.py VERSION, the models' VERSION) and say
so in the commit, or find what changed by mistake. The pins of numpy, scipy and onnxruntime in
pyproject.toml are part of this contract.

Regenerate (after a deliberate format change only): ``.venv/bin/python tests/codec/test_golden.py``
prints every digest as this file lists them; copy the ones that changed into GOLDEN.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from codec import phasing
from codec.keys import keys_for_phonemes
from codec.score import DEFAULT_TIMING, PhonemeTime, Score

KEY = b"cuecast-golden-vector-key"
PAYLOAD = bytes(range(32))

GOLDEN = {
    "stream_k": "470a934470b6454b",           # K layer packets of SCORE (FEC 8+2, 400 bit/s)
    "synth_track": "3e4d903c3f7f4d39",        # synthesizer's 120 fps parameter track of SCORE
    "stream_kp": "4594a3b844732eae",          # K + P layer packets (P from the synth track)
    "decoded_p_track": "7cc4b40ed1eb493e",    # the decoder's P track from those packets
    "audio_frame_m0": "b383eff0ea8d48d0",     # audio carrier raw frame bits, modes 0..3
    "audio_frame_m1": "659cf4f227097abf",
    "audio_frame_m2": "ffa9ae98140686b7",
    "audio_frame_m3": "84824b4503cdce80",
    "audio_tables": "9b4115afa21e24f6",       # keyed bins, sync word, bit order, filler
    "audio_chips": "f26eea4017816ec0",        # keyed spreading vectors, dithers, lattice steps
    "video_bits": "dd6c9b57ae4c92fd",         # video carrier packet bits (run-in included)
    "video_band_1080": "8a9766d80a8814db",    # the band's luma as marked at 1080p25
    "video_band_720": "b15154aa7d49ceab",     # ... at 720p50
    "onnx_markers": "8089d5bbf83a21a9",       # shipped cuer.onnx on PARAMS (float32)
    "numpy_markers": "862df5347b5cb222",      # shipped cuer.npz's numpy forward on PARAMS (float64)
}


def digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(a if isinstance(a, bytes) else np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def golden_score() -> Score:
    """Fourteen French phonemes with fixed times (one breath group, 9 keys once phased)."""
    syms = ["b", "ɔ̃", "ʒ", "u", "ʁ", "a", "t", "u", "s", "l", "ɛ", "m", "ɔ̃", "d"]
    durs = [90, 180, 110, 170, 90, 150, 80, 160, 120, 70, 150, 90, 200, 110]
    ph, t = [], 700
    for s, d in zip(syms, durs):
        ph.append(PhonemeTime(s, t, t + d, 0))
        t += d
    return Score(phonemes=ph, keys=phasing.phase(keys_for_phonemes(syms), ph, DEFAULT_TIMING), duration_ms=t + 700)


def golden_params() -> np.ndarray:
    """40 frames of the 29 model parameters on a grid of sixteenths (exact in float32 and float64)."""
    return (np.arange(40 * 29).reshape(40, 29) % 17 - 8) / 16.0


# --- computations (shared by the tests and the regeneration below) ----------------------------------

def _models():
    from codec.cuer import models
    try:
        return models.load()
    except Exception as e:          # a checkout without `make models`
        pytest.skip(f"no shipped cuer models: {e}")


def _synth_track(m):
    from codec.synth import Synthesizer
    return Synthesizer(m).synthesize(golden_score(), fps=120).params


def _stream(track=None) -> bytes:
    from codec.stream import player, scheduler
    # the encoder's own choices (quality, rounding, search) pinned: they are not the format, and a
    # better encoder must not move these digests
    pcfg = None if track is None else player.PConfig(fps=120, quality=44, deadzone=0.34, rdo_lambda=0.3)
    return scheduler.to_bytes(scheduler.build_all(golden_score(), track, scheduler.StreamConfig(), pcfg,
                                                  400.0 if track is None else 4000.0))


def _audio_modem():
    from codec.audiomark.modem import AudioModem
    return AudioModem(48000, KEY)


def _video_band(width, height, fps):
    from codec.videomark import VideoModem
    vm = VideoModem(width, height, fps, 1, KEY)
    return vm.embed_frame(np.full((height, width), 128, np.uint8), PAYLOAD, 513)[:vm.embed_lines]


def compute() -> dict[str, str]:
    """Every digest of GOLDEN, as this code computes it now."""
    from codec.cuer import models as M
    from lab.cuer import onnx_export
    from codec.stream.reassembly import Reassembler
    from codec.videomark import VideoModem
    out = {"stream_k": digest(_stream())}
    m = _models()
    track = _synth_track(m)
    out["synth_track"] = digest(track)
    kp = _stream(track)
    out["stream_kp"] = digest(kp)
    r = Reassembler()
    r.push_stream(kp)
    out["decoded_p_track"] = digest(r.p_track(n_frames=len(track)).params)
    am = _audio_modem()
    for mode in range(am.params.n_modes):
        out[f"audio_frame_m{mode}"] = digest(am.frame_bits(PAYLOAD[:am.params.modes[mode]], mode))
    out["audio_tables"] = digest(am.sync_bins, am.data_bins, am.sync_word, am.bit_order, am.filler)
    out["audio_chips"] = digest(am.sync_u, am.data_u, am.data_dither,
                                np.array([am.sync_dither, am.delta, am.delta_sync]))
    out["video_bits"] = digest(VideoModem(1920, 1080, 25, 1, KEY).packet_bits(PAYLOAD, 513))
    out["video_band_1080"] = digest(_video_band(1920, 1080, 25))
    out["video_band_720"] = digest(_video_band(1280, 720, 50))
    out["onnx_markers"] = digest(onnx_export.run(M.default_dir() / M.ONNX_NAME, golden_params()))
    out["numpy_markers"] = digest(m.generate(golden_params()))
    return out


# --- the tests ---------------------------------------------------------------------------------------

def test_the_k_layer_stream_of_a_fixed_score_is_bit_exact():
    assert digest(_stream()) == GOLDEN["stream_k"]


def test_the_synth_track_and_the_p_layer_are_bit_exact_and_the_decoder_resynthesizes_the_same_track():
    from codec.stream.reassembly import Reassembler
    from codec.synth import Synthesizer
    m = _models()
    track = _synth_track(m)
    assert digest(track) == GOLDEN["synth_track"]
    kp = _stream(track)
    assert digest(kp) == GOLDEN["stream_kp"]
    r = Reassembler()
    r.push_stream(kp)
    assert r.report.lost == 0 and r.report.p_lost == 0
    assert digest(r.p_track(n_frames=len(track)).params) == GOLDEN["decoded_p_track"]
    # the set-top box without a P layer resynthesizes from the K layer it decoded: the same bytes
    assert digest(Synthesizer(m).synthesize(r.score(), fps=120).params) == GOLDEN["synth_track"]


def test_the_audio_carriers_frame_bits_and_keyed_chips_are_bit_exact():
    am = _audio_modem()
    assert am.params.n_modes == 4
    for mode in range(4):
        assert digest(am.frame_bits(PAYLOAD[:am.params.modes[mode]], mode)) == GOLDEN[f"audio_frame_m{mode}"], mode
    assert digest(am.sync_bins, am.data_bins, am.sync_word, am.bit_order, am.filler) == GOLDEN["audio_tables"]
    assert digest(am.sync_u, am.data_u, am.data_dither,
                  np.array([am.sync_dither, am.delta, am.delta_sync])) == GOLDEN["audio_chips"]


def test_the_video_carriers_packet_and_band_are_bit_exact():
    from codec.videomark import VideoModem
    assert digest(VideoModem(1920, 1080, 25, 1, KEY).packet_bits(PAYLOAD, 513)) == GOLDEN["video_bits"]
    assert digest(_video_band(1920, 1080, 25)) == GOLDEN["video_band_1080"]
    assert digest(_video_band(1280, 720, 50)) == GOLDEN["video_band_720"]


def test_the_shipped_models_onnx_and_numpy_forward_passes_are_bit_exact_and_agree():
    from codec.cuer import models as M
    from lab.cuer import onnx_export
    pytest.importorskip("onnxruntime")
    m = _models()
    p = golden_params()
    onnx_out = onnx_export.run(M.default_dir() / M.ONNX_NAME, p)
    numpy_out = m.generate(p)
    assert digest(onnx_out) == GOLDEN["onnx_markers"]
    assert digest(numpy_out) == GOLDEN["numpy_markers"]
    assert float(np.max(np.abs(onnx_out - numpy_out))) < 0.01          # mm: float32 against float64


if __name__ == "__main__":
    now = compute()
    for k, v in now.items():
        print(f'    "{k}": "{v}",' + ("" if GOLDEN.get(k) == v else "   # changed"))
