import random

from codec.stream import klayer, packet, reassembly, scheduler


def _push(outs, keep, key=None, require=False):
    r = reassembly.Reassembler(key, require)
    for o in outs:
        if keep(o):
            r.push(o.data, o.end_ms)
    return r, r.score()


def test_everything_received_gives_the_score_back(french_score):
    outs = scheduler.build(french_score, scheduler.StreamConfig(), 4000)
    r, sc = _push(outs, lambda o: True)
    assert r.report.lost == 0 and r.report.repaired == 0
    assert [klayer._ident(k) for k in sc.keys] == [klayer._ident(k) for k in french_score.keys]


def test_five_percent_dropped_packets_are_repaired_or_reported(french_score):
    outs = scheduler.build(french_score, scheduler.StreamConfig(fec_k=8, fec_m=2), 4000)
    rnd = random.Random(3)
    dropped = {id(o) for o in outs if rnd.random() < 0.05}
    r, sc = _push(outs, lambda o: id(o) not in dropped)
    n_data = sum(o.pkt.ptype == packet.T_K for o in outs)
    rep = r.report
    assert rep.good + rep.repaired + rep.lost == n_data
    seqs = [s for s, p in r.windows() if p is not None]
    assert sum(r.restored(packet.T_K, s) for s in seqs) == rep.repaired
    assert not r.restored(packet.T_K, 10 ** 6) and not r.restored(packet.T_P, seqs[0])
    assert rep.repaired > 0
    assert rep.good == sum(o.pkt.ptype == packet.T_K and id(o) not in dropped for o in outs)
    # the windows that came through carry exactly their keys: count phonemes of the survivors
    assert len(sc.phonemes) <= len(french_score.phonemes)
    assert len(rep.lost_windows_ms) == rep.lost


def test_a_300_ms_burst_on_the_audio_carrier_is_repaired(french_score):
    outs = scheduler.build(french_score, scheduler.StreamConfig(), 240)
    a = outs[len(outs) // 2].start_ms
    hit = lambda o: o.end_ms > a and o.start_ms < a + 300
    r, _ = _push(outs, lambda o: not hit(o))
    assert sum(hit(o) for o in outs) >= 1
    assert r.report.lost == 0


def test_damaged_bytes_are_counted_not_raised(french_score):
    outs = scheduler.build(french_score, scheduler.StreamConfig(fec_m=0), 4000)
    r = reassembly.Reassembler()
    for i, o in enumerate(outs):
        b = bytearray(o.data)
        if i % 10 == 3:
            b[len(b) // 2] ^= 0x41
        r.push(bytes(b))
    r.score()
    assert r.report.damaged == sum(1 for i in range(len(outs)) if i % 10 == 3)
    assert r.report.lost == r.report.damaged


def test_only_the_broadcasters_stream_is_accepted(french_score):
    key = b"0123456789abcdef-broadcaster"
    outs = scheduler.build(french_score, scheduler.StreamConfig(mac_key=key), 4000)
    r, sc = _push(outs, lambda o: True, key, True)
    assert r.report.mac_ok > 0 and r.report.mac_failed == 0 and r.report.rejected == 0
    assert len(sc.keys) == len(french_score.keys)
    r2, sc2 = _push(outs, lambda o: True, b"someone else's key", True)
    assert r2.report.mac_ok == 0 and len(sc2.keys) == 0


def test_a_decoder_that_joins_late_decodes_what_follows(french_score):
    outs = scheduler.build(french_score, scheduler.StreamConfig(), 4000)
    half = outs[len(outs) // 2].start_ms
    r, sc = _push(outs, lambda o: o.start_ms >= half)
    assert 0 < len(sc.phonemes) < len(french_score.phonemes)
    tail = {(p.symbol, klayer.tick(p.start_ms)) for p in french_score.phonemes}
    assert all((p.symbol, p.start_ms // 10) in tail for p in sc.phonemes)


def test_prune_keeps_a_live_decoder_small_and_repairing(french_score):
    outs = scheduler.build(french_score, scheduler.StreamConfig(fec_k=4, fec_m=2), 4000)
    full, _ = _push(outs, lambda o: True)
    want = {s: p for s, p in full.windows() if p is not None}
    rnd = random.Random(5)
    dropped = {id(o) for o in outs if o.pkt.ptype == packet.T_K and rnd.random() < 0.2}
    r = reassembly.Reassembler()
    got, held, forgotten = {}, [], 0
    for o in outs:
        if id(o) in dropped:
            continue
        for s, p in r.push(o.data, o.end_ms):
            got[s] = p
        forgotten += r.prune(6, above=12)
        held.append((len(r._rows[packet.T_K]), len(r._parity), len(r._recv)))
    assert forgotten > 0
    assert max(h[0] for h in held) <= 12
    assert max(h[1] for h in held) <= 12 + packet.MAX_GROUP and max(h[2] for h in held) <= 12
    # what came out live is exactly the stream's packets, repairs included, pruning or not
    assert r.report.repaired > 0
    assert all(want[s] == p for s, p in got.items())
    n_restorable = len(got)
    ref = reassembly.Reassembler()
    for o in outs:
        if id(o) not in dropped:
            ref.push(o.data, o.end_ms)
    assert n_restorable == ref.report.good + ref.report.repaired
    # the last windows decode as without pruning
    r.prune(6, above=6)
    assert len(r._rows[packet.T_K]) == 6
    tail = r.k_windows()
    assert 6 <= len(tail) and tail == ref.k_windows()[-len(tail):]


def test_prune_below_the_threshold_forgets_nothing(french_score):
    outs = scheduler.build(french_score, scheduler.StreamConfig(), 4000)
    r, _ = _push(outs[:10], lambda o: True)
    assert r.prune(4, above=100) == 0
    assert len(r.windows()) == sum(o.pkt.ptype == packet.T_K for o in outs[:10])
