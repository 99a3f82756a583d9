"""What waits to be written, in the order it must be written: the output's two lanes.

The demuxer puts, in the order it reads them, the programme's sound (audio lane) and its pictures
(video lane): a passed-through GOP as its packets, a cued GOP as a ``CuedGop`` the video worker fills
with decoded pictures and closes when its last picture is in. Each item is due ``delay`` after its
datagram arrived. The output thread takes the earliest due item that is ready: the sound never waits
for a cued GOP still being decoded, and within the video lane the order is kept (a GOP's pictures,
then the next GOP's). A ``Marker`` (a new writer for a new session) is in both lanes: the lane that
reaches it first waits for the other.

    lanes = Lanes()
    lanes.audio(item, due) ; lanes.video(item, due) ; g = lanes.cued_gop(...) ; g.add(item, due) ; g.close()
    lanes.marker(m)
    lane, item = lanes.take(stop, timeout)     # blocks until an item is due (or timeout): ("a"|"v"|"m", item)
"""

from __future__ import annotations

import collections
import itertools
import threading
import time
from dataclasses import dataclass, field


@dataclass
class Marker:
    """Something both lanes must reach before it is done (a new writer for a new session). ``ready``
    is set once its payload is known (a writer waiting for the first picture's size)."""
    what: str
    payload: object = None
    ready_now: bool = False
    n: int = field(default_factory=itertools.count().__next__)
    ready: threading.Event = field(default_factory=threading.Event)

    def __post_init__(self):
        if self.ready_now:
            self.ready.set()


class CuedGop:
    """A GOP whose pictures the video worker decodes: filled with (due, item), then closed. Beside
    them, where the input can be passed through, its packets as they came (``copy``, until
    ``demuxed``): when the GOP is given up before its first picture is written (``Lanes.judge``:
    the box cannot cue it in time), those are written instead, and the worker stops decoding it."""

    def __init__(self, lanes: "Lanes", n: int):
        self.lanes, self.n = lanes, n
        self.items: collections.deque = collections.deque()
        self.closed = False
        self.copies: collections.deque = collections.deque()    # (due, ("copy", ...)) as demuxed
        self.arrived = 0                # packets demuxed into it
        self.demuxed_all = False        # the demuxer is past it (the next key frame, the session's end)
        self.started = False            # a picture of it has been written
        self.given_up = False           # written as its copies (passed through) instead

    def add(self, item, due: float) -> None:
        with self.lanes.cv:
            if self.given_up:
                return
            self.items.append((due, item))
            self.lanes.cv.notify_all()

    def copy(self, item, due: float) -> None:
        """One of the GOP's packets as it came (a passed-through picture, should the GOP be given up)."""
        with self.lanes.cv:
            self.copies.append((due, item))
            self.arrived += 1
            self.lanes.cv.notify_all()

    def demuxed(self) -> None:
        with self.lanes.cv:
            self.demuxed_all = True
            self.lanes.cv.notify_all()

    def close(self) -> None:
        with self.lanes.cv:
            self.closed = True
            self.lanes.cv.notify_all()


class Lanes:
    def __init__(self, clock=time.monotonic):
        self.clock = clock
        self.cv = threading.Condition()
        self._a: collections.deque = collections.deque()      # (due, item | Marker)
        self._v: collections.deque = collections.deque()      # (due, item | Marker | CuedGop)
        self._gops = itertools.count(1)
        #: called (under the lanes' lock) once per cued GOP, when its first due time has come and nothing
        #: of it has been written: True gives it up (its copies are written instead)
        self.judge = None

    def audio(self, item, due: float) -> None:
        with self.cv:
            self._a.append((due, item))
            self.cv.notify_all()

    def video(self, item, due: float) -> None:
        with self.cv:
            self._v.append((due, item))
            self.cv.notify_all()

    def cued_gop(self, due: float) -> CuedGop:
        with self.cv:
            g = CuedGop(self, next(self._gops))
            self._v.append((due, g))
            self.cv.notify_all()
            return g

    def marker(self, m: Marker) -> None:
        with self.cv:
            self._a.append((0.0, m))
            self._v.append((0.0, m))
            self.cv.notify_all()

    def pending(self) -> int:
        """Items waiting (a cued GOP counts its pictures, and 1 while open)."""
        with self.cv:
            n = len(self._a)
            for _, x in self._v:
                if isinstance(x, CuedGop):
                    n += len(x.copies) + (0 if x.demuxed_all else 1) if x.given_up else \
                        len(x.items) + (0 if x.closed else 1)
                else:
                    n += 1
            return n

    def overdue(self) -> float:
        """How long (s) the earliest item waiting in either lane is past its due time (0: none is): the
        output is behind when this grows (a cued GOP's pictures still to be decoded or encoded)."""
        now = self.clock()
        with self.cv:
            dues = [self._a[0][0]] if self._a and not isinstance(self._a[0][1], Marker) else []
            if self._v and not isinstance(self._v[0][1], Marker):
                due, x = self._v[0]
                head = (x.copies if x.given_up else x.items) if isinstance(x, CuedGop) else None
                dues.append(head[0][0] if head else due)
        return max(0.0, now - min(dues)) if dues else 0.0

    def _video_head(self):
        """(due, item) of the video lane's next ready item, "wait" (a cued GOP still decoding), or None."""
        while self._v:
            due, x = self._v[0]
            if not isinstance(x, CuedGop):
                return due, x
            if x.given_up:
                if x.copies:
                    return x.copies[0]
                if not x.demuxed_all:
                    return "wait"
                self._v.popleft()
                continue
            if x.items:
                return x.items[0]
            if not x.closed:
                return "wait"
            self._v.popleft()                  # a cued GOP all written
        return None

    def take(self, stop: threading.Event, timeout: float = 0.2):
        """The next item once due: ("a", item), ("v", item) or ("m", Marker); None after ``timeout``."""
        end = self.clock() + timeout
        with self.cv:
            while not stop.is_set():
                self._judge_head()
                a = self._a[0] if self._a else None
                v = self._video_head()
                if isinstance(a, tuple) and isinstance(a[1], Marker) and isinstance(v, tuple) \
                        and v[1] is a[1]:
                    self._a.popleft()
                    self._v.popleft()
                    return "m", a[1]
                cands = []
                if a is not None and not isinstance(a[1], Marker):
                    cands.append((a[0], "a"))
                if isinstance(v, tuple) and not isinstance(v[1], Marker):
                    cands.append((v[0], "v"))
                now = self.clock()
                if cands:
                    due, lane = min(cands)
                    if due <= now:
                        return lane, self._pop(lane)
                    wake = min(due, end)
                else:
                    wake = end
                if now >= end:
                    return None
                self.cv.wait(max(0.0, wake - now))
        return None

    def _judge_head(self) -> None:
        """A cued GOP at the video lane's head, due, nothing of it written: cue it, or give it up?"""
        if self.judge is None or not self._v:
            return
        due, x = self._v[0]
        if isinstance(x, CuedGop) and not x.started and not x.given_up and x.copies \
                and min(due, x.items[0][0] if x.items else due) <= self.clock():
            x.started = not self.judge(x)        # judged once: cued from here on, or given up
            if not x.started:
                x.given_up = True
                x.items.clear()

    def _pop(self, lane: str):
        if lane == "a":
            return self._a.popleft()[1]
        due, x = self._v[0]
        if isinstance(x, CuedGop):
            if x.given_up:
                return x.copies.popleft()[1]
            x.started = True
            return x.items.popleft()[1]
        self._v.popleft()
        return x

    def clear(self) -> None:
        with self.cv:
            self._a.clear()
            self._v.clear()
            self.cv.notify_all()
