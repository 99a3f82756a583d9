import os
import subprocess
import sys

import numpy as np
import pytest

from codec import phasing
from codec.errors import InputError
from codec.keys import keys_for_phonemes
from codec.score import PhonemeTime, Score
from codec.synth import Synthesizer, dictionary as D
from codec.synth.synthesizer import SHAPE_COLS
from codec.synth.synthesizer import key_sequence


def bonjour_score(start=900, durs=(90, 180, 110, 170, 160)):
    syms = ["b", "ɔ̃", "ʒ", "u", "ʁ"]
    ph, t = [], start
    for s, d in zip(syms, durs):
        ph.append(PhonemeTime(s, t, t + d, 0))
        t += d
    return Score(phonemes=ph, keys=phasing.phase(keys_for_phonemes(syms), ph, "gibert2005"), duration_ms=t + 600)


def test_the_key_sequence_starts_and_ends_at_rest():
    ks = key_sequence(bonjour_score())
    assert (ks[0].shape, ks[0].placement) == (0, 0) and (ks[-1].shape, ks[-1].placement) == (0, 0)
    assert [(k.shape, k.placement) for k in ks[1:-1]] == [(4, 2), (1, 3), (3, 1)]


def test_each_target_lands_on_its_placement_at_the_scores_time(small_dictionary, places):
    sc = bonjour_score()
    tr = Synthesizer(None, small_dictionary).synthesize(sc, fps=1000)
    assert tr.params.shape[1] == 29
    for k in key_sequence(sc):
        got = tr.params[k.placement_target_ms, 0:3]
        assert np.linalg.norm(got - places[k.placement]) < 1.0, (k.shape, k.placement)


def test_smoothing_removes_the_jump_a_replacement_leaves_and_raw_concatenation_keeps_it(small_dictionary, places):
    d = small_dictionary.without([((0, 0), (4, 2))])          # the paper's Fig. 10 situation
    sc = bonjour_score()
    syn = Synthesizer(None, d)
    raw = syn.synthesize(sc, fps=1000, smooth=False)
    smo = syn.synthesize(sc, fps=1000, smooth=True)
    assert ("00-24", "00-34") in smo.replacements
    jump = lambda tr: np.abs(np.diff(tr.params[:, 0:3], axis=0)).max()
    assert jump(raw) > 20.0 and jump(smo) < 3.0
    k24 = key_sequence(sc)[1]
    # raw: the replacement heads for the chin; smoothed: the hand is at the mouth at 24's target
    i = k24.placement_target_ms - 1
    assert np.linalg.norm(raw.params[i, 0:3] - places[3]) < np.linalg.norm(raw.params[i, 0:3] - places[2])
    assert np.linalg.norm(smo.params[i + 1, 0:3] - places[2]) < 1.0


def test_video_frame_rates_sample_the_same_motion(small_dictionary):
    sc = bonjour_score()
    syn = Synthesizer(None, small_dictionary)
    for fps in (25, 30, 50, 60, 120):
        # the holds cover the picture shown at each target: the motion of a picture rate is its own
        ref = syn.synthesize(sc, fps=1000, picture_fps=fps if fps < 120 else None)
        tr = syn.synthesize(sc, fps=fps)
        assert tr.fps == fps and abs(tr.n_frames / fps - ref.n_frames / 1000) < 2.0 / fps
        for f in range(0, tr.n_frames, fps // 5 if fps % 5 == 0 else fps):
            ms = f * 1000 // fps
            if f * 1000 % fps == 0:
                np.testing.assert_allclose(tr.params[f], ref.params[ms], atol=1e-9)


def test_the_picture_on_screen_at_each_shape_target_holds_the_shape(small_dictionary):
    sc = bonjour_score()
    syn = Synthesizer(None, small_dictionary)
    st = small_dictionary.shape_targets()
    for fps in (25, 30):
        tr = syn.synthesize(sc, fps=fps)
        for k in sc.keys:
            if k.kind == "rest" or k.shape not in st:
                continue
            f = k.shape_target_ms * fps // 1000          # the picture a viewer sees at the target
            np.testing.assert_allclose(tr.params[f, SHAPE_COLS], st[k.shape], atol=1e-6)


def test_a_frame_rate_that_is_not_a_whole_number_is_refused(small_dictionary):
    with pytest.raises(InputError):
        Synthesizer(None, small_dictionary).synthesize(bonjour_score(), fps=29.97)


_CHILD = r"""
import hashlib, sys
from codec.cuer import models
from codec.synth import Synthesizer, dictionary as D
from codec.synth.synthesizer import SHAPE_COLS
from codec.score import Score
d = D.load(sys.argv[1])
sc = Score.load(sys.argv[2])
syn = Synthesizer(models.load(), d)
tr = syn.synthesize(sc, fps=120)
print(hashlib.sha256(tr.params.tobytes()).hexdigest(), hashlib.sha256(tr.markers(models.load()).tobytes()).hexdigest(),
      syn.last_limit.frames_smoothed)
"""


@pytest.mark.slow
def test_two_processes_with_different_blas_threads_give_the_same_bytes(small_dictionary, tmp_path):
    # limits low enough for the kinematic limit to smooth (its decisions use the models' markers)
    d = D.Dictionary(small_dictionary.takes, dict(small_dictionary.meta, corpus_speed_p999_mm_s=400.0,
                                                  corpus_accel_p999_mm_s2=15000.0))
    d.save(tmp_path / "u.npz")
    bonjour_score(durs=(45, 90, 55, 85, 80)).save(str(tmp_path / "s.json"))
    out = []
    for threads in ("1", "2"):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=threads, OMP_NUM_THREADS=threads, MKL_NUM_THREADS=threads)
        r = subprocess.run([sys.executable, "-c", _CHILD, str(tmp_path / "u.npz"), str(tmp_path / "s.json")],
                           env=env, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        out.append(r.stdout.split())
    assert out[0] == out[1] and len(out[0]) == 3
    assert int(out[0][2]) > 0


def _tv_score():
    """Two sentences at the duration model's tempo (TV tempo), as `cuecast synth TEXT` makes them."""
    from cuecast.commands.synth import score_for_text
    return score_for_text("Il fait très froid ce matin dans le nord du pays. Mon père aime beaucoup la musique.")


@pytest.mark.slow
def test_at_tv_tempo_every_key_holds_its_shape_fully_formed_at_its_target():
    """The shape at each key's shape target is the recordings' typical shape of that key (their mean), held for
    at least one 25 fps picture; without the holds the corpus cuer's under-formed realizations and the
    kinematic limit left thumbs half out and indexes half folded (issue 21)."""
    from codec.cuer import models
    m = models.load()
    sc = _tv_score()
    syn = Synthesizer(m)
    tr = syn.synthesize(sc, fps=120)
    st = syn.d.shape_targets()
    sd = syn.d.param_sd[5:17]
    from codec.synth import targets as T
    ks = key_sequence(sc)
    c = np.array([k.shape_target_ms for k in ks], float)
    h = T.half_widths(c, T.SHAPE_HOLD_MS)
    t = tr.times_ms
    assert np.median(h) >= 30.0
    for k, ci, hi in zip(ks, c, h):
        inside = np.abs(t - ci) <= hi - 1.0
        assert inside.any()
        err = np.abs(tr.params[inside, 5:17] - st[k.shape]) / sd
        assert err.max() < 1e-6, (k.shape, k.placement, k.shape_target_ms)
    off = Synthesizer(m, hold=False).synthesize(sc, fps=120)
    err = [np.sqrt(np.mean(((off.params[int(round(k.shape_target_ms * 0.12)), 5:17] - st[k.shape]) / sd) ** 2))
           for k in key_sequence(sc)]
    assert np.median(err) > 0.3


@pytest.mark.slow
def test_the_kinematic_limit_slows_the_hands_travel_never_its_shape_or_the_lips():
    from codec.cuer import models
    m = models.load()
    sc = _tv_score()
    syn = Synthesizer(m)
    tr = syn.synthesize(sc, fps=120)
    free = Synthesizer(m, limit=False).synthesize(sc, fps=120)
    assert syn.last_limit.within
    assert np.array_equal(tr.params[:, 5:17], free.params[:, 5:17])
    assert np.array_equal(tr.params[:, 22:29], free.params[:, 22:29])


def test_the_lips_shut_on_p_b_m_and_round_on_u_o_y():
    from codec import chart
    from codec.cuer import faceskel, models
    m = models.load()
    sc = _tv_score()
    tr = Synthesizer(m).synthesize(sc, fps=25)
    mk = tr.markers(m)
    up, lo = 50 + faceskel.MARKERS.index("inner_up_c"), 50 + faceskel.MARKERS.index("inner_lo_c")
    cr, cl = 50 + faceskel.MARKERS.index("lip_corner_r"), 50 + faceskel.MARKERS.index("lip_corner_l")
    gap = mk[:, up, 2] - mk[:, lo, 2]
    width = np.linalg.norm(mk[:, cr] - mk[:, cl], axis=1)
    at = lambda p: int(round((p.start_ms + p.end_ms) / 2 * 25 / 1000))
    bil = [gap[at(p)] for p in sc.phonemes if chart.normalize(p.symbol) in ("p", "b", "m")]
    close = [gap[at(p)] for p in sc.phonemes if chart.normalize(p.symbol) in ("i", "y", "u")]
    rounded = [width[at(p)] for p in sc.phonemes if chart.normalize(p.symbol) in ("u", "o", "y")]
    spread = [width[at(p)] for p in sc.phonemes if chart.normalize(p.symbol) in ("i", "e", "a")]
    assert len(bil) >= 3 and max(bil) < 3.0 < min(close)
    assert max(rounded) < min(spread)
