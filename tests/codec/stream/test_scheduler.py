from codec.stream import packet, scheduler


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
    cfg = scheduler.StreamConfig(fec_k=4, fec_m=1, interleave=2)
    outs = scheduler.build(french_score, cfg, rate_bps=4000)
    groups = [o.group for o in outs[:8]]
    assert groups == [0, 1, 0, 1, 0, 1, 0, 1]
    assert outs[8].pkt.ptype == packet.T_PARITY


def test_a_decoder_joining_mid_speech_cues_within_3_s_on_the_video_carrier(french_score):
    outs = scheduler.build(french_score, scheduler.StreamConfig(), rate_bps=4000)
    j = scheduler.join_times(outs, _speech(french_score))
    assert j.n > 100
    assert j.mean_ms <= 3000 and j.speech_missed_p95_ms <= 3000
