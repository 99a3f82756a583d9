import numpy as np

from codec.videomark import params as P
from codec.videomark.sync import row_levels, runin_pattern


def test_the_run_in_is_balanced_keyed_and_stable():
    a, b = runin_pattern(b"key one"), runin_pattern(b"key two")
    assert a.shape == (P.N_ROWS, P.RUNIN_SYMBOLS)
    assert (a.sum(axis=1) == P.RUNIN_SYMBOLS // 2).all()
    assert not np.array_equal(a, b)
    assert np.array_equal(a, runin_pattern(b"key one"))


def _row(runin, lo, hi, seed):
    g = np.random.default_rng(seed)
    bits = np.concatenate([runin, g.integers(0, 2, P.DATA_SYMBOLS_PER_ROW)])
    return np.where(bits == 1, hi, lo) + g.normal(0, 6, bits.shape), bits


def test_the_threshold_follows_shifted_and_compressed_levels():
    runin = runin_pattern(b"k")[0]
    means, bits = _row(runin, 70.0, 150.0, 0)
    lv = row_levels(means, runin)
    assert 95 < lv.threshold < 125 and 70 < lv.contrast < 90 and lv.runin_errors == 0
    assert np.array_equal(means >= lv.threshold, bits == 1)


def test_a_flat_or_wrongly_patterned_row_is_rejected():
    runin = runin_pattern(b"k")[0]
    flat = np.full(P.SYMBOLS_PER_ROW, 120.0) + np.random.default_rng(1).normal(0, 10, P.SYMBOLS_PER_ROW)
    assert row_levels(flat, runin) is None
    means, _ = _row(1 - runin, 16.0, 235.0, 2)     # the complement of the run-in
    assert row_levels(means, runin) is None
