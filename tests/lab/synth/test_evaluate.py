
from lab.synth import evaluate


def test_a_reading_drops_transits_shorter_than_a_gesture_and_merges_what_they_split():
    rate = 120
    f = lambda ms: int(ms * rate / 1000)
    seq = [0] * f(300) + [5] * f(17) + [3] * f(25) + [2] * f(120) + [1] * f(33) + [2] * f(10) + [3] * f(125) \
        + [1] * f(250) + [0] * f(300)
    assert evaluate.reading(seq, rate) == [0, 2, 3, 1, 0]
    # the raw concatenation of the paper's Fig. 10: the chin held as long as a gesture is read
    raw = [0] * f(300) + [3] * f(100) + [2] * f(40) + [3] * f(120) + [1] * f(250) + [0] * f(300)
    assert evaluate.reading(raw, rate) == [0, 3, 1, 0]
    assert evaluate.reading(raw, rate, min_ms=30) == [0, 3, 2, 3, 1, 0]
    assert evaluate.reading([], rate) == []


def test_the_real_cuers_transits_are_allowed_between_two_keys_and_nothing_else():
    readings = [(0, 2, [0, 5, 2]), (0, 2, [0, 5, 3, 2]), (0, 2, [3, 2]),      # the last: its rest misread
                (2, 3, [2, 3]), (3, 1, [3, 1])]
    allowed = evaluate.transits(readings)
    assert allowed == {(0, 2): {5, 3}, (2, 3): set(), (3, 1): set()}
    assert evaluate.reads_as([0, 5, 2, 3, 1], [0, 2, 3, 1], allowed)
    assert evaluate.reads_as([0, 2, 3, 1], [0, 2, 3, 1], allowed)
    assert not evaluate.reads_as([0, 5, 2, 4, 3, 1], [0, 2, 3, 1], allowed)     # 4 is no transit of 2-3
    assert not evaluate.reads_as([0, 5, 2, 3], [0, 2, 3, 1], allowed)           # 1 never reached
    assert not evaluate.reads_as([0, 2, 3, 1], [0, 2, 3, 1, 0], allowed)
    tight = evaluate.transits(readings[:1])
    assert not evaluate.reads_as([0, 5, 3, 2, 3, 1], [0, 2, 3, 1], tight)       # the replacement's chin
