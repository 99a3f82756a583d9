"""The unit dictionary's build from the reference cuer's recordings (``lab.synth.build``)."""
import pytest
import numpy as np

from codec.cuer import models
from codec.synth import dictionary as D
from codec.synth.kinematics import CorpusKinematics
from lab.cuer import corpus
from lab.synth import build


def test_a_take_is_fitted_from_the_recorded_markers_as_a_lab_would():
    m = models.load()
    rec = corpus.corpus3_sentence(3)
    rec.markers = rec.markers[:360]        # the first 3 s
    tk = build.fit_take(m, rec)
    assert tk.params.shape == (120, 29) and tk.has_hand
    gen = m.generate(tk.params)
    obs = rec.markers[::D.STRIDE].astype(float)
    err = np.linalg.norm(gen - obs, axis=-1)
    assert np.nanmedian(err[:, :50]) < 3.0 and np.nanmedian(err[:, 50:]) < 2.0
    assert [k[:2] for k in tk.keys] == [(k.shape, k.placement) for k in rec.keys]


@pytest.mark.slow
def test_a_build_takes_its_join_yardstick_from_the_markers_as_recorded():
    recs = [corpus.corpus3_sentence(i) for i in (5, 9)]
    d = build.build(models.load(), recs)
    ck = CorpusKinematics(120)
    for r in recs:
        ck.add(r.markers)
    want = ck.figures()
    assert d.meta["corpus_speed_p999_mm_s"] == want["corpus_speed_p999_mm_s"]
    assert d.meta["corpus_accel_p999_mm_s2"] == want["corpus_accel_p999_mm_s2"]
    assert d.meta["corpus_sentences"] == 2 and "recorded" in d.meta["corpus_kinematics"]
    # the fitted, cleaned tracks through the models move slower than the recorded markers
    assert 0 < d.meta["units_speed_p999_mm_s"] < d.meta["corpus_speed_p999_mm_s"]
    assert 0 < d.meta["units_accel_p999_mm_s2"] < d.meta["corpus_accel_p999_mm_s2"]
    assert len(d.dikeys) > 10
