"""The decoder's main job: a marked programme in, the programme with its virtual cuer out.

    decode(src, out, options=DecodeOptions()) -> (DecodeReport, decoded Score)

input:  a programme marked by ``cuecast encode`` (possibly transcoded, cut or
        rescaled since), the key it was marked with;
output: OUT (``decoder.mux.composite``: the cuer drawn in a corner, audio and
        every other stream copied, atomic), and a report: per carrier the
        frames found and packets read, per layer the packets good, repaired
        and lost, the layers seen, the keys decoded, the gaps with no cues;
        optionally the decoded score (JSON) and the cuer's markers (C3D).

Stages:

    probe ─► audio carrier: codec.audiomark detect (streaming, every frame)
          ─► video carrier: codec.videomark scan (stops after the first
             seconds when no frame carries a mark: the encoder marks every frame)
    ─► per carrier: frame payloads in order ─► one byte stream ─► packets,
       each with the time its last byte arrived
    ─► packets of both carriers by arrival ─► one Reassembler per layer
       (K again on the video is a duplicate the reassembler drops)
    ─► K layer ─► score; P layer ─► parameter track, or without it the
       synthesizer on the K layer's score (``cuer_track``: codec.synth, the encoder's own)
    ─► models ─► 113 markers per frame ─► renderer ─► composite

Programme time 0 of the stream is the first sample of the audio track the
encoder read; frame k of the picture is at (video start − audio start) +
k / fps of that clock.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Iterable, Iterator

import numpy as np

from codec import rng
from codec.errors import MediaError, WatermarkError
from codec.score import Score
from codec.stream import packet
from codec.stream.reassembly import Reassembler

log = logging.getLogger(__name__)

#: frames scanned for a video mark before deciding there is no video carrier
VIDEO_PROBE_FRAMES = 250
#: a stretch this long with no key gesture is reported as a gap
GAP_MS = 2000


@dataclass(frozen=True)
class DecodeOptions:
    key: bytes = rng.DEFAULT_KEY
    corner: str = "bottom-right"
    size: str = "30%"
    audio_stream: int | None = None        # None: the track the encoder marks (codec.probe.cued_audio_track)
    video_stream: int = 0
    carriers: tuple[str, ...] = ("audio", "video")
    backend: str | None = None
    aa: str = "fxaa"
    video_settings: object = None          # decoder.mux video settings (default x264 veryfast)
    render: bool = True                    # False: extract and reassemble only (no OUT)
    keep_band: bool = False                # True: leave the video carrier's band (dashes) in the picture
    require_mac: bool = False              # keep only packet groups whose MAC verifies with ``key``


@dataclass
class Received:
    """One carrier's haul: (arrival ms, packet) and what it cost."""
    carrier: str
    frames: int = 0               # carrier frames that checked
    scanned: int = 0              # frames (video) or seconds (audio) looked at
    packets: list[tuple[int, packet.Packet]] = field(default_factory=list)
    damaged: int = 0              # byte runs between packets that did not parse
    seconds: float = 0.0

    def to_json(self) -> dict:
        return {"frames": self.frames, "scanned": self.scanned, "packets": len(self.packets),
                "damaged_runs": self.damaged, "seconds": round(self.seconds, 3)}


def split_timed(chunks: Iterable[tuple[int, bytes]]) -> tuple[list[tuple[int, packet.Packet]], int]:
    """Carrier payloads [(time ms, bytes)] in order -> packets with the time of their last byte."""
    times, data = [], bytearray()
    bounds = []
    for t, b in chunks:
        if b:
            data += b
            bounds.append(len(data))
            times.append(t)
    out, damaged = [], 0
    import bisect
    for off, p in packet.split(bytes(data)):
        if p is None:
            damaged += 1
            continue
        end = off + packet.OVERHEAD + len(p.payload)
        j = bisect.bisect_left(bounds, end)
        out.append((times[min(j, len(times) - 1)], p))
    return out, damaged


def read_audio_carrier(src, info, opts: DecodeOptions, progress=None) -> Received:
    from codec.audiomark import AudioModem
    t0 = time.monotonic()
    a = info.audio_stream(opts.audio_stream)
    modem = AudioModem(a.sample_rate, opts.key)
    r = Received("audio")
    seen = [0]

    from codec.probe import carrier_mix_of, carrier_tracks
    from codec.mediaread import track_blocks
    # 5.1, 7.1 (or one mono track per channel): the carrier is in the mix a stereo downmix makes
    tracks, names = carrier_tracks(info, opts.audio_stream)
    mix = carrier_mix_of(info, tracks, names)

    def blocks():
        for b in track_blocks(src, tracks, info, 1 << 16):
            seen[0] += len(b)
            if progress:
                progress("audio", seen[0] / a.sample_rate)
            yield b if mix is None else (b @ mix.weights).astype(np.float32)[:, None]

    chunks = []
    fl = modem.params.frame_samples * a.sample_rate // modem.params.sample_rate
    for f in modem.detect_blocks(blocks()):
        chunks.append(((f.start_sample + fl) * 1000 // a.sample_rate, f.payload))
    r.frames = len(chunks)
    r.scanned = seen[0] // a.sample_rate
    r.packets, r.damaged = split_timed(chunks)
    r.seconds = time.monotonic() - t0
    return r


def read_video_carrier(src, info, opts: DecodeOptions, progress=None) -> Received:
    from codec.videomark.io import probe as vprobe, scan_file
    t0 = time.monotonic()
    r = Received("video")
    vi = vprobe(src)
    seen: dict[int, tuple[int, bytes]] = {}
    base, last = 0, None
    for i, p in scan_file(src, opts.key, vi):
        r.scanned = i + 1
        if progress and i % 25 == 0:
            progress("video", i * vi.fps_den / vi.fps_num)
        if p is None:
            if not seen and i + 1 >= VIDEO_PROBE_FRAMES:
                break                         # no video carrier: the encoder marks every frame
            continue
        c = p.counter
        if last is not None and c < last and last - c > 0x8000:
            base += 0x10000
        last = c
        k = base + c
        if k not in seen:
            t = (i + 1) * 1000 * vi.fps_den // vi.fps_num + vi.start_ms
            seen[k] = (t, p.payload)
    r.frames = len(seen)
    a_start = (info.audio_stream(opts.audio_stream).start_ms or 0) if info.audio else 0
    chunks = [(t - a_start, b) for _, (t, b) in sorted(seen.items())]
    r.packets, r.damaged = split_timed(chunks)
    r.seconds = time.monotonic() - t0
    return r


def reassemble(received: list[Received], key: bytes | None = None, require_mac: bool = False,
               end_ms: int | None = None) -> dict[int, Reassembler]:
    """Packets of every carrier, by arrival, into one Reassembler per layer (``end_ms``: the
    programme's end, which no decoded window passes)."""
    layers = {L: Reassembler(key, require_mac, end_ms=end_ms) for L in (packet.T_K, packet.T_P)}
    allp = sorted((t, i, p) for r in received for i, (t, p) in enumerate(r.packets))
    for t, _, p in allp:
        layer = packet.layer_of(p)
        if layer in layers:
            layers[layer].push(p.to_bytes(), t)
    return layers


def gaps(score: Score, end_ms: int, min_ms: int = GAP_MS) -> list[list[int]]:
    """Stretches of at least ``min_ms`` with no key gesture under way."""
    spans = sorted((min(k.shape_onset_ms, k.placement_onset_ms), max(k.shape_offset_ms, k.placement_offset_ms))
                   for k in score.keys if k.kind != "rest")
    out, t = [], 0
    for a, b in spans:
        if a - t >= min_ms:
            out.append([t, a])
        t = max(t, b)
    if end_ms - t >= min_ms:
        out.append([t, end_ms])
    return out


@dataclass(frozen=True)
class LayerReport:
    """One layer of the stream, as reassembled: windows and packets good, repaired, lost, refused."""
    windows: int
    good: int
    repaired: int
    repaired_late: int
    lost: int
    damaged: int
    duplicates: int
    undecodable: int
    out_of_bounds: int
    mac_rejected: int
    mac_groups: dict[str, int]
    rejections: dict[str, int]

    @classmethod
    def of(cls, r: Reassembler, layer: int) -> LayerReport:
        wins = r.windows(layer)
        if layer == packet.T_K:
            r.k_windows()                      # fills lost, undecodable, out_of_bounds, repaired_late
        rep = r.report
        refused = r.mac_rejected(layer)
        return cls(len(wins), rep.good, rep.repaired, rep.repaired_late,
                   sum(p is None and s not in refused for s, p in wins), rep.damaged, rep.duplicates,
                   rep.undecodable, rep.out_of_bounds, len(refused),
                   {"ok": rep.mac_ok, "failed": rep.mac_failed, "unverified": rep.mac_unverified},
                   dict(sorted(rep.rejections.items())))

    def to_json(self) -> dict:
        return {"windows": self.windows, "good": self.good, "repaired": self.repaired,
                "repaired_late": self.repaired_late, "lost": self.lost, "damaged": self.damaged,
                "duplicates": self.duplicates, "undecodable": self.undecodable, "out_of_bounds": self.out_of_bounds,
                "mac_rejected": self.mac_rejected, "mac_groups": dict(self.mac_groups),
                "rejections": dict(self.rejections)}


def _layer_report(r: Reassembler, layer: int) -> dict:
    return LayerReport.of(r, layer).to_json()


def _has_picture(info) -> bool:
    return bool([s for s in info.video if "attached_pic" not in s.disposition])


@dataclass(frozen=True)
class Marked:
    """Stage 1 (probe): the marked programme, as far as it goes."""
    info: object                 # codec.probe.MediaInfo
    duration_ms: int             # up to where a recording cut short ends
    video: object | None         # the picture the cuer is drawn on (None: no OUT)
    options: DecodeOptions       # with the audio track resolved
    warnings: list[str]


def probe_marked(src: Path, out: Path | None, options: DecodeOptions) -> Marked:
    from codec.probe import probe
    # a recording cut short is decoded as far as it goes (said in the report), not refused
    info = probe(src, scan=True, truncated_ok=True)
    if options.audio_stream is None:
        from codec.probe import cued_audio_track
        options = replace(options, audio_stream=cued_audio_track(info)[0] if info.audio else 0)
    dur_ms = info.duration_ms or 0
    warnings = []
    if info.truncated:
        ends = [(s.end_ms or 0) - (s.start_ms or 0) for s in info.streams if s.kind in ("audio", "video")]
        dur_ms = min(dur_ms, max(ends, default=dur_ms)) if dur_ms else max(ends, default=0)
        warnings.append(f"{info.truncated.split('; fetch')[0]}; decoded up to there")
        log.warning("%s", warnings[-1])
    v = None
    if out is not None:
        if src.resolve() == out.resolve():
            raise MediaError(f"{out}: is the input itself; write the cued programme to another file")
        if not _has_picture(info):
            raise MediaError(f"{src}: has no picture to draw the cuer on; read its cue stream alone with "
                             f"--score FILE or --json (no -o)")
        v = info.video_stream(options.video_stream)
    return Marked(info, dur_ms, v, options, warnings)


@dataclass(frozen=True)
class Carriers:
    """Stage 2: what each carrier held, and the carriers skipped (and why)."""
    received: list[Received]
    skipped: dict[str, str]

    def to_json(self) -> dict:
        return {**{r.carrier: r.to_json() for r in self.received},
                **{c: {"skipped": why} for c, why in self.skipped.items()}}


def read_carriers(src: Path, m: Marked, say) -> Carriers:
    info, options, total_s = m.info, m.options, m.duration_ms / 1000
    received, skipped = [], {}
    if info.audio and "audio" in options.carriers:
        received.append(read_audio_carrier(src, info, options, lambda k, s: say("audio carrier", s, total_s)))
    if _has_picture(info) and "video" in options.carriers:
        try:
            received.append(read_video_carrier(src, info, options, lambda k, s: say("video carrier", s, total_s)))
        except WatermarkError as e:            # a picture the carrier cannot be in (too small): skip it
            log.info("video carrier skipped: %s", e)
            skipped["video"] = str(e)
    if not received:
        raise MediaError(f"{src}: has no {' or '.join(options.carriers)} track to read a cue stream from")
    if not any(r.packets for r in received):
        what = " and ".join(r.carrier for r in received)
        raise WatermarkError(f"{src}: no cuecast stream in its {what} track(s): the programme is not marked, or "
                             f"it was marked with another key (give it with --key FILE)")
    return Carriers(received, skipped)


@dataclass(frozen=True)
class Stream:
    """Stage 3: the carriers' packets reassembled into layers, and the K layer's score."""
    k: Reassembler
    p: Reassembler
    score: Score
    seen: list[str]              # the layers seen ("K", "P")


def reassemble_stream(src: Path, m: Marked, carriers: Carriers) -> Stream:
    options, dur_ms = m.options, m.duration_ms
    layers = reassemble(carriers.received, options.key, options.require_mac, dur_ms or None)
    rk, rp = layers[packet.T_K], layers[packet.T_P]
    score = rk.score()
    if not score.keys and not rk.windows(packet.T_K):
        raise WatermarkError(f"{src}: the stream found carries no key layer; it cannot be cued")
    score.duration_ms = max(score.duration_ms, dur_ms)
    if dur_ms:                              # no window passes the programme's end (by more than the margin)
        from codec.stream.reassembly import END_MARGIN_MS
        score.duration_ms = min(score.duration_ms, dur_ms + END_MARGIN_MS)
    seen = [name for name, r, L in (("K", rk, packet.T_K), ("P", rp, packet.T_P)) if r.windows(L)]
    for name, r, L in (("key", rk, packet.T_K), ("parameter", rp, packet.T_P)):
        if options.require_mac and r.mac_rejected(L):
            n = len(r.mac_rejected(L))
            m.warnings.append(f"{src}: {n} of the {name} layer's {r.held(L)} packets refused for want of a valid "
                              f"MAC (not lost: they are there, and not this key's broadcaster's"
                              + (", or the programme was marked without --mac)" if n == r.held(L) else ")"))
            log.warning("%s", m.warnings[-1])
    return Stream(rk, rp, score, seen)


@dataclass(frozen=True)
class Cuer:
    """Stage 4: the cuer's parameter track -- the P layer, or the synthesizer on the K layer."""
    models: object               # codec.cuer.models.Models
    fps: int
    params: np.ndarray           # (frames, 29)
    source: str                  # "P layer" or "resynthesized from the K layer"


def cuer_parameters(stream: Stream, dur_ms: int) -> Cuer:
    from codec.cuer import models as cmodels
    models = cmodels.load()
    rp, score = stream.p, stream.score
    ptrack = rp.p_track(end_ms=dur_ms or None) if rp.held(packet.T_P) else None
    if ptrack is not None and ptrack.windows:
        fps, params = ptrack.fps, ptrack.params
        # frames of lost windows before the first: from the K layer's synthesis
        if np.isnan(params).any():
            syn = cuer_track(score, fps, len(params), models=models)
            bad = np.isnan(params)
            params[bad] = syn[bad]
        return Cuer(models, fps, params, "P layer")
    return Cuer(models, 25, cuer_track(score, 25, models=models), "resynthesized from the K layer")


@dataclass(frozen=True)
class Overlay:
    """Stage 5: the cuer drawn and composited into OUT."""
    placement: object            # decoder.mux.Placement
    frames: int
    band_hidden_lines: int
    render_s: float
    render_fps: float | None
    backend: str | None

    def to_json(self) -> dict:
        return {"placement": self.placement.to_json(), "frames": self.frames,
                "band_hidden_lines": self.band_hidden_lines, "render_s": round(self.render_s, 3),
                "render_fps": self.render_fps, "backend": self.backend}


def draw_cuer(src: Path, out: Path, m: Marked, carriers: Carriers, cuer: Cuer, say) -> Overlay:
    from decoder import mux as dmux
    from decoder.render.renderer import make_renderer
    options, v, info, dur_ms = m.options, m.video, m.info, m.duration_ms
    place = dmux.placement(v.width, v.height, options.corner, options.size)
    # the renderer is made where it draws: composite pulls the frames from its feeder thread,
    # and an OpenGL context belongs to the thread that made it
    made: list = []

    def renderer():
        if not made:
            made.append(make_renderer((place.width, place.height), aa=options.aa, backend=options.backend))
        return made[0]
    rate = v.frame_rate
    if not rate:
        raise MediaError(f"{src}: its video track has no frame rate ffmpeg can tell; cannot draw onto it")
    a_start = info.audio_stream(options.audio_stream).start_ms if info.audio else 0
    offset = (v.start_ms or 0) - (a_start or 0)
    n = v.frames or int(dur_ms * rate.numerator // (1000 * rate.denominator))
    stats = {"frames": 0, "render_s": 0.0}
    frames = _overlay(cuer.models, renderer, cuer.params, cuer.fps, n, rate, offset, stats,
                      lambda k: say("drawing", k * rate.denominator / rate.numerator, dur_ms / 1000))
    # the video carrier's band is of no use to the viewer: hidden where the picture carries one
    marked = any(r.carrier == "video" and r.packets for r in carriers.received)
    blank = 0
    if marked and not options.keep_band:
        from codec.videomark.params import embed_lines
        blank = embed_lines(v.height)
    crep = dmux.composite(src, out, frames, place, video_stream=options.video_stream,
                          video_settings=options.video_settings, info=info, blank_top=blank)
    return Overlay(place, crep.frames, blank, stats["render_s"],
                   round(stats["frames"] / stats["render_s"], 1) if stats["render_s"] else None,
                   type(made[0]).__name__ if made else None)


@dataclass(frozen=True)
class DecodeReport:
    """What ``decode`` did, stage by stage; ``to_json()`` is ``cuecast decode --json``."""
    input: str
    output: str | None
    duration_ms: int
    carriers: Carriers
    layers_seen: list[str]
    cuer_from: str
    warnings: list[str]
    K: LayerReport
    P: LayerReport | None
    phonemes: int
    keys: int
    speech_keys: int
    lost_windows_ms: list[int]
    gaps_ms: list[list[int]]
    c3d: str | None
    overlay: Overlay | None
    seconds: dict[str, float]

    @property
    def x_realtime(self) -> float | None:
        total = self.seconds["total"]
        return round(self.duration_ms / 1000 / total, 2) if total > 0 else None

    def to_json(self) -> dict:
        rep = {"input": self.input, "output": self.output, "duration_ms": self.duration_ms,
               "carriers": self.carriers.to_json(), "layers_seen": self.layers_seen, "cuer_from": self.cuer_from,
               "warnings": self.warnings, "K": self.K.to_json(), "P": self.P.to_json() if self.P else None,
               "phonemes": self.phonemes, "keys": self.keys, "speech_keys": self.speech_keys,
               "lost_windows_ms": self.lost_windows_ms, "gaps_ms": self.gaps_ms}
        if self.c3d is not None:
            rep["c3d"] = self.c3d
        if self.overlay is not None:
            rep["overlay"] = self.overlay.to_json()
        rep["seconds"] = {k: round(v, 3) for k, v in self.seconds.items()}
        rep["x_realtime"] = self.x_realtime
        return rep


def decode(src: str | os.PathLike, out: str | os.PathLike | None, options: DecodeOptions = DecodeOptions(),
           score_out: str | os.PathLike | None = None, c3d_out: str | os.PathLike | None = None,
           progress: Callable[[str, float, float | None], None] | None = None) -> tuple[DecodeReport, Score]:
    """Extract, reassemble, reconstruct the cuer and composite it onto SRC into OUT."""
    src, out = Path(src), Path(out) if out is not None else None
    say = progress or (lambda *a: None)
    t0 = time.monotonic()
    times: dict[str, float] = {}
    m = probe_marked(src, out, options)
    carriers = read_carriers(src, m, say)
    times.update((f"{r.carrier}_carrier", r.seconds) for r in carriers.received)
    t = time.monotonic()
    stream = reassemble_stream(src, m, carriers)
    times["reassemble"] = time.monotonic() - t
    t = time.monotonic()
    cuer = cuer_parameters(stream, m.duration_ms)
    times["parameters"] = time.monotonic() - t
    score = stream.score
    if score_out is not None:
        score.save(score_out)
    if c3d_out is not None:
        from codec.cuer import c3d_io
        from codec.cuer.markers import MARKERS
        c3d_io.write(c3d_out, cuer.models.generate(cuer.params), MARKERS, rate_hz=cuer.fps)
    overlay = None
    if out is not None and m.options.render:
        t = time.monotonic()
        overlay = draw_cuer(src, out, m, carriers, cuer, say)
        times["render_and_write"] = time.monotonic() - t
    times["total"] = time.monotonic() - t0
    report = DecodeReport(
        str(src), str(out) if out is not None else None, m.duration_ms, carriers, stream.seen, cuer.source,
        m.warnings, LayerReport.of(stream.k, packet.T_K),
        LayerReport.of(stream.p, packet.T_P) if "P" in stream.seen else None, len(score.phonemes),
        len(score.keys), sum(k.kind != "rest" for k in score.keys), list(stream.k.report.lost_windows_ms),
        gaps(score, m.duration_ms), str(c3d_out) if c3d_out is not None else None, overlay, times)
    return report, score


def cuer_track(score: Score, fps: int, n_frames: int | None = None, *, models=None,
               synthesizer=None) -> np.ndarray:
    """The cuer's parameter track for a score: what a decoder draws when it has no P layer.

    input:  a K-layer score (keys and phonemes, programme ms from 0), a frame rate, optionally
            the number of frames wanted (the track is cut, or its last frame held, to that length);
            the cuer models (``codec.cuer.models.load()``) or a ready ``codec.synth.Synthesizer``
            (made once by a caller that synthesizes often: the daemon).
    output: (frames, 29) parameters at ``fps`` -- hand motion 5, hand shape 12, head 5, face 7
            (``codec.stream.player.GROUPS``), by the encoder's own synthesizer (dikey
            concatenation and anticipatory smoothing), so that a decoder resynthesizing from K
            draws the same cuer the encoder would have sent in P. A score with no keys gives
            the cuer at rest (the hand at its rest placement, the neutral face).
    """
    if not score.keys:
        from codec.synth import dictionary as D
        d = D.load()
        p = np.zeros((n_frames or 1, 29))
        p[:, :22] = d.placement_rest_row()[:22]
        p[:, 22:] = d.neutral_face()
        return p
    if synthesizer is None:
        from codec.synth import Synthesizer
        if models is None:
            from codec.cuer import models as cmodels
            models = cmodels.load()
        synthesizer = Synthesizer(models)
    x = synthesizer.synthesize(score, fps=fps, end_ms=max(score.duration_ms, 1)).params
    if n_frames is not None:
        if len(x) < n_frames:
            x = np.concatenate([x, np.repeat(x[-1:], n_frames - len(x), axis=0)])
        x = x[:n_frames]
    return x


def _overlay(models, renderer, params: np.ndarray, fps: int, n: int, rate, offset_ms: int, stats: dict,
             progress=None, chunk: int = 100) -> Iterator[np.ndarray]:
    """RGBA frames for programme frames 0..n-1 (parameters sampled at each frame's time), drawn by
    ``decoder.render.drive.ScoreDriver``: the same cuer `cuecast render --score` and the review page show.

    ``renderer()`` gives the renderer (made on first use, in the thread that consumes the frames)."""
    from decoder.render.drive import ScoreDriver
    drv = ScoreDriver(fps=fps, models=models, params=params)
    times = [offset_ms + k * 1000 * rate.denominator // rate.numerator for k in range(n)]
    for k, img in enumerate(drv.frames(renderer, times, chunk, stats)):
        yield img
        if progress and ((k + 1) % chunk == 0 or k + 1 == n):
            progress(k + 1)
