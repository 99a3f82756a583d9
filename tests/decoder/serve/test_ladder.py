"""decoder.serve.ladder: the order in which the daemon gives way, and the recent latencies (a clock in
the test's hands, no threads)."""

from __future__ import annotations

import pytest

from decoder.serve.ladder import MAX_INTERVAL, RETRY_S, Ladder, LatencyWindow


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def feed(lad: Ladder, clock: Clock, late_ms, seconds: float, every: float = 0.04):
    """Pictures every ``every`` s for ``seconds``, each ``late_ms`` (a number or f(t)) late."""
    end = clock.t + seconds
    while clock.t < end:
        clock.t += every
        lad.late(late_ms(clock.t) if callable(late_ms) else late_ms)


def test_on_time_nothing_is_given_up():
    c = Clock()
    lad = Ladder(700, clock=c)
    feed(lad, c, 10, 10)
    assert lad.gop_mode() == "cued" and lad.draw_every() == 1 and lad.state().step is None


def test_a_single_stall_is_not_a_lag():
    c = Clock()
    lad = Ladder(700, clock=c)
    feed(lad, c, 0, 1)
    lad.late(600)                        # one picture late (a page fault, the collector)
    feed(lad, c, 0, 1)
    assert lad.draw_every() == 1 and lad.gop_mode() == "cued"


def test_a_growing_lag_lowers_the_cuers_rate_then_passes_through_at_the_next_key_frame():
    c = Clock()
    lad = Ladder(700, clock=c)
    t0 = c.t
    feed(lad, c, lambda t: 200 * (t - t0), 0.9)      # 200 ms later every second: a deficit
    assert lad.draw_every() > 1 and lad.gop_mode() == "cued"
    assert lad.state().step == "cuer_rate"
    feed(lad, c, lambda t: 200 * (t - t0), 1.0)      # still growing past the pass threshold (210 ms)
    assert lad.draw_every() == 0                    # decided: nothing drawn for the rest of the GOP
    assert lad.state().step == "passthrough"
    assert lad.gop_mode() == "pass"                 # from the next key frame
    steps = [s for _, s in lad.take_changes()]
    assert steps == ["cuer_rate"] * steps.count("cuer_rate") + ["passthrough"] and steps[0] == "cuer_rate"


def test_a_large_lag_goes_straight_to_passthrough():
    c = Clock()
    lad = Ladder(700, clock=c)
    feed(lad, c, 400, 0.5)
    assert lad.gop_mode() == "pass"


def test_cueing_is_tried_again_after_a_back_off_that_doubles_while_tries_fail():
    c = Clock()
    lad = Ladder(700, clock=c)
    feed(lad, c, 400, 0.5)
    assert lad.gop_mode() == "pass"
    c.t += RETRY_S - 0.1
    assert lad.gop_mode() == "pass"
    c.t += 0.2
    assert lad.gop_mode(caught_up=False) == "pass"   # the worker still behind: not yet
    assert lad.gop_mode() == "cued" and lad.draw_every() >= 2    # the retry, the cuer at half rate
    feed(lad, c, 400, 0.5)                           # fails at once
    assert lad.gop_mode() == "pass"
    assert lad.state().retry_in_s == pytest.approx(2 * RETRY_S, abs=0.05)
    c.t += 2 * RETRY_S + 0.1
    assert lad.gop_mode() == "cued"
    feed(lad, c, 5, 40)                              # this time it holds: the rate comes back up
    assert lad.draw_every() == 1 and lad.state().step is None
    feed(lad, c, 400, 0.5)
    assert lad.gop_mode() == "pass" and lad.state().retry_in_s == pytest.approx(RETRY_S, abs=0.05)


def test_without_passthrough_the_cuer_is_all_it_gives_up():
    c = Clock()
    lad = Ladder(700, can_pass=False, clock=c)
    feed(lad, c, 500, 1)
    assert lad.gop_mode() == "cued" and lad.draw_every() == MAX_INTERVAL
    assert "not H.264" in lad.state().reason


def test_reuse_is_the_first_step_and_says_so():
    c = Clock()
    lad = Ladder(700, clock=c)
    lad.reused()
    assert lad.state().step == "reuse" and lad.level() == 1 and "reused" in lad.state().reason
    c.t += 2
    assert lad.state().step is None and lad.level() == 0


def test_the_latency_window_gives_nearest_rank_quantiles_and_the_alarm():
    c = Clock()
    w = LatencyWindow(clock=c)
    assert w.quantiles() is None and w.over(1.0) is None
    for i in range(100):
        c.t += 0.04
        w.add(0.3 + i / 1000)                      # 0.300 ... 0.399
    q = w.quantiles()
    assert q["p50"] == pytest.approx(0.349) and q["p95"] == pytest.approx(0.394) and q["max"] == pytest.approx(0.399)
    w.add(1.4)
    assert w.over(1.0) == 1.4
    c.t += 6
    assert w.over(1.0) is None                      # the alarm holds 5 s
    c.t += 30
    assert w.quantiles() is None                    # 30 s of history


def test_a_cued_gop_given_up_before_it_starts_is_written_as_its_packets_and_the_ladder_passes_through():
    """Lanes.judge at a cued GOP's first due time, nothing of it written: True writes its packets as
    they came (the programme on time, uncued) and drops its pictures; the ladder steps down in order."""
    import threading
    from decoder.serve.lanes import Lanes
    t = [0.0]
    lanes = Lanes(clock=lambda: t[0])
    asked = []
    lanes.judge = lambda g: asked.append(g.n) or True
    g = lanes.cued_gop(0.3)
    for k in range(3):
        g.copy(("copy", k), 0.3 + 0.04 * k)
    g.add(("pic", 0), 0.3)
    g.demuxed()
    lanes.video(("copy", "next"), 0.5)
    stop = threading.Event()
    t[0] = 1.0
    got = [lanes.take(stop, 0.0) for _ in range(4)]
    assert got == [("v", ("copy", 0)), ("v", ("copy", 1)), ("v", ("copy", 2)), ("v", ("copy", "next"))]
    assert asked == [g.n] and g.given_up
    g.add(("pic", 1), 0.34)                      # the worker's pictures of it, later: not kept
    assert not g.items and lanes.pending() == 0
    h = lanes.cued_gop(2.0)                      # judged False: cued, judged once
    lanes.judge = lambda g: asked.append(g.n) or False
    h.copy(("copy", 9), 2.0)
    h.add(("pic", 9), 2.0)
    h.close()
    t[0] = 2.5
    assert lanes.take(stop, 0.0) == ("v", ("pic", 9)) and asked == [g.n, h.n]
    lad = Ladder()
    lad.give_up("a cued GOP given up")
    assert lad.gop_mode() == "pass" and lad.passthrough         # from the next key frame
    assert [s for _, s in lad.take_changes()] == ["cuer_rate", "passthrough"]
