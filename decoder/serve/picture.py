"""The engine's picture side: the video worker, the drawer of the cuer, the output thread.

    [video]  the input's video packets, in order: decoded (``av`` decoder of the session's codec),
             the video carrier read from each picture's top band (``VideoModem.detect_frame``); a cued
             GOP's pictures go to its ``CuedGop`` in the output's video lane. Of a passed-through GOP
             only the key frame is decoded, for the carrier's clock (its packet counter), the other
             pictures are not (counted as ``cuecast_carrier_pictures_skipped``): decoding them all for
             the carrier was most of the CPU passthrough cost (0.09 of a core at 720p25, 0.28 at
             1080i25, ``python -m bench serve --cpu``); its packets go out as they came.
    [draw]   the newest cued picture's programme time -> ``CueTrack.cuer_at`` -> models -> renderer,
             for one picture in ``Ladder.draw_every()``
    [output] ``Lanes.take``: each item once due; sound and passed-through pictures copied, cued pictures
             composited with the freshest cuer drawn for them (or the last: reused) and encoded

``PicturePath`` is a part of ``Engine`` (engine.py): it uses the engine's config, metrics, ladder, lanes.
"""

from __future__ import annotations

import collections
import logging
import threading
import time

import numpy as np

from codec.errors import CuecastError

from . import config as C
from .outputs import TICKS

log = logging.getLogger("cuecast.serve")

#: fade of the overlay when cues stop (ms)
FADE_MS = 300
#: without passthrough (an input that is not H.264), a picture this much under the latency budget is
#: dropped rather than written later than the budget (ms)
WRITE_MARGIN_MS = 200
#: the video carrier's band is hidden while a mark was read in the picture this recently (s)
BAND_HOLD_S = 2.0
#: a passed-through picture later than this is not decoded for the carrier (up to the next key frame);
#: cueing is tried again only when the worker is less behind than this
CARRIER_LAG_S = 0.2
#: video packets waiting for the worker at most (about 80 s at 25 fps): past that, passed-through
#: packets waiting only for the carrier are forgotten (a cued GOP's never are)
VIDEO_BACKLOG = 2000
#: decoded pictures' metadata kept for the packets still in the decoder
META_KEPT = 256


class PicturePath:
    def __init__(self):
        self._vwork: collections.deque = collections.deque()
        self._vcv = threading.Condition()
        self.newest = None                  # (epoch n, local ms, track, count) of the newest cued picture
        self._pictures = 0                  # cued pictures decoded (the drawer's rate counts them)
        self.drawn: collections.deque = collections.deque(maxlen=12)   # (epoch n, local ms, rgba | None)
        self._draw_cv = threading.Condition()
        self.overlay_on = False
        self.programme = None               # ProgrammeWriter
        self.overlay = None
        self.last_latency_ms = 0
        self._lat_max = 0.0
        self.renderer_name = None
        self.cuer_source = None             # where the last cuer drawn came from: "P", "K"
        self.band = (0, 0.0)                # (lines, monotonic s): the video carrier's band, when last seen
        self.gop = None                     # the GOP the demuxer is in: a CuedGop, or None (passed through)
        self.video_spec = None
        self._last_v = None                 # what the last picture written was: "copy", "pic" or None
        self._shown = None                  # (rgba, off_since): the cuer on screen
        self._busy = 0                      # items the video worker holds
        self._worker = None

    # --- demuxer side --------------------------------------------------------------------------
    def _video_start(self, v) -> None:
        self.gop = None
        if v is not None:
            self._vput(("start", v.codec_context.name, v.codec_context.extradata))

    def _video_put(self, pkt, pts: int, arrival: float, e, gop) -> None:
        self._vput(("pkt", pkt, pts, arrival, e, gop))

    def _video_end(self, clear: bool) -> None:
        """The demuxer ended: the pictures still in the decoder out; ``clear``: the session too (the
        cuer fades out of the overlay after them)."""
        self._vput(("end", clear))

    def _vput(self, item) -> None:
        with self._vcv:
            self._vwork.append(item)
            if len(self._vwork) > VIDEO_BACKLOG:       # the worker is starved: forget carrier-only work
                kept = [x for x in self._vwork if x[0] != "pkt" or x[5] is not None]
                self.m.carrier_skipped.inc(len(self._vwork) - len(kept))
                self._vwork = collections.deque(kept)
            self._vcv.notify_all()

    def _vget(self, timeout: float):
        with self._vcv:
            if not self._vwork:
                self._vcv.wait(timeout)
            if not self._vwork:
                return None
            self._busy = 1
            return self._vwork.popleft()

    def _backlog_late_ms(self) -> float | None:
        """How late (ms past its due time) the oldest picture of a cued GOP waiting for the worker is:
        the watch tells the ladder, so that a worker stuck on one picture is still seen behind."""
        with self._vcv:
            head = next((x for x in self._vwork if x[0] == "pkt" and x[5] is not None), None)
        if head is None:
            return None
        return (time.monotonic() - head[3]) * 1000 - self.cfg.delay_ms

    def _caught_up(self) -> bool:
        """Are the video worker and the output within CARRIER_LAG_S of the input (so that cueing may be
        tried again)? A retry while the output still drains a failed try's pictures adds to its lag."""
        w = self._worker
        with self._vcv:
            waiting = self._vwork[0][3] if self._vwork and self._vwork[0][0] == "pkt" else None
        behind = time.monotonic() - waiting if waiting is not None else (w.lag if w and self._busy else 0.0)
        return behind < CARRIER_LAG_S and self.lanes.overdue() < CARRIER_LAG_S

    def _output_busy(self) -> bool:
        """Is anything of the input still to be written (decoded, or waiting in the lanes)?"""
        with self._vcv:
            work = bool(self._vwork) or self._busy
        return bool(work) or self.lanes.pending() > 0

    # --- the video worker ------------------------------------------------------------------------
    def _video_loop(self) -> None:
        w = self._worker = _Worker(self)
        while not self.stop.is_set():
            item = self._vget(0.2)
            if item is None:
                continue
            try:
                w.take(item)
            finally:
                with self._vcv:
                    self._busy = 0

    def _carrier(self, fr, local: int, e, vmodem, anchor_only: bool = False):
        """The video carrier in this picture's top band, to the epoch's CueTrack; the modem (made anew
        when the picture's size changes, False when this size carries none). ``anchor_only``: a key
        frame decoded alone (passthrough): its packet gives the clock; its bytes, cut from the
        pictures around it, would only be damage to the stream splitter."""
        from codec.videomark.modem import VideoModem
        rate = self.video_spec.rate if self.video_spec else 25
        num, den = rate.numerator, rate.denominator
        if vmodem is None or (vmodem and (vmodem.width != fr.width or vmodem.height != fr.height)):
            try:
                vmodem = VideoModem(fr.width, fr.height, num, den, self.key)
            except CuecastError:
                vmodem = False
        if not vmodem:
            return vmodem
        p = vmodem.detect_frame(luma_band(fr, vmodem.band_lines + 2))
        if p is not None:
            from codec.videomark.params import embed_lines
            from .engine import tr_lock
            self.band = (embed_lines(fr.height), time.monotonic())
            self.m.carrier_frames.labels("video").inc()
            tr = e.track
            with tr_lock(tr):                    # a key frame alone: its counter (the clock), not its bytes
                tr.video_payload(local, p.counter, b"" if anchor_only else p.payload, (num, den))
            self._windows(e)
            if tr.rebased:                       # the programme's own time jumped: the demuxer starts an epoch
                e.rebase_asked = True
        return vmodem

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
        try:                                    # what writing a cued picture costs here (the first GOP's judge)
            from .cpu import write_cost_per_pixel
            self.cpu.write_per_px = write_cost_per_pixel()
            log.info("a cued picture written: %.1f ms of CPU at 1080 (measured at 640x360)",
                     self.cpu.write_per_px * 1920 * 1080 * 1000)
        except Exception as e:                  # the ladder decides alone
            log.warning("writing cost not measured: %s", e)
        self.renderer_name = type(r).__name__
        return r

    def _draw_loop(self) -> None:
        from codec.cuer.fitting import single_thread
        r = self._renderer()                    # made here: a GL context belongs to the thread that made it
        done, last_count = None, -10 ** 9
        while not self.stop.is_set():
            with self._draw_cv:
                while not self.stop.is_set() and (self.newest is None or self.newest[:2] == done):
                    self._draw_cv.wait(0.2)
                if self.stop.is_set():
                    return
                n, local, tr, count = self.newest
            done = (n, local)
            every = self.ladder.draw_every()
            if every == 0 or count - last_count < every:
                continue                          # the cuer at a lower rate (or not at all): the CPU to the programme
            last_count = count
            prog = tr.prog_ms(local)
            params, source = tr.cuer_at(prog) if prog is not None else (None, None)
            if params is None:
                self.drawn.append((n, local, None))
                continue
            t, c = time.perf_counter(), time.thread_time()
            with single_thread():
                mk = self._models.generate(params[None])[0]
            img = r.render_markers(mk)
            self.m.render_s.set(time.perf_counter() - t)
            self.cpu.cost("draw", time.thread_time() - c)
            self.m.cuer_from.labels(source).inc()
            self.cuer_source = source
            self.drawn.append((n, local, img))

    # --- output -----------------------------------------------------------------------------
    def _output_loop(self) -> None:
        while not self.stop.is_set():
            got = self.lanes.take(self.stop, 0.2)
            if got is None:
                continue
            lane, item = got
            if lane == "m":
                while not item.ready.wait(0.2):      # the first picture's size still to come
                    if self.stop.is_set():
                        return
                if item.payload != "keep":
                    self._switch_writer(item.payload)
            elif lane == "a":
                if self.programme is not None:
                    _, pkt, pts, dts, _arrival = item
                    self.programme.copy(pkt, "a", pts, dts)
            elif item[0] == "copy":
                self._write_copy(item)
                self.cpu.passing()
            elif item[0] == "pic":
                c = time.thread_time()
                self._write_picture(item)
                self.cpu.cost("write", time.thread_time() - c)
            elif item[0] == "clear":
                self._fade_out()

    def _switch_writer(self, w) -> None:
        if self.programme is not None:
            self.programme.close()
        self.programme = w
        self._last_v = None                       # the next encoded picture is an IDR

    def _write_copy(self, item) -> None:
        _, pkt, pts, dts, arrival, _local, reorder = item
        if self.programme is not None:
            self.programme.reorder = max(self.programme.reorder, reorder)
            self.programme.copy(pkt, "v", pts, dts)
        self._overlay_frame(None, pts)
        self._shown = None
        self._set_overlay(False)
        self.m.degraded.labels("passthrough").inc()
        self._last_v = "copy"
        self._written(arrival)

    def _write_picture(self, item) -> None:
        _, rgb, pts, local, arrival, e, fps, reorder = item
        now = time.monotonic()
        if arrival >= self.opened:
            self.ladder.late((now - arrival) * 1000 - self.cfg.delay_ms)
        if not self.ladder.can_pass and now - arrival > (self.cfg.max_latency_ms - WRITE_MARGIN_MS) / 1000:
            self.m.late.inc()                     # no passthrough for this input: late pictures dropped
            return
        img, alpha = self._cuer_for(e, local, fps)
        self._set_overlay(img is not None)
        self._overlay_frame(img if alpha >= 1 or img is None else _fade(img, alpha), pts)
        if self.programme is not None and self.programme.v is not None:
            h = rgb.shape[0]
            lines, seen = self.band
            if lines and time.monotonic() - seen < BAND_HOLD_S and lines < h:
                rgb = rgb.copy() if not rgb.flags.writeable else rgb
                rgb[:lines] = rgb[lines]             # the carrier's dashes are of no use to the viewer
            if img is not None:
                rgb = _composite(rgb, img, self._placement(rgb), alpha)
            self.programme.reorder = max(self.programme.reorder, reorder)
            self.programme.picture(rgb, pts, key=self._last_v != "pic")
        self._last_v = "pic"
        self._written(arrival)

    def _cuer_for(self, e, local: int, fps: int):
        """The cuer picture for this moment: (rgba | None, alpha); counts fresh and reused drawings."""
        img = None
        shown, off_since = self._shown or (None, None)
        cand = [d for d in list(self.drawn) if d[0] == e.n and d[1] <= local + 5]
        fresh = None
        if cand:
            best = max(cand, key=lambda d: d[1])
            if best[2] is not None:
                img = best[2]
                fresh = best[1] >= local - 1000 // max(1, fps) // 2
                shown, off_since = img, None
            elif shown is not None:
                off_since = off_since or time.monotonic()
        elif shown is not None and self.overlay_on:
            img, fresh = shown, False                # nothing drawn for this moment yet: the last picture
        if fresh is True:
            self.m.rendered.inc()
        elif fresh is False:
            self.m.dropped.inc()
            self.ladder.reused()
        if img is not None and self.ladder.draw_every() != 1:
            self.m.degraded.labels("cuer_rate").inc()
        elif fresh is False:
            self.m.degraded.labels("reuse").inc()
        alpha = 1.0
        if img is None and shown is not None and off_since is not None:
            k = (time.monotonic() - off_since) * 1000 / FADE_MS
            if k < 1:
                img, alpha = shown, 1 - k          # fade out cleanly
            else:
                shown = None
        self._shown = (shown, off_since) if shown is not None else None
        return img, alpha

    def _placement(self, rgb):
        from decoder import mux as dmux
        h, w = rgb.shape[:2]
        key = (w, h, self.cfg.corner, self.cfg.size)
        if getattr(self, "_place_key", None) != key:
            self._place, self._place_key = dmux.placement(w, h, self.cfg.corner, self.cfg.size), key
        return self._place

    def _written(self, arrival: float) -> None:
        """A picture is out: its latency from its datagram's arrival."""
        lat = time.monotonic() - arrival
        self.last_latency_ms = int(lat * 1000)
        self.m.latency.set(lat)
        self.m.latency_h.observe(lat)
        self.latency.add(lat)
        if lat > self._lat_max:
            self._lat_max = lat
            self.m.latency_max.set(lat)
        self.m.frames_out.inc()

    def _overlay_frame(self, img, pts: int) -> None:
        from .outputs import OverlayWriter
        if self.overlay is None:
            okind, owhere = C.parse_sink(self.cfg.overlay, "overlay")
            if okind == "none":
                return
            fps = max(1, round(self.video_spec.rate)) if self.video_spec else 25
            self.overlay = OverlayWriter(okind, owhere, self.cfg.overlay_size, fps)
        self.overlay.frame(img, pts * 1000 // TICKS)

    def _fade_out(self) -> None:
        """The input is gone: fade the cuer out of the overlay."""
        shown = self._shown[0] if self._shown else None
        if shown is not None and self.overlay is not None:
            n = max(1, FADE_MS * self.overlay.fps // 1000)
            t = (self.overlay.pts + 1) * 1000 // self.overlay.fps
            for i in range(n):
                self.overlay.frame(_fade(shown, 1 - (i + 1) / n), t + i * 1000 // self.overlay.fps)
            self.overlay.frame(None, t + n * 1000 // self.overlay.fps)
        self._shown = None
        self._set_overlay(False)

    def _set_overlay(self, on: bool) -> None:
        if on != self.overlay_on:
            self.overlay_on = on
            self._event({"event": "overlay", "shown": on})

    def _close_outputs(self) -> None:
        for o in (self.programme, self.overlay):
            if o is not None:
                o.close()
        self.programme = self.overlay = None


class _Worker:
    """The video worker's state: the session's decoder, the cued GOPs whose pictures are still in it."""

    def __init__(self, eng: PicturePath):
        self.eng = eng
        self.dec = None
        self.meta: dict = {}                # a packet's own pts -> (pts ticks, arrival, epoch, gop), while in the decoder
        self.open: list = []                # cued GOPs not yet closed, oldest first
        self.vmodem = None
        self.skipping = False               # searching, behind: no picture decoded until the next key frame
        self.mode = None                    # passed through: "all" pictures decoded, or "key" frames alone
        self.lag = 0.0                      # how far behind its packets' arrival the worker is (s)

    def take(self, item) -> None:
        kind = item[0]
        if kind == "start":
            import av
            self._flush()
            self.dec = av.CodecContext.create(item[1], "r")
            if item[2]:
                self.dec.extradata = item[2]
            self.dec.thread_type = "SLICE"
            self.vmodem = None
            self.skipping, self.mode = False, None
            return
        if kind == "end":
            self._flush()
            self.dec = None
            if item[1]:
                self.eng.lanes.video(("clear",), time.monotonic())
            return
        _, pkt, pts, arrival, e, gop = item
        self.lag = time.monotonic() - arrival
        if self.dec is None:
            if gop is not None:
                gop.close()
            return
        mode = None
        if gop is not None and gop.given_up:       # passed through instead: its pictures not decoded
            gop = None
        if gop is None:
            mode = self._carrier_only(pkt, arrival, e)
            if mode is None:
                return
        else:
            self.mode = None
            if not self.open or self.open[-1] is not gop:
                self.open.append(gop)
        c = time.thread_time()
        self._decode(pkt, pts, arrival, e, gop, alone=mode == "key")
        if gop is not None:                       # a cued picture's decoding, carrier and conversion
            self.eng.cpu.cost("decode", time.thread_time() - c)

    def _carrier_only(self, pkt, arrival: float, e) -> str | None:
        """A passed-through packet: how to decode it for the carrier. Until the epoch's first K window,
        every picture ("all": the carrier's copies of the K packets cue a joining box sooner), while the
        worker keeps within CARRIER_LAG_S of the input (else from the next key frame); then only key
        frames, each alone ("key": the clock). None: not decoded (counted)."""
        behind = time.monotonic() - arrival > CARRIER_LAG_S
        if pkt.is_keyframe:
            if self.open:                         # the cued GOPs before: all their pictures out first
                self._flush()
            self.skipping = False
        searching = e.track.last_window_ms is None
        if behind or self.skipping or not (searching or pkt.is_keyframe):
            self.skipping = self.skipping or (behind and searching)
            self.eng.m.carrier_skipped.inc()
            return None
        if not searching and self.mode == "all":     # from decoding every picture to key frames alone
            self._flush()
        self.mode = "all" if searching else "key"
        return self.mode

    def _decode(self, pkt, pts: int, arrival: float, e, gop, alone: bool = False) -> None:
        import av
        self.meta[pkt.pts] = (pts, arrival, e, gop)
        if len(self.meta) > META_KEPT:
            for k in list(self.meta)[:META_KEPT // 2]:
                del self.meta[k]
        try:
            frames = self.dec.decode(pkt)
            if alone:                             # a key frame alone: out now, the decoder ready for the next
                frames += self.dec.decode(None)
                self.dec.flush_buffers()
        except av.FFmpegError:
            if gop is not None:
                self.eng.m.undecodable.inc()
            return
        for fr in frames:
            self._picture(fr)

    def _flush(self) -> None:
        """Every picture still in the decoder out; the cued GOPs closed; the decoder ready for a key frame."""
        if self.dec is not None:
            try:
                for fr in self.dec.decode(None):
                    self._picture(fr)
            except Exception:
                pass
            try:
                self.dec.flush_buffers()
            except Exception:
                pass
        for g in self.open:
            g.close()
        self.open = []
        self.meta.clear()
        self.mode = None

    def _picture(self, fr) -> None:
        eng = self.eng
        m = self.meta.pop(fr.pts, None)
        if m is None:
            return
        pts, arrival, e, gop = m
        if eng._pending_writer is not None:      # the session's size, known now: its writer
            from dataclasses import replace
            eng.video_spec = replace(eng.video_spec, width=fr.width, height=fr.height)
            eng._writer_for(eng.video_spec, eng._pending_audio, eng._pending_writer)
            eng._pending_writer = None
        while gop is not None and self.open and self.open[0] is not gop:
            self.open.pop(0).close()              # a later GOP's picture: the earlier GOP is complete
        local = pts * 1000 // TICKS
        self.lag = time.monotonic() - arrival
        due = arrival + eng.cfg.delay_ms / 1000
        if gop is not None and eng.ladder.giving_up and time.monotonic() > due:
            eng.m.carrier_skipped.inc()           # passthrough decided: the late GOP's pictures, quickly
        else:
            self.vmodem = eng._carrier(fr, local, e, self.vmodem, anchor_only=gop is None and self.mode == "key")
        if gop is None:
            return
        rgb = fr.to_ndarray(format="rgb24")
        eng._pictures += 1
        with eng._draw_cv:
            eng.newest = (e.n, local, e.track, eng._pictures)
            eng._draw_cv.notify_all()
        fps = max(1, round(eng.video_spec.rate)) if eng.video_spec else 25
        gop.add(("pic", rgb, e.out(pts), local, arrival, e, fps, eng.reorder), due)
        if arrival >= eng.opened:                 # the probe's backlog is the demuxer's start, not a lag
            eng.ladder.late((time.monotonic() - due) * 1000)


#: 8-bit planar YUV formats whose first plane is the luma (limited range: 16-235)
_YUV8 = ("yuv420p", "yuv422p", "yuv444p")
#: limited-range luma -> full-range grey, as swscale does it for ``to_ndarray(format="gray")``
#: (identical on every picture of the starvation soak's 720p and 1080i inputs)
_FULL = np.clip(np.round((np.arange(256) - 16) * 255 / 219), 0, 255).astype(np.uint8)


def luma_band(fr, lines: int) -> np.ndarray:
    """The top ``lines`` lines of a decoded picture as full-range grey (what the video carrier is read
    in), from the luma plane itself rather than the whole picture converted (1.6 ms at 1080, the band
    8 us). Other pixel formats or ranges: converted as before."""
    if fr.format.name not in _YUV8 or getattr(fr, "color_range", 0) not in (0, 1):
        return fr.to_ndarray(format="gray")[:lines]
    pl = fr.planes[0]
    return _FULL[np.frombuffer(pl, np.uint8).reshape(-1, pl.line_size)[:min(lines, fr.height), :fr.width]]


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
