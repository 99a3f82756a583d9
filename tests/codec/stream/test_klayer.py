import pytest

from codec import phasing
from codec.errors import StreamError
from codec.keys import keys_for_groups
from codec.score import Event, KeyGesture, PhonemeTime, Score, syllables_per_second
from codec.stream import klayer


def _round_trip(score, window_ms=klayer.DEFAULT_WINDOW_MS):
    wins = klayer.split_score(score, window_ms)
    payloads = [klayer.encode(w) for w in wins]
    dec = [klayer.decode(p, w.t_ms, w.timing) for p, w in zip(payloads, wins)]
    return klayer.join_windows(dec), payloads


def _assert_same(a: Score, b: Score, tol_ms=5):
    assert [(p.symbol, p.group) for p in a.phonemes] == [(p.symbol, p.group) for p in b.phonemes]
    for p, q in zip(a.phonemes, b.phonemes):
        assert abs(p.start_ms - q.start_ms) <= tol_ms and abs(p.end_ms - q.end_ms) <= tol_ms
    assert [klayer._ident(k) for k in a.keys] == [klayer._ident(k) for k in b.keys]
    for k, q in zip(a.keys, b.keys):
        for f in klayer.FIELDS:
            assert abs(getattr(k, f) - getattr(q, f)) <= tol_ms, (k, q, f)


def _bonjour(timing="gibert2005"):
    from codec.keys import Word
    words = [[Word("bonjour", ("b", "ɔ̃", "ʒ", "u", "ʁ"))], [Word("merci", ("m", "ɛ", "ʁ", "s", "i"))]]
    ph, t = [], 1203
    for g, ws in enumerate(words):
        for p in ws[0].phonemes:
            ph.append(PhonemeTime(p, t, t + 83, g))
            t += 83
        t += 900
    keys = phasing.phase(keys_for_groups(words), ph, timing)
    return Score(timing=timing, duration_ms=t, phonemes=ph, keys=keys,
                 events=[Event("music", 0, 1100, "[Musique]")])


def test_bonjour_merci_round_trips_with_its_keys_and_times():
    sc = _bonjour()
    out, payloads = _round_trip(sc)
    _assert_same(sc, out)
    assert [(e.kind, e.start_ms, e.end_ms) for e in out.events] == [("music", 0, 1100)]
    # ten phonemes, six keys with six times each, rests, an event: about 2 bytes a phoneme
    assert sum(len(p) for p in payloads) <= 24


def test_a_minute_of_french_round_trips_exactly_at_about_100_bit_per_s(french_score):
    out, payloads = _round_trip(french_score)
    _assert_same(french_score, out)
    rate = 8 * sum(len(p) for p in payloads) / (french_score.duration_ms / 1000)
    syl = syllables_per_second(french_score)
    assert 4.0 <= syl <= 7.0
    assert rate <= 100, f"{rate:.1f} bit/s at {syl:.2f} syllables/s"


def test_attina_phasing_round_trips(french_score_attina):
    out, _ = _round_trip(french_score_attina)
    _assert_same(french_score_attina, out)


def test_keys_that_break_the_chart_still_round_trip(french_score):
    sc = Score.from_json(french_score.to_json())
    sc.keys[3].shape = 7 if sc.keys[3].shape != 7 else 6         # a changed key
    del sc.keys[10]                                               # a missing key
    sc.keys.insert(20, KeyGesture(0, 0, "rest", [], "", -1, sc.keys[20].group,
                                  *(sc.keys[19].placement_offset_ms,) * 6))  # an extra rest
    sc.keys[30].shape_target_ms += 37                             # a gesture off the model
    sc.keys[30].shape_offset_ms += 37
    out, _ = _round_trip(sc)
    _assert_same(sc, out)


def test_a_predicted_key_costs_less_than_an_edited_one(french_score):
    wins = klayer.split_score(french_score)
    w = next(w for w in wins if len(w.keys) >= 5)
    base = len(klayer.encode(w))
    w2 = klayer.KWindow(w.t_ms, w.timing, w.phonemes, [KeyGesture(**k.__dict__) for k in w.keys], w.events,
                        w.next_key)
    w2.keys[1].shape = (w2.keys[1].shape % 8) + 1
    assert len(klayer.encode(w2)) > base


def test_times_off_the_grid_stay_within_five_ms():
    sc = _bonjour()
    for p in sc.phonemes:
        p.start_ms += 4
        p.end_ms += 4
    out, _ = _round_trip(sc)
    for p, q in zip(sc.phonemes, out.phonemes):
        assert abs(p.start_ms - q.start_ms) <= 5


def test_unknown_timing_is_refused_with_a_stream_error():
    sc = _bonjour()
    w = klayer.split_score(sc)[0]
    w.timing = "mine"
    with pytest.raises(StreamError):
        klayer.encode(w)


def test_long_silences_get_keepalive_windows():
    sc = _bonjour()
    for p in sc.phonemes[5:]:
        p.start_ms += 100000
        p.end_ms += 100000
    for k in sc.keys:
        if k.group == 1 or k.kind == "rest":
            for f in klayer.FIELDS:
                setattr(k, f, getattr(k, f) + 100000)
    wins = klayer.split_score(sc)
    gaps = [b.t_ms - a.t_ms for a, b in zip(wins, wins[1:])]
    assert max(gaps) <= klayer.KEEPALIVE_MS
    out, _ = _round_trip(sc)
    _assert_same(sc, out)


@pytest.mark.slow
@pytest.mark.parametrize("timing", ["gibert2005", "attina"])
def test_decoded_times_are_within_minus_4_and_plus_5_ms_of_the_encoders(french_score, timing):
    """docs/stream.md's bound, measured: every residue of a time on the 10 ms grid, both ends reached."""
    import random
    sc = Score.from_json(french_score.to_json())
    sc.timing = timing
    rnd = random.Random(5)
    for p in sc.phonemes:
        p.start_ms += rnd.randrange(10)
        p.end_ms = max(p.start_ms, p.end_ms + rnd.randrange(10))
    for k in sc.keys:
        for art in ("shape", "placement"):
            f = [f"{art}_onset_ms", f"{art}_target_ms", f"{art}_offset_ms"]
            v = sorted(getattr(k, n) + rnd.randrange(10) for n in f)
            for n, x in zip(f, v):
                setattr(k, n, x)
    out, _ = _round_trip(sc)
    err = [q.start_ms - p.start_ms for p, q in zip(sc.phonemes, out.phonemes)]
    err += [q.end_ms - p.end_ms for p, q in zip(sc.phonemes, out.phonemes)]
    err += [getattr(q, f) - getattr(k, f) for k, q in zip(sc.keys, out.keys) for f in klayer.FIELDS]
    assert len(out.keys) == len(sc.keys) and len(err) > 1000
    assert (min(err), max(err)) == (-4, 5)
