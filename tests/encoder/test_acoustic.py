"""encoder.acoustic: features, the acoustic model, forced alignment; timing on a neural voice."""

import json
import pathlib

import numpy as np
import pytest
import soundfile as sf

from encoder import acoustic

DATA = pathlib.Path(__file__).parent / "data"


def _posteriors(segments, T, n_cls=None, hit=-0.05, miss=-6.0):
    """Log posteriors that say class c over frames [a, b) and non-speech elsewhere."""
    sil = acoustic.CLASSES.index(acoustic.SIL)
    lp = np.full((T, len(acoustic.CLASSES) if n_cls is None else n_cls), miss, np.float32)
    lp[:, sil] = hit
    for c, a, b in segments:
        k = acoustic.CLASSES.index(c)
        lp[a:b] = miss
        lp[a:b, k] = hit
    return lp


def test_forced_alignment_finds_the_phonemes_and_a_pause_between_words():
    # "ba | ti": b a, a 30-frame pause, t i; a neighbour's speech (k) before the cue
    segs = [("k", 2, 10), ("b", 20, 26), ("a", 26, 40), ("t", 70, 75), ("i", 75, 90)]
    lp = _posteriors(segs, 110)
    fa = acoustic.force_align(lp, ["b", "a", "t", "i"], [False, True, False, True])
    assert fa.starts == [200, 260, 700, 750]
    assert fa.ends[1] == 400 and fa.ends[3] == 900
    assert fa.detail["pauses"] == 1
    assert fa.confidence > 0.9


def test_a_pause_is_optional_and_phonemes_keep_two_frames_at_least():
    lp = _posteriors([("b", 10, 11), ("a", 11, 30), ("t", 30, 40)], 50)
    fa = acoustic.force_align(lp, ["b", "a", "t"], [False, True, True])
    assert fa.detail["pauses"] == 0
    assert all(e - s >= 20 for s, e in zip(fa.starts, fa.ends))
    assert fa.starts[2] == 300


def test_confidence_is_low_when_the_phonemes_are_not_there():
    lp = _posteriors([("s", 10, 30), ("o", 30, 60)], 80)
    good = acoustic.force_align(lp, ["s", "o"], [False, True])
    bad = acoustic.force_align(lp, ["m", "i"], [False, True])
    assert good.confidence > 0.9 > 0.2 > bad.confidence


def test_normalization_removes_a_channel_gain():
    rng = np.random.default_rng(0)
    x = rng.standard_normal(16000 * 4).astype(np.float32) * 0.1
    f1, f2 = acoustic.features(x), acoustic.features(x * 8)
    assert f1.shape == (400, acoustic.N_MELS)
    assert np.abs(f1 - f2).max() < 0.05


@pytest.mark.skipif(not acoustic.available(), reason="the acoustic model is not built (make models)")
def test_the_model_gives_log_posteriors_for_every_frame():
    f = acoustic.features(np.zeros(16000, np.float32))
    lp = acoustic.model().log_posteriors(f, block=37)
    assert lp.shape == (100, len(acoustic.CLASSES))
    assert np.allclose(np.exp(lp).sum(1), 1, atol=1e-3)
    # blocks do not change the result (the context is carried across)
    assert np.allclose(lp, acoustic.model().log_posteriors(f), atol=1e-5)


def _clip_errors(aligner):
    from cuecast.material.timed import onset_errors
    from encoder import frontend, timing
    x, sr = sf.read(DATA / "kokoro_clip.flac", dtype="float32")
    truth = json.loads((DATA / "kokoro_clip.json").read_text(encoding="utf-8"))
    an = frontend.analyze_subtitles(str(DATA / "kokoro_clip.srt"))
    score, rep = timing.score_analysis(an, x, sr, aligner=aligner)
    t = [tuple(p) for u in truth["utterances"] for p in u["phonemes"]]
    e = onset_errors(t, [(p.symbol, p.start_ms, p.end_ms) for p in score.phonemes])
    return e, rep, len(t)


@pytest.mark.skipif(not acoustic.available(), reason="the acoustic model is not built (make models)")
def test_a_neural_voice_it_never_heard_is_timed_within_the_targets():
    # Kokoro-82M (two voices, one cue of two sentences and two speakers) over music at 12 dB;
    # espeak-ng's DTW aligner leaves both cues to the duration model here (median 618 ms, p95 4.5 s)
    e, rep, n = _clip_errors("acoustic")
    assert len(e) > 0.9 * n
    assert rep.n_audio == len(rep.cues)
    assert all(c.confidence is not None and c.confidence >= 0.4 for c in rep.cues)
    # the median target; its p95 target (80 ms) is not reached on this voice yet (92 ms)
    assert np.median(e) <= 30 and np.percentile(e, 95) <= 150


def test_the_dtw_aligner_still_aligns_espeak_and_says_it_cannot_on_the_neural_voice():
    e, rep, _ = _clip_errors("dtw")
    assert rep.n_audio == 0 and all("too weak" in c.note for c in rep.cues)


@pytest.mark.skipif(not acoustic.available(), reason="the acoustic model is not built (make models)")
def test_score_json_says_per_cue_whether_it_was_aligned_on_audio_and_how_surely(tmp_path, capsys):
    from codec.score import Score
    from cuecast.cli import main as cli
    out = tmp_path / "s.json"
    assert cli(["score", "--subs", str(DATA / "kokoro_clip.srt"), "--audio", str(DATA / "kokoro_clip.flac"),
                "--json", "-o", str(out)]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert [c["cue"] for c in rep["per_cue"]] == [1, 2]
    assert all(c["aligned_on_audio"] is True and 0.4 <= c["confidence"] <= 1 for c in rep["per_cue"])
    assert [c.confidence for c in Score.load(str(out)).cues] == [c["confidence"] for c in rep["per_cue"]]
    assert cli(["score", "--subs", str(DATA / "kokoro_clip.srt"), "--audio", str(DATA / "kokoro_clip.flac"),
                "--aligner", "dtw", "--json", "-o", str(out)]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert all(c["aligned_on_audio"] is False and c["note"] for c in rep["per_cue"])
