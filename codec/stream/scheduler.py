"""Look-ahead scheduling: windows -> packets -> send times on a carrier.

input: K windows (``klayer.split_score``) and/or P windows, the stream settings
(``StreamConfig``) and the carrier's capacity (bit/s, or slots of bytes);
output: every packet (data, FEC parity, MAC, repeated K copies) with its
deadline and send interval (``schedule``) or slot (``place_slots``), in
transmission order.

Rules (``docs/stream.md``, Scheduling):
- the data for window time T is fully sent by T - L (``lookahead_ms``;
  default 1000 ms: a decoder's 400 ms plus the 600 ms a gesture may start
  before its sound); packets are sent as late as that allows (so a decoder
  that joins receives current data soon), back to back when the carrier is
  full; what cannot make its deadline is sent as soon as possible and
  counted late;
- FEC: every ``fec_k`` data packets of a layer, ``fec_m`` parity packets;
  with ``interleave`` D > 1 the data of D consecutive groups is sent
  interleaved (packet i of each group in turn). Parity is spread over the
  next block's data (default ``parity_spread``; else right after its block);
  with ``repair_lead_ms`` R a block's data and parity are all due by its first
  window's time - R, so that every restoration is in time for a live decoder;
- ``repeat_lead_ms`` R: every K data packet is sent again, due R before its
  window (data for now for a decoder tuning in, an in-time repair);
  ``place_slots(..., repeat_lead_ms=R)`` instead fits such copies into the
  bytes a slotted carrier leaves free, never moving another packet;
- MAC: with a key, the group's tag rides in each of its parity packets (or,
  without FEC, in one MAC packet after the group).
"""

from __future__ import annotations

from dataclasses import dataclass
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
    #: None: a group's parity follows its last data packet (due with it). An int R: every repair is
    #: due R ms before the window it repairs: a group's parity, and its data packets after the first,
    #: by its first window's time - R (so the FEC restores any of them in time)
    repair_lead_ms: int | None = None
    #: K data packets sent a second time, due this long before their window (None: once): the
    #: data a joining decoder needs for now, and an in-time repair of a lost first copy
    repeat_lead_ms: int | None = None
    #: parity packets spread over the next group's span instead of sent back to back after their group
    #: (a burst of parity pushes the data before it early, which a joining decoder waits out)
    parity_spread: bool = True

    @property
    def min_lead_ms(self) -> int:
        """Every packet that makes a K window available is due at least this long before the
        window's time (what a decoder may assume of arrivals to estimate programme time)."""
        leads = [self.lookahead_ms] + [x for x in (self.repair_lead_ms, self.repeat_lead_ms) if x is not None]
        return min(leads)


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
    repeat: bool = False  #: the second copy of a data packet (``repeat_lead_ms``)

    @property
    def late(self) -> bool:
        return self.end_ms > self.deadline_ms


#: data payloads stay below this so that a packet fits a parity row with its MAC tag (2 + 8 + 245 <= 255)
MAX_DATA_PAYLOAD = packet.MAX_PAYLOAD - 2 - packet.MAC_BYTES - packet.OVERHEAD


def k_packets(windows: Sequence[klayer.KWindow], tabs=None,
              max_payload: int = MAX_DATA_PAYLOAD) -> list[tuple[Packet, int]]:
    """K windows -> (packet, window time ms), sequence numbers from 0. A window whose payload is over
    ``max_payload`` is split (``klayer.split_window``) until every part fits; StreamError (with the
    window's time, ``at_ms``) for a window that cannot be carried."""
    from ..errors import StreamError
    out = []
    todo = list(windows)[::-1]
    while todo:
        w = todo.pop()
        try:
            payload = klayer.encode(w, tabs)
        except StreamError as e:
            raise StreamError(f"the key window at {w.t_ms} ms: {e}", field=e.field, at_ms=w.t_ms) from None
        if len(payload) > max_payload:
            parts = klayer.split_window(w)
            if parts is None:
                raise StreamError(f"the key window at {w.t_ms} ms ({len(w.keys)} key(s) and {len(w.events)} "
                                  f"event(s) in one) needs {len(payload)} bytes, over a packet's {max_payload}",
                                  at_ms=w.t_ms)
            todo += parts[::-1]
            continue
        flags = klayer.TIMING_CODES.index(w.timing)
        out.append((Packet(packet.T_K, len(out) % packet.SEQ_MOD, packet.time_field(w.t_ms), payload, flags), w.t_ms))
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
    D = max(1, cfg.interleave)
    data: list[Out] = []
    for b in range(0, len(groups), D):
        blk = groups[b:b + D]
        for i in range(max(len(g) for g in blk)):
            for g in blk:
                if i < len(g):
                    data.append(g[i])
    if cfg.repair_lead_ms is not None:
        # every packet of an interleaved block of groups, parity included, due by the block's first
        # window's time - R: any packet the code can restore is restored by then
        R = cfg.repair_lead_ms
        for b in range(0, len(groups), D):
            t0 = min(g[0].window_ms for g in groups[b:b + D]) - R
            for o in [o for g in groups[b:b + D] for o in g] + [o for ex in extras[b:b + D] for o in ex]:
                o.deadline_ms = min(o.deadline_ms, t0)
    elif cfg.parity_spread:
        # parity j of m due at (j+1)/(m+1) of the way through the next block's span, so that it rides
        # between the next block's data instead of in one burst right after its own
        for b in range(0, len(groups), D):
            blk = groups[b:b + D]
            t_last = max(g[-1].window_ms for g in blk)
            span = max(1, t_last - min(g[0].window_ms for g in blk) + cfg.window_ms)
            ex = [o for e in extras[b:b + D] for o in e]
            for j, o in enumerate(ex):
                o.deadline_ms = t_last - L + (j + 1) * span // (len(ex) + 1)
    more = [o for ex in extras for o in ex]
    if cfg.repeat_lead_ms is not None and layer == packet.T_K:
        more += [Out(o.pkt, o.data, layer, o.window_ms, o.window_ms - cfg.repeat_lead_ms, -1, repeat=True)
                 for o in data]
    if cfg.repair_lead_ms is None and not cfg.parity_spread and cfg.repeat_lead_ms is None:
        # each block's parity (and MAC) right after the block's data, due with its last packet
        order = []
        i = 0
        for b in range(0, len(groups), D):
            n = sum(len(g) for g in groups[b:b + D])
            order.extend(data[i:i + n])
            i += n
            for ex in extras[b:b + D]:
                order.extend(ex)
        return order
    return _merge(data, sorted(more, key=lambda o: o.deadline_ms))


def _merge(data: list[Out], more: list[Out]) -> list[Out]:
    """Data packets in their order, the others (sorted by deadline) each before the first data
    packet due after it (after the data packets due with it)."""
    out, j = [], 0
    for d in data:
        while j < len(more) and more[j].deadline_ms < d.deadline_ms:
            out.append(more[j])
            j += 1
        out.append(d)
    return out + more[j:]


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


# --- a carrier whose capacity comes in slots (the audio modem's frames, the picture's packets) ------

@dataclass
class SlotPlaced:
    """Where one packet went on a slotted carrier."""
    out: Out
    pos: int | None             #: its first byte in the carrier's byte space (None: never sent)
    arrival_ms: int | None      #: end of the slot that carries its last byte
    first_slot: int = -1
    last_slot: int = -1

    @property
    def late(self) -> bool:
        return self.arrival_ms is None or self.arrival_ms > self.out.deadline_ms

    @property
    def undelivered(self) -> bool:
        """Arrives after its window's time (or never)."""
        return self.arrival_ms is None or self.arrival_ms > self.out.window_ms


class _SlotSpace:
    """The carrier's slots as one byte space: its bytes, which are used, and the slot of each position."""

    def __init__(self, slots):
        import numpy as np
        self.cum = [0]
        for sl in slots:
            self.cum.append(self.cum[-1] + int(sl.capacity))
        self.total = self.cum[-1]
        self.ends = [int(sl.end_ms) for sl in slots]
        self.used = np.zeros(self.total, bool)
        self.buf = bytearray(self.total)

    def room_by(self, t: int) -> int:
        """Bytes in the slots that end by ``t``."""
        import bisect
        return self.cum[bisect.bisect_right(self.ends, t)]

    def slot_of(self, position: int) -> int:
        import bisect
        return bisect.bisect_right(self.cum, position) - 1

    def put(self, out: Out, st: int) -> SlotPlaced:
        end = st + len(out.data)
        self.buf[st:end] = out.data
        self.used[st:end] = True
        j0, j1 = self.slot_of(st), self.slot_of(end - 1)
        return SlotPlaced(out, st, self.ends[j1], j0, j1)

    def free_runs(self) -> list[list[int]]:
        """[start, end) of the runs of unused positions, in order."""
        import numpy as np
        free = np.flatnonzero(~self.used)
        if not len(free):
            return []
        cuts = np.flatnonzero(np.diff(free) > 1)
        a = np.concatenate([[free[0]], free[cuts + 1]])
        b = np.concatenate([free[cuts] + 1, [free[-1] + 1]])
        return [[int(x), int(y)] for x, y in zip(a, b)]

    def frames(self) -> list[bytes]:
        """The used bytes of each slot, in order."""
        import numpy as np
        return [bytes(np.frombuffer(bytes(self.buf[a:b]), np.uint8)[self.used[a:b]])
                for a, b in zip(self.cum, self.cum[1:])]


def place_slots(outs: Sequence[Out], slots, repeat_lead_ms: int | None = None,
                gap_slots: int = 1) -> tuple[list[bytes], list[SlotPlaced]]:
    """Packets (transmission order) into slots (``start_ms``, ``end_ms``, ``capacity`` bytes each)
    -> (payload per slot, placements).

    The look-ahead rule of ``encoder.pipeline.place``: backward, each packet ends in the last slot
    that finishes by its deadline and before the next packet starts; forward, no overlap and
    nothing before the first slot. Then, with ``repeat_lead_ms`` R, the **spare** bytes carry a
    second copy of K data packets (a carousel that costs the stream nothing it needs): each copy
    goes into the latest run of free bytes that ends by its window's time − R and starts at least
    ``gap_slots`` whole slots after its first copy's last slot (one burst does not take both);
    windows without such a run get no copy. The payloads are the used bytes of each slot in
    order: copies sit between packets, and a receiver concatenating the payloads reads them as
    packets like any other (a copy is the same bytes; the reassembler keeps the first).
    """
    space = _SlotSpace(slots)
    placed = _place_once(outs, space)
    if repeat_lead_ms is not None and space.total:
        extra = _place_copies(placed, space, repeat_lead_ms, gap_slots, len(slots))
        placed = sorted(placed + extra, key=lambda q: (q.pos is None, q.pos if q.pos is not None else 0))
    return space.frames(), placed


def _place_once(outs: Sequence[Out], space: _SlotSpace) -> list[SlotPlaced]:
    """Each packet once: backward to the latest end its deadline and the next packet allow, then forward."""
    lens = [len(o.data) for o in outs]
    n = len(outs)
    e = [0] * n
    nxt = space.total
    for i in range(n - 1, -1, -1):
        e[i] = min(space.room_by(outs[i].deadline_ms), nxt)
        nxt = e[i] - lens[i]
    placed: list[SlotPlaced] = []
    pos = 0
    for i, o in enumerate(outs):
        st = max(e[i] - lens[i], pos)
        if st + lens[i] > space.total:
            placed.append(SlotPlaced(o, None, None))
            continue
        placed.append(space.put(o, st))
        pos = st + lens[i]
    return placed


def _place_copies(placed: list[SlotPlaced], space: _SlotSpace, repeat_lead_ms: int, gap_slots: int,
                  n_slots: int) -> list[SlotPlaced]:
    """Second copies of the K data packets in the spare bytes, the latest windows first."""
    runs = space.free_runs()
    firsts = [p for p in placed if p.pos is not None and p.out.pkt.ptype == packet.T_K and not p.out.repeat]
    extra: list[SlotPlaced] = []
    for p in sorted(firsts, key=lambda q: -q.out.window_ms):
        ln = len(p.out.data)
        limit = space.room_by(p.out.window_ms - repeat_lead_ms)
        lo = space.cum[min(n_slots, p.last_slot + 1 + gap_slots)]
        for r in range(len(runs) - 1, -1, -1):
            a, b = runs[r]
            if a >= limit:
                continue
            end = min(b, limit)
            if end - max(a, lo) < ln:
                if b <= lo:
                    break
                continue
            st = end - ln
            runs[r:r + 1] = [x for x in ([a, st], [end, b]) if x[1] > x[0]]
            cp = Out(p.out.pkt, p.out.data, p.out.layer, p.out.window_ms,
                     p.out.window_ms - repeat_lead_ms, -1, repeat=True)
            extra.append(space.put(cp, st))
            break
    return extra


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
MAX_P_PAYLOAD = MAX_DATA_PAYLOAD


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
