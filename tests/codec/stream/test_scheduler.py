import random

import pytest

from codec.stream import klayer, packet, reassembly, scheduler


def _speech(score):
    grp = {}
    for p in score.phonemes:
        grp.setdefault(p.group, []).append(p)
    return [(v[0].start_ms, v[-1].end_ms) for v in grp.values()]


def test_data_arrives_a_lookahead_before_its_window(french_score):
    cfg = scheduler.StreamConfig(lookahead_ms=1000)
    outs = scheduler.build(french_score, cfg, rate_bps=4000)
    data = [o for o in outs if o.pkt.ptype == packet.T_K]
    late = [o for o in data if o.end_ms > o.window_ms - 1000]
    # only a window in the first second of programme can be late (nothing is sent before 0)
    assert all(o.window_ms < 1000 + cfg.window_ms for o in late)
    assert all(a.end_ms <= b.start_ms for a, b in zip(outs, outs[1:]))


def test_parity_follows_its_group_and_interleaving_alternates_groups(french_score):
    cfg = scheduler.StreamConfig(fec_k=4, fec_m=1, interleave=2, parity_spread=False)
    outs = scheduler.build(french_score, cfg, rate_bps=4000)
    groups = [o.group for o in outs[:8]]
    assert groups == [0, 1, 0, 1, 0, 1, 0, 1]
    assert outs[8].pkt.ptype == packet.T_PARITY


def test_spread_parity_rides_between_the_next_blocks_data(french_score):
    cfg = scheduler.StreamConfig(fec_k=4, fec_m=2, interleave=2)
    assert cfg.parity_spread
    outs = scheduler.build(french_score, cfg, rate_bps=4000)
    data = [o for o in outs if o.pkt.ptype == packet.T_K]
    assert [o.group for o in data[:8]] == [0, 1, 0, 1, 0, 1, 0, 1]      # interleaving kept
    pos = {id(o): i for i, o in enumerate(outs)}
    for gi in (0, 1):
        par = [o for o in outs if o.pkt.ptype == packet.T_PARITY and o.group == gi]
        assert len(par) == 2
        nxt = [pos[id(o)] for o in data if o.group in (2, 3)]
        # after its own block, among the next block's data, and not back to back
        assert all(min(nxt) < pos[id(p)] < max(nxt) for p in par), (par, nxt)
    blocks = {}
    for o in outs:
        if o.pkt.ptype == packet.T_PARITY:
            blocks.setdefault(o.group // 2, []).append(pos[id(o)])
    assert all(max(v) - min(v) > 1 for v in blocks.values() if len(v) == 4)


def _restore_times(outs, drop):
    """Reassemble in arrival order: unwrapped seq -> when its window became available."""
    r = reassembly.Reassembler()
    got = {}
    for o in sorted((o for o in outs if not drop(o)), key=lambda o: o.end_ms):
        for u, _ in r.push(o.data, o.end_ms):
            got.setdefault(u, o.end_ms)
    return r, got


def test_with_a_repair_lead_every_restoration_is_in_time(french_score):
    cfg = scheduler.StreamConfig(window_ms=1250, lookahead_ms=3000, fec_k=3, fec_m=1, repair_lead_ms=200)
    outs = scheduler.build(french_score, cfg, rate_bps=400)
    data = [o for o in outs if o.pkt.ptype == packet.T_K]
    first = {}
    for o in data:
        first[o.group] = min(first.get(o.group, o.window_ms), o.window_ms)
    assert all(o.deadline_ms <= first[o.group] - 200 for o in outs if o.group >= 0)
    rnd = random.Random(4)
    # one data packet of every group lost (the most a 3+1 code restores)
    lost = {}
    for o in data:
        lost.setdefault(o.group, [])
        lost[o.group].append(id(o))
    gone = {rnd.choice(v) for v in lost.values()}
    r, got = _restore_times(outs, lambda o: id(o) in gone)
    r.score()
    assert r.report.lost == 0 and r.report.repaired == len(gone)
    late_by_deadline = sum(o.late for o in outs)
    assert r.report.repaired_late <= late_by_deadline      # only what the carrier could not fit in time
    assert r.report.repaired_late <= len(gone) // 20
    by_seq = {i: o for i, o in enumerate(data)}
    assert all(got[u] <= by_seq[u].window_ms for u in got if not by_seq[u].late)


def test_repeated_k_packets_serve_a_decoder_that_lost_every_first_copy(french_score):
    cfg = scheduler.StreamConfig(fec_m=0, repeat_lead_ms=0)
    assert cfg.min_lead_ms == 0 and scheduler.StreamConfig().min_lead_ms == 1000
    outs = scheduler.build(french_score, cfg, rate_bps=4000)
    data = [o for o in outs if o.pkt.ptype == packet.T_K]
    firsts = [o for o in data if not o.repeat]
    copies = [o for o in data if o.repeat]
    assert len(copies) == len(firsts) and all(c.deadline_ms == c.window_ms for c in copies)
    assert [c.data for c in copies] == [f.data for f in firsts]
    r, got = _restore_times(outs, lambda o: not o.repeat)
    sc = r.score()
    assert r.report.lost == 0 and len(got) == len(firsts)
    assert [klayer._ident(k) for k in sc.keys] == [klayer._ident(k) for k in french_score.keys]
    assert sum(got[i] > f.window_ms for i, f in enumerate(firsts)) <= 2      # the programme's start
    # everything received: every copy is a duplicate
    r2, _ = _restore_times(outs, lambda o: False)
    assert r2.report.duplicates == len(copies)


def test_a_decoder_joining_mid_speech_cues_within_3_s_on_the_video_carrier(french_score):
    outs = scheduler.build(french_score, scheduler.StreamConfig(), rate_bps=4000)
    j = scheduler.join_times(outs, _speech(french_score))
    assert j.n > 100
    assert j.mean_ms <= 3000 and j.speech_missed_p95_ms <= 3000


class _Slot:
    def __init__(self, a, b, c):
        self.start_ms, self.end_ms, self.capacity = a, b, c


def _slots(score, ms, nbytes):
    return [_Slot(i * ms, (i + 1) * ms, nbytes) for i in range(score.duration_ms // ms + 200)]


def test_slotted_placement_meets_deadlines_and_its_frames_read_back(french_score):
    cfg = scheduler.StreamConfig()
    outs = scheduler.protect(packet.T_K, scheduler.k_packets(klayer.split_score(french_score)), cfg)
    slots = _slots(french_score, 960, 28)                       # the audio modem's frames
    frames, placed = scheduler.place_slots(outs, slots)
    assert len(frames) == len(slots) and all(len(f) <= 28 for f in frames)
    assert all(p.arrival_ms is not None for p in placed)
    late = [p for p in placed if p.late]
    assert all(p.out.window_ms < 6000 for p in late)             # only where nothing can be sent earlier
    assert all(slots[p.last_slot].end_ms == p.arrival_ms for p in placed)
    r = reassembly.Reassembler()
    r.push_stream(b"".join(frames))
    sc = r.score()
    assert r.report.lost == 0 and r.report.damaged == 0
    assert [klayer._ident(k) for k in sc.keys] == [klayer._ident(k) for k in french_score.keys]


def test_spare_bytes_carry_k_copies_in_time_without_moving_anything(french_score):
    cfg = scheduler.StreamConfig(window_ms=2000)
    outs = scheduler.protect(packet.T_K, scheduler.k_packets(klayer.split_score(french_score, 2000)), cfg)
    slots = _slots(french_score, 40, 32)                        # a 25 fps picture's packets
    f0, p0 = scheduler.place_slots(outs, slots)
    frames, placed = scheduler.place_slots(outs, slots, repeat_lead_ms=0)
    first = {id(p.out): p for p in placed if not p.out.repeat}
    assert [(p.pos, p.arrival_ms) for p in p0] == [(first[id(p.out)].pos, first[id(p.out)].arrival_ms) for p in p0]
    data = [p for p in placed if p.out.pkt.ptype == packet.T_K and not p.out.repeat]
    copies = [p for p in placed if p.out.repeat]
    assert len(copies) >= 0.9 * len(data)
    by_seq = {(p.out.pkt.seq, p.out.window_ms): p for p in data}
    for c in copies:
        d = by_seq[(c.out.pkt.seq, c.out.window_ms)]
        assert c.out.data == d.out.data and c.arrival_ms <= c.out.window_ms
        assert c.first_slot >= d.last_slot + 2                  # a slot between: one burst takes one copy
    # the payloads read back as one stream: every copy a duplicate, nothing damaged
    r = reassembly.Reassembler()
    r.push_stream(b"".join(frames))
    r.score()
    assert r.report.damaged == 0 and r.report.duplicates == len(copies) and r.report.lost == 0
    # a decoder that lost every first copy still has the copied windows before their time
    r2 = reassembly.Reassembler()
    got = {}
    for p in sorted((p for p in placed if p.out.repeat or p.out.pkt.ptype != packet.T_K), key=lambda p: p.arrival_ms):
        for u, q in r2.push(p.out.data, p.arrival_ms):
            got.setdefault(u, (p.arrival_ms, q))
    assert sum(a <= packet.unwrap(q.time, 0) * packet.TICK_MS for a, q in got.values()) >= 0.9 * len(copies)


def _squeezed(score, ms_per_phoneme: int = 2):
    """The score with its phonemes and keys squeezed to ``ms_per_phoneme`` each: a window of any
    length then holds more than a packet can carry (what the duration model does to cues it has no
    room for)."""
    from codec.score import KeyGesture, PhonemeTime, Score
    t0 = score.phonemes[0].start_ms
    f = lambda t: t0 + (t - t0) * ms_per_phoneme // 70
    ph = [PhonemeTime(p.symbol, f(p.start_ms), max(f(p.start_ms), f(p.end_ms)), p.group) for p in score.phonemes]
    keys = [KeyGesture(**{**k.__dict__, **{n: f(getattr(k, n)) for n in klayer.FIELDS}}) for k in score.keys]
    return Score(timing=score.timing, duration_ms=f(score.duration_ms), phonemes=ph, keys=keys)


@pytest.mark.slow
def test_a_window_over_a_packet_is_split_until_every_part_fits_and_decodes_to_the_same_score(french_score):
    sc = _squeezed(french_score)
    wins = klayer.split_score(sc, 6000)
    assert max(len(klayer.encode(w)) for w in wins) > scheduler.MAX_DATA_PAYLOAD   # the overflow
    pk = scheduler.k_packets(wins)
    assert len(pk) > len(wins) and max(len(p.payload) for p, _ in pk) <= scheduler.MAX_DATA_PAYLOAD
    assert [p.seq for p, _ in pk] == [i % 256 for i in range(len(pk))]
    dec = [klayer.decode(p.payload, t, klayer.TIMING_CODES[p.flags]) for p, t in pk]
    got = klayer.join_windows(dec)
    assert [(p.symbol, p.group) for p in got.phonemes] == [(p.symbol, p.group) for p in sc.phonemes]
    assert [klayer._ident(k) for k in got.keys] == [klayer._ident(k) for k in sc.keys]
    # with FEC and a MAC every packet fits its parity row
    outs = scheduler.protect(packet.T_K, pk, scheduler.StreamConfig(mac_key=b"k" * 16))
    assert all(len(o.data) <= packet.MAX_PACKET for o in outs)


def test_a_window_that_cannot_be_split_is_refused_with_its_time():
    from codec.errors import StreamError
    from codec.score import KeyGesture
    keys = [KeyGesture(1, 1, "C", ["p"] * 8, "", -1, 0, *(1000 + 10 * i,) * 6) for i in range(1)]
    w = klayer.KWindow(1000, keys=keys)
    assert klayer.split_window(w) is None
    with pytest.raises(StreamError) as e:
        scheduler.k_packets([w], max_payload=4)
    assert e.value.at_ms == 1000 and "1000 ms" in str(e.value)
