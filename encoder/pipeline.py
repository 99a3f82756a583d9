"""The encoder's main job: a programme and its subtitles in, the marked programme out.

    encode(src, out, subs=None, options=EncodeOptions()) -> (EncodeReport, the score sent)

input:  a programme (anything ffmpeg reads, with an audio track), its
        subtitles (an SRT/WebVTT file, or None: the programme's own subtitle
        track), the options (carriers, timing model, key, stream settings);
output: OUT, written atomically by ``encoder.mux.write_programme`` (only the
        marked streams re-encoded, everything else copied), and a report:
        cues, keys, bits sent per layer and carrier, packets late or never
        sent and the cues they belong to, time per stage.

Stages:

    probe ─► subtitles (file or track) ─► score (encoder.timing, aligned on the
    programme's own audio) ─► [video carrier: synthesizer ─► P track]
    ─► stream: K layer for the audio; K again and P for the video
    ─► capacity profile of the audio (codec.audiomark, slot by slot)
    ─► look-ahead placement of the packets into the slots each carrier offers
    ─► marked audio (chunk by chunk) and marked pictures ─► write_programme

Carrier framing (what the decoder undoes, ``decoder.pipeline``): each carrier
carries the stream's packets back to back as one byte stream cut into its own
frames — an audio frame (one 0.96 s slot, up to 28 bytes) or a video packet
(up to 32 bytes per frame, 2 frames above 30 fps). A receiver concatenates the
payloads in time order (audio) or counter order (video); a lost frame costs
the packets it held, which the stream's FEC restores. Every video frame is
marked (empty payload when there is nothing to send), so a receiver that sees
no mark in the first seconds knows there is no video carrier.

Placement (``codec.stream.scheduler.place_slots``) is the stream scheduler's rule on a carrier whose
capacity comes in slots: each packet ends in the last slot that finishes by
its deadline (window time minus the look-ahead) and before the next packet,
then a forward pass keeps packets from overlapping and from starting before
the first slot. A packet whose last byte lands in a slot ending after its
deadline is late; after its window's own time it is undelivered (its cues
miss their start); with no capacity left it is never sent. On the picture the spare bytes
carry a second copy of each K packet (a joining decoder cues sooner).
"""

from __future__ import annotations

import os
import tempfile
import time
from dataclasses import dataclass, replace
from fractions import Fraction
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np

from codec import rng
from codec.errors import InputError, MediaError, StreamError, WatermarkError
from codec.score import DEFAULT_TIMING, Score
from codec.stream import klayer, packet
from codec.stream.player import FPS_CODES
from codec.stream.scheduler import (SlotPlaced, StreamConfig, k_packets, merge_by_deadline, p_packets, place_slots,
                                    protect)

CARRIERS = ("audio", "video")
def parse_carriers(text: str) -> tuple[str, ...]:
    """``--carriers`` text -> carriers, the audio carrier always among them (it carries K):
    ``band`` and ``audio,band`` give ("audio", "video")."""
    from codec.videomark.params import CARRIER_NAMES
    names = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in names if c not in CARRIER_NAMES]
    if bad or not names:
        raise InputError(f"--carriers {text}: give audio, band (the top-line band, with the audio) or audio,band")
    got = {CARRIER_NAMES[c] for c in names} | {"audio"}
    return tuple(c for c in CARRIERS if c in got)


#: audio slots analysed per chunk, and slots of context on each side (the analysis is local)
CHUNK_SLOTS = 32
MARGIN_SLOTS = 1
#: K windows of the encoder: 2 s (the stream's default 1.25 s spends a quarter of the audio
#: carrier's ~200 bit/s on packet headers and parity; measured in bench_mainjob)
WINDOW_MS = 2000


@dataclass(frozen=True)
class EncodeOptions:
    carriers: tuple[str, ...] = ("audio",)
    timing: str = DEFAULT_TIMING
    key: bytes = rng.DEFAULT_KEY
    stream: StreamConfig = StreamConfig(window_ms=WINDOW_MS)
    audio_stream: int | None = None     # None: chosen (codec.probe.cued_audio_track)
    video_stream: int = 0
    subtitle_stream: int = 0
    teletext_page: int = 888            # the DVB teletext page of the subtitles, for a teletext track
    vad: str | None = None
    lexicon: object = None
    subtitle_encoding: str | None = None  # the subtitle file's encoding when detection gets it wrong
    capture: str | None = None          # a C3D capture of the interpreter: the cuer's motion and the keys
    capture_names: str | None = None    # its marker-name map (TSV), if its labels are not cuecast's
    capture_start_ms: int = 0           # the programme time of the capture's first frame
    audio_settings: object = None       # codec.mediawrite.AudioSettings
    video_settings: object = None       # codec.mediawrite.VideoSettings (e.g. preset="veryfast")
    adapt: bool = True                  # longer K windows / less parity when the audio cannot carry K

    def check(self) -> None:
        bad = [c for c in self.carriers if c not in CARRIERS]
        if bad or not self.carriers:
            raise InputError(f"--carriers {','.join(self.carriers)}: give audio, video or audio,video")
        if "audio" not in self.carriers:
            raise InputError("--carriers: the audio carrier is always on (it carries the key layer); "
                             "give audio or audio,video")
        if self.capture and "video" not in self.carriers:
            raise InputError("--capture: the captured motion travels in the picture (the parameter layer); "
                             "give --carriers band")


# --- placement on a slotted carrier ------------------------------------------------------------

@dataclass(frozen=True)
class Slot:
    start_ms: int
    end_ms: int
    capacity: int            # bytes


# --- the audio carrier, chunk by chunk ----------------------------------------------------------

class _Samples:
    """A sliding window over a stream of (n, ch) blocks: ``get(a, b)`` for increasing ranges."""

    def __init__(self, blocks: Iterator[np.ndarray], channels: int):
        self.it = iter(blocks)
        self.buf = np.zeros((0, channels), np.float32)
        self.base = 0
        self.done = False

    def get(self, a: int, b: int) -> np.ndarray:
        parts, have = [self.buf], self.base + len(self.buf)
        while not self.done and have < b:
            try:
                blk = next(self.it)
            except StopIteration:
                self.done = True
                break
            parts.append(blk)
            have += len(blk)
        if len(parts) > 1:                       # one copy per request, not one per block
            self.buf = np.concatenate(parts)
        return self.buf[max(0, a - self.base):max(0, b - self.base)]

    def drop_before(self, a: int) -> None:
        k = a - self.base
        if k > 0:
            self.buf = self.buf[k:]
            self.base = a

    @property
    def known_end(self) -> int | None:
        return self.base + len(self.buf) if self.done else None


def _slot_native(modem) -> int | None:
    """Native samples per slot when slots fall on whole samples and resampling periods, else None."""
    fs = modem.params.frame_samples * modem.sample_rate
    if fs % modem.params.sample_rate:
        return None
    L = fs // modem.params.sample_rate
    return L if L % modem._down == 0 else None


def carrier_blocks(blocks: Iterator[np.ndarray], mix) -> Iterator[np.ndarray]:
    """The blocks as the one-channel mix the carrier lives in (``codec.probe.carrier_mix``; None: as they are)."""
    for b in blocks:
        yield b if mix is None else (b @ mix.weights).astype(np.float32)[:, None]


def audio_capacity(blocks: Iterator[np.ndarray], channels: int, modem,
                   progress: Callable[[int], None] | None = None) -> tuple[list[int], list[int], int]:
    """(slot start samples, bytes each slot carries (0: none; the modem's mode for its sound), total
    samples) of a whole track, analysed chunk by chunk."""
    L = _slot_native(modem)
    src = _Samples(blocks, channels)
    if L is None:                                    # odd rates: the whole track at once
        x = src.get(0, 1 << 62)
        prof = modem.capacity(x)
        return prof.slot_starts, prof.slot_bytes, len(x)
    starts, nbytes = [], []
    c = 0
    while True:
        a = max(0, (c * CHUNK_SLOTS - MARGIN_SLOTS) * L)
        b = ((c + 1) * CHUNK_SLOTS + MARGIN_SLOTS) * L
        seg = src.get(a, b)
        if len(seg) == 0:
            break
        prof = modem.capacity(seg)
        first = a // L
        for j, (_s, nb) in enumerate(zip(prof.slot_starts, prof.slot_bytes)):
            g = first + j
            if c * CHUNK_SLOTS <= g < (c + 1) * CHUNK_SLOTS:
                starts.append(g * L)
                nbytes.append(int(nb))
        if progress:
            progress(min(len(seg), CHUNK_SLOTS * L))
        end = src.known_end
        if end is not None and b >= end:
            break
        src.drop_before((c + 1) * CHUNK_SLOTS * L - MARGIN_SLOTS * L)
        c += 1
    end = src.base + len(src.buf)
    return starts, nbytes, end


def marked_audio(blocks: Iterator[np.ndarray], channels: int, modem, frames: dict[int, bytes],
                 mix=None) -> Iterator[np.ndarray]:
    """The track with ``frames`` ({slot start sample: payload}; an empty payload is a beacon)
    embedded, as float32 blocks.

    ``mix`` (``codec.probe.carrier_mix`` of a track of more than two channels): the mark is made in
    that mix and added to the channels that carry speech (centre and front pair) at the gains that
    put it whole into the mix; the others are untouched.

    Marks are additive and local: each chunk of slots is embedded with a slot of
    context on either side and the marks overlap-added, which gives the
    whole-track embedding without holding the track in memory.
    """
    L = _slot_native(modem)
    src = _Samples(blocks, channels)
    gains = None if mix is None else mix.gains.astype(np.float32)
    mixed = (lambda x: x) if mix is None else (lambda x: (x @ mix.weights)[:, None])
    if L is None:
        x = src.get(0, 1 << 62)
        fr = sorted(frames.items())
        if not fr:
            yield x
        elif mix is None:
            yield modem.embed_frames(x, fr).astype(np.float32)
        else:
            m = mixed(x)
            yield np.clip(x + (modem.embed_frames(m, fr) - m) * gains, -1.0, 1.0).astype(np.float32)
        return
    acc = np.zeros((0,), np.float32)           # marks for samples [emitted, emitted + len(acc))
    emitted = 0
    c = 0
    while True:
        a = max(0, (c * CHUNK_SLOTS - MARGIN_SLOTS) * L)
        b = ((c + 1) * CHUNK_SLOTS + MARGIN_SLOTS) * L
        seg = src.get(a, b)
        lo, hi = c * CHUNK_SLOTS * L, (c + 1) * CHUNK_SLOTS * L
        mine = [(s - a, d) for s, d in frames.items() if lo <= s < hi and s - a + L <= len(seg)]
        seg_end = a + len(seg)
        if len(acc) < seg_end - emitted:
            acc = np.concatenate([acc, np.zeros(seg_end - emitted - len(acc), np.float32)])
        if mine:
            m = mixed(seg)
            try:
                y = modem.embed_frames(m, sorted(mine))
            except WatermarkError:                   # a slot the local analysis finds too small: skip it
                prof = modem.capacity(m)
                room = dict(zip(prof.slot_starts, prof.slot_bytes))
                y = modem.embed_frames(m, sorted(f for f in mine if room.get(f[0], 0) >= len(f[1])))
            d = y - m                            # the same mark is on every channel (of the mix)
            acc[a - emitted:seg_end - emitted] += d.mean(axis=1, dtype=np.float32) if d.ndim == 2 else d
        end = src.known_end
        last = end is not None and b >= end
        upto = seg_end if last else max(emitted, hi - MARGIN_SLOTS * L)
        if upto > emitted:
            x = src.get(emitted, upto)
            from codec.audiomark.modem import limit_mark
            mk = limit_mark(x, acc[:upto - emitted], modem.sample_rate, gains)    # no clipping added
            mark = mk[:, None] if gains is None else mk[:, None] * gains[None, :]
            out = np.clip(x + mark, -1.0, 1.0).astype(np.float32)
            yield out
            acc = acc[upto - emitted:]
            emitted = upto
            src.drop_before(emitted)
        if last or len(seg) == 0:
            break
        c += 1


# --- the job ---------------------------------------------------------------------------------

def _cues_of(score: Score, spans: list[tuple[int, int]]) -> list[int]:
    out = []
    for c in score.cues:
        if any(c.start_ms < b and a < c.end_ms for a, b in spans):
            out.append(c.index)
    return out


def _cue_details(score: Score, indices: Sequence[int]) -> list[dict]:
    """The cues of ``indices`` as the user knows them: number, times (ms), text."""
    want = set(indices)
    return [{"index": c.index, "start_ms": c.start_ms, "end_ms": c.end_ms, "text": c.text}
            for c in score.cues if c.index in want]


def _k_windows(score: Score, cfg: StreamConfig) -> list[tuple[int, int | None, int, int]]:
    """Per K window: (time, when its first gesture starts or None without keys, span of its keys)."""
    out = []
    for w in klayer.split_score(score, cfg.window_ms):
        ks = [k for k in w.keys if k.kind != "rest"]
        if not ks:
            out.append((w.t_ms, None, w.t_ms, w.t_ms))
            continue
        on = min(min(k.shape_onset_ms, k.placement_onset_ms) for k in ks)
        off = max(max(k.shape_offset_ms, k.placement_offset_ms) for k in ks)
        out.append((w.t_ms, on, on, off))
    return out


def _arrivals(placed: Sequence[SlotPlaced]) -> dict[int, int | None]:
    """K window time -> earliest arrival of its data packet on any carrier (None: never)."""
    out: dict[int, int | None] = {}
    for pl in placed:
        if pl.out.pkt.ptype == packet.T_K:
            w, a = pl.out.window_ms, pl.arrival_ms
            if w not in out or (a is not None and (out[w] is None or a < out[w])):
                out[w] = a
    return out


def judge(wins, arrivals: dict[int, int | None], lookahead_ms: int):
    """(undelivered spans, late spans): a window is undelivered when its packet arrives after its
    first gesture starts (or never), late when after the look-ahead deadline."""
    bad, late = [], []
    for t, need, a, b in wins:
        got = arrivals.get(t)
        if need is None:
            continue
        if got is None or got > need:
            bad.append((a, b))
        elif got > t - lookahead_ms:
            late.append((a, b))
    return bad, late


#: stream settings the encoder tries, in order, when the audio carrier cannot deliver every K window
#: (window ms, parity packets per 8): longer windows and less parity spend fewer bits on overhead
ADAPT = ((3000, 2), (4000, 2), (4000, 1), (6000, 1))
#: K windows tried last, when those overflow a packet: keys without phonemes (a capture's with no
#: subtitles) are coded one by one, and 2 s of them can pass a packet's 255 bytes
SHORTER_MS = (1000, 500)


def fit_k_to_audio(score: Score, cfg: StreamConfig, slots: Sequence[Slot]):
    """The first of cfg and ADAPT whose K layer the audio slots deliver entirely in time (else the one
    with the fewest keys never on air, then the fewest in windows arriving after their first gesture):
    (cfg, K outs, placement, frames, undelivered spans)."""
    best, err = None, None
    tries = ((cfg.window_ms, cfg.fec_m),) + tuple(a for a in ADAPT if a[0] > cfg.window_ms)
    tries += tuple((w, cfg.fec_m) for w in SHORTER_MS if w < cfg.window_ms)
    for w, m in tries:
        c = replace(cfg, window_ms=w, fec_m=m)
        try:
            outs = protect(packet.T_K, k_packets(klayer.split_score(score, c.window_ms)), c)
        except StreamError as e:         # a key the format cannot carry (windows over a packet are split)
            err = e
            continue
        frames, placed = place_slots(outs, slots)
        wins, arr = _k_windows(score, c), _arrivals(placed)
        bad, _ = judge(wins, arr, c.lookahead_ms)
        never = [(a, b) for t, need, a, b in wins if need is not None and arr.get(t) is None]

        def keys_in(spans):
            return sum(1 for k in score.keys if k.kind != "rest" and
                       any(a <= min(k.shape_onset_ms, k.placement_onset_ms) <= b for a, b in spans))
        n_bad = (keys_in(never), keys_in(bad))          # keys never on air first, then keys late
        if best is None or n_bad < best[0]:
            best = (n_bad, c, outs, placed, frames, bad)
        if n_bad == (0, 0):
            break
    if best is None:
        raise err
    return best[1:]


#: the P layer of the synthesized cuer: quality 37 (a 0.77 mm step, the capture's), 1.98 kbit/s at 25 fps
#: over half-second windows. Quality 44 (1.41 mm, 1.42 kbit/s) lost what the viewer reads in few markers:
#: the thumb of shape 6 and the V of 8 at the picture shown at a target (held-out programme heldout-301
#: of bench/legibility_tv.py, ``decoder.render.seen`` at the picture on screen: 204 of 217 keys after the
#: P layer at 44, 214 at 37, 216 from the synthesizer itself)
SYNTH_P_QUALITY = 37


def build_streams(score: Score | None, track: np.ndarray | None, cfg: StreamConfig, p_fps: int, pcfg=None):
    """(K outs or None without a score, P outs or None): data, parity and MAC packets in
    transmission order. ``pcfg``: the P layer's settings (default: windows of half a second at
    ``SYNTH_P_QUALITY``)."""
    from codec.stream.player import PConfig
    k = protect(packet.T_K, k_packets(klayer.split_score(score, cfg.window_ms)), cfg) if score is not None else None
    p = None
    if track is not None:
        p = protect(packet.T_P, p_packets(track, pcfg or PConfig(fps=p_fps, window_frames=p_fps // 2 or 1,
                                                                  quality=SYNTH_P_QUALITY)), cfg)
    return k, p


def p_rate_for(fps_num: int, fps_den: int) -> int:
    """The P layer's frame rate for a picture rate: the nearest one the format has, at most 60."""
    f = fps_num / fps_den
    return min((r for r in FPS_CODES if r <= 60), key=lambda r: (abs(r - f), r))


#: language tags of French (ISO 639-2/B and /T, 639-1)
FRENCH = ("fra", "fre", "fr")


def _not_french(src: Path, tracks, n: int, kind: str, option: str) -> list[str]:
    """A warning when the track used is tagged in another language and another track is French."""
    lang = tracks[n].language if 0 <= n < len(tracks) else None
    french = [k for k, s in enumerate(tracks) if (s.language or "").lower() in FRENCH]
    if lang and lang.lower() not in FRENCH and lang.lower() != "und" and french:
        return [f"{src}: {kind} track {n} is tagged {lang!r}, and {kind} track {french[0]} is French: "
                f"give {option} {french[0]} if that is the one to cue"]
    return []


def _subtitle_file(src: Path, subs, info, options: EncodeOptions, td: str, optional: bool):
    """(path, name as the user knows it) of the subtitles: the file, the programme's track, or the captions
    in its picture; (None, None) when there are none and they are ``optional`` (a capture gives the keys)."""
    from encoder import mux
    if subs is not None:
        if not Path(subs).is_file():
            raise InputError(f"{subs}: no such subtitle file; give an SRT, WebVTT, EBU STL, TTML, SCC or ASS file")
        return Path(subs), str(subs)
    if info.subtitles:
        return (mux.extract_subtitles(src, Path(td) / "track.srt", options.subtitle_stream, info, options.teletext_page),
                f"{src} (subtitle track {options.subtitle_stream})")
    path = mux.extract_captions(src, Path(td) / "captions.ass", info)   # CEA-608, as US programmes carry them
    if path is not None:
        return path, f"{src} (CEA-608 captions in the picture)"
    if optional:
        return None, None
    raise InputError(f"{src}: has no subtitle track and no closed captions in its picture; give the "
                     f"subtitles with --subs FILE")


def _named(e: StreamError, score: Score | None, subs_name: str | None) -> StreamError:
    """A stream the encoder cannot build, said with the subtitle file and the cue it comes from."""
    from encoder.subtitles import fmt_ms
    where = subs_name or "the programme"
    if e.at_ms is not None:
        cues = (score.cues if score is not None else []) or []
        c = min(cues, key=lambda c: (not c.start_ms <= e.at_ms < max(c.end_ms, c.start_ms + 1),
                                     abs(c.start_ms - e.at_ms)), default=None)
        where += (f": cue {c.index} ({fmt_ms(c.start_ms)} --> {fmt_ms(c.end_ms)}, \"{c.text[:40]}\")" if c is not None
                  else f": at {fmt_ms(e.at_ms)}")
    return StreamError(f"{where}: {e}", field=e.field, at_ms=e.at_ms)


def _subtitle_score(src: Path, subs, info, options: EncodeOptions, say, optional: bool = False,
                    dur_ms: int | None = None):
    """(score timed on the programme's sound, cues aligned on it, warnings, subtitles' name, their offset),
    or a None score when there are no subtitles and they are ``optional``. Cues that start at or after
    ``dur_ms`` (the programme's end) are said and cut before any timing."""
    from encoder import frontend, timing
    warnings = _not_french(src, info.audio, options.audio_stream, "audio", "--audio-track")
    with tempfile.TemporaryDirectory(prefix="cuecast-encode-") as td:
        subs_path, subs_name = _subtitle_file(src, subs, info, options, td, optional)
        if subs_path is None:
            return None, 0, warnings + [f"{src}: no subtitles: the keys are the capture's alone"], None, 0
        pics = [v for v in info.video if "attached_pic" not in v.disposition]
        fps = float(pics[0].frame_rate) if pics and pics[0].frame_rate else None   # MicroDVD counts frames
        analysis = frontend.analyze_subtitles(str(subs_path), options.lexicon,
                                              encoding=options.subtitle_encoding, fps=fps)
        # what was repaired or skipped in the subtitles, named as the user knows them
        warnings = [w.replace(str(subs_path), subs_name) for w in analysis.warnings] + warnings
        if subs is None and info.subtitles:
            warnings += _not_french(src, info.subtitles, options.subtitle_stream, "subtitle", "--subtitle-track")
        # the subtitles' clock (the file's start) onto the programme's (the audio's first sample)
        sub_offset = timing.subtitle_offset_ms(info, options.audio_stream)
        analysis = analysis.shifted(sub_offset)
        if dur_ms is not None:
            warnings += timing.past_the_end(analysis, dur_ms, subs_name)
            analysis = replace(analysis, cues=[c for c in analysis.cues if c.start_ms < dur_ms])
        audio16, sr16 = timing.load_audio(str(src), options.audio_stream)
        n_cues = len(analysis.cues)
        score, trep = timing.score_analysis(analysis, audio16, sr16, options.timing, options.vad,
                                            progress=lambda k: say("timing cues", k, n_cues))
        del audio16
    if not score.keys:
        raise InputError(f"{subs_name}: no French words to cue in these subtitles")
    return score, trep.n_audio, warnings, subs_name, sub_offset


#: the P layer of a captured interpreter: quality 37 (a 0.77 mm step) over 0.8 s windows, which keeps
#: a capture fitted by the models within 1 mm at under 2 kbit/s (bench_capture; the synthesized cuer's
#: smoother motion keeps the default, 44)
CAPTURE_P_QUALITY = 37
CAPTURE_P_WINDOW_MS = 800


def _capture_score(options: EncodeOptions, score: Score | None, p_fps: int, dur_ms: int, warnings: list[str]):
    """(the score with the capture's keys, the P track, its P settings, the capture's report)."""
    from codec.cuer import models as cmodels
    from codec.cuer import recognize
    from codec.stream.player import PConfig
    from encoder import capture
    cap = capture.read_capture(options.capture, options.capture_names, options.capture_start_ms)
    if cap.missing:
        warnings.append(f"{options.capture}: {len(cap.missing)} of 113 markers never captured "
                        f"({', '.join(cap.missing[:6])}{' ...' if len(cap.missing) > 6 else ''}); the models "
                        f"fill them in from the others")
    models = cmodels.load()
    n_frames = max(1, -(-dur_ms * p_fps // 1000))
    track, fit = capture.p_track(cap, models, p_fps, n_frames)
    keys = capture.recognize_keys(cap, models, recognize.load())
    report = {"file": str(options.capture), "rate_hz": cap.rate_hz, "frames": len(cap.markers),
              "start_ms": cap.start_ms, "duration_ms": cap.duration_ms, "markers_missing": cap.missing,
              "labels_unknown": cap.unknown, "p_quality": CAPTURE_P_QUALITY,
              "fit": {"frames": fit.frames, "markers_used_share": round(fit.markers_used_share, 4),
                      "rejected_as_mislabelled_share": round(fit.rejected_share, 4),
                      "frames_outside_capture": fit.outside_capture},
              "keys_recognized": sum(k.kind != "rest" for k in keys)}
    if score is not None:
        ag = capture.compare(score.keys, keys)
        report["against_subtitles"] = ag.to_json()
        score = replace(score, keys=capture.merged_keys(score.keys, keys))
    else:
        score = capture.score_of_keys(keys, dur_ms)
    # (a window whose payload would not fit a packet is shortened by the P coder itself)
    pcfg = PConfig(fps=p_fps, window_frames=max(1, CAPTURE_P_WINDOW_MS * p_fps // 1000), quality=CAPTURE_P_QUALITY)
    return score, track, pcfg, report


def _subtitle_language(src: Path, subs, info, options: EncodeOptions) -> str | None:
    """The language the subtitles say they are in: the track's tag, or the file's own (TTML, STL...)."""
    if subs is None:
        tracks = info.subtitles
        n = options.subtitle_stream
        return tracks[n].language if 0 <= n < len(tracks) and tracks[n].language not in (None, "und") else None
    try:
        with open(subs, "rb") as f:
            data = f.read(1 << 16)
    except OSError:
        return None
    from encoder.subformats import language
    return language(data)


# --- the job's stages, each with its typed report ----------------------------------------------

@dataclass(frozen=True)
class Programme:
    """Stage 1 (probe): what the programme holds and what of it the job uses."""
    info: object                 # codec.probe.MediaInfo
    audio: object                # the audio track marked (codec.probe.StreamInfo)
    video: object | None         # the picture, with the video carrier
    audio_choice: str            # why that audio track
    duration_ms: int             # programme time, from the audio's first sample
    options: EncodeOptions       # with the audio track resolved


def probe_programme(src: Path, out: Path, subs, options: EncodeOptions) -> Programme:
    """The programme probed and checked for the carriers asked, before any work."""
    from codec.probe import cued_audio_track
    from codec.probe import probe
    info = probe(src, scan=True)
    audio_choice = "given (--audio-track)"
    if options.audio_stream is None:
        n, audio_choice = cued_audio_track(info, _subtitle_language(src, subs, info, options))
        options = replace(options, audio_stream=n)
    a_info = info.audio_stream(options.audio_stream)
    v_info = _video_for_carrier(src, info, options) if "video" in options.carriers else None
    if src.resolve() == out.resolve():
        raise MediaError(f"{out}: is the input itself; cuecast never modifies its input — write to another file")
    if not a_info.sample_rate or a_info.sample_rate < 32000:
        raise MediaError(f"{src}: audio track {options.audio_stream} runs at {a_info.sample_rate} Hz; the audio "
                         f"carrier needs at least 32 kHz — resample the programme to 44.1 or 48 kHz")
    # programme time runs from the audio's first sample: a transport stream's clock may start anywhere
    # (an hour in, off air), so the scan's end is taken from the track's own start
    a_len = a_info.end_ms - (a_info.start_ms or 0) if a_info.end_ms is not None else 0
    dur_ms = max(info.duration_ms or 0, a_info.duration_ms or 0, a_len)
    return Programme(info, a_info, v_info, audio_choice, dur_ms, options)


def _video_for_carrier(src: Path, info, options: EncodeOptions):
    """The picture the video carrier goes in, refused (saying to mark the sound alone) when it cannot."""
    if not [s for s in info.video if "attached_pic" not in s.disposition]:
        raise MediaError(f"{src}: has no video track for the video carrier; mark the sound alone "
                         f"with --carriers audio")
    v_info = info.video_stream(options.video_stream)
    if (v_info.width or 0) % 2 or (v_info.height or 0) % 2:
        raise MediaError(f"{src}: its picture is {v_info.width}x{v_info.height}; the video carrier needs an "
                         f"even width and height — mark the sound alone with --carriers audio (the picture "
                         f"is then copied untouched), or scale the picture to an even size first")
    from codec.videomark import VideoModem
    rate = v_info.frame_rate or Fraction(25)
    try:                                     # a picture the carrier cannot be in: said before any work
        VideoModem(v_info.width, v_info.height, rate.numerator, rate.denominator, options.key)
    except WatermarkError as e:
        raise MediaError(f"{src}: {e}; mark the sound alone with --carriers audio") from None
    return v_info


@dataclass(frozen=True)
class Subtitles:
    """Stage 2 (score): the subtitles timed on the programme's sound."""
    score: Score | None          # None: no subtitles, and a capture gives the keys
    cues_aligned: int            # cues aligned on the audio
    warnings: list[str]
    name: str | None             # the subtitles as the user knows them
    offset_ms: int               # their clock onto the programme's


def score_subtitles(src: Path, subs, prog: Programme, say) -> Subtitles:
    options = prog.options
    score, n_aligned, warnings, name, offset = _subtitle_score(src, subs, prog.info, options, say,
                                                               optional=bool(options.capture),
                                                               dur_ms=prog.duration_ms)
    if score is not None:
        score = replace(score, duration_ms=max(score.duration_ms, prog.duration_ms))
    return Subtitles(score, n_aligned, warnings, name, offset)


@dataclass(frozen=True)
class Parameters:
    """Stage 3 (video carrier only): the P layer -- the synthesized cuer, or the captured interpreter."""
    score: Score                 # the subtitles' score, with a capture's keys merged in
    fps: int                     # the P layer's frame rate
    outs: list | None            # its packets in transmission order (None: no video carrier)
    capture: dict | None         # the capture's report
    stage: str | None            # "capture" or "synthesize": the stage's name in the report's seconds


def cuer_parameters(prog: Programme, subs: Subtitles, cfg: StreamConfig) -> Parameters:
    options, score = prog.options, subs.score
    track, p_fps, pcfg, capture_report, stage = None, 25, None, None, None
    if prog.video is not None:
        from codec.cuer import models as cmodels
        rate = prog.video.frame_rate
        p_fps = p_rate_for(rate.numerator, rate.denominator) if rate else 25
        if options.capture:
            score, track, pcfg, capture_report = _capture_score(options, score, p_fps, prog.duration_ms,
                                                                subs.warnings)
            stage = "capture"
        else:
            from codec.synth import Synthesizer
            track = Synthesizer(cmodels.load()).synthesize(score, fps=p_fps, end_ms=max(score.duration_ms, 1)).params
            stage = "synthesize"
    try:
        _, p_outs = build_streams(None, track, cfg, p_fps, pcfg)    # the K layer waits for the audio's capacity
    except StreamError as e:
        raise _named(e, score, subs.name) from None
    return Parameters(score, p_fps, p_outs, capture_report, stage)


@dataclass(frozen=True)
class LayerStats:
    """One layer's packets on one carrier."""
    packets: int
    bytes: int                   # of the packets sent
    bits_per_s: float
    late: int                    # sent, after the look-ahead deadline
    after_window_time: int       # sent, after their window's own time
    never_sent: int

    @classmethod
    def of(cls, placed: Sequence[SlotPlaced], layer: int, total_s: float) -> LayerStats:
        mine = [p for p in placed if p.out.layer == layer]
        sent = [p for p in mine if p.arrival_ms is not None]
        n = sum(len(p.out.data) for p in sent)
        return cls(len(mine), n, round(8 * n / max(total_s, 1e-3), 1), sum(p.late for p in sent),
                   sum(p.undelivered for p in sent), len(mine) - len(sent))

    def to_json(self) -> dict:
        return {"packets": self.packets, "bytes": self.bytes, "bits_per_s": self.bits_per_s, "late": self.late,
                "after_window_time": self.after_window_time, "never_sent": self.never_sent}


@dataclass(frozen=True)
class AudioCarrier:
    """Stage 4: the audio's capacity slot by slot, the K layer fitted to it and placed in its slots."""
    modem: object                # codec.audiomark.AudioModem
    tracks: list[int]            # the tracks marked (several: one mono track per channel)
    names: list[str]             # their channels
    mix: object | None           # codec.probe.carrier_mix_of: the mix the mark is made in (None: as they are)
    channels: int
    slot_bytes: list[int]        # bytes each slot carries (0: none)
    slots: list[Slot]            # the usable slots
    config: StreamConfig         # the K layer's settings, as fitted to the slots
    k_outs: list                 # the K layer's packets in transmission order
    placed: list[SlotPlaced]     # and where they went
    data_frames: dict[int, bytes]     # {slot start sample: K bytes}
    frames: dict[int, bytes]     # every slot's frame: those, and beacons (b"") in the others
    duration_ms: int

    def to_json(self) -> dict:
        total_s = self.duration_ms / 1000
        return {"sample_rate": self.modem.sample_rate, "slots": len(self.slot_bytes), "usable_slots": len(self.slots),
                "capacity_bps": round(8 * sum(self.slot_bytes) / max(total_s, 1e-3), 1),
                "frames_sent": len(self.data_frames), "beacons": len(self.frames) - len(self.data_frames),
                "K": LayerStats.of(self.placed, packet.T_K, total_s).to_json()}


def audio_carrier(src: Path, prog: Programme, score: Score, subs_name: str | None, cfg: StreamConfig,
                  say) -> AudioCarrier:
    from codec.audiomark import AudioModem
    from codec.probe import carrier_mix_of, carrier_tracks
    from codec.mediaread import track_blocks
    options, a_info, info = prog.options, prog.audio, prog.info
    sr = a_info.sample_rate
    modem = AudioModem(sr, options.key)
    done = [0]

    def cap_progress(n):
        done[0] += n
        say("capacity", done[0] / sr, prog.duration_ms / 1000)

    # 5.1, 7.1: the mark in the downmix, on the centre and front pair; one mono track per channel: the
    # front pair's and centre's tracks read as one track of three channels
    tracks, names = carrier_tracks(info, options.audio_stream)
    ch = len(names) if len(tracks) > 1 else a_info.channels
    cmix = carrier_mix_of(info, tracks, names)
    starts, nbytes, _ = audio_capacity(
        carrier_blocks(track_blocks(src, tracks, info), cmix), 1 if cmix is not None else ch, modem, cap_progress)
    fl = int(round(modem.params.frame_samples * sr / modem.params.sample_rate))
    a_slots_idx = [i for i, b in enumerate(nbytes) if b]
    a_slots = [Slot(starts[i] * 1000 // sr, (starts[i] + fl) * 1000 // sr, nbytes[i]) for i in a_slots_idx]
    try:
        if options.adapt:
            cfg_k, k_outs, a_placed, a_frames, _ = fit_k_to_audio(score, cfg, a_slots)
        else:
            cfg_k = cfg
            k_outs, _ = build_streams(score, None, cfg, 25)
            a_frames, a_placed = place_slots(k_outs, a_slots)
    except StreamError as e:
        raise _named(e, score, subs_name) from None
    # every slot carries a frame: the K packets' bytes, or a beacon (no bytes, every bit known) that
    # lets a receiver tuning in lock within a slot or two even where nothing is sent
    data_frames = {starts[i]: f for i, f in zip(a_slots_idx, a_frames) if f}
    audio_frames = {s: data_frames.get(s, b"") for s in starts}
    return AudioCarrier(modem, tracks, names, cmix, ch, nbytes, a_slots, cfg_k, k_outs, a_placed, data_frames,
                        audio_frames, prog.duration_ms)


@dataclass(frozen=True)
class VideoCarrier:
    """Stage 5: the picture's packets (P, and K again in the spare bytes), one every ``repeat`` frames."""
    modem: object                # codec.videomark.VideoModem
    frames: int | None           # the picture's frames, as probed
    repeat: int                  # frames per packet (2 above 30 fps)
    payloads: list[bytes]        # packet k's bytes, in frames k*repeat .. (k+1)*repeat-1
    placed: list[SlotPlaced]
    duration_ms: int

    @property
    def capacity_bps(self) -> int:
        """The payload bit rate the picture carries: a frame's bytes, at one packet per ``repeat``
        frames (``cuecast mark embed-video``'s own figure)."""
        return self.modem.bitrate_bps // self.repeat

    def to_json(self) -> dict:
        total_s = self.duration_ms / 1000
        return {"frames": self.frames, "repeat": self.repeat, "capacity_bps": self.capacity_bps,
                "K": LayerStats.of(self.placed, packet.T_K, total_s).to_json(),
                "P": LayerStats.of(self.placed, packet.T_P, total_s).to_json()}


def video_carrier(prog: Programme, k_outs: list, p_outs: list | None) -> VideoCarrier:
    from codec.videomark import VideoModem
    from codec.videomark.io import default_repeat
    v_info = prog.video
    rate = v_info.frame_rate
    repeat = default_repeat(rate.numerator, rate.denominator)
    n_frames = v_info.frames or int(prog.duration_ms * rate.numerator // (1000 * rate.denominator))
    vmodem = VideoModem(v_info.width, v_info.height, rate.numerator, rate.denominator, prog.options.key)
    cap = vmodem.capacity_bytes_per_frame
    n_pk = -(-n_frames // repeat)
    fms = lambda f: f * 1000 * rate.denominator // rate.numerator
    v_slots = [Slot(fms(k * repeat), fms((k + 1) * repeat), cap) for k in range(n_pk)]
    v_outs = merge_by_deadline(k_outs, p_outs or [])
    # the picture's spare bytes carry a second copy of each K packet, before its window's time:
    # a decoder that tunes in (or lost the first copy) is cueing sooner
    v_payloads, v_placed = place_slots(v_outs, v_slots, repeat_lead_ms=0)
    return VideoCarrier(vmodem, v_info.frames, repeat, v_payloads, v_placed, prog.duration_ms)


def _marked_pictures(src: Path, prog: Programme, video: VideoCarrier) -> Iterator[np.ndarray]:
    """The programme's frames with the video carrier's packets embedded."""
    from codec.mediaread import video_frames
    h = prog.video.height
    # one frame every 1/fps: the marked picture goes back through a raw pipe at that rate, so a
    # variable-rate picture (a gap, dropped frames) would otherwise run ahead of its sound
    for i, f in enumerate(video_frames(src, prog.options.video_stream, "yuv420p", info=prog.info,
                                           constant_rate=True)):
        k = i // video.repeat
        payload = video.payloads[k] if k < len(video.payloads) else b""
        g = f.copy()
        g[:h] = video.modem.embed_frame(f[:h], payload, counter=k & 0xFFFF)
        yield g


def write_marked(src: Path, out: Path, prog: Programme, audio: AudioCarrier, video: VideoCarrier | None, say):
    """Stage 6: the marked sound and pictures written into OUT (``encoder.mux.write_programme``)."""
    from codec.mediaread import track_blocks
    from encoder import mux
    options, info = prog.options, prog.info
    a_blocks = marked_audio(track_blocks(src, audio.tracks, info), audio.channels, audio.modem, audio.frames,
                            audio.mix)
    sr, total_s = prog.audio.sample_rate, prog.duration_ms / 1000

    def mux_progress(kind, n):
        if kind == "audio":
            say("writing", n / sr, total_s)

    floor = None
    if video is not None:
        from codec.videomark.params import min_bit_rate
        v = prog.video
        floor = min_bit_rate(v.width, v.height, v.frame_rate.numerator, v.frame_rate.denominator)
    return mux.write_programme(src, out, audio=a_blocks, audio_stream=options.audio_stream,
                               audio_split=tuple(audio.tracks) if len(audio.tracks) > 1 else None,
                               audio_settings=options.audio_settings,
                               video=_marked_pictures(src, prog, video) if video is not None else None,
                               video_stream=options.video_stream, video_settings=options.video_settings,
                               video_min_bit_rate=floor, info=info, progress=mux_progress)


@dataclass(frozen=True)
class CueDetail:
    index: int
    start_ms: int
    end_ms: int
    text: str

    def to_json(self) -> dict:
        return {"index": self.index, "start_ms": self.start_ms, "end_ms": self.end_ms, "text": self.text}


@dataclass(frozen=True)
class Delivery:
    """Stage 7: which K windows, and so which cues, reach the receiver in time."""
    windows: int                 # K windows
    undelivered_ms: list[int]    # windows arriving after their first gesture starts (or never)
    late_ms: list[int]           # windows arriving after the look-ahead deadline
    cues_undelivered: list[int]
    cues_undelivered_detail: list[CueDetail]
    cues_late: list[int]
    undelivered_in_programme: bool    # an undelivered window starts before the programme's end


def judge_delivery(score: Score, cfg_k: StreamConfig, placed: list[SlotPlaced], dur_ms: int) -> Delivery:
    spans = _k_windows(score, cfg_k)
    bad_spans, late_spans = judge(spans, _arrivals(placed), cfg_k.lookahead_ms)
    bad = _cues_of(score, bad_spans)
    return Delivery(len(spans), [a for a, _ in bad_spans], [a for a, _ in late_spans], bad,
                    [CueDetail(**d) for d in _cue_details(score, bad)], _cues_of(score, late_spans),
                    any(a < dur_ms for a, _ in bad_spans))


@dataclass(frozen=True)
class AudioTrackReport:
    index: int
    language: str | None
    layout: str | None
    chosen: str                  # why this track
    marked_channels: list[str]
    marked_tracks: list[int] | None     # one mono track per channel: the tracks marked

    @classmethod
    def of(cls, prog: Programme, audio: AudioCarrier) -> AudioTrackReport:
        a, names = prog.audio, audio.names
        marked = [c for c, g in zip(names, audio.mix.gains) if g > 0] if audio.mix is not None else list(names)
        return cls(prog.options.audio_stream, a.language, a.layout, prog.audio_choice, marked,
                   audio.tracks if len(audio.tracks) > 1 else None)

    def to_json(self) -> dict:
        return {"index": self.index, "language": self.language, "layout": self.layout, "chosen": self.chosen,
                "marked_channels": self.marked_channels,
                **({"marked_tracks": self.marked_tracks} if self.marked_tracks is not None else {})}


#: what the report advises when the audio alone leaves cues undelivered
ADVICE_VIDEO = ("the audio carrier could not deliver every K window in time; "
                "add the video carrier (--carriers audio,video), which carries K again")


@dataclass(frozen=True)
class EncodeReport:
    """What ``encode`` did, stage by stage; ``to_json()`` is ``cuecast encode --json``."""
    input: str
    output: str
    subtitles: str | None
    duration_ms: int
    audio_track: AudioTrackReport
    carriers: tuple[str, ...]
    timing: str
    cues: int
    cues_aligned_on_audio: int
    subtitle_offset_ms: int
    phonemes: int
    keys: int
    speech_keys: int
    k_window_ms: int
    k_fec: tuple[int, int]
    p_fps: int | None
    audio: AudioCarrier
    video: VideoCarrier | None
    delivery: Delivery
    mux: object                  # encoder.mux.MuxReport
    warnings: list[str]
    capture: dict | None
    seconds: dict[str, float]

    @property
    def x_realtime(self) -> float | None:
        total = self.seconds["total"]
        return round(self.duration_ms / 1000 / total, 2) if total > 0 else None

    @property
    def advice(self) -> str | None:
        return ADVICE_VIDEO if self.delivery.undelivered_in_programme and self.video is None else None

    def to_json(self) -> dict:
        d = self.delivery
        layers = {"audio": self.audio.to_json(), **({"video": self.video.to_json()} if self.video else {})}
        rep = {
            "input": self.input, "output": self.output, "subtitles": self.subtitles, "duration_ms": self.duration_ms,
            "audio_track": self.audio_track.to_json(), "carriers": list(self.carriers), "timing": self.timing,
            "cues": self.cues, "cues_aligned_on_audio": self.cues_aligned_on_audio,
            "subtitle_offset_ms": self.subtitle_offset_ms, "phonemes": self.phonemes, "keys": self.keys,
            "speech_keys": self.speech_keys, "k_windows": d.windows, "k_window_ms": self.k_window_ms,
            "k_fec": list(self.k_fec), "p_fps": self.p_fps, "layers": layers,
            "cues_undelivered": d.cues_undelivered,
            "cues_undelivered_detail": [c.to_json() for c in d.cues_undelivered_detail],
            "cues_late": d.cues_late, "windows_undelivered_ms": d.undelivered_ms, "windows_late_ms": d.late_ms,
            "mux": self.mux.to_json(), "warnings": self.warnings,
            **({"capture": self.capture} if self.capture is not None else {}),
            "seconds": {k: round(v, 3) for k, v in self.seconds.items()}, "x_realtime": self.x_realtime,
        }
        if self.advice is not None:
            rep["advice"] = self.advice
        return rep


class _Clock:
    """Seconds per stage, in the order they ran."""

    def __init__(self):
        self.t0 = self.t = time.monotonic()
        self.seconds: dict[str, float] = {}

    def lap(self, stage: str | None) -> None:
        now = time.monotonic()
        if stage:
            self.seconds[stage] = now - self.t
        self.t = now

    def total(self) -> dict[str, float]:
        self.seconds["total"] = time.monotonic() - self.t0
        return self.seconds


def encode(src: str | os.PathLike, out: str | os.PathLike, subs: str | os.PathLike | None = None,
           options: EncodeOptions = EncodeOptions(),
           progress: Callable[[str, float, float | None], None] | None = None) -> tuple[EncodeReport, Score]:
    """Mark SRC with the cues of SUBS (or of its subtitle track) into OUT; returns (report, score sent).

    ``progress(stage, done, total)`` is called as the stages advance (seconds of programme).
    """
    options.check()
    src, out = Path(src), Path(out)
    say = progress or (lambda *a: None)
    clock = _Clock()
    prog = probe_programme(src, out, subs, options)
    clock.lap("probe")
    subtitles = score_subtitles(src, subs, prog, say)
    clock.lap("score")
    cfg = prog.options.stream
    params = cuer_parameters(prog, subtitles, cfg)
    clock.lap(params.stage)
    score = params.score
    audio = audio_carrier(src, prog, score, subtitles.name, cfg, say)
    clock.lap("capacity")
    video = video_carrier(prog, audio.k_outs, params.outs) if prog.video is not None else None
    clock.lap(None)
    written = write_marked(src, out, prog, audio, video, say)
    clock.lap("mark_and_write")
    delivery = judge_delivery(score, audio.config, audio.placed + (video.placed if video else []), prog.duration_ms)
    opts, cfg_k = prog.options, audio.config
    report = EncodeReport(
        str(src), str(out), subtitles.name, prog.duration_ms, AudioTrackReport.of(prog, audio), opts.carriers,
        opts.timing, len(score.cues), subtitles.cues_aligned, subtitles.offset_ms, len(score.phonemes),
        len(score.keys), sum(k.kind != "rest" for k in score.keys), cfg_k.window_ms, (cfg_k.fec_k, cfg_k.fec_m),
        params.fps if video is not None else None, audio, video, delivery, written, subtitles.warnings,
        params.capture, clock.total())
    return report, score
