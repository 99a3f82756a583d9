"""The live loop: input sessions, the programme out on the input's clock, the cuer drawn when it can be.

Threads (a fixed set for the daemon's life; all stop on ``Engine.stop``):

    input reader ─► ByteQueue (each chunk with its arrival time) ─► [demux] PyAV on the MPEG-TS,
        one *session* per stretch of input; demuxing only, which never falls behind:
        audio packets ─► the output's audio lane (copied), and decoded ─► [audio] AudioModem ─► CueTrack
        video packets ─► at each key frame the Ladder says whether the GOP is cued or passed through
                      ─► passed through: the video lane (copied) ─┐
                      ─► [video] decoded ─► VideoModem ─► CueTrack; a cued GOP's pictures ─► video lane
    [draw]   the newest cued picture's programme time ─► CueTrack.cuer_at ─► models ─► renderer, for one
             picture in ``Ladder.draw_every()`` (it skips rather than lags)
    [output] each item written ``delay_ms`` after its datagram arrived (``lanes.Lanes``): sound and
             passed-through pictures copied, cued pictures composited with the freshest cuer drawn
             for them (or the last one: reused, counted) and encoded, into one MPEG-TS / HLS output
    [watch]  states that come from the absence of things; the allocator's trim

The order in which the daemon gives way when the CPU is short (``ladder``): reuse the last cuer
picture, lower the cuer's frame rate, pass the programme through uncued; never delay or drop the
programme itself. Latency is measured from the datagram's arrival to the output's write.

A session ends when the input stops for ``loss_ms`` (the reader's file reports end of file), when
the demuxer gives up on the bytes, or on a reload; the next one starts when bytes come again, with
a new CueTrack (a new clock, new reassembler). Inside a session a jump of the input's own time (a
sender restarted, a channel changed) also starts a new *epoch*: a new CueTrack and audio detector,
same demuxer, the output's clock carrying on.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from codec import rng
from codec.errors import CuecastError

from . import config as C
from .cpu import CpuBudget
from .cues import CueTrack
from .ladder import Ladder, LatencyWindow
from .lanes import Lanes, Marker
from .outputs import TICKS, ProgrammeWriter, VideoSpec, spec_of
from .picture import PicturePath
from .status import Metrics

log = logging.getLogger("cuecast.serve")

#: a jump of the input's PTS backwards by more than this, or forwards by more than JUMP_FWD_MS: a new time base
JUMP_BACK_MS = 500
JUMP_FWD_MS = 3000
#: the session's demuxer: its streams probed until each has its parameters, at most 0.5 s of input
#: (probesize 1 MB: at 64 KB an 8 Mbit/s 1080i25 input's MP2 sound had no sample rate yet and the
#: output's header was refused, EINVAL: no programme out at all). Bytes read by the probe: the loopback
#: test's 320x240 98 KB (as at 64 KB), 720p25 3.2 Mbit/s 295 KB, 1080i25 8 Mbit/s 426 KB. Not
#: ``fpsprobesize`` 0 (131 KB at 1080i): the first 8 AAC frames of the loopback test were then lost
DEMUX_OPTIONS = {"probesize": "1000000", "analyzeduration": "500000"}
#: no K window in this long of marked-looking input: "no mark" (unmarked programme or another key)
NO_MARK_MS = 6000
#: the free pages the C allocator holds are given back this often (``memory.trim``): a stall's
#: pictures would otherwise stay resident for good (a step in the soak's memory at each worse stall)
TRIM_EVERY_MS = 30000
#: audio blocks waiting for the audio carrier's detector (about 4 s); more: dropped and counted
AUDIO_QUEUE_BLOCKS = 200
#: the input is gone but the output still writes what came before: "no input" waits this long at most (s)
DRAIN_WAIT_S = 3.0
#: at a stop, the threads get this long in all to end (SIGTERM: the process exits within 2 s) (s)
STOP_JOIN_S = 0.8
#: no bytes for this long: the demuxer gives its last packets (a TS marks no picture's end), so the
#: last picture before a pause goes out now; the session carries on if bytes come before loss_ms (ms)
FLUSH_MS = 300


@dataclass
class Epoch:
    n: int
    track: CueTrack
    started: float = field(default_factory=time.monotonic)
    audio_q: "queue.Queue | None" = None   # the engine's audio queue while this epoch is current
    audio_t0: int | None = None        # local ms of the first audio sample fed
    samples: int = 0
    last_v: int | None = None
    last_a: int | None = None
    sample_rate: int = 48000
    l0: int = 0                        # input ticks (90 kHz) of output tick ``base``
    base: int = 0
    rebase_asked: bool = False         # the video carrier saw the programme's own time jump

    def out(self, ticks: int) -> int:
        """Output ticks of an input time (90 kHz ticks)."""
        return self.base + ticks - self.l0


def ticks_of(ts: int | None, tb) -> int | None:
    if ts is None:
        return None
    return ts if tb == Fraction(1, TICKS) else int(ts * tb * TICKS)


class Engine(PicturePath):
    def __init__(self, cfg: C.ServeConfig, metrics: Metrics | None = None, events=None):
        self.cfg = cfg
        self.m = metrics or Metrics()
        self.m.on_scrape = self._scrape
        self.stop = threading.Event()
        self.reload = threading.Event()
        self.key = rng.load_key(cfg.key_file or None)
        self.events = events
        self.epoch: Epoch | None = None
        self._epochs = 0
        self._audio_q: queue.Queue = queue.Queue(maxsize=AUDIO_QUEUE_BLOCKS)   # (epoch, block | None)
        self._audio_thread: threading.Thread | None = None
        self.state = "starting"
        self.state_since = time.monotonic()
        self.session_info: dict = {}
        self.reader = None
        self.errors: list[str] = []
        self._lock = threading.Lock()
        self._models = None
        self._synth = None
        self.windows_total = 0
        self.reloads = 0                    # SIGHUPs that loaded a configuration
        self.clock_check_ms = None          # the audio-alone clock minus the video clock, last K window
        self.lanes = Lanes()
        self.lanes.judge = self._give_up_gop
        self.ladder = Ladder(cfg.max_latency_ms - cfg.delay_ms)
        self.latency = LatencyWindow()
        self.cpu = CpuBudget()              # what the box allows, what cueing costs (the ladder's retries)
        self.sizes = None                   # the writer's spec (None: the next session makes outputs anew)
        self.out_max: int | None = None     # the largest output tick handed to the lanes
        self.reorder = 0                    # the input's largest pts - dts (ticks)
        self._reported_input: dict = {}
        self._lost_at: float | None = None
        self._pending_writer: Marker | None = None  # a writer the first decoded picture will make
        self._pending_audio = None
        self.opened = 0.0                   # when the current demuxer was opened (after its probe)
        self.latest_local = None            # (epoch n, local ms) of the newest picture demuxed
        PicturePath.__init__(self)

    # --- state ---------------------------------------------------------------------------
    def _set_state(self, s: str, why: str = "") -> None:
        if s != self.state:
            log.info("state %s -> %s%s", self.state, s, f" ({why})" if why else "",
                     extra={"fields": {"event": "state", "state": s, "from": self.state}})
            for x in ("starting", "no input", "no mark", "waiting for cues", "cueing", "idle"):
                self.m.sync.labels(x).set(1 if x == s else 0)
            self.state, self.state_since = s, time.monotonic()
            self._event({"event": "status", "state": s, "why": why})

    def _event(self, d: dict) -> None:
        if self.events is not None:
            self.events.write({"t": round(time.time(), 3), **d})

    def health(self) -> dict:
        e = self.epoch
        tr = e.track if e else None
        q = self.reader.q if self.reader else None
        age = time.monotonic() - q.last_data if q and q.last_data else None
        degraded, reason = self.degraded()
        lat = self.latency.quantiles()
        return {
            "healthy": self.state not in ("no input", "starting"),
            # models loaded, the renderer warm and the input open (a UDP datagram sent before the
            # socket is bound is lost: the programme's first key frame with it)
            "ready": self.renderer_name is not None and self._synth is not None and self.reader is not None,
            "state": self.state, "since_s": round(time.monotonic() - self.state_since, 1),
            "degraded": degraded, "degraded_reason": reason,
            "degradation": self.ladder.state().__dict__,
            "overlay": "shown" if self.overlay_on else "hidden",
            "input": {"url": self.cfg.input, "bytes": q.bytes_in if q else 0,
                      "last_data_s_ago": round(age, 2) if age is not None else None,
                      "connects": self.reader.connects if self.reader else 0,
                      "dropped": q.drops.__dict__ if q else None},
            "epoch": e.n if e else 0,
            "clock": tr.clock_source if tr else "none",
            "audio_clock_minus_video_ms": self.clock_check_ms,
            "windows_decoded": self.windows_total,
            "cuer_from": {"P": "P layer", "K": "resynthesized from K"}.get(self.cuer_source),
            # arrival of the datagram -> output write, the last picture and the last 30 s
            "latency_ms": self.last_latency_ms,
            "latency_recent_ms": {k: round(v * 1000) for k, v in lat.items()} if lat else None,
            "renderer": self.renderer_name,
            "reloads": self.reloads,
            "errors": self.errors[-5:],
        }

    def degraded(self) -> tuple[bool, str | None]:
        """The alarm: a lag over the budget (a picture later than ``max_latency_ms`` in the last 5 s),
        or a step of the ladder taken (the cuer reused or slowed, the programme passed through)."""
        budget = self.cfg.max_latency_ms / 1000
        over = self.latency.over(budget)
        why = []
        if over is not None:
            why.append(f"lag over the budget: a picture written {over:.2f} s after its datagram "
                       f"arrived (budget {budget:.2f} s) in the last 5 s")
        st = self.ladder.state()
        if st.step is not None and st.reason:
            why.append(st.reason)
        return bool(why), "; ".join(why) or None

    def _scrape(self) -> None:
        """Before /metrics is read: the input's counters and the recent latencies."""
        q = self.reader.q if self.reader else None
        if q is not None:
            self.m.bytes_in.set(q.bytes_in)
            d = q.drops
            for key, counter in (("socket_datagrams", self.m.in_dropped_dgrams.labels("socket")),
                                 ("queue_chunks", self.m.in_dropped_dgrams.labels("queue")),
                                 ("queue_bytes", self.m.in_dropped_bytes.labels("queue")),
                                 ("continuity_errors", self.m.in_cc_errors),
                                 ("datagrams", self.m.in_datagrams)):
                v = getattr(d, key)
                was = self._reported_input.get((id(q), key), 0)
                if v > was:
                    counter.inc(v - was)
                self._reported_input[(id(q), key)] = v
        lat = self.latency.quantiles()
        for k, name in (("p50", "0.5"), ("p95", "0.95"), ("max", "1")):
            self.m.latency_recent.labels(name).set(lat[k] if lat else 0)
        self.m.degradation.set(self.ladder.level())

    # --- main ----------------------------------------------------------------------------
    def _load(self) -> None:
        from codec.cuer import models as cmodels
        from codec.synth import Synthesizer
        self._models = cmodels.load()
        self._synth = Synthesizer(self._models)

    def run(self) -> None:
        """Until ``stop``: sessions of input, with the video, drawer and output threads beside."""
        self._load()                          # before any input: the first session must not wait for it
        threads = [threading.Thread(target=self._guard(fn), name=name, daemon=True)
                   for name, fn in (("draw", self._draw_loop), ("video", self._video_loop),
                                    ("output", self._output_loop), ("watch", self._watch_loop))]
        for t in threads:
            t.start()
        while not self.stop.is_set() and self.renderer_name is None:      # the drawer warms up first
            self.stop.wait(0.1)
        try:
            while not self.stop.is_set():
                try:
                    self._open_reader()
                except CuecastError as e:           # e.g. a reload to a port that is taken
                    log.error("%s", e)
                    self.errors.append(str(e))
                    self.stop.set()
                    break
                self.reload.clear()
                while not self.stop.is_set() and not self.reload.is_set():
                    if not self.reader.q.wait_data(0.25):
                        continue
                    self._session()
                self._close_reader()
        finally:
            self.stop.set()
            for cv in (self._draw_cv, self._vcv, self.lanes.cv):    # every waiting thread wakes now
                with cv:
                    cv.notify_all()
            self._end_epoch()
            deadline = time.monotonic() + STOP_JOIN_S
            for t in threads:
                t.join(timeout=max(0.05, deadline - time.monotonic()))
            self._close_outputs()

    def _guard(self, fn):
        def run():
            try:
                fn()
            except Exception as e:                  # a bug in one thread must not leave the box silent
                log.exception("thread %s failed: %s", threading.current_thread().name, e)
                self.errors.append(f"{threading.current_thread().name}: {e}")
                self.stop.set()
        return run

    def _open_reader(self) -> None:
        from .inputs import open_input
        kind, where = C.parse_input(self.cfg.input)
        self.reader = open_input(kind, where, self.stop, loop=self.cfg.loop)

    def _close_reader(self) -> None:
        if self.reader is not None:
            self.reader.close()
            self.reader.join(timeout=1.0)

    # --- input sessions --------------------------------------------------------------------
    def _session(self) -> None:
        """One stretch of input: demuxers one after the other while the input only pauses (shorter
        than ``loss_ms``: each pause flushes the last picture out), the same epoch carrying on."""
        f = self.reader.session(self.cfg.loss_ms, FLUSH_MS)
        first = True
        try:
            while not self.stop.is_set() and not self.reload.is_set():
                if not self._demuxer(f, first):
                    break
                first = False
                if not f.quiet or not f.resume():
                    break
        finally:
            self._end_epoch()
            self._video_end(clear=True)           # then the cuer fades out of the overlay
        if f.ended_by_loss:
            self.m.restarts.labels("input lost").inc()
            self._lost()

    def _demuxer(self, f, first: bool) -> bool:
        """Demux ``f`` until it ends; False when it was not a stream at all."""
        import av
        try:
            c = av.open(f, format="mpegts", options=dict(DEMUX_OPTIONS), timeout=None)
        except Exception as e:
            self.m.restarts.labels("unreadable").inc()
            log.info("input not readable as MPEG-TS (%s); waiting for a stream", e)
            if not f.ended_by_loss:
                self.reader.q.clear()
            return False
        try:
            v = c.streams.video[0] if c.streams.video else None
            a = c.streams.audio[0] if c.streams.audio else None
            if v is None and a is None:
                self.m.restarts.labels("no streams").inc()
                return False
            self._start_session(c, v, a, first)
            self._demux(c, f, v, a)
            return True
        except Exception as e:
            if not self.stop.is_set():
                self.m.restarts.labels("demux error").inc()
                log.info("input session ended: %s", e)
            return False
        finally:
            try:
                c.close()
            except Exception:
                pass
            self._gop_demuxed()
            self._video_end(clear=False)          # the pictures still in the decoder, out

    def _start_session(self, c, v, a, first: bool = True) -> None:
        """A new session (or a new demuxer after a pause, ``first`` False): its writer (kept from the
        last session when the streams are alike), the ladder for its video, its first epoch (after a
        pause, the epoch carries on unless the streams changed)."""
        self.session_info = {"video": bool(v), "audio": bool(a)}
        spec = None
        if v is not None:
            cc = v.codec_context
            rate = v.average_rate or v.guessed_rate or Fraction(25)
            spec = VideoSpec(cc.name, cc.width, cc.height, Fraction(rate))
        self.video_spec = spec
        self.cpu.fps = float(spec.rate) if spec is not None else 25.0
        self.cpu.pixels = spec.width * spec.height if spec is not None and spec.width else None
        self.ladder.can_pass = spec is not None and spec.codec == "h264"
        self.ladder.set_slack(self.cfg.max_latency_ms - self.cfg.delay_ms)
        self.reorder = 0
        self.opened = time.monotonic()             # what arrived before: the probe's, not a lag
        if spec is not None and not spec.width:     # joined between key frames: the size comes with the first
            self._pending_writer = Marker("writer")  # picture decoded (the worker makes the writer then)
            self._pending_audio = a
            self.lanes.marker(self._pending_writer)
        elif self._writer_for(spec, a):
            first = True
        if first or self.epoch is None:
            starts = [ticks_of(s.start_time, s.time_base) for s in (v, a) if s is not None and s.start_time is not None]
            self._new_epoch("session", a.sample_rate if a else 48000, l0=min(starts) if starts else None)
        self._video_start(v)

    def _writer_for(self, spec, a, marker: Marker | None = None) -> bool:
        """A new writer when the streams differ from the current writer's (or a reload asked for one),
        handed to the output through a marker in both lanes; True when one was made."""
        want = spec_of(spec, a)
        new = self.sizes is None or self.sizes != want
        if new:
            kind, where = C.parse_output(self.cfg.output)
            w = ProgrammeWriter(kind, where, spec, a, self.cfg.video_bitrate) if kind != "none" else None
            self.sizes = want
        if marker is not None:                   # the marker already in the lanes: its writer now
            marker.payload = w if new else "keep"
            marker.ready.set()
        elif new:
            self.lanes.marker(Marker("writer", w, ready_now=True))
        return new

    def _demux(self, c, f, v, a) -> None:
        import av
        streams = [s for s in (v, a) if s is not None]
        delay = self.cfg.delay_ms / 1000
        for pkt in c.demux(*streams):
            if self.stop.is_set() or self.reload.is_set():
                break
            pts = ticks_of(pkt.pts, pkt.time_base)
            dts = ticks_of(pkt.dts, pkt.time_base)
            if pts is None and dts is None:
                continue                             # the demuxer's flush packet
            arrival = f.arrival_of(pkt.pos)
            if pkt.stream.type == "video":
                self.m.frames_in.inc()
                self._demux_video(pkt, pts if pts is not None else dts, dts, arrival, arrival + delay)
            else:
                try:
                    frames = pkt.decode()
                except av.FFmpegError:
                    frames = []                      # a damaged packet: copied all the same
                self._demux_audio(pkt, pts if pts is not None else dts, dts, arrival, arrival + delay, frames)

    def _demux_audio(self, pkt, pts: int, dts, arrival: float, due: float, frames) -> None:
        import av
        e = self._check_jump(self.epoch, pts * 1000 // TICKS, "last_a", pts)
        out = e.out(pts)
        self.out_max = out if self.out_max is None else max(self.out_max, out)
        q = av.Packet(bytes(pkt))
        self.lanes.audio(("copy", q, out, e.out(dts) if dts is not None else out, arrival), due)
        for fr in frames:
            if fr.pts is not None:
                self._audio(fr, ticks_of(fr.pts, fr.time_base) * 1000 // TICKS, e)

    def _demux_video(self, pkt, pts: int, dts, arrival: float, due: float) -> None:
        import av
        e = self._check_jump(self.epoch, pts * 1000 // TICKS, "last_v", pts)
        if e.rebase_asked:                          # the programme's own time jumped (a splice, a loop)
            self._new_epoch("programme time base changed", e.sample_rate, keep_clock=e)
            e = self.epoch
        if dts is not None:
            self.reorder = max(self.reorder, pts - dts)
        out = e.out(pts)
        self.out_max = out if self.out_max is None else max(self.out_max, out)
        self.latest_local = (e.n, pts * 1000 // TICKS)
        gop = self._gop_for(pkt, due)
        if self.ladder.can_pass:                    # passed through: the packet as it came (a cued GOP
            copy = av.Packet(bytes(pkt))            # keeps it, should it be given up before it starts)
            copy.is_keyframe = pkt.is_keyframe
            item = ("copy", copy, out, e.out(dts) if dts is not None else out, arrival, pts * 1000 // TICKS,
                    self.reorder)
            if gop is None:
                self.lanes.video(item, due)
            else:
                gop.copy(item, due)
        self._video_put(pkt, pts, arrival, e, gop)

    def _gop_for(self, pkt, due: float):
        """At a key frame, the Ladder's choice for the GOP it starts: a CuedGop, or None (passed through)."""
        if pkt.is_keyframe:
            self._gop_demuxed()
            short = self.cpu.short(draw_every=2) if self.ladder.passthrough else None
            mode = self.ladder.gop_mode(self._caught_up(), short)
            self.gop = self.lanes.cued_gop(due) if mode == "cued" or not self.ladder.can_pass else None
            self._take_ladder_changes()
        return self.gop

    def _gop_demuxed(self) -> None:
        if self.gop is not None:
            self.gop.demuxed()

    def _give_up_gop(self, gop) -> bool:
        """A cued GOP at its first due time, nothing of it written yet (the output's thread, under the
        lanes' lock): given up, its packets written as they came, when passthrough is already decided,
        or when the daemon has a CPU quota (a cgroup's) and cueing needs more than it
        (``CpuBudget.short``: the pictures' measured costs, else the cost of writing one measured at
        start, scaled to the picture's size). Once its first picture is encoded the rest must be too:
        at 1080i25 on a quarter of a core that held the programme back 10 s. Without a quota the
        estimate of what the box gives errs low (other jobs would give way), so the ladder decides."""
        if self.ladder.giving_up:
            why = "passthrough decided"
        elif self.cpu.quota is not None and (short := self.cpu.short(draw_every=2)) is not None:
            why = short
        else:
            return False
        self.m.gops_given_up.inc()
        self.ladder.give_up(f"a cued GOP given up before its first picture ({why})")
        return True

    def _take_ladder_changes(self) -> None:
        for _, to in self.ladder.take_changes():
            self.m.degradation_changes.labels(to).inc()
            st = self.ladder.state()
            log.warning("degradation: %s (%s)", to, st.reason or "back to cueing every picture",
                        extra={"fields": {"event": "degradation", "step": to, "reason": st.reason}})
            self._event({"event": "degradation", "step": to, "reason": st.reason})

    def _new_epoch(self, why: str, sample_rate: int, l0: int | None = None, keep_clock: Epoch | None = None) -> None:
        self._end_epoch()
        self._epochs += 1
        e = Epoch(self._epochs, CueTrack(self.key, self._synth), sample_rate=sample_rate)
        e.track.eager = lambda: not self.ladder.giving_up
        if keep_clock is not None:                  # the programme's time jumped, not the input's
            e.l0, e.base, e.last_v, e.last_a = keep_clock.l0, keep_clock.base, keep_clock.last_v, keep_clock.last_a
        else:
            e.l0 = l0 if l0 is not None else 0
            e.base = 0 if self.out_max is None else self.out_max + TICKS // 25   # the output clock carries on
            e.pending_l0 = l0 is None               # set from the epoch's first packet
        self._audio_worker()
        e.audio_q = self._audio_q
        self.epoch = e
        log.info("epoch %d (%s)", e.n, why, extra={"fields": {"event": "epoch", "epoch": e.n, "why": why}})
        self._event({"event": "epoch", "epoch": e.n, "why": why})
        if e.n > 1:
            self.m.restarts.labels(why).inc()
        if self.state in ("starting", "no input", "no mark"):    # a new programme: decide afresh
            self._set_state("waiting for cues", why)

    def _end_epoch(self) -> None:
        e = self.epoch
        if e is not None and e.audio_q is not None:
            try:
                e.audio_q.put((e, None), timeout=0.5)
            except queue.Full:
                pass                               # the next epoch's first block ends it as well
            e.audio_q = None

    def _audio_worker(self) -> None:
        """The one audio detection thread (started at the first epoch, restarted only if it died):
        not one per epoch, since every new thread may get a C allocator arena of its own that
        glibc seldom gives back (the soak's resident memory rose in steps at epochs)."""
        t = self._audio_thread
        if t is None or not t.is_alive():
            self._audio_thread = threading.Thread(target=self._audio_worker_loop, name="audio", daemon=True)
            self._audio_thread.start()

    def _check_jump(self, e: Epoch, local: int, attr: str, ticks: int) -> Epoch:
        if getattr(e, "pending_l0", False):
            e.l0, e.pending_l0 = ticks, False
        last = getattr(e, attr)
        if last is not None and (local < last - JUMP_BACK_MS or local > last + JUMP_FWD_MS):
            self._new_epoch("time base changed", e.sample_rate, l0=ticks)
            e = self.epoch
        setattr(e, attr, local)
        return e

    def _audio(self, fr, local: int, e: Epoch) -> None:
        """A decoded audio frame to the audio carrier's detector (never blocks the demuxer: a block
        the detector has no room for is dropped and counted)."""
        x = audio_block(fr)
        if e.audio_t0 is None:
            e.audio_t0 = local
            e.sample_rate = fr.sample_rate
        if e.audio_q is not None:
            try:
                e.audio_q.put_nowait((e, x))
            except queue.Full:
                self.m.audio_blocks_dropped.inc()

    # --- the audio carrier ------------------------------------------------------------------
    def _audio_worker_loop(self) -> None:
        """Items ``(epoch, block)`` from the demuxer, ``(epoch, None)`` at an epoch's end: each epoch's
        blocks through its own detector; a block of another epoch also ends the current one."""
        q = self._audio_q
        pending = None
        while not self.stop.is_set():
            if pending is None:
                try:
                    pending = q.get(timeout=0.2)
                except queue.Empty:
                    continue
            e, x = pending
            pending = None
            if x is None:                            # the end of an epoch already finished (or empty)
                continue
            pending = self._audio_epoch(e, x, q)

    def _audio_epoch(self, e: Epoch, first, q):
        """Detect epoch ``e``'s carrier from ``first`` on; returns the next epoch's first item, if one
        came before this epoch's end."""
        nxt = []

        def blocks():
            yield first
            while not self.stop.is_set():
                try:
                    item = q.get(timeout=0.2)
                except queue.Empty:
                    continue
                if item[0] is not e:
                    if item[1] is not None:
                        nxt.append(item)
                    return
                if item[1] is None:
                    return
                yield item[1]
        it = blocks()
        try:
            self._audio_loop(e, it)
        except Exception as ex:                  # this epoch's audio carrier only: the next epoch starts afresh
            log.exception("audio carrier of epoch %d stopped: %s", e.n, ex)
            self.errors.append(f"audio-{e.n}: {ex}")
            for _ in it:                          # keep draining so the demuxer never blocks on it
                pass
        return nxt[0] if nxt else None

    def _audio_loop(self, e: Epoch, blocks) -> None:
        from codec.audiomark import AudioModem
        modem = AudioModem(e.sample_rate, self.key)
        fl = modem.params.frame_samples * e.sample_rate // modem.params.sample_rate
        for f in modem.detect_blocks(blocks, chunk_frames=2):
            if self.stop.is_set():
                return
            local = (e.audio_t0 or 0) + (f.start_sample + fl) * 1000 // e.sample_rate
            start = (e.audio_t0 or 0) + f.start_sample * 1000 // e.sample_rate
            self.m.carrier_frames.labels("audio").inc()
            with tr_lock(e.track):
                e.track.audio_payload(local, f.payload, start)
            self._windows(e)

    def _windows(self, e: Epoch) -> None:
        tr = e.track
        new = tr.take_new_windows()
        d = tr.clock_disagreement_ms() if new else None
        if d is not None:                        # what an audio-only programme's clock would be off by
            self.m.clock_check.observe(abs(d) / 1000)
            self.clock_check_ms = d
        for w in new:
            self.windows_total += 1
            self.m.windows.inc()
            self._event({"event": "window", "epoch": e.n, "t_ms": w.t_ms, "timing": w.timing,
                         "keys": [{"shape": k.shape, "placement": k.placement, "kind": k.kind,
                                   "phonemes": k.phonemes, "word": k.word,
                                   **{f: getattr(k, f) for f in ("shape_onset_ms", "shape_target_ms",
                                                                 "shape_offset_ms", "placement_onset_ms",
                                                                 "placement_target_ms", "placement_offset_ms")}}
                                  for k in w.keys],
                         "phonemes": [[p.symbol, p.start_ms, p.end_ms] for p in w.phonemes]})
        # per-layer counters: report the increase since the last look
        from codec.stream import packet as P
        seen = getattr(tr, "_reported", None) or {}
        for layer, name in ((P.T_K, "K"), (P.T_P, "P")):
            c = tr.counts[layer]
            for outcome in ("good", "repaired", "lost"):
                v = getattr(c, outcome)
                d = v - seen.get((layer, outcome), 0)
                if d > 0:
                    self.m.packets.labels(name, outcome).inc(d)
                seen[(layer, outcome)] = v
            for outcome, v in tr.reasm.mac_live[layer].items():
                d = v - seen.get((layer, "mac " + outcome), 0)
                if d > 0:
                    self.m.mac_groups.labels(name, outcome).inc(d)
                seen[(layer, "mac " + outcome)] = v
        for carrier, s in tr.split.items():
            d = s.damaged - seen.get(carrier, 0)
            if d > 0:
                self.m.damaged.labels(carrier).inc(d)
            seen[carrier] = s.damaged
        d = tr.stale - seen.get("stale", 0)
        if d > 0:
            self.m.stale_windows.inc(d)
        seen["stale"] = tr.stale
        for outcome, v in (("decoded", tr.p_windows_total), ("undecodable", tr.p_undecodable)):
            d = v - seen.get(("P", outcome), 0)
            if d > 0:
                self.m.p_windows.labels(outcome).inc(d)
            seen[("P", outcome)] = v
        tr._reported = seen

    # --- watch: states that come from the absence of things ------------------------------------
    def _watch_loop(self) -> None:
        from . import memory
        next_trim = time.monotonic() + TRIM_EVERY_MS / 1000
        while not self.stop.wait(0.25):
            if time.monotonic() >= next_trim:       # what a stall's pictures left in the arenas, back
                next_trim = time.monotonic() + TRIM_EVERY_MS / 1000
                held, used = memory.held_free_bytes(), memory.in_use_bytes()
                if held is not None:
                    self.m.heap_free.set(held)
                    self.m.heap_used.set(used)
                memory.trim()
            self.cpu.sample()
            late = self._backlog_late_ms()
            if late is not None and late > 0:      # the worker behind on a cued GOP: the ladder sees it
                self.ladder.late(late)
            e = self.epoch
            q = self.reader.q if self.reader else None
            if q is None or not q.last_data or time.monotonic() - q.last_data > self.cfg.loss_ms / 1000:
                if self.state not in ("starting",) or (q and q.last_data):
                    self._lost()
                continue
            self._lost_at = None
            if e is None:
                continue
            tr = e.track
            if tr.last_window_ms is None:
                if time.monotonic() - e.started > NO_MARK_MS / 1000:
                    self._set_state("no mark", "no cue stream found: the programme is not marked, "
                                               "or it was marked with another key")
                elif self.state in ("no input", "starting", "cueing", "idle"):
                    self._set_state("waiting for cues", "new input")
                continue
            nl = self.latest_local
            prog = tr.prog_ms(nl[1]) if nl and nl[0] == e.n else None
            if prog is not None and tr.covered(prog):
                self._set_state("cueing")
            else:
                self._set_state("idle", "no cue window covers the programme now")


    def _lost(self) -> None:
        """The input is gone: "no input", once the output has written what came before (at most
        DRAIN_WAIT_S later): the box says it has no input only when it has stopped outputting."""
        with self._lock:
            now = time.monotonic()
            self._lost_at = self._lost_at or now
            if self._output_busy() and now - self._lost_at < DRAIN_WAIT_S:
                return                              # the watch asks again in 0.25 s
            self._set_state("no input", f"nothing received for {self.cfg.loss_ms} ms")


def audio_block(fr) -> np.ndarray:
    """A decoded audio frame as the detector reads it: float32 samples x channels; a track of more
    than two channels as the one-channel mix its carrier lives in (``codec.probe.carrier_mix``: the
    stereo downmix's mean, as the encoder marked it), not the plain mean of its channels."""
    x = fr.to_ndarray()
    if x.dtype != np.float32:
        x = x.astype(np.float32) / (32768.0 if x.dtype == np.int16 else 2.0 ** 31 if x.dtype == np.int32 else 1.0)
    names = tuple(c.name for c in fr.layout.channels)
    x = x.T if fr.format.is_planar else x.reshape(-1, len(names))
    if len(names) > 2:
        mix = _mix_of(names)
        x = (x @ mix.weights).astype(np.float32)[:, None]
    return x


_MIXES: dict = {}


def _mix_of(names: tuple[str, ...]):
    if names not in _MIXES:
        from codec.probe import StreamInfo, carrier_mix
        _MIXES[names] = carrier_mix(StreamInfo(0, "audio", 0, None, channels=len(names), channel_names=names))
    return _MIXES[names]


def tr_lock(tr: CueTrack):
    return tr.plock
