import numpy as np
import pytest

from codec.synth import smooth


def test_ramps_start_at_zero_end_at_one_and_the_smooth_one_has_flat_ends():
    for kind in smooth.RAMPS:
        assert smooth.ramp(0.0, kind) == 0.0 and smooth.ramp(1.0, kind) == 1.0
    e = 1e-4
    assert smooth.ramp(e, "smooth") < 1e-6 and 1 - smooth.ramp(1 - e, "smooth") < 1e-6
    with pytest.raises(ValueError):
        smooth.ramp(0.5, "cubic")


def test_the_correction_closes_every_join_onto_the_next_units_start():
    # three units on frames 0-9, 10-19, 20-29 with jumps between them
    seg = np.repeat([0, 1, 2], 10)
    prog = np.tile(np.linspace(0, 1, 10, endpoint=False), 3)
    vals = np.concatenate([np.full(10, 0.0), np.full(10, 5.0), np.full(10, -3.0)])[:, None]
    starts = np.array([[0.0], [5.0], [-3.0]])
    ends = starts.copy()
    ej, sj = smooth.jumps(starts, ends, [True, True, True])
    out = smooth.anticipatory(vals, seg, prog, ej, sj)
    assert np.all(sj == 0)
    # the first unit now rises toward 5 and the second falls toward -3; their starts are unchanged
    assert out[0, 0] == 0.0 and out[10, 0] == 5.0 and out[20, 0] == -3.0
    assert out[9, 0] > 4.5 and out[19, 0] < -2.5
    assert np.all(np.diff(out[:10, 0]) >= 0)


def test_a_join_whose_next_unit_starts_on_a_replaced_key_keeps_the_previous_end():
    starts = np.array([[0.0], [9.0]])
    ends = np.array([[2.0], [1.0]])
    v = smooth.join_values(starts, ends, [True, False])
    assert v[0, 0] == 2.0
    ej, sj = smooth.jumps(starts, ends, [True, False])
    assert ej[0, 0] == 0.0 and sj[1, 0] == -7.0


def test_path_progress_never_goes_back_and_a_detour_keeps_the_time_progress():
    n = 40
    tp = np.linspace(0.0, 1.0, n)
    seg = np.zeros(n, int)
    sd = np.ones(2)
    # a straight move that wobbles back a little half-way
    x = np.stack([10.0 * tp - 0.8 * np.sin(np.pi * 6 * tp) * (tp > 0.3), np.zeros(n)], 1)
    p = smooth.path_progress(x, seg, tp, x[:1], x[-1:], sd)
    assert np.all(np.diff(p) >= 0) and p[0] == 0.0 and p[-1] == 1.0
    # a detour (out 10 and back, the targets 2 apart: straightness 0.1): time progress
    y = np.stack([2.0 * tp, 10.0 * np.sin(np.pi * tp)], 1)
    q = smooth.path_progress(y, seg, tp, y[:1], y[-1:], sd)
    np.testing.assert_allclose(q, tp)
