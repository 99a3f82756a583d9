import pytest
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
    assert r.report.mac_ok > 0 and r.report.mac_failed == 0 and r.report.mac_rejected == 0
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


# --- hostile packets: every field checked, every rejection named, memory bounded ---------------

def _p_payload(first_frame: int, n: int = 8, fps: int = 120) -> bytes:
    """A valid P payload of n still frames (generic model) whose first-frame field is ``first_frame``."""
    import numpy as np
    from codec.stream import player
    cfg = player.PConfig(fps=fps, window_frames=n, model_version=0)
    return player.encode_indices(np.zeros((n, player.N_PARAMS), np.int64), cfg, first_frame)


def _k_stream(score, **kw):
    return scheduler.to_bytes(scheduler.build(score, scheduler.StreamConfig(**kw), 4000))


def test_a_p_window_placed_before_the_programme_is_a_named_rejection(french_score):
    # the negp.cs: a K stream plus one valid P packet at time 0 whose first-frame field is 200
    neg = packet.Packet(packet.T_P, 0, 0, _p_payload(200)).to_bytes()
    r = reassembly.Reassembler()
    r.push_stream(_k_stream(french_score) + neg)
    tr = r.p_track()
    assert tr.windows == [] and len(tr.params) == 0
    assert r.report.rejections == {"P first frame": 1} and r.report.out_of_bounds == 1
    assert len(r.score().keys) == len(french_score.keys)


@pytest.mark.slow
def test_p_packets_far_apart_cannot_make_a_track_longer_than_the_programme(french_score):
    import tracemalloc
    # the 60 P packets, each 327 s after the one before (the wrap's half): a 547 MB track
    forged = b"".join(packet.Packet(packet.T_P, i, t, _p_payload(t * 120 // 100 % 256)).to_bytes()
                      for i, t in ((i, i * 32767 % 65536) for i in range(60)))
    r = reassembly.Reassembler()
    r.push_stream(_k_stream(french_score) + forged)
    tracemalloc.start()
    tr = r.p_track()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    end_ms = r.programme_end_ms()
    assert end_ms <= french_score.duration_ms + reassembly.KEEPALIVE_MS
    assert len(tr.params) <= (end_ms + reassembly.END_MARGIN_MS) * 120 // 1000
    assert peak < 20e6
    assert r.report.p_windows == 1 and r.report.rejections["P time"] + \
        r.report.rejections.get("P first frame", 0) == 59


def test_a_track_is_never_longer_than_a_known_programme_end(french_score):
    forged = b"".join(packet.Packet(packet.T_P, i, i * 900, _p_payload(i * 1080 % 256, 255)).to_bytes()
                      for i in range(6))
    r = reassembly.Reassembler(end_ms=20_000)
    r.push_stream(forged)
    tr = r.p_track()
    assert len(tr.params) <= (20_000 + reassembly.END_MARGIN_MS) * 120 // 1000
    assert r.report.rejections.get("P time", 0) >= 1


def test_a_forged_k_window_far_ahead_is_refused_and_the_windows_after_it_kept(french_score):
    outs = scheduler.build(french_score, scheduler.StreamConfig(fec_m=0), 4000)
    ks = [o for o in outs if o.pkt.ptype == packet.T_K]
    mid = ks[len(ks) // 2].pkt
    # a valid K packet (an empty window) in the middle of the sequence, 300 s after its neighbours
    forged = packet.Packet(packet.T_K, (mid.seq + 1) % 256, (mid.time + 30000) % 65536,
                           klayer.encode(klayer.KWindow((mid.time + 30000) * 10)))
    data = b"".join(o.data for o in outs if o.pkt is not ks[len(ks) // 2 + 1].pkt)
    r = reassembly.Reassembler()
    r.push_stream(data.replace(mid.to_bytes(), mid.to_bytes() + forged.to_bytes()))
    sc = r.score()
    assert r.report.rejections == {"K time": 1} and r.report.lost == 0
    assert len(sc.keys) <= len(french_score.keys) and sc.duration_ms <= french_score.duration_ms + 1000
    assert len(sc.keys) > 0.8 * len(french_score.keys)


def test_a_k_window_whose_times_run_past_half_the_wrap_is_refused():
    import pytest
    from codec.errors import StreamError
    from codec.score import PhonemeTime
    w = klayer.KWindow(10_000, phonemes=[PhonemeTime("a", 10_000, 10_000 + 400_000, 0)])
    c = klayer._Enc(klayer.tables())          # the encoder's checks bypassed: a hostile payload
    klayer._code(c, w, 0)
    payload = c.e.finish()
    with pytest.raises(StreamError) as e:
        klayer.decode(payload, 10_000)
    assert e.value.field == "K span"
    with pytest.raises(StreamError):
        klayer.encode(w)                      # the encoder never sends it
    r = reassembly.Reassembler()
    r.push(packet.Packet(packet.T_K, 0, 1000, payload).to_bytes())
    assert r.k_windows() == [None] and r.report.rejections == {"K span": 1} and r.report.lost == 0


def test_a_forged_parity_group_costs_a_bounded_number_of_restorations(french_score, monkeypatch):
    import os as _os
    outs = scheduler.build(french_score, scheduler.StreamConfig(fec_m=0), 4000)
    data = [o.data for o in outs if o.pkt.ptype == packet.T_K][:40]
    calls = []
    real = packet.restore
    monkeypatch.setattr(packet, "restore", lambda *a: calls.append(1) or real(*a))
    r = reassembly.Reassembler()
    # 32 groups of 32 + 8 claimed over the first packets, each with 8 parity rows of noise
    for first in range(32):
        for j in range(8):
            pl = bytes([(0 << 6) | (j << 3) | 7, 32]) + _os.urandom(200)
            r.push(packet.Packet(packet.T_PARITY, first, 0, pl).to_bytes())
    for d in data[1:]:
        r.push(d)
    # groups overlapping one already held are refused: each packet completes at most one group
    assert r.report.rejections == {"parity group": 31 * 8}
    assert len(calls) <= len(data)
    assert r.report.repaired == 0 and r.report.good == len(data) - 1


# --- the MAC: refusals said as such, apart from losses, over both layers ---------------------------

def _kp_stream(score, key):
    import numpy as np
    x = np.cumsum(np.random.default_rng(0).normal(0, 0.05, (score.duration_ms * 120 // 1000, 29)), axis=0)
    from codec.stream import player
    return scheduler.build_all(score, x, scheduler.StreamConfig(mac_key=key),
                               player.PConfig(model_version=0), rate_bps=8000)


@pytest.mark.slow
def test_mac_refusals_are_counted_apart_from_losses_over_both_layers(french_score):
    key = b"0123456789abcdef-broadcaster"
    outs = _kp_stream(french_score, key)
    n_k = sum(o.pkt.ptype == packet.T_K for o in outs)
    n_p = sum(o.pkt.ptype == packet.T_P for o in outs)
    groups = sum(o.pkt.ptype == packet.T_PARITY and o.pkt.payload[0] >> 3 & 7 == 0 for o in outs)
    r, sc = _push(outs, lambda o: True, b"someone else's key", True)
    tr = r.p_track()
    rep = r.report
    assert rep.mac_rejected == n_k + n_p and rep.rejections == {"MAC": n_k + n_p}
    assert rep.lost == 0 and rep.p_lost == 0 and not sc.keys and tr.windows == []
    assert rep.mac_failed == groups and rep.mac_ok == 0           # the groups of both layers
    assert r.mac_rejected(packet.T_P) and r.held(packet.T_P) == n_p
    good, _ = _push(outs, lambda o: True, key, True)
    assert good.p_track().windows and good.report.mac_ok == groups and good.report.mac_rejected == 0


def test_a_live_decoder_counts_the_mac_groups_as_they_complete(french_score):
    from lab.stream import fuzz
    key = b"0123456789abcdef-broadcaster"
    outs = scheduler.build(french_score, scheduler.StreamConfig(mac_key=key), 4000)
    ks = [i for i, o in enumerate(outs) if o.pkt.ptype == packet.T_K]
    bad = bytearray(outs[ks[3]].data)
    bad[6] ^= 0x10                                   # a changed payload with a valid CRC: forged
    r = reassembly.Reassembler(key)
    for i, o in enumerate(outs):
        r.push(fuzz.refresh_crc(bytes(bad)) if i == ks[3] else o.data)
    groups = sum(o.pkt.ptype == packet.T_PARITY and o.pkt.payload[0] >> 3 & 7 == 0 for o in outs)
    assert r.mac_live[packet.T_K] == {"verified": groups - 1, "failed": 1}
    assert r.mac_live[packet.T_P] == {"verified": 0, "failed": 0}
