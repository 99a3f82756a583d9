"""Live first: how the daemon gives way when the box cannot keep up, and what it tells.

The programme's output follows the input's clock: every picture is written ``delay_ms`` after its
datagram arrived. When the CPU does not allow decoding, drawing the cuer, compositing and encoding
every picture in that time, the daemon degrades in this order, and never delays or drops the
programme itself:

1. **reuse**: a picture is composited with the last cuer picture drawn (the drawer did not keep up);
2. **cuer_rate**: the cuer is drawn for one picture in 2, 4, then 8 (the drawing's CPU goes to the
   programme);
3. **passthrough**: from the input's next key frame the programme is passed through uncued (its
   packets copied, no decoding or encoding for the output), and cueing is tried again after a
   back-off (2 s, doubling to 64 s while the tries fail).

``Ladder`` decides steps 2 and 3 from the cued path's lateness (how long after its due time a
picture is ready to be written, or a packet is decoded); step 1 happens by itself and is counted
per picture. ``LatencyWindow`` keeps the recent latencies (arrival -> write) for the
p50 / p95 / max in ``/metrics`` and the alarm in ``/health``.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from dataclasses import dataclass

#: sustained lateness of the cued path (ms past the pictures' due times), as a share of the slack the
#: budget leaves after the delay (max_latency_ms - delay_ms, 700 ms by default), that lowers the cuer's
#: rate (140 ms by default) ...
STEP_SHARE = 0.12
#: ... and that passes the programme through from the next key frame (210 ms by default): the lag
#: still grows until that key frame, by the GOP's length times the deficit, so the decision is early
PASS_SHARE = 0.3
#: the cuer's rate is never lowered below one picture in this many
MAX_INTERVAL = 8
#: a step is held at least this long before the next one down (s)
HOLD_S = 0.3
#: lateness under this for RELAX_S seconds raises the cuer's rate again
RELAX_MS = 20
RELAX_S = 5.0
#: the first retry of cueing after passthrough, and the longest wait between retries (s)
RETRY_S = 2.0
RETRY_MAX_S = 64.0
#: cueing that lasted this long after a retry is a success: the back-off starts afresh (s)
SUCCESS_S = 30.0
#: lateness is *sustained* when every picture in this long was that late (a single stall is not) (s)
LATE_WINDOW_S = 0.3
#: ... and at least this many pictures were seen in it
LATE_MIN_SEEN = 3

STEPS = ("reuse", "cuer_rate", "passthrough")


@dataclass
class LadderState:
    """What the ladder is doing now (for /health)."""
    step: str | None                 #: None (all cued), "reuse", "cuer_rate" or "passthrough"
    cuer_every: int                  #: the cuer is drawn for one picture in this many
    passthrough: bool
    retry_in_s: float | None         #: passthrough: cueing is tried again in this long
    reason: str | None


class Ladder:
    def __init__(self, slack_ms: float = 700.0, can_pass: bool = True, clock=time.monotonic):
        self.clock = clock
        self.step_ms, self.pass_ms = STEP_SHARE * slack_ms, PASS_SHARE * slack_ms
        self.can_pass = can_pass        # passthrough needs an H.264 input (one output stream for both)
        self.interval = 1
        self.passthrough = False        # the GOPs decided from now on are passed through
        self.pending_pass = False       # passthrough decided, waiting for the next key frame
        self.retry_at = 0.0
        self.backoff = RETRY_S
        self.cued_since = clock()
        self.changed = clock()
        self._late: collections.deque = collections.deque()   # (t, ms)
        self._calm_since = clock()
        self._lock = threading.Lock()
        self.reason: str | None = None
        self.changes: collections.deque = collections.deque(maxlen=256)   # (t, step): take_changes()
        self.retrying = False           # cued again after passthrough, not yet for SUCCESS_S
        self.last_reuse = 0.0           # when a picture last reused an older cuer drawing
        self.tried_at = clock()         # the last try at cueing (the start, or a retry)

    def set_slack(self, slack_ms: float) -> None:
        """The budget's slack after the delay changed (a reload)."""
        self.step_ms, self.pass_ms = STEP_SHARE * slack_ms, PASS_SHARE * slack_ms

    # --- observations ------------------------------------------------------------------------
    def late(self, ms: float) -> None:
        """The cued path is ``ms`` late (past a picture's due time; <= 0: on time)."""
        now = self.clock()
        with self._lock:
            self._late.append((now, ms))
            # the window, or the last few when pictures come seldom (a box so starved that fewer than
            # LATE_MIN_SEEN are seen in the window must still be judged)
            while len(self._late) > LATE_MIN_SEEN and self._late[0][0] < now - LATE_WINDOW_S:
                self._late.popleft()
            if ms > RELAX_MS:
                self._calm_since = now
            if self.passthrough or self.pending_pass or len(self._late) < LATE_MIN_SEEN:
                return
            worst = min(m for _, m in self._late)          # sustained: every picture that late
            if worst > self.pass_ms or (worst > self.step_ms and self.interval >= MAX_INTERVAL
                                        and now - self.changed >= HOLD_S):
                if self.interval < MAX_INTERVAL:      # the stated order: the cuer's rate first, at once
                    self.interval = MAX_INTERVAL
                    self.changes.append((now, "cuer_rate"))
                self._to_pass(now, f"the cued path is {worst:.0f} ms late")
            elif worst > self.step_ms and now - self.changed >= HOLD_S:
                self.interval *= 2
                self.changed = now
                self.reason = f"the cued path was {worst:.0f} ms late: the cuer drawn for 1 picture in {self.interval}"
                self.changes.append((now, "cuer_rate"))
            elif self.interval > 1 and now - self._calm_since >= RELAX_S and now - self.changed >= RELAX_S:
                self.interval //= 2
                self.changed = now
                self.reason = None if self.interval == 1 else self.reason
                self.changes.append((now, "cuer_rate" if self.interval > 1 else "full"))

    def give_up(self, why: str) -> None:
        """A cued GOP was given up before it started (``Engine._give_up_gop``): passthrough from the next
        key frame, in the stated order (the cuer's rate first)."""
        now = self.clock()
        with self._lock:
            if self.passthrough or self.pending_pass or not self.can_pass:
                return
            if self.interval < MAX_INTERVAL:
                self.interval = MAX_INTERVAL
                self.changes.append((now, "cuer_rate"))
            self._to_pass(now, why)

    def _to_pass(self, now: float, why: str) -> None:
        if not self.can_pass:              # no passthrough for this input: the cuer is all it can give up
            self.interval = MAX_INTERVAL
            self.reason = f"{why}; the cuer drawn for 1 picture in {MAX_INTERVAL} (no passthrough: not H.264)"
            return
        self.pending_pass = True
        # a retry that failed soon: wait longer before the next one; cueing that held: start afresh
        if self.retrying and now - self.cued_since < SUCCESS_S:
            self.backoff = min(RETRY_MAX_S, self.backoff * 2)
        else:
            self.backoff = RETRY_S
        self.retrying = False
        self.reason = f"{why}: the programme passed through uncued from the next key frame"

    def take_changes(self) -> list[tuple[float, str]]:
        with self._lock:
            out = list(self.changes)
            self.changes.clear()
        return out

    def reused(self) -> None:
        self.last_reuse = self.clock()

    # --- decisions ---------------------------------------------------------------------------
    def gop_mode(self, caught_up: bool = True, short: str | None = None) -> str:
        """At each key frame of the input: "cued" or "pass" for the GOP it starts. ``caught_up``: the
        video worker and the output are not behind the input (a retry waits for them). ``short``: why
        the box cannot afford cueing now (``cpu.CpuBudget.short``): the retry waits for that to
        change, or for RETRY_MAX_S since the last try (the estimate may err low)."""
        now = self.clock()
        with self._lock:
            if self.pending_pass:
                self.pending_pass, self.passthrough = False, True
                self.retry_at = now + self.backoff
                self.changed = now
                self.changes.append((now, "passthrough"))
            elif self.passthrough and now >= self.retry_at and caught_up and short is not None \
                    and now - self.tried_at < RETRY_MAX_S:
                self.reason = (f"the programme passed through uncued; not cueing again yet: {short} "
                               f"(tried within {RETRY_MAX_S:.0f} s of the last try regardless)")
            elif self.passthrough and now >= self.retry_at and caught_up:
                self.tried_at = now
                self.passthrough = False
                self.cued_since = self.changed = self._calm_since = now
                self._late.clear()
                self.interval = max(self.interval, 2)   # try again gently: the cuer at half rate
                self.retrying = True
                self.reason = f"trying to cue again after {self.backoff:.0f} s of passthrough"
                self.changes.append((now, "retry"))
            return "pass" if self.passthrough else "cued"

    @property
    def giving_up(self) -> bool:
        """Passthrough decided or in force: the cued pictures still to come need no cuer (nor carrier)."""
        return self.passthrough or self.pending_pass

    def draw_every(self) -> int:
        """The drawer draws the cuer for one picture in this many (0: not at all)."""
        return 0 if self.passthrough or self.pending_pass else self.interval

    def state(self) -> LadderState:
        now = self.clock()
        with self._lock:
            if self.passthrough or self.pending_pass:
                step = "passthrough"
            elif self.interval > 1:
                step = "cuer_rate"
            elif now - self.last_reuse < 1.0:
                step = "reuse"
            else:
                step = None
            reason = self.reason if step in ("passthrough", "cuer_rate") else \
                "the drawer did not keep up: the last cuer picture reused" if step == "reuse" else None
            return LadderState(step, self.interval, self.passthrough,
                               round(max(0.0, self.retry_at - now), 1) if self.passthrough else None, reason)

    def level(self) -> int:
        s = self.state().step
        return 0 if s is None else STEPS.index(s) + 1


#: recent latencies kept for the quantiles in /metrics (s)
WINDOW_S = 30.0
#: a picture over the budget this recently: the alarm in /health (s)
ALARM_S = 5.0


class LatencyWindow:
    """Latencies (arrival -> write, s) of the pictures written in the last ``WINDOW_S`` seconds."""

    def __init__(self, clock=time.monotonic):
        self.clock = clock
        self._d: collections.deque = collections.deque()
        self._lock = threading.Lock()

    def add(self, lat: float) -> None:
        now = self.clock()
        with self._lock:
            self._d.append((now, lat))
            while self._d and self._d[0][0] < now - WINDOW_S:
                self._d.popleft()

    def quantiles(self) -> dict[str, float] | None:
        """{"p50", "p95", "max"} in s over the window (nearest rank), None when nothing was written."""
        now = self.clock()
        with self._lock:
            v = sorted(x for t, x in self._d if t >= now - WINDOW_S)
        if not v:
            return None
        def rank(q):                       # nearest rank: the smallest value with q of them at or below
            return v[min(len(v) - 1, max(0, math.ceil(q * len(v)) - 1))]
        return {"p50": rank(0.5), "p95": rank(0.95), "max": v[-1]}

    def over(self, budget_s: float, within_s: float = ALARM_S) -> float | None:
        """The largest latency over ``budget_s`` in the last ``within_s`` seconds, or None."""
        now = self.clock()
        with self._lock:
            bad = [x for t, x in self._d if t >= now - within_s and x > budget_s]
        return max(bad) if bad else None
