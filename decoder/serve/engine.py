"""The live loop: input sessions, extraction, the cuer drawn on time, outputs.

Threads (all stop on ``Engine.stop``):

    input reader ─► ByteQueue ─► [demux] PyAV on the MPEG-TS, one *session* per stretch of input
        audio frames ─► [audio] AudioModem.detect_blocks (streaming) ─► CueTrack.audio_payload
        video frames ─► luma ─► VideoModem.detect_frame ─► CueTrack.video_payload
                     ─► "newest picture" for the drawer, and the picture to the output queue
    [draw]   the newest picture's programme time ─► CueTrack.params_at ─► models ─► renderer
             (draws as fast as it can, always the newest moment: it skips rather than lags)
    [output] each picture goes out ``delay_ms`` after it was decoded with the freshest cuer
             drawn for it (or the last one: a dropped overlay frame, counted); later than
             ``max_latency_ms``: out at once, no cuer waited for (counted as late)

A session ends when the input stops for ``loss_ms`` (the reader's file reports end of
file), when the demuxer gives up on the bytes, or on a reload; the next one starts when
bytes come again, with a new CueTrack (a new clock, new reassembler). Inside a session a
jump of the input's own time (a sender restarted, a channel changed) also starts a new
*epoch*: a new CueTrack and audio detector, same demuxer.
"""

from __future__ import annotations

import collections
import logging
import queue
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from codec import rng
from codec.errors import CuecastError

from . import config as C
from .cues import CueTrack
from .status import Metrics

log = logging.getLogger("cuecast.serve")

#: a jump of the input's PTS backwards by more than this, or forwards by more than JUMP_FWD_MS: a new time base
JUMP_BACK_MS = 500
JUMP_FWD_MS = 3000
#: fade of the overlay when cues stop (ms)
FADE_MS = 300
#: no K window in this long of marked-looking input: "no mark" (unmarked programme or another key)
NO_MARK_MS = 6000
#: what compositing, encoding and sending one picture may take (the drop decision leaves this much)
WRITE_MARGIN_MS = 200
#: items (pictures and audio frames) waiting for the output: about 2 s of 25 fps pictures and 48 kHz AAC
#: frames, twice the latency budget (a picture older than that is dropped as late anyway); it bounds
#: what a stalled output can hold (400 items was up to ~280 MB of 640x360 pictures).
OUT_QUEUE_ITEMS = 150
#: the video carrier's band is hidden while a mark was read in the picture this recently (s)
BAND_HOLD_S = 2.0
#: the free pages the C allocator holds are given back this often (``memory.trim``): a stall's
#: pictures would otherwise stay resident for good (a step in the soak's memory at each worse stall)
TRIM_EVERY_MS = 30000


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
    out_base: int = 0                  # output ms of local ms 0
    sample_rate: int = 48000


class Engine:
    def __init__(self, cfg: C.ServeConfig, metrics: Metrics | None = None, events=None):
        self.cfg = cfg
        self.m = metrics or Metrics()
        self.stop = threading.Event()
        self.reload = threading.Event()
        self.key = rng.load_key(cfg.key_file or None)
        self.events = events
        self.epoch: Epoch | None = None
        self._epochs = 0
        self.out_q: queue.Queue = queue.Queue(maxsize=OUT_QUEUE_ITEMS)
        self._audio_q: queue.Queue = queue.Queue(maxsize=200)     # (epoch, block | None) to the audio thread
        self._audio_thread: threading.Thread | None = None
        self.newest = None                  # (epoch n, local ms, track) of the newest picture
        self.drawn: collections.deque = collections.deque(maxlen=12)   # (epoch n, local ms, rgba | None)
        self._draw_cv = threading.Condition()
        self.state = "starting"
        self.state_since = time.monotonic()
        self.overlay_on = False
        self.programme = None               # ProgrammeWriter (made at the first picture)
        self.overlay = None
        self.sizes = None
        self.out_ms = 0                     # the output clock's newest time
        self.last_latency_ms = 0
        self.session_info: dict = {}
        self.renderer_name = None
        self.reader = None
        self.errors: list[str] = []
        self._lock = threading.Lock()
        self._models = None
        self._synth = None
        self.windows_total = 0
        self.cuer_source = None             # where the last cuer drawn came from: "P", "K"
        self._lat_max = 0.0
        self.reloads = 0                    # SIGHUPs that loaded a configuration
        self.clock_check_ms = None          # the audio-alone clock minus the video clock, last K window
        self.band = (0, 0.0)                # (lines, monotonic s): the video carrier's band, when last seen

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
        return {
            "healthy": self.state not in ("no input", "starting"),
            # models loaded, the renderer warm and the input open (a UDP datagram sent before the
            # socket is bound is lost: the programme's first key frame with it)
            "ready": self.renderer_name is not None and self._synth is not None and self.reader is not None,
            "state": self.state, "since_s": round(time.monotonic() - self.state_since, 1),
            "overlay": "shown" if self.overlay_on else "hidden",
            "input": {"url": self.cfg.input, "bytes": q.bytes_in if q else 0,
                      "last_data_s_ago": round(age, 2) if age is not None else None,
                      "connects": self.reader.connects if self.reader else 0},
            "epoch": e.n if e else 0,
            "clock": tr.clock_source if tr else "none",
            "audio_clock_minus_video_ms": self.clock_check_ms,
            "windows_decoded": self.windows_total,
            "cuer_from": {"P": "P layer", "K": "resynthesized from K"}.get(self.cuer_source),
            "latency_ms": self.last_latency_ms,
            "renderer": self.renderer_name,
            "reloads": self.reloads,
            "errors": self.errors[-5:],
        }

    # --- main ----------------------------------------------------------------------------
    def _load(self) -> None:
        from codec.cuer import models as cmodels
        from codec.synth import Synthesizer
        self._models = cmodels.load()
        self._synth = Synthesizer(self._models)

    def run(self) -> None:
        """Until ``stop``: sessions of input, with the drawer and the output threads beside."""
        self._load()                          # before any input: the first session must not wait for it
        threads = [threading.Thread(target=self._guard(self._draw_loop), name="draw", daemon=True),
                   threading.Thread(target=self._guard(self._output_loop), name="output", daemon=True),
                   threading.Thread(target=self._guard(self._watch_loop), name="watch", daemon=True)]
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
            with self._draw_cv:
                self._draw_cv.notify_all()
            self._end_epoch()
            for t in threads:
                t.join(timeout=1.0)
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
        import av
        f = self.reader.session(self.cfg.loss_ms)
        try:
            c = av.open(f, format="mpegts", options={"probesize": "65536", "analyzeduration": "500000"},
                        timeout=None)
        except Exception as e:
            self.m.restarts.labels("unreadable").inc()
            log.info("input not readable as MPEG-TS (%s); waiting for a stream", e)
            if not f.ended_by_loss:
                self.reader.q.clear()
            return
        try:
            v = c.streams.video[0] if c.streams.video else None
            a = c.streams.audio[0] if c.streams.audio else None
            if v is None and a is None:
                self.m.restarts.labels("no streams").inc()
                return
            self.session_info = {"video": bool(v), "audio": bool(a)}
            for s in c.streams:
                s.thread_type = "SLICE" if s.type == "video" else s.thread_type
            self._new_epoch("session", a.sample_rate if a else 48000)
            vmodem = None
            streams = [s for s in (v, a) if s is not None]
            for pkt in c.demux(*streams):
                if self.stop.is_set() or self.reload.is_set():
                    break
                try:
                    frames = pkt.decode()
                except av.FFmpegError:
                    continue                         # a damaged packet: the decoder resyncs on the next
                for fr in frames:
                    if fr.pts is None:
                        continue
                    local = int(fr.pts * fr.time_base * 1000)
                    if pkt.stream.type == "video":
                        vmodem = self._video(fr, local, v, vmodem)
                    else:
                        self._audio(fr, local)
        except Exception as e:
            if self.stop.is_set():
                return
            self.m.restarts.labels("demux error").inc()
            log.info("input session ended: %s", e)
        finally:
            try:
                c.close()
            except Exception:
                pass
            self._end_epoch()
            # after the session's last pictures (the decoder's flush included): the cuer fades out
            self._put(("clear", time.monotonic(), None, 0, None, 0))
        if f.ended_by_loss:
            self.m.restarts.labels("input lost").inc()
            self._lost()

    def _new_epoch(self, why: str, sample_rate: int) -> None:
        self._end_epoch()
        self._epochs += 1
        e = Epoch(self._epochs, CueTrack(self.key, self._synth), sample_rate=sample_rate)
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

    def _check_jump(self, e: Epoch, local: int, attr: str) -> Epoch:
        last = getattr(e, attr)
        if last is not None and (local < last - JUMP_BACK_MS or local > last + JUMP_FWD_MS):
            self._new_epoch("time base changed", e.sample_rate)
            e = self.epoch
        setattr(e, attr, local)
        return e

    def _video(self, fr, local: int, stream, vmodem):
        from codec.videomark.modem import VideoModem
        e = self._check_jump(self.epoch, local, "last_v")
        rate = stream.average_rate or stream.guessed_rate or 25
        num, den = rate.numerator, rate.denominator
        if vmodem is None or vmodem.width != fr.width or vmodem.height != fr.height:
            try:
                vmodem = VideoModem(fr.width, fr.height, num, den, self.key)
            except CuecastError:
                vmodem = False
        y = fr.to_ndarray(format="gray")
        if vmodem:
            p = vmodem.detect_frame(y[:vmodem.band_lines + 2])
            if p is not None:
                from codec.videomark.params import embed_lines
                self.band = (embed_lines(fr.height), time.monotonic())
                self.m.carrier_frames.labels("video").inc()
                tr = e.track
                with tr_lock(tr):
                    tr.video_payload(local, p.counter, p.payload, (num, den))
                self._windows(e)
                if tr.rebased:                       # the programme's own time jumped (a splice, a loop)
                    self._new_epoch("programme time base changed", e.sample_rate)
                    e = self.epoch
                    with tr_lock(e.track):
                        e.track.video_payload(local, p.counter, p.payload, (num, den))
        rgb = fr.to_ndarray(format="rgb24")
        now = time.monotonic()
        self.m.frames_in.inc()
        with self._draw_cv:
            self.newest = (e.n, local, e.track)
            self._draw_cv.notify_all()
        fps = max(1, round(num / den))
        self._put(("v", now, e, local, rgb, fps))
        return vmodem

    def _audio(self, fr, local: int) -> None:
        e = self._check_jump(self.epoch, local, "last_a")
        x = fr.to_ndarray()
        if x.dtype != np.float32:
            x = x.astype(np.float32) / (32768.0 if x.dtype == np.int16 else 1.0)
        if fr.format.is_planar:
            x = x.T
        else:
            x = x.reshape(-1, len(fr.layout.channels))
        if e.audio_t0 is None:
            e.audio_t0 = local
            e.sample_rate = fr.sample_rate
        if e.audio_q is not None:
            try:
                e.audio_q.put((e, x), timeout=0.5)
            except queue.Full:
                pass
        self._put(("a", time.monotonic(), e, local, fr, 0))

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
        for outcome, v in (("decoded", tr.p_windows_total), ("undecodable", tr.p_undecodable)):
            d = v - seen.get(("P", outcome), 0)
            if d > 0:
                self.m.p_windows.labels(outcome).inc(d)
            seen[("P", outcome)] = v
        tr._reported = seen

    def _put(self, item) -> None:
        try:
            self.out_q.put(item, timeout=0.2)
        except queue.Full:                       # the output is stuck: drop the oldest, never block the input
            try:
                self.out_q.get_nowait()
            except queue.Empty:
                pass
            self.m.late.inc()

    # --- the cuer ---------------------------------------------------------------------------
    def _renderer(self):
        from decoder.render.renderer import make_renderer
        size = self.cfg.overlay_size
        r = make_renderer((size, size), aa=self.cfg.aa, backend=self.cfg.backend or None)
        # the first drawing compiles the shaders (seconds on a CPU rasterizer): before any programme
        from decoder.pipeline import cuer_track
        from codec.score import Score
        t = time.perf_counter()
        r.render_markers(self._models.generate(cuer_track(Score(), 25, 1))[0])
        log.info("renderer %s ready (first frame %.2f s)", type(r).__name__, time.perf_counter() - t)
        self.renderer_name = type(r).__name__
        return r

    def _draw_loop(self) -> None:
        from codec.cuer.fitting import single_thread
        r = self._renderer()                    # made here: a GL context belongs to the thread that made it
        done = None
        while not self.stop.is_set():
            with self._draw_cv:
                while not self.stop.is_set() and (self.newest is None or self.newest[:2] == done):
                    self._draw_cv.wait(0.2)
                if self.stop.is_set():
                    return
                n, local, tr = self.newest
            done = (n, local)
            if self.last_latency_ms > self.cfg.delay_ms + 150:
                # the output is running late: give it the CPU, skip this drawing (a dropped overlay frame)
                self.stop.wait(0.04)
                continue
            prog = tr.prog_ms(local)
            params, source = tr.cuer_at(prog) if prog is not None else (None, None)
            if params is None:
                self.drawn.append((n, local, None))
                continue
            t = time.perf_counter()
            with single_thread():
                mk = self._models.generate(params[None])[0]
            img = r.render_markers(mk)
            self.m.render_s.set(time.perf_counter() - t)
            self.m.cuer_from.labels(source).inc()
            self.cuer_source = source
            self.drawn.append((n, local, img))

    # --- output -----------------------------------------------------------------------------
    def _output_loop(self) -> None:
        from decoder import mux as dmux
        shown = None          # (rgba, local ms drawn for, monotonic when it went off)
        off_since = None
        while not self.stop.is_set():
            try:
                item = self.out_q.get(timeout=0.2)
            except queue.Empty:
                continue
            kind, arrived, e, local, payload, fps = item
            cfg = self.cfg
            if kind == "clear":                      # the input is gone: fade the cuer out of the overlay
                if shown is not None and self.overlay is not None:
                    n = max(1, FADE_MS * self.overlay.fps // 1000)
                    for i in range(n):
                        self.out_ms += 1000 // self.overlay.fps
                        self.overlay.frame(_fade(shown, 1 - (i + 1) / n), self.out_ms)
                    self.out_ms += 1000 // self.overlay.fps
                    self.overlay.frame(None, self.out_ms)
                shown, off_since = None, None
                self._set_overlay(False)
                continue
            wait = arrived + cfg.delay_ms / 1000 - time.monotonic()
            if wait > 0:
                if self.stop.wait(wait):
                    return
            if not hasattr(e, "_l0"):               # the output clock carries on where it was
                e._l0 = local
                e.out_base = self.out_ms + 40 if self.out_ms else 0
            out_ms = e.out_base + local - e._l0
            self.out_ms = max(self.out_ms, out_ms)
            if kind == "a":
                if self.programme is not None:
                    self.programme.audio(payload, out_ms)
                continue
            rgb = payload
            # a picture this late (what writing it costs included) is dropped: the output never falls behind
            late = time.monotonic() - arrived > (cfg.max_latency_ms - WRITE_MARGIN_MS) / 1000
            img = None
            if late:                                 # starved: drop the picture rather than fall behind
                self.m.late.inc()
                continue
            else:
                cand = [d for d in list(self.drawn) if d[0] == e.n and d[1] <= local + 5]
                if cand:
                    best = max(cand, key=lambda d: d[1])
                    if best[2] is not None:
                        img = best[2]
                        if best[1] >= local - 1000 // max(1, fps) // 2:
                            self.m.rendered.inc()
                        else:
                            self.m.dropped.inc()
                        shown, off_since = img, None
                    elif shown is not None:
                        off_since = off_since or time.monotonic()
                elif shown is not None and self.overlay_on:
                    img = shown                      # nothing drawn for this moment yet: the last picture
                    self.m.dropped.inc()
            alpha = 1.0
            if img is None and shown is not None and off_since is not None:
                k = (time.monotonic() - off_since) * 1000 / FADE_MS
                if k < 1:
                    img, alpha = shown, 1 - k          # fade out cleanly
                else:
                    shown = None
            self._set_overlay(img is not None)
            self._write(rgb, img, alpha, out_ms, fps, dmux)
            lat = time.monotonic() - arrived
            self.last_latency_ms = int(lat * 1000)
            self.m.latency.set(lat)
            self.m.latency_h.observe(lat)
            if lat > self._lat_max:
                self._lat_max = lat
                self.m.latency_max.set(lat)
            self.m.frames_out.inc()

    def _lost(self) -> None:
        with self._lock:
            self._set_state("no input", f"nothing received for {self.cfg.loss_ms} ms")

    def _set_overlay(self, on: bool) -> None:
        if on != self.overlay_on:
            self.overlay_on = on
            self._event({"event": "overlay", "shown": on})

    def _write(self, rgb, img, alpha, out_ms, fps, dmux) -> None:
        from .outputs import OverlayWriter, ProgrammeWriter
        h, w = rgb.shape[:2]
        cfg = self.cfg
        sz = self.sizes                          # a reload (another thread) may set it to None
        if sz != (w, h, fps, cfg.corner, cfg.size):
            kind, where = C.parse_output(cfg.output)
            if sz is None:                       # first picture, or a reload that restarts: outputs anew
                self._close_outputs()
            elif self.programme is not None and sz[:3] != (w, h, fps):
                self.programme.close()
                self.programme = None
            if self.programme is None and kind != "none":
                self.programme = ProgrammeWriter(kind, where, w, h, fps, cfg.video_bitrate)
            okind, owhere = C.parse_sink(cfg.overlay, "overlay")
            if self.overlay is None and okind != "none":
                self.overlay = OverlayWriter(okind, owhere, cfg.overlay_size, fps)
            self.place = dmux.placement(w, h, cfg.corner, cfg.size)
            self.sizes = (w, h, fps, cfg.corner, cfg.size)
        if self.overlay is not None:
            self.overlay.frame(img if alpha >= 1 or img is None else _fade(img, alpha), out_ms)
        if self.programme is not None:
            lines, seen = self.band
            if lines and time.monotonic() - seen < BAND_HOLD_S and lines < h:
                rgb = rgb.copy() if not rgb.flags.writeable else rgb
                rgb[:lines] = rgb[lines]             # the carrier's dashes are of no use to the viewer
            if img is not None:
                rgb = _composite(rgb, img, self.place, alpha)
            self.programme.video(rgb, out_ms)

    def _close_outputs(self) -> None:
        for o in (self.programme, self.overlay):
            if o is not None:
                o.close()
        self.programme = self.overlay = None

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
            e = self.epoch
            q = self.reader.q if self.reader else None
            if q is None or not q.last_data or time.monotonic() - q.last_data > self.cfg.loss_ms / 1000:
                if self.state not in ("starting",) or (q and q.last_data):
                    self._lost()
                continue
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
            nl = self.newest
            prog = tr.prog_ms(nl[1]) if nl and nl[0] == e.n else None
            if prog is not None and tr.covered(prog):
                self._set_state("cueing")
            else:
                self._set_state("idle", "no cue window covers the programme now")


def tr_lock(tr: CueTrack):
    return tr.plock


def _fade(img: np.ndarray, alpha: float) -> np.ndarray:
    out = img.copy()
    out[..., 3] = (out[..., 3].astype(np.float32) * alpha).astype(np.uint8)
    return out


def _composite(rgb: np.ndarray, rgba: np.ndarray, place, alpha: float = 1.0) -> np.ndarray:
    from PIL import Image
    if rgba.shape[0] != place.height or rgba.shape[1] != place.width:
        rgba = np.asarray(Image.fromarray(rgba, "RGBA").resize((place.width, place.height), Image.BILINEAR))
    out = rgb.copy() if not rgb.flags.writeable else rgb
    region = out[place.y:place.y + place.height, place.x:place.x + place.width].astype(np.float32)
    a = rgba[..., 3:4].astype(np.float32) * (alpha / 255.0)
    region = region * (1 - a) + rgba[..., :3].astype(np.float32) * a
    out[place.y:place.y + place.height, place.x:place.x + place.width] = region.astype(np.uint8)
    return out
