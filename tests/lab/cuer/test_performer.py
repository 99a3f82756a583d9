import numpy as np

from codec import chart
from codec.cuer import faceskel, handskel
from lab.cuer import performer
from codec.cuer.geometry import apply
from codec.keys import keys_for_phonemes


def _perf(seed=5):
    ph = chart.split_phonemes("bɔ̃ʒuʁmɛʁsi")
    return ph, performer.perform([ph], np.random.default_rng(seed))


def test_performer_cues_the_keys_of_the_chart():
    ph, p = _perf()
    want = [(k.shape, k.placement) for k in keys_for_phonemes(ph)]
    got = [(k.shape, k.placement) for k in p.keys if k.kind != "rest"]
    assert got == want
    assert p.markers.shape == (p.n_frames, 113, 3)
    assert p.keys[0].kind == "rest" and p.keys[-1].kind == "rest"


def test_the_reference_finger_reaches_each_placement_at_its_target_time():
    ph, p = _perf(6)
    t = performer.frame_times_ms(p.n_frames)
    for k in p.keys[1:-1]:
        i = int(np.argmin(np.abs(t - k.placement_target_ms)))
        ref = "index" if chart.REFERENCE_FINGER[k.shape] == 1 else "middle"
        tip = p.markers[i, handskel.tip_of(ref)]
        head_inv = np.linalg.inv(p.head[i])
        local = apply(head_inv, tip[None])[0]
        target = faceskel.placement_point(k.placement)
        assert np.linalg.norm(local - target) < 45, (k, local, target)


def test_gestures_lead_the_sound_as_in_table_ii():
    ph, p = _perf(7)
    starts = [x.start_ms for x in p.phonemes]
    for k in p.keys:
        if k.kind == "rest":
            continue
        assert k.shape_onset_ms < k.shape_target_ms
        assert k.placement_target_ms < starts[k.first_phoneme] + 60


def test_the_head_moves_toward_the_hand_by_a_few_percent():
    rng = np.random.default_rng(8)
    shares = []
    for _ in range(6):
        p = performer.perform([chart.split_phonemes("lezamiɔ̃mɑ̃ʒevytʁ")], rng)
        shares += [s for s in p.head_share if s > 0]
    assert 0.03 < np.mean(shares) < 0.13
