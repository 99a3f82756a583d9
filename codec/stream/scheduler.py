"""Look-ahead scheduling: windows -> packets -> send times on a carrier.

input: K windows (``klayer.split_score``) and/or P windows, the stream settings
(``StreamConfig``) and the carrier's capacity (bit/s); output: every packet
(data, FEC parity, MAC) with its send interval, in transmission order.

Rules:
- the data for window time T is fully sent by T - L (``lookahead_ms``;
  default 1000 ms: a decoder's 400 ms plus the 600 ms a gesture may start
  before its sound); packets are sent as late as that allows (so a decoder
  that joins receives current data soon), back to back when the carrier is
  full; what cannot make its deadline is sent as soon as possible and
  counted late;
- FEC: every ``fec_k`` data packets of a layer, ``fec_m`` parity packets,
  sent right after the group's last data packet; with ``interleave`` D > 1
  the packets of D consecutive groups are sent interleaved (packet i of each
  group in turn) so that a burst hits each group at most once per D packets;
- MAC: with a key, the group's tag rides in each of its parity packets (or,
  without FEC, in one MAC packet after the group).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

from . import klayer, packet
from .packet import Packet


@dataclass(frozen=True)
class StreamConfig:
    window_ms: int = klayer.DEFAULT_WINDOW_MS
    lookahead_ms: int = 1000
    fec_k: int = 8
    fec_m: int = 2
    interleave: int = 1
    mac_key: bytes | None = None


@dataclass
class Out:
    """One packet on its way out."""
    pkt: Packet
    data: bytes
    layer: int            #: the layer it belongs to (a parity/MAC packet: the layer it covers)
    window_ms: int        #: programme time of its window (parity/MAC: of the group's last window)
    deadline_ms: int
    group: int = -1
    start_ms: int = 0
    end_ms: int = 0

    @property
    def late(self) -> bool:
        return self.end_ms > self.deadline_ms


def k_packets(windows: Sequence[klayer.KWindow], tabs=None) -> list[tuple[Packet, int]]:
    """K windows -> (packet, window time ms), sequence numbers from 0."""
    out = []
    for i, w in enumerate(windows):
        payload = klayer.encode(w, tabs)
        flags = klayer.TIMING_CODES.index(w.timing)
        out.append((Packet(packet.T_K, i % packet.SEQ_MOD, packet.time_field(w.t_ms), payload, flags), w.t_ms))
    return out


def protect(layer: int, pkts: Sequence[tuple[Packet, int]], cfg: StreamConfig) -> list[Out]:
    """Data packets of one layer -> data + parity + MAC packets in transmission order."""
    L = cfg.lookahead_ms
    groups: list[list[Out]] = []
    for gi in range(0, len(pkts), cfg.fec_k):
        grp = []
        for p, t in pkts[gi:gi + cfg.fec_k]:
            grp.append(Out(p, p.to_bytes(), layer, t, t - L, gi // cfg.fec_k))
        groups.append(grp)
    extras: list[list[Out]] = []
    for g in groups:
        ex = []
        rows = [o.data for o in g]
        last_t = g[-1].window_ms
        tag = packet.mac_tag(cfg.mac_key, rows) if cfg.mac_key else None
        if cfg.fec_m > 0:
            for pp in packet.parity_packets(layer, rows, g[0].pkt.seq, g[0].pkt.time, cfg.fec_m, tag):
                ex.append(Out(pp, pp.to_bytes(), layer, last_t, last_t - L, g[0].group))
        elif cfg.mac_key:
            mp = packet.mac_packet(cfg.mac_key, layer, rows, g[0].pkt.seq, g[0].pkt.time)
            ex.append(Out(mp, mp.to_bytes(), layer, last_t, last_t - L, g[0].group))
        extras.append(ex)
    order: list[Out] = []
    D = max(1, cfg.interleave)
    for b in range(0, len(groups), D):
        blk = groups[b:b + D]
        for i in range(max(len(g) for g in blk)):
            for g in blk:
                if i < len(g):
                    order.append(g[i])
        for ex in extras[b:b + D]:
            order.extend(ex)
    # within a block the deadlines of the interleaved packets are those of the earliest ones
    return order


def schedule(outs: list[Out], rate_bps: float, start_ms: int = 0) -> list[Out]:
    """Send intervals on a carrier of ``rate_bps``, as late as the deadlines allow.

    Transmission order is kept. Backward pass: each packet ends at its deadline
    or when the next one starts, whichever is earlier; forward pass: nothing
    before ``start_ms`` and no overlap (those packets are late).
    """
    if rate_bps <= 0:
        raise ValueError("carrier rate must be positive")
    dur = [int(round(8 * len(o.data) * 1000 / rate_bps)) for o in outs]
    nxt = None
    # a packet's deadline never exceeds a later packet's (keeps the order feasible)
    dl = [o.deadline_ms for o in outs]
    for i in range(len(outs) - 2, -1, -1):
        dl[i] = min(dl[i], dl[i + 1]) if outs[i].pkt.ptype in (packet.T_K, packet.T_P) else dl[i]
    for i in range(len(outs) - 1, -1, -1):
        end = dl[i] if nxt is None else min(dl[i], nxt)
        outs[i].end_ms = end
        outs[i].start_ms = end - dur[i]
        nxt = outs[i].start_ms
    t = start_ms
    for i, o in enumerate(outs):
        if o.start_ms < t:
            o.start_ms = t
            o.end_ms = t + dur[i]
        t = o.end_ms
    return outs


def build(score, cfg: StreamConfig = StreamConfig(), rate_bps: float = 400.0, tabs=None) -> list[Out]:
    """A score -> the scheduled K stream (data, parity, MAC) on one carrier."""
    wins = klayer.split_score(score, cfg.window_ms)
    outs = protect(packet.T_K, k_packets(wins, tabs), cfg)
    return schedule(outs, rate_bps)


def to_bytes(outs: Sequence[Out]) -> bytes:
    """The stream file (.cs): packets back to back in transmission order."""
    return b"".join(o.data for o in outs)


@dataclass
class JoinStats:
    mean_ms: float              #: wall-clock wait from joining to cueing
    p95_ms: float
    max_ms: float
    speech_missed_mean_ms: float  #: speech time left uncued after joining (pauses not counted)
    speech_missed_p95_ms: float
    speech_missed_max_ms: float
    n: int


def join_times(outs: Sequence[Out], speech: Sequence[tuple[int, int]], step_ms: int = 97) -> JoinStats:
    """How long a decoder joining at time tau waits before it cues, over tau in speech.

    It cues from the first window it receives completely (a data packet whose
    sending starts at or after tau), at max(end of receipt, window time) --
    the moment it has data for what is being said. Wall-clock waits that span
    a pause overstate what a viewer misses, so the speech time missed is
    given too.
    """
    import numpy as np
    data = sorted(((o.start_ms, o.end_ms, o.window_ms) for o in outs if o.pkt.ptype in packet.LAYERS))
    starts = np.array([d[0] for d in data])
    ready = np.array([max(d[1], d[2]) for d in data])
    # a later-starting packet can be ready earlier (interleaving): best from each index on
    best = np.minimum.accumulate(ready[::-1])[::-1] if len(ready) else ready
    sp = sorted(speech)
    sa = np.array([a for a, _ in sp])
    sb = np.array([b for _, b in sp])
    cum = np.concatenate([[0], np.cumsum(sb - sa)])

    def speech_before(t):  # speech time in [0, t)
        i = int(np.searchsorted(sa, t, "right"))
        if i == 0:
            return 0.0
        return float(cum[i - 1] + min(t, sb[i - 1]) - sa[i - 1])

    waits, missed = [], []
    for a, b in sp:
        for tau in range(a, b, step_ms):
            i = int(np.searchsorted(starts, tau, "left"))
            if i < len(best):
                waits.append(best[i] - tau)
                missed.append(speech_before(best[i]) - speech_before(tau))
    if not waits:
        return JoinStats(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0)
    w, m = np.array(waits, float), np.array(missed, float)
    return JoinStats(float(w.mean()), float(np.percentile(w, 95)), float(w.max()),
                     float(m.mean()), float(np.percentile(m, 95)), float(m.max()), len(w))


#: P payloads stay below this so that a packet fits a parity row with its MAC tag (2 + 8 + 245 <= 255)
MAX_P_PAYLOAD = packet.MAX_PAYLOAD - 2 - packet.MAC_BYTES - packet.OVERHEAD


def p_packets(track, pcfg) -> list[tuple[Packet, int]]:
    """A parameter track -> (P packet, window time ms), sequence numbers from 0."""
    from . import player
    out = []
    for i, (f0, payload) in enumerate(player.encode_track(track, pcfg, MAX_P_PAYLOAD)):
        t = f0 * 1000 // pcfg.fps
        out.append((Packet(packet.T_P, i % packet.SEQ_MOD, packet.time_field(t), payload, pcfg.source & 3), t))
    return out


def build_all(score, track=None, cfg: StreamConfig = StreamConfig(), pcfg=None,
              rate_bps: float = 400.0, tabs=None) -> list[Out]:
    """K stream of a score, and P stream of a track if given, scheduled together on one carrier
    (merged by deadline, each layer's groups kept whole)."""
    outs = protect(packet.T_K, k_packets(klayer.split_score(score, cfg.window_ms), tabs), cfg)
    if track is not None:
        from .player import PConfig
        pouts = protect(packet.T_P, p_packets(track, pcfg or PConfig()), cfg)
        outs = merge_by_deadline(outs, pouts)
    return schedule(outs, rate_bps)


def merge_by_deadline(a: list[Out], b: list[Out]) -> list[Out]:
    """Two layers' packet lists (each in transmission order) -> one, by deadline, groups kept whole."""
    out, i, j = [], 0, 0
    while i < len(a) or j < len(b):
        if j >= len(b) or (i < len(a) and a[i].deadline_ms <= b[j].deadline_ms):
            out.append(a[i])
            i += 1
        else:
            out.append(b[j])
            j += 1
    return out
