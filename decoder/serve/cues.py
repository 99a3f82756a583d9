"""The live cue track: carrier bytes in, the cuer's parameters for any moment out.

    track = CueTrack(key)
    track.audio_payload(local_ms, payload, start_ms)   # one audio-carrier frame (times of its last and first sample)
    track.video_payload(local_ms, counter, payload, fps)   # one video-carrier packet (the frame's time)
    track.prog_ms(local_ms) -> int | None        # programme time of a moment of the input (None: no clock yet)
    track.params_at(prog_ms) -> (29,) | None     # None: no cue window covers that moment (overlay off)
    track.cuer_at(prog_ms) -> (params | None, "P" | "K" | None)   # ... and where they came from
    new = track.take_new_windows()               # decoded K windows since the last call (for the event stream)

"local" time is the input's own clock in ms (its PTS), which restarts with
every input session; programme time is the encoder's (0 = the programme's
first audio sample), what the K windows' times are in.

The clock, local -> programme:
- with the video carrier, exact: packet k of the picture carrier was embedded
  in frames k*repeat ... (``encoder.pipeline``), so the frame where counter k
  first shows is at programme time k*repeat/fps (kept modulo the K layer's
  655.36 s time wrap, then unwrapped against the last K window);
- with the audio carrier alone, exact modulo 960 ms, estimated to a whole
  number of 960 ms: the audio carrier's frame slots lie on a grid from
  programme time 0 (every ``AUDIO_FRAME_MS``; ``encoder.pipeline.audio_capacity``),
  so a detected frame's start gives the offset modulo 960 ms (to the
  detector's precision). Which multiple comes from the K layer's deadline: the
  encoder puts a K packet's last byte in the last slot that ends by its
  window time − the minimum lead (``StreamConfig.min_lead_ms``, 1 s by default)
  when the carrier has room (``encoder.pipeline.place``), so (window time −
  lead − arrival) is the offset plus a slack of 0 .. 960 ms,
  less the lateness of a late packet, more when the carrier was full and the
  packet went early. Each such bound is floored onto the grid and the median
  taken; a packet the FEC restored is skipped (it arrives with the parity that
  completed its group, late, and says nothing of the lead). The error is therefore a whole number of slots, between the
  smallest slack (minus a slot) and the largest: 0 on a carrier with room,
  up to a few slots on one saturated by dense speech (``docs/serve.md``
  has the figures measured against the video clock).
  Without frame starts (``start_ms`` not given): the smallest bound.

The cuer's parameters, per moment:
- from the P layer when a P window covers it (the parameters the encoder sent:
  its synthesizer's, or a human interpreter's motion): each P packet is decoded
  as it arrives (``codec.stream.player.decode_window``) and placed on the
  programme clock by its time field and first frame;
- otherwise resynthesized from the K layer (``decoder.pipeline.cuer_track``, the
  encoder's own synthesizer) over the kept K windows: as each K window arrives
  while no P window has been seen (an audio-only programme), else only when a
  moment without P is asked for after a new K window (a programme whose P layer
  arrives whole never pays for it).

Only the last ``KEEP_WINDOWS`` K windows and ``KEEP_P_WINDOWS`` P windows are
kept (and the reassembler is pruned to match), so memory stays flat over hours.
"""

from __future__ import annotations

import collections
import logging
import statistics
import threading
from dataclasses import dataclass

import numpy as np

from codec.audiomark.params import Params as AudioParams
from codec.errors import StreamError
from codec.stream import klayer, packet
from codec.stream.reassembly import Reassembler
from codec.stream.scheduler import StreamConfig

log = logging.getLogger(__name__)

#: windows kept for the synthesis (and in the reassembler)
KEEP_WINDOWS = 6
#: every packet that makes a K window available is due at least this long before the window
#: (the look-ahead, or a repair/repeat lead if shorter): the audio-alone clock's deadline bound
MIN_LEAD_MS = StreamConfig().min_lead_ms
#: the audio carrier's frame slot (960 ms): slots start on this grid from programme time 0
AUDIO_FRAME_MS = AudioParams().frame_samples * 1000 // AudioParams().sample_rate
#: slack below the deadline bound a frame start may show (detector jitter, ms rounding)
CLOCK_TOL_MS = 20
#: audio clock bounds kept (each decoded K window's deadline bound)
CLOCK_VOTES = 64
#: frame rate the cuer's parameters are synthesized at
SYNTH_FPS = 25
#: programme time wraps (the packets' 16-bit time field, 10 ms ticks)
WRAP_MS = packet.TIME_MOD * packet.TICK_MS
#: keep synthesized frames this long before the oldest window
MARGIN_MS = 1000
#: P windows kept (the encoder's are half a second: 32 s of them)
KEEP_P_WINDOWS = 64
#: a K window is stale when its end is this long before the moment it arrives (the clock's tolerance)
STALE_TOL_MS = 40
#: the audio-alone clock judges staleness once it has this many deadline bounds
STALE_VOTES = 3


@dataclass(frozen=True)
class PWindow:
    """One decoded P window on the programme clock."""
    start_ms: int               #: programme ms of its first frame
    fps: int
    frames: np.ndarray          #: (n, 29)

    @property
    def end_ms(self) -> int:
        return self.start_ms + len(self.frames) * 1000 // self.fps

    def at(self, prog_ms: int) -> np.ndarray:
        return self.frames[min(len(self.frames) - 1, max(0, (prog_ms - self.start_ms) * self.fps // 1000))]


class StreamSplitter:
    """One carrier's byte stream -> packets, as the bytes arrive (damage skipped and counted)."""

    def __init__(self):
        self.buf = bytearray()
        self.damaged = 0
        self._bad = False

    def feed(self, data: bytes) -> list[packet.Packet]:
        self.buf += data
        out, i, n = [], 0, len(self.buf)
        while i + packet.OVERHEAD <= n:
            end = i + packet.OVERHEAD + self.buf[i + 4]
            if end > n:
                # incomplete, or damage claiming a long length: a whole packet further on says which
                j = self._next_whole(i + 1, n)
                if j is None:
                    break
                if not self._bad:
                    self.damaged += 1
                    self._bad = True
                i = j
                continue
            try:
                p = packet.parse(bytes(self.buf[i:end]))
            except StreamError:
                if not self._bad:
                    self.damaged += 1
                    self._bad = True
                i += 1
                continue
            self._bad = False
            out.append(p)
            i = end
        del self.buf[:i]
        if len(self.buf) > 4 * packet.MAX_PACKET:
            del self.buf[:len(self.buf) - packet.MAX_PACKET]
        return out

    def _next_whole(self, start: int, n: int) -> int | None:
        for j in range(start, n - packet.OVERHEAD + 1):
            end = j + packet.OVERHEAD + self.buf[j + 4]
            if end <= n:
                try:
                    packet.parse(bytes(self.buf[j:end]))
                    return j
                except StreamError:
                    pass
        return None


@dataclass
class LayerCount:
    good: int = 0
    repaired: int = 0
    lost: int = 0
    damaged: int = 0


class CueTrack:
    def __init__(self, key: bytes | None = None, synthesizer=None):
        self.key = key
        self.reasm = Reassembler(key)
        self.split = {"audio": StreamSplitter(), "video": StreamSplitter()}
        self._k_ref: int | None = None           # last K window time, ticks unwrapped
        self.windows: dict[int, klayer.KWindow] = {}
        self._new: list[klayer.KWindow] = []
        self._synth = synthesizer
        self._params: tuple[int, np.ndarray] | None = None   # (programme ms of row 0, rows at SYNTH_FPS)
        self._stale = False                      # K windows arrived since the last resynthesis
        #: is the cuer wanted now? If not (the programme passed through), a K window does not resynthesize
        #: in the feeding thread (the audio carrier's: half its CPU on an eighth of a core, its blocks
        #: then dropped); ``cuer_at`` brings the cuer up to date when one is drawn
        self.eager = lambda: True
        self._synth_lock = threading.Lock()
        self.p_windows: dict[int, PWindow] = {}   # by start ms
        self._p_starts: list[int] = []           # sorted keys of p_windows
        self._p_ref: int | None = None           # last P packet time, ticks unwrapped
        self.p_undecodable = 0
        self.p_windows_total = 0
        self.resyntheses = 0
        self._lock = threading.Lock()
        self.plock = threading.Lock()            # callers feeding from several threads hold this
        self._offset_video: list[int] = []       # recent (programme − local) from video anchors
        self._offset_audio: int | None = None    # smallest deadline bound (programme − local)
        self._phases: collections.deque = collections.deque(maxlen=9)    # audio frame starts, local ms mod grid
        self._votes: collections.deque = collections.deque(maxlen=CLOCK_VOTES)  # deadline bounds
        self._last_video_counter: int | None = None
        self.window_ms = 2000
        self.first_window_ms: int | None = None
        self.last_window_ms: int | None = None
        self.counts = {packet.T_K: LayerCount(), packet.T_P: LayerCount()}
        self._highest = {packet.T_K: None, packet.T_P: None}
        self.video_frames = 0
        self.audio_frames = 0
        self.rebase_events = 0
        self.rebased = False
        self.stale = 0                           # K windows dropped: their time had passed

    # --- carriers ---------------------------------------------------------------------
    def audio_payload(self, local_ms: int, payload: bytes, start_ms: int | None = None) -> None:
        """One audio-carrier frame: ``local_ms`` when its last sample arrived, ``start_ms`` its first
        (the slot grid's phase; without it the audio clock is the deadline estimate only)."""
        self.audio_frames += 1
        if start_ms is not None:
            self._phases.append(start_ms % AUDIO_FRAME_MS)
        for p in self.split["audio"].feed(payload):
            self._packet(p, local_ms)

    def video_payload(self, local_ms: int, counter: int, payload: bytes, fps: tuple[int, int]) -> None:
        from codec.videomark.io import default_repeat
        num, den = fps
        if counter != self._last_video_counter:
            self.video_frames += 1
            rep = default_repeat(num, den)
            prog = (counter * rep * 1000 * den // num) % WRAP_MS
            ref = self.last_window_ms
            if ref is not None:
                prog = ref + ((prog - ref + WRAP_MS // 2) % WRAP_MS) - WRAP_MS // 2
            off = prog - local_ms
            with self._lock:
                if self._offset_video and abs(off - statistics.median(self._offset_video)) > 500:
                    # a new programme time base under the same input clock (a splice, a channel change)
                    self._offset_video = [o for o in self._offset_video[-2:] if abs(o - off) <= 500]
                    if not self._offset_video:
                        self.rebase_events += 1
                        self.rebased = True         # the caller starts afresh (new reassembler, new windows)
                self._offset_video = (self._offset_video + [off])[-9:]
            self._last_video_counter = counter
            for p in self.split["video"].feed(payload):
                self._packet(p, local_ms)

    def _packet(self, p: packet.Packet, local_ms: int) -> None:
        layer = packet.layer_of(p)
        if layer is None:                   # a damaged parity or MAC header, or no layer of ours
            return
        before = self.reasm.report.repaired
        got = self.reasm.push(p.to_bytes(), local_ms)
        c = self.counts[layer]
        c.repaired += self.reasm.report.repaired - before
        c.good += len(got) - (self.reasm.report.repaired - before)
        for u, q in got:
            hi = self._highest[layer]
            if hi is not None and u > hi + 1:
                c.lost += u - hi - 1
            if hi is not None and u <= hi:
                c.lost = max(0, c.lost - 1)         # repaired (or late) after being counted lost
            self._highest[layer] = u if hi is None else max(hi, u)
            if layer == packet.T_K:
                self._k_window(u, q, local_ms)
            else:
                self._p_window(q)
        self._prune()

    def _k_window(self, u: int, p: packet.Packet, local_ms: int) -> None:
        t = p.time if self._k_ref is None else packet.unwrap(p.time, self._k_ref)
        timing = klayer.TIMING_CODES[p.flags] if p.flags < len(klayer.TIMING_CODES) else None
        if timing is None:
            return
        try:
            w = klayer.decode(p.payload, t * packet.TICK_MS, timing)
        except StreamError:
            return
        self._k_ref = t if self._k_ref is None else max(self._k_ref, t)
        if self._passed(w, local_ms):
            return
        if not self.reasm.restored(packet.T_K, u):  # a restored packet came late, with its group's parity
            bound = w.t_ms - MIN_LEAD_MS - local_ms
            self._offset_audio = bound if self._offset_audio is None else min(self._offset_audio, bound)
            self._votes.append(bound)
        with self._lock:
            self.windows[u] = w
            for old in sorted(self.windows)[:-KEEP_WINDOWS]:
                del self.windows[old]
            ts = sorted(x.t_ms for x in self.windows.values())
            if len(ts) >= 2:
                self.window_ms = max(200, min(b - a for a, b in zip(ts, ts[1:])) or 2000)
            self.first_window_ms = w.t_ms if self.first_window_ms is None else min(self.first_window_ms, w.t_ms)
            self.last_window_ms = max(self.last_window_ms or w.t_ms, w.t_ms)
        self._new.append(w)
        self._stale = True
        if not self.p_windows and self.eager():  # no P layer (yet): resynthesize now, in the feeding thread
            self._refresh()

    def _passed(self, w: klayer.KWindow, local_ms: int) -> bool:
        """A window whose time has passed when it arrives (the encoder may place a window late, in a
        later slot): not shown, not a clock vote, counted. Judged on a clock already set: the video
        clock, or the audio clock once it has STALE_VOTES bounds (the first windows make it)."""
        with self._lock:
            video = bool(self._offset_video)
        if not video and len(self._votes) < STALE_VOTES:
            return False
        now = self.prog_ms(local_ms)
        end = max([w.t_ms + self.window_ms] + [max(k.shape_offset_ms, k.placement_offset_ms) for k in w.keys]
                  + [p.end_ms for p in w.phonemes])
        if now is None or end > now - STALE_TOL_MS:
            return False
        self.stale += 1
        log.info("K window at %d ms arrived at programme time %d ms, after its end: dropped", w.t_ms, now)
        return True

    def _refresh(self) -> None:
        if self._stale:
            with self._synth_lock:                # one resynthesis at a time, by whoever asks first
                if self._stale:
                    self._resynthesize()

    def _p_window(self, p: packet.Packet) -> None:
        from codec.stream import player
        ref = self._p_ref if self._p_ref is not None else self._k_ref
        t = p.time if ref is None else packet.unwrap(p.time, ref)
        try:
            cfg, f0, frames = player.decode_window(p.payload)
        except StreamError:
            self.p_undecodable += 1
            return
        self._p_ref = t if self._p_ref is None else max(self._p_ref, t)
        first = player.unwrap_frame(f0, t * packet.TICK_MS * cfg.fps // 1000)
        w = PWindow(first * 1000 // cfg.fps, cfg.fps, frames)
        import bisect
        with self._lock:
            if w.start_ms not in self.p_windows:
                bisect.insort(self._p_starts, w.start_ms)
            self.p_windows[w.start_ms] = w
            while len(self._p_starts) > KEEP_P_WINDOWS:
                del self.p_windows[self._p_starts.pop(0)]
        self.p_windows_total += 1

    def _p_at(self, prog_ms: int) -> PWindow | None:
        import bisect
        with self._lock:
            i = bisect.bisect_right(self._p_starts, prog_ms) - 1
            if i < 0:
                return None
            w = self.p_windows[self._p_starts[i]]
        return w if prog_ms < w.end_ms else None

    def _prune(self) -> None:
        """Forget reassembler rows far behind (its state is otherwise kept for the whole programme)."""
        self.reasm.prune(2 * KEEP_WINDOWS + 16, above=4 * KEEP_WINDOWS + 16)

    # --- the cuer ---------------------------------------------------------------------
    def _resynthesize(self) -> None:
        if self._synth is None:
            return
        from decoder.pipeline import cuer_track
        with self._lock:
            self._stale = False
            us = sorted(self.windows)
            wins = []
            for a, b in zip(us, us[1:] + [None]):
                wins.append(self.windows[a])
                if b is not None:
                    wins.extend([None] * (b - a - 1))
        score = klayer.join_windows(wins)
        first = [w.t_ms for w in wins if w is not None] + [k.shape_onset_ms for k in score.keys] + \
            [k.placement_onset_ms for k in score.keys] + [p.start_ms for p in score.phonemes]
        base = max(0, min(first) - MARGIN_MS)
        end = max(w.t_ms for w in wins if w is not None) + self.window_ms + MARGIN_MS
        shifted = _shift(score, -base)
        shifted.duration_ms = end - base
        try:                                          # windows with no keys: the cuer at rest
            params = cuer_track(shifted, SYNTH_FPS, (end - base) * SYNTH_FPS // 1000 + 1, synthesizer=self._synth)
            self.resyntheses += 1
        except Exception as e:                      # a score the synthesizer cannot take: no cuer for it
            log.warning("resynthesis failed for windows %d..%d ms: %s", base, end, e)
            params = None
        with self._lock:
            self._params = (base, params) if params is not None else self._params

    def covered(self, prog_ms: int) -> bool:
        """Is there a decoded P window for this moment, or a K window (or one just before it, within
        two windows)?"""
        if self._p_at(prog_ms) is not None:
            return True
        with self._lock:
            if self.last_window_ms is None:
                return False
            return (self.first_window_ms - 40 <= prog_ms <= self.last_window_ms + 2 * self.window_ms)

    def params_at(self, prog_ms: int) -> np.ndarray | None:
        return self.cuer_at(prog_ms)[0]

    def cuer_at(self, prog_ms: int) -> tuple[np.ndarray | None, str | None]:
        """The cuer's 29 parameters for a programme moment, and their source: "P" (a P window
        covers it), "K" (resynthesized from the K windows), or (None, None): nothing covers it."""
        w = self._p_at(prog_ms)
        if w is not None:
            return w.at(prog_ms), "P"
        if not self.covered(prog_ms):
            return None, None
        self._refresh()                           # a P window lost: the K layer's, brought up to date
        with self._lock:
            if self._params is None:
                return None, None
            base, p = self._params
        i = (prog_ms - base) * SYNTH_FPS // 1000
        if i < 0:
            return None, None
        return p[min(len(p) - 1, i)], "K"

    # --- clock ------------------------------------------------------------------------
    def prog_ms(self, local_ms: int) -> int | None:
        with self._lock:
            if self._offset_video:
                return local_ms + int(statistics.median(self._offset_video))
        off = self.audio_offset()
        return None if off is None else local_ms + off

    def audio_offset(self) -> int | None:
        """(programme − local) ms from the audio carrier alone: on the slot grid when frame starts
        are known, else the smallest deadline bound; None before the first K window."""
        if self._offset_audio is None:
            return None
        ph = list(self._phases)
        if not ph:
            return self._offset_audio
        F = AUDIO_FRAME_MS
        d = [((x - ph[0] + F // 2) % F) - F // 2 for x in ph]       # around the first (the grid wraps)
        phase = ph[0] + int(statistics.median(d))
        # programme time of a frame start is a multiple of F: offset = k*F - (local start), and
        # offset <= bound < offset + F for a packet in the last slot by its deadline; k: the median
        cands = sorted(F * ((b + phase + CLOCK_TOL_MS) // F) - phase for b in self._votes)
        return cands[len(cands) // 2]

    @property
    def clock_source(self) -> str:
        if self._offset_video:
            return "video"
        if self._offset_audio is None:
            return "none"
        return "audio" if self._phases else "audio-estimate"

    def clock_disagreement_ms(self) -> int | None:
        """Audio-alone clock minus the video clock, when both are known (how far off an audio-only
        programme would be: measured live, on the programme at hand)."""
        with self._lock:
            if not self._offset_video:
                return None
            v = int(statistics.median(self._offset_video))
        a = self.audio_offset()
        return None if a is None else a - v

    def take_new_windows(self) -> list[klayer.KWindow]:
        out, self._new = self._new, []
        return out


def _shift(score, d: int):
    from codec.score import Event, KeyGesture, PhonemeTime, Score
    s = Score(timing=score.timing, duration_ms=score.duration_ms)
    s.phonemes = [PhonemeTime(p.symbol, p.start_ms + d, p.end_ms + d, p.group) for p in score.phonemes]
    for k in score.keys:
        q = KeyGesture(**k.__dict__)
        for f in ("shape_onset_ms", "shape_target_ms", "shape_offset_ms", "placement_onset_ms",
                  "placement_target_ms", "placement_offset_ms"):
            setattr(q, f, getattr(q, f) + d)
        s.keys.append(q)
    s.events = [Event(e.kind, e.start_ms + d, e.end_ms + d, e.text) for e in score.events]
    return s
