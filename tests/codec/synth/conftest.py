"""A small dictionary made in code: keys at known places, minimum-jerk moves, noise, varied timing.

It shares nothing with the reference cuer: placements are points in the
first three hand-motion parameters, shapes are points in the first three
hand-shape parameters, the face parameters follow the phonemes' classes.
"""

import numpy as np
import pytest

from codec.synth import dictionary as D

PLACE = {0: (0.0, -200.0, -150.0), 1: (80.0, 0.0, 0.0), 2: (100.0, 40.0, 20.0), 3: (100.0, 40.0, -20.0),
         4: (90.0, 60.0, 30.0), 5: (90.0, 40.0, -60.0)}


def shape_point(s):
    return np.array([np.cos(s), np.sin(s), 0.3 * s], float) * 2.0


def _mj(s):
    s = np.clip(s, 0, 1)
    return s ** 3 * (10 - 15 * s + 6 * s * s)


def make_take(keys, rng, phonemes=(), jitter_ms=20.0, name="t"):
    """keys: [(shape, placement)], one every ~300 ms (jittered); a take sampled every STEP_MS."""
    times = [150.0]
    for _ in keys[1:]:
        times.append(times[-1] + rng.uniform(220, 420))
    end = times[-1] + 400
    n = int(end // D.STEP_MS) + 1
    t = np.arange(n) * D.STEP_MS
    p = np.zeros((n, 29))
    mids = [(a + b) / 2 + rng.normal(0, jitter_ms) for a, b in zip(times, times[1:])]
    for cols, value in ((slice(0, 3), lambda k: np.array(PLACE[k[1]])), (slice(5, 8), lambda k: shape_point(k[0]))):
        v = np.array([value(k) for k in keys])
        out = np.tile(v[0], (n, 1))
        for i in range(1, len(keys)):
            a, b, m = times[i - 1], times[i], mids[i - 1]
            s = np.where(t < m, 0.5 * (t - a) / (m - a), 0.5 + 0.5 * (t - m) / (b - m))
            s = np.where(t < a, 0.0, np.where(t > b, 1.0, s))
            out = np.where((t >= a)[:, None], v[i - 1] + _mj(s)[:, None] * (v[i] - v[i - 1]), out)
        p[:, cols] = out
    p += rng.normal(0, 0.05, p.shape)
    ph = []
    tt = 300
    for _j, sym in enumerate(phonemes):
        d = int(rng.integers(80, 160))
        ph.append((sym, tt, tt + d, 0))
        p[(t >= tt) & (t < tt + d), 22] += 1.0 if sym in ("p", "b", "m") else -0.5
        tt += d
    kt = [(s, pl, int(round(x)), int(round(x))) for (s, pl), x in zip(keys, times)]
    return D.Take(name, p, True, kt, ph)


@pytest.fixture(scope="session")
def small_dictionary():
    rng = np.random.default_rng(7)
    seqs = [[(0, 0), (4, 2), (1, 3), (3, 1), (0, 0)],
            [(0, 0), (4, 3), (1, 3), (3, 1), (0, 0)],
            [(0, 0), (5, 1), (4, 2), (6, 5), (2, 4), (0, 0)],
            [(0, 0), (5, 1), (4, 2), (6, 5), (2, 4), (0, 0)],
            [(0, 0), (2, 4), (4, 2), (1, 3), (0, 0)]]
    takes = [make_take(s, rng, ("b", "ɔ̃", "ʒ", "u", "ʁ"), name=f"t{i}") for i, s in enumerate(seqs)]
    return D.Dictionary(takes, {"source": "test"})


@pytest.fixture(scope="session")
def places():
    return {k: np.array(v) for k, v in PLACE.items()}
