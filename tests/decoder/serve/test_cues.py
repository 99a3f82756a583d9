"""decoder.serve.cues: carrier bytes as they arrive -> K windows, the programme clock, the cuer's parameters."""

from __future__ import annotations

import numpy as np
import pytest

from codec.score import Score
from codec.stream import packet, scheduler
from codec.stream.scheduler import StreamConfig
from decoder.serve.cues import KEEP_WINDOWS, CueTrack, StreamSplitter

TEXT = ("Bonjour à tous. Ce soir, la météo reste capricieuse sur une grande partie du pays. "
        "Des orages sont attendus dans le sud-ouest dès demain matin.")


def _score(text: str = TEXT, start: int = 900) -> Score:
    from encoder.timing import score_text
    return score_text(text, start_ms=start, tail_ms=700)


@pytest.fixture(scope="module")
def stream():
    sc = _score()
    outs = scheduler.build(sc, StreamConfig(window_ms=2000), rate_bps=233.0)
    return sc, outs


def _frames(outs, size=28):
    """The stream cut into carrier frames, each at the programme time its last byte was sent."""
    data = scheduler.to_bytes(outs)
    ends = np.cumsum([len(o.data) for o in outs])
    t_end = [o.end_ms for o in outs]
    out = []
    for j in range(0, len(data), size):
        i = min(int(np.searchsorted(ends, j + size)), len(outs) - 1)
        out.append((t_end[i], data[j:j + size]))
    return out


def _key(k):
    return (k.shape, k.placement, k.kind, k.placement_target_ms // 10)


def _near(k, among, ticks: int = 1) -> bool:
    """The same key at the same time, to the stream's 10 ms grid."""
    return any(k[:3] == o[:3] and abs(k[3] - o[3]) <= ticks for o in among)


def test_splitter_skips_garbage_and_keeps_packets_cut_across_feeds(stream):
    _, outs = stream
    data = scheduler.to_bytes(outs)
    rng = np.random.default_rng(1)
    noisy = rng.integers(0, 256, 333, dtype=np.uint8).tobytes() + data[:500] + b"\x00" * 50 + data[500:]
    s = StreamSplitter()
    got = []
    for j in range(0, len(noisy), 7):
        got += s.feed(noisy[j:j + 7])
    want = [o.data for o in outs]
    have = [p.to_bytes() for p in got]
    # the packet the zeros cut is lost; every other one comes out whole, in order
    assert len(have) >= len(want) - 1 and all(h in want for h in have)
    assert s.damaged >= 1 and len(s.buf) <= 4 * packet.MAX_PACKET


def test_audio_only_gives_the_encoders_keys_and_a_clock_no_later_than_the_truth(stream):
    sc, outs = stream
    offset = 7000                                   # the input's clock started 7 s into the programme
    tr = CueTrack()
    for o in outs:                                  # each packet when its last byte was sent
        tr.audio_payload(o.end_ms - offset, o.data)
    wins = tr.take_new_windows()
    assert len(wins) >= 4
    got = sorted({_key(k) for w in wins for k in w.keys})
    kept_from = min(w.t_ms for w in tr.windows.values())
    want = sorted({_key(k) for k in sc.keys})
    assert all(_near(g, want) for g in got)
    assert all(_near(w, got) for w in want if w[3] * 10 >= kept_from + 2000)
    # the deadline bound: the clock is off by at most the worst lateness of a K packet (behind), or the
    # smallest slack of the on-time ones (ahead)
    err = tr.prog_ms(0) - offset
    worst_late = max(0, max(o.end_ms - o.deadline_ms for o in outs if o.pkt.ptype == packet.T_K))
    slack = min(o.deadline_ms - o.end_ms for o in outs if o.pkt.ptype == packet.T_K and not o.late)
    assert -worst_late - 40 <= err <= max(slack, 0) + 40, (err, worst_late, slack)
    assert tr.clock_source == "audio-estimate"
    c = tr.counts[packet.T_K]
    assert c.good >= len(wins) and c.lost == 0


def test_a_lost_frame_is_repaired_or_counted_and_the_video_anchor_is_exact(stream):
    sc, outs = stream
    fr = _frames(outs)
    tr = CueTrack()
    for i, (t, b) in enumerate(fr):
        if i == len(fr) // 3:
            continue                                # one audio frame lost
        tr.audio_payload(t, b)
    c = tr.counts[packet.T_K]
    assert c.repaired + c.lost >= 1
    # picture carrier: counter k was embedded from frame k (25 fps, one frame per packet)
    for k in range(100, 110):
        tr.video_payload(k * 40 - 3000, k, b"", (25, 1))
    assert tr.clock_source == "video"
    assert tr.prog_ms(0) == 3000


def test_memory_stays_bounded_over_many_windows(stream):
    sc, outs = stream
    tr = CueTrack()
    span = sc.duration_ms + 2000
    for rep in range(8):                            # the programme again and again, later each time
        shifted = scheduler.build(_shifted(sc, rep * span), StreamConfig(window_ms=2000), rate_bps=233.0)
        for t, b in _frames(shifted):
            tr.audio_payload(t, b)
        tr.take_new_windows()
    assert len(tr.windows) <= KEEP_WINDOWS
    assert all(len(tr.reasm.windows(L)) <= 4 * KEEP_WINDOWS + 16 for L in packet.LAYERS)


def _shifted(sc, d):
    from decoder.serve.cues import _shift
    s = _shift(sc, d)
    s.duration_ms = sc.duration_ms + d
    return s


@pytest.mark.slow
def test_parameters_cover_the_decoded_windows_and_stop_after_them(stream):
    from codec.cuer import models
    from codec.synth import Synthesizer
    sc, outs = stream
    tr = CueTrack(synthesizer=Synthesizer(models.load()))
    for t, b in _frames(outs):
        tr.audio_payload(t, b)
    last = tr.last_window_ms
    k = next(k for k in sc.keys if k.kind != "rest" and k.placement_target_ms > min(tr.windows[u].t_ms for u in tr.windows) + 1000)
    p = tr.params_at(k.placement_target_ms)
    assert p is not None and p.shape == (29,) and np.isfinite(p).all()
    assert tr.params_at(last + 3 * tr.window_ms + 100) is None      # no window covers it: overlay off
    assert not tr.covered(last + 3 * tr.window_ms + 100)


@pytest.fixture(scope="module")
def human():
    """A K + P stream where P is not what K resynthesizes: the encoder's synthesis plus a slow
    head drift (what an interpreter's motion differs by), 25 fps, half-second P windows."""
    from codec.cuer import models
    from codec.stream.player import PConfig
    from codec.synth import Synthesizer
    from decoder.pipeline import cuer_track
    sc = _score()
    synth = Synthesizer(models.load())
    base = cuer_track(sc, 25, synthesizer=synth)
    t = np.arange(len(base)) / 25.0
    drift = np.zeros_like(base)
    drift[:, 17:22] = 6.0 * np.sin(2 * np.pi * 0.3 * t)[:, None]        # head: ~12 quantizer steps
    pcfg = PConfig(fps=25, window_frames=12)
    outs = scheduler.build_all(sc, base + drift, StreamConfig(window_ms=2000), pcfg=pcfg, rate_bps=4000.0)
    return sc, base, drift, outs, synth, pcfg


def test_the_cuer_is_drawn_from_the_p_layer_and_from_k_where_p_was_lost(human):
    from codec.stream import player
    sc, base, drift, outs, synth, pcfg = human
    sent_p = player.decode_track(player.encode_track(base + drift, pcfg, scheduler.MAX_P_PAYLOAD))
    lost_group = 1                                  # one FEC group of P windows lost whole (data and parity)
    lost = [o for o in outs if o.layer == packet.T_P and o.group == lost_group]
    lost_ms = [o.window_ms for o in lost if o.pkt.ptype == packet.T_P]
    a, b = min(lost_ms), max(lost_ms) + 480
    tr = CueTrack(synthesizer=synth)
    rng = np.random.default_rng(3)
    for o in outs:
        if o in lost:
            continue
        # each packet when its last byte was sent, now and then after a run of garbage bytes
        tr.audio_payload(o.end_ms - 2000, o.data if rng.random() > 0.1 else rng.bytes(7) + o.data)
    assert tr.p_windows and tr.p_undecodable == 0
    sources: dict = {}
    on_p, d_p, d_k = [], [], []
    for t_ms in range(200, sc.duration_ms - 200, 40):
        x, src = tr.cuer_at(t_ms)
        if x is None:
            continue
        sources.setdefault(src, []).append(t_ms)
        i = t_ms * 25 // 1000
        if src == "P":
            on_p.append(np.abs(x - sent_p[i]).max())
            d_p.append(((x - base[i])[17:22].mean(), drift[i, 17]))
        else:
            d_k.append(np.abs(x - base[i])[17:22].max())
    assert set(sources) == {"P", "K"}
    # P wherever it arrived, K exactly where it was lost
    assert all(not (a <= t < b) for t in sources["P"]) and all(a <= t < b for t in sources["K"])
    # the P frames drawn are the ones sent, at their programme time (to the frame)
    assert max(on_p) < 1e-6
    # ... so they carry the interpreter's own motion, which the K resynthesis does not
    got, want = np.array(d_p).T
    assert np.corrcoef(got, want)[0, 1] > 0.8
    assert np.median(d_k) < 1.5


@pytest.mark.slow
def test_p_windows_kept_are_bounded(human):
    from decoder.serve.cues import KEEP_P_WINDOWS
    sc, base, drift, outs, synth, pcfg = human
    track = base + drift
    tr = CueTrack()
    span = sc.duration_ms + 2000
    for rep in range(3):
        sh = scheduler.build_all(_shifted(sc, rep * span), np.concatenate([track[:1].repeat(rep * span // 40, 0), track]),
                                 StreamConfig(window_ms=2000), pcfg=pcfg, rate_bps=4000.0)
        for o in sh:
            if o.window_ms >= rep * span:
                tr.audio_payload(o.end_ms, o.data)
    assert 0 < len(tr.p_windows) <= KEEP_P_WINDOWS
    assert max(tr.p_windows) > 2 * span                 # the newest are the ones kept


@pytest.mark.parametrize("offset,start", [(7013, 3000), (-2480, 900), (655_360 - 40, 100)])
def test_audio_alone_the_clock_is_on_the_carriers_slot_grid_within_its_bound(offset, start):
    from encoder.pipeline import Slot, fit_k_to_audio
    from decoder.serve.cues import AUDIO_FRAME_MS as F
    # the encoder's own stream settings and placement into the audio mark's slots (28 bytes every
    # 960 ms), a fifth of the slots unusable at random; speech from `start` (from 100 ms: late packets)
    sc = _score(start=start)
    rng = np.random.default_rng(offset % 97)
    slots = [Slot(j * F, (j + 1) * F, 28) for j in range(sc.duration_ms // F + 8) if rng.random() > 0.2]
    _, _, placed, frames, _ = fit_k_to_audio(sc, StreamConfig(), slots)
    slack = [p.out.deadline_ms - p.arrival_ms for p in placed if p.out.pkt.ptype == packet.T_K and p.arrival_ms]
    tr, plain = CueTrack(), CueTrack()
    for s, data in zip(slots, frames):
        if not data:
            continue                                  # the encoder embeds no frame there
        jitter = int(rng.integers(-3, 4))             # the detector's frame start, to a few ms
        tr.audio_payload(s.end_ms - offset + jitter, data, s.start_ms - offset + jitter)
        plain.audio_payload(s.end_ms - offset + jitter, data)
    assert len(tr.take_new_windows()) >= 3
    assert tr.clock_source == "audio" and plain.clock_source == "audio-estimate"
    err = tr.prog_ms(0) - offset
    # a whole number of slots (to the detector's jitter), within the packets' slack and lateness
    assert abs(err - F * round(err / F)) <= 3, err
    assert min(slack) - F - 3 <= err <= max(slack) + 3, (err, slack)
    # the smallest bound alone: off by up to the worst lateness, never more than the least slack ahead
    assert min(slack) - 10 <= plain.prog_ms(0) - offset <= max(0, min(slack)) + 10


def _two_lines(first: str, first_ms: int, second: str, second_ms: int) -> Score:
    """Two spoken lines, the second from ``second_ms`` (its phoneme groups after the first's)."""
    from decoder.serve.cues import _shift
    a = _score(first, start=first_ms)
    b = _shift(_score(second, start=0), second_ms)
    g, n = max(p.group for p in a.phonemes) + 1, len(a.phonemes)
    for p in b.phonemes:
        p.group += g
    for k in b.keys:
        k.group, k.first_phoneme = k.group + g, k.first_phoneme + n
    a.phonemes += b.phonemes
    a.keys += b.keys
    a.duration_ms = b.duration_ms + second_ms         # (_shift keeps the duration it was given)
    return a


@pytest.mark.parametrize("clock", ["video", "audio"])
def test_a_key_window_placed_10_s_late_is_dropped_counted_and_never_shown(clock, tmp_path):
    """The encoder's own placement on an audio carrier whose slots are unusable for 11.5 s (a quiet
    stretch, say): the K window at 5950 ms has no room before its deadline and its packet ends in the
    first usable slot, 9.5 s after its time (late, after its window's time); the windows before and
    after are on time. The daemon must drop it (its cues are for speech long gone), count it in
    cuecast_key_windows_stale_total, and neither send it in the event stream nor keep it for the
    cuer. Judged on the video carrier's clock, and on the audio carrier's alone (4 windows before it
    made that clock)."""
    import json
    from codec.videomark.io import default_repeat
    from decoder.serve import config as C
    from decoder.serve.engine import Engine, Epoch
    from decoder.serve.outputs import EventWriter
    from encoder.pipeline import Slot
    from codec.stream.scheduler import place_slots, protect, k_packets
    from codec.stream import klayer
    sc = _two_lines("Bonjour à tous, et bienvenue dans votre journal. Ce soir, la météo reste capricieuse.", 1000,
                    "Des orages sont attendus dans le sud-ouest dès demain matin.", 20000)
    cfg = StreamConfig()
    outs = protect(packet.T_K, k_packets(klayer.split_score(sc, cfg.window_ms)), cfg)
    F = 960
    slots = [Slot(j * F, (j + 1) * F, 28 if j < 3 or j >= 15 else 0) for j in range(sc.duration_ms // F + 4)]
    frames, placed = place_slots(outs, slots)
    data = [p for p in placed if p.out.pkt.ptype == packet.T_K]
    late = [p for p in data if p.undelivered]
    # the premise, as the encoder reports it: one K window late, after its time, by ~10 s
    assert [p.out.window_ms for p in late] == [5950] and 9000 <= late[0].arrival_ms - 5950 <= 10000
    # (its group's parity comes after it: the FEC does not bring it back sooner)
    assert all(p.arrival_ms > late[0].arrival_ms for p in placed if p.out.pkt.ptype != packet.T_K)
    offset = 7013                                   # the input's clock started 7 s before the programme
    ev = tmp_path / "events.jsonl"
    eng = Engine(C.load(None, input="udp://127.0.0.1:9", output="none", http="none"), events=EventWriter("file", ev))
    tr = CueTrack()
    e = Epoch(1, tr)
    rep, video_at = default_repeat(25, 1), 0
    held = []                                       # the windows the track keeps, after each frame
    for s, b in zip(slots, frames):
        while clock == "video" and video_at <= s.end_ms:      # the picture carrier's counters, 25 fps
            tr.video_payload(video_at + offset, video_at // 40 // rep, b"", (25, 1))
            video_at += 40
        if b:
            tr.audio_payload(s.end_ms + offset, b, s.start_ms + offset)
            eng._windows(e)
            held.append(sorted(w.t_ms for w in tr.windows.values()))
    shown = [x["t_ms"] for x in map(json.loads, ev.read_text().splitlines()) if x["event"] == "window"]
    assert tr.clock_source == ("video" if clock == "video" else "audio")
    assert tr.prog_ms(0) == -offset if clock == "video" else abs(tr.prog_ms(0) + offset) <= 20
    assert tr.stale == 1
    assert eng.m.registry.get_sample_value("cuecast_key_windows_stale_total") == 1
    assert 5950 not in shown and shown == [p.out.window_ms for p in data if p is not late[0]]
    assert all(5950 not in h for h in held)         # never among the windows the cuer is drawn from


def test_while_the_cuer_is_not_wanted_k_windows_do_not_resynthesize_in_the_feeding_thread(stream):
    """Passed through (``eager`` False): the audio carrier's thread only decodes; the cuer is brought up
    to date when it is asked for (half that thread's CPU on an eighth of a core went to resynthesis)."""
    from codec.cuer import models
    from codec.synth import Synthesizer
    sc, outs = stream
    tr = CueTrack(synthesizer=Synthesizer(models.load()))
    tr.eager = lambda: False
    for t, b in _frames(outs):
        tr.audio_payload(t, b)
    assert tr.windows and tr.resyntheses == 0
    k = next(k for k in sc.keys if k.kind != "rest" and k.placement_target_ms > min(tr.windows[u].t_ms for u in tr.windows) + 1000)
    assert tr.cuer_at(k.placement_target_ms)[0] is not None and tr.resyntheses == 1
