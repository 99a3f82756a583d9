"""Reassembly, the decoder's side: packets -> windows -> score, with a report.

input: packet bytes as the carriers deliver them (in any order, damaged or
missing ones included), optionally with the time each was received; output:
the decoded K windows as they become available (``push`` returns them), the
score (``score()``) and a report: data packets good, repaired by the FEC
(and how many of those too late for their window), lost; MAC groups
verified, failed, unverifiable.

Sequence numbers (mod 256) and programme time (mod 655.36 s) are unwrapped
against the last values seen (or the receive time, when given). A missing
packet costs its own window only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import StreamError
from . import klayer, packet
from .packet import Packet


#: a stream's programme ends at most this long after its last K window (the encoder sends a K packet
#: at least this often, through the programme's end: ``klayer.KEEPALIVE_MS``)
KEEPALIVE_MS = klayer.KEEPALIVE_MS
#: a decoded score or track never runs past the programme's end by more than this: one P window at
#: the lowest frame rate the format has (255 frames at 24 fps = 10.6 s), rounded up
END_MARGIN_MS = 11_000
#: the decoder's chain of windows links each window to one of the last this many received before it
CHAIN_REACH = 64


@dataclass
class Report:
    packets: int = 0            #: packets (or damaged chunks) pushed
    damaged: int = 0            #: failed to parse (CRC, length, version)
    good: int = 0               #: data packets received intact
    repaired: int = 0           #: data packets restored by the FEC
    repaired_late: int = 0      #: ... of which after their window's time
    lost: int = 0               #: K data packets neither received nor restored
    undecodable: int = 0        #: intact packets whose payload did not decode
    #: intact packets that decode but break the decoder's bounds: a time off the programme's clock,
    #: a window overlapping another, a frame rate or model other than the layer's (``rejections``)
    out_of_bounds: int = 0
    duplicates: int = 0
    mac_ok: int = 0             #: MAC groups verified (both layers)
    mac_failed: int = 0
    mac_unverified: int = 0     #: groups with a packet missing, or no MAC received
    mac_rejected: int = 0       #: data packets dropped for want of a valid MAC (require_mac): not lost
    p_windows: int = 0          #: P windows in the decoded track
    p_lost: int = 0             #: P data packets neither received nor restored
    lost_windows_ms: list[int] = field(default_factory=list)
    #: every packet refused after its CRC passed, by the field that refused it ("MAC", "K time",
    #: "P first frame", "K payload", ...: ``docs/stream.md``, Decoder bounds)
    rejections: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> dict:
        d = dict(self.__dict__)
        d["lost_windows_ms"] = list(self.lost_windows_ms[:1000])
        d["rejections"] = dict(sorted(self.rejections.items()))
        return d

    def reject(self, what: str, n: int = 1) -> None:
        self.rejections[what] = self.rejections.get(what, 0) + n


def unwrap_times(fields: list[int]) -> list[int]:
    """Time fields (ticks mod 2^16) in sequence order -> unwrapped ticks: the first as it stands, each
    next nearest the median of the (up to) five before it (one forged time does not move the rest)."""
    out: list[int] = []
    for f in fields:
        if not out:
            out.append(f)
            continue
        recent = sorted(out[-5:])
        out.append(packet.unwrap(f, recent[len(recent) // 2]))
    return out


def longest_chain(items: list, linked, reach: int = CHAIN_REACH) -> set[int]:
    """Indices of the longest run i1 < i2 < ... of ``items`` (in sequence order) in which
    ``linked(items[a], items[b])`` holds for each consecutive pair, b at most ``reach`` after a:
    the windows consistent with each other, whatever a few forged ones say. O(reach * n)."""
    n = len(items)
    best = [1] * n
    prev = [-1] * n
    for b in range(n):
        for a in range(max(0, b - reach), b):
            if best[a] + 1 > best[b] and linked(items[a], items[b]):
                best[b], prev[b] = best[a] + 1, a
    if not n:
        return set()
    i = max(range(n), key=lambda j: (best[j], -j))
    out = set()
    while i >= 0:
        out.add(i)
        i = prev[i]
    return out


@dataclass
class PTrack:
    """The P layer's decoded track: frames (n, 29) at ``fps`` (NaN before its first window), the
    windows placed (first frame, frames) and the programme's end it was bounded by."""
    params: object
    fps: int | None
    windows: list[tuple[int, int]]
    end_frames: int | None


class Reassembler:
    """Collects packets of one programme; K layer to a score, P layer to a track (``p_track``).

    ``end_ms``: the programme's end on its clock when the decoder knows it (a recording's
    duration): no window after it (plus ``END_MARGIN_MS``) is kept. Without it the programme is
    what the K layer says: it ends ``KEEPALIVE_MS`` after its last K window.
    """

    def __init__(self, key: bytes | None = None, require_mac: bool = False, tabs=None,
                 end_ms: int | None = None):
        self.key = key
        self.require_mac = require_mac and key is not None
        self.tabs = tabs
        self.end_ms = end_ms
        self.report = Report()
        self._rows: dict[int, dict[int, tuple[Packet, bytes, bool]]] = {L: {} for L in packet.LAYERS}
        self._parity: dict[tuple[int, int], dict] = {}
        self._mac: dict[tuple[int, int], tuple[int, bytes]] = {}
        self._seq_ref: dict[int, int | None] = {L: None for L in packet.LAYERS}
        self._recv: dict[tuple[int, int], int] = {}
        self._mac_rejected: dict[int, set[int]] = {L: set() for L in packet.LAYERS}
        self._decoded: dict[tuple[int, int, bytes], object] = {}   # (seq, time, payload) -> window or error
        self._k_end_ms: int | None = None       # the K layer's last window kept, ms
        self._undecodable = {L: 0 for L in packet.LAYERS}
        #: MAC groups checked as they complete (a live decoder never asks for ``windows``): result by group
        self._mac_live: dict[tuple[int, int], bool] = {}
        self.mac_live = {L: {"verified": 0, "failed": 0} for L in packet.LAYERS}
        self._out_of_bounds = {L: 0 for L in packet.LAYERS}

    # --- input ---------------------------------------------------------------------------
    def _useq(self, layer: int, seq: int) -> int:
        ref = self._seq_ref[layer]
        u = seq if ref is None else packet.unwrap(seq, ref, packet.SEQ_MOD)
        self._seq_ref[layer] = u if ref is None else max(ref, u)
        return u

    def push(self, data: bytes, recv_ms: int | None = None) -> list[tuple[int, Packet]]:
        """One packet's bytes. Returns the data packets that became available: (unwrapped seq, packet)."""
        self.report.packets += 1
        try:
            p = packet.parse(bytes(data))
        except StreamError:
            self.report.damaged += 1
            return []
        return self._add(p, bytes(data), recv_ms)

    def push_stream(self, data: bytes) -> None:
        """A .cs byte stream (packets back to back, damage skipped)."""
        for _, p in packet.split(data):
            if p is None:
                self.report.packets += 1
                self.report.damaged += 1
            else:
                self.report.packets += 1
                self._add(p, p.to_bytes(), None)

    def _add(self, p: Packet, raw: bytes, recv_ms: int | None) -> list[tuple[int, Packet]]:
        if p.ptype in packet.LAYERS:
            u = self._useq(p.ptype, p.seq)
            rows = self._rows[p.ptype]
            if u in rows:
                self.report.duplicates += 1
                return []
            rows[u] = (p, raw, False)
            self.report.good += 1
            if recv_ms is not None:
                self._recv[(p.ptype, u)] = recv_ms
            out = [(u, p)]
            # parity that came before the rest of its group restores once enough of it is here
            for first in range(u - packet.MAX_GROUP + 1, u + 1):
                g = self._parity.get((p.ptype, first))
                if g is not None and first + g["k"] > u:
                    out += self._try_restore(p.ptype, first, recv_ms)
            self._check_mac_live(p.ptype, [s for s, _ in out])
            return out
        try:
            if p.ptype == packet.T_PARITY:
                layer, j, m, k, row, tag = packet.parity_info(p)
                u = self._useq(layer, p.seq)
                if (layer, u) not in self._parity:
                    self._no_overlap(layer, u, k)
                g = self._parity.setdefault((layer, u), {"k": k, "m": m, "rows": {}, "recv": recv_ms, "tried": 0})
                if g["k"] != k or g["m"] != m:
                    raise StreamError(f"parity packets of group {u} disagree: {g['k']} + {g['m']} and {k} + {m}",
                                      field="parity group")
                if tag is not None:
                    self._mac[(layer, u)] = (k, tag)
                g["rows"][j] = row
                if recv_ms is not None:
                    g["recv"] = recv_ms
                got = self._try_restore(layer, u, recv_ms)
                self._check_mac_live(layer, [u] + [s for s, _ in got])
                return got
            if p.ptype == packet.T_MAC:
                layer, k, tag = packet.mac_info(p)
                u = self._useq(layer, p.seq)
                self._mac[(layer, u)] = (k, tag)
                self._check_mac_live(layer, [u])
        except StreamError as e:
            self.report.damaged += 1
            if e.field:
                self.report.reject(e.field)
        return []

    def _check_mac_live(self, layer: int, seqs: list[int]) -> None:
        """Verify, once, every MAC group that the data packets ``seqs`` (or a tag for a group starting
        there) complete: ``mac_live`` counts them as they come (``windows`` recounts everything)."""
        if self.key is None or not seqs:
            return
        rows = self._rows[layer]
        for first in range(min(seqs) - packet.MAX_GROUP + 1, max(seqs) + 1):
            m = self._mac.get((layer, first))
            if m is None or (layer, first) in self._mac_live:
                continue
            k, tag = m
            grp = [rows.get(first + i) for i in range(k)]
            if any(r is None for r in grp):
                continue
            ok = packet.mac_ok(self.key, [r[1] for r in grp], tag)
            self._mac_live[(layer, first)] = ok
            self.mac_live[layer]["verified" if ok else "failed"] += 1

    def _no_overlap(self, layer: int, first: int, k: int) -> None:
        """A new FEC group may not share a data packet with one already held (the encoder's groups
        are consecutive and disjoint): each data packet then completes at most one group, and a
        packet's arrival costs at most one restoration."""
        for f in range(first - packet.MAX_GROUP + 1, first + k):
            g = self._parity.get((layer, f))
            if g is not None and f < first + k and first < f + g["k"]:
                raise StreamError(f"FEC group {first} of {k} packets overlaps group {f} of {g['k']}",
                                  field="parity group")

    def _try_restore(self, layer: int, first: int, recv_ms: int | None = None) -> list[tuple[int, Packet]]:
        """Restore what the group starting at ``first`` can; restored packets count as received at
        ``recv_ms`` (the arrival that completed the group). A group is tried again only with more of
        it in than at its last failed try (at most k + m tries: bounded time per packet)."""
        g = self._parity[(layer, first)]
        k, m = g["k"], g["m"]
        rows = self._rows[layer]
        have = {i: rows[first + i][1] for i in range(k) if first + i in rows}
        n_in = len(have) + len(g["rows"])
        if len(have) == k or n_in < k or n_in <= g["tried"]:
            return []
        try:
            got = packet.restore(have, g["rows"], k, m)
        except StreamError:
            g["tried"] = n_in
            return []
        out = []
        for i, raw in got.items():
            try:
                p = packet.parse(raw)
            except StreamError:
                continue
            if p.ptype != layer:
                continue
            rows[first + i] = (p, raw, True)
            self.report.repaired += 1
            if recv_ms is not None or g["recv"] is not None:
                self._recv[(layer, first + i)] = recv_ms if recv_ms is not None else g["recv"]
            out.append((first + i, p))
        if len(out) < len(got):
            g["tried"] = n_in
        return out

    def restored(self, layer: int, useq: int) -> bool:
        """Was data packet ``useq`` (unwrapped, as ``push`` returns it) restored by the FEC rather than
        received? A restored packet's arrival says nothing of the look-ahead (it comes with the
        packet that completed its group): a decoder estimating programme time from arrivals skips it."""
        r = self._rows.get(layer, {}).get(useq)
        return bool(r is not None and r[2])

    def prune(self, keep: int, above: int | None = None) -> int:
        """Forget what a live decoder no longer needs; returns the data packets forgotten.

        Per layer, once more than ``above`` (default ``2 * keep``) data packets
        are held, only the newest ``keep`` (by sequence number) are kept, with
        the parity and MAC groups that may still cover them (groups starting
        up to ``packet.MAX_GROUP`` before the oldest kept) and their receive
        times. The report's running counts are unchanged; ``windows`` and
        ``k_windows`` then start at the oldest packet kept. The hysteresis
        (``above`` > ``keep``) keeps the cost per pushed packet flat.
        """
        if keep < 1:
            raise ValueError("prune must keep at least one packet per layer")
        above = 2 * keep if above is None else max(above, keep)
        dropped = 0
        for layer, rows in self._rows.items():
            if len(rows) <= above:
                continue
            cut = sorted(rows)[-keep]
            for s in [s for s in rows if s < cut]:
                del rows[s]
                dropped += 1
            for k in [k for k in self._parity if k[0] == layer and k[1] < cut - packet.MAX_GROUP]:
                del self._parity[k]
            for k in [k for k in self._mac if k[0] == layer and k[1] < cut - packet.MAX_GROUP]:
                del self._mac[k]
            for k in [k for k in self._mac_live if k[0] == layer and k[1] < cut - packet.MAX_GROUP]:
                del self._mac_live[k]
            for k in [k for k in self._recv if k[0] == layer and k[1] < cut]:
                del self._recv[k]
            self._mac_rejected[layer] = {s for s in self._mac_rejected[layer] if s >= cut}
        if dropped:
            self._decoded.clear()
        return dropped

    # --- output ----------------------------------------------------------------------------
    def _verify_macs(self) -> dict[int, set[int]]:
        """Per layer, the sequence numbers of data packets covered by a valid MAC; the report's MAC
        counts are those of both layers."""
        ok: dict[int, set[int]] = {L: set() for L in packet.LAYERS}
        rep = self.report
        rep.mac_ok = rep.mac_failed = rep.mac_unverified = 0
        for (L, first), (k, tag) in self._mac.items():
            rows = self._rows[L]
            grp = [rows.get(first + i) for i in range(k)]
            if any(r is None for r in grp):
                rep.mac_unverified += 1
            elif packet.mac_ok(self.key, [r[1] for r in grp], tag):
                rep.mac_ok += 1
                ok[L].update(first + i for i in range(k))
            else:
                rep.mac_failed += 1
        return ok

    def windows(self, layer: int = packet.T_K) -> list[tuple[int, Packet | None]]:
        """(unwrapped seq, packet or None when lost or refused for its MAC) from the first to the last
        seen; ``mac_rejected(layer)`` tells the refused ones."""
        rows = self._rows[layer]
        allowed = self._verify_macs() if self.key is not None else None
        if self.require_mac:
            for L in packet.LAYERS:
                self._mac_rejected[L] = {s for s in self._rows[L] if s not in allowed[L]}
            self.report.mac_rejected = sum(len(v) for v in self._mac_rejected.values())
            self.report.rejections.pop("MAC", None)
            if self.report.mac_rejected:
                self.report.rejections["MAC"] = self.report.mac_rejected
        if not rows:
            return []
        refused = self._mac_rejected[layer]
        lo, hi = min(rows), max(rows)
        out = []
        for s in range(lo, hi + 1):
            r = rows.get(s)
            out.append((s, r[0] if r is not None and s not in refused else None))
        return out

    def held(self, layer: int) -> int:
        """Data packets of the layer held (received or restored), whether they decode or not."""
        return len(self._rows[layer])

    def mac_rejected(self, layer: int) -> set[int]:
        """Sequence numbers of the layer's data packets refused for want of a valid MAC."""
        return set(self._mac_rejected[layer])

    def _decode_k(self, s: int, t: int, p: Packet):
        key = (s, t, p.payload)
        if key not in self._decoded:
            timing = klayer.TIMING_CODES[p.flags] if p.flags < len(klayer.TIMING_CODES) else None
            try:
                if timing is None:
                    raise StreamError(f"K packet {s}: phasing model code {p.flags} is reserved", field="K flags")
                self._decoded[key] = klayer.decode(p.payload, t * packet.TICK_MS, timing, self.tabs)
            except StreamError as e:
                self._decoded[key] = e
        return self._decoded[key]

    def _counts_reset(self, layer: int) -> None:
        rep = self.report
        pre = "K " if layer == packet.T_K else "P "
        for k in [k for k in rep.rejections if k.startswith(pre)]:
            del rep.rejections[k]
        if layer == packet.T_K:
            rep.lost = rep.repaired_late = 0
            rep.lost_windows_ms = []
        else:
            rep.p_lost = rep.p_windows = 0
        self._undecodable[layer] = self._out_of_bounds[layer] = 0

    def _counts_total(self) -> None:
        self.report.undecodable = sum(self._undecodable.values())
        self.report.out_of_bounds = sum(self._out_of_bounds.values())

    def _refuse(self, layer: int, e: StreamError, decodable: bool) -> None:
        name = e.field or ("K payload" if layer == packet.T_K else "P payload")
        self.report.reject(name)
        if decodable:
            self._out_of_bounds[layer] += 1
        else:
            self._undecodable[layer] += 1

    def _end_ticks(self) -> int | None:
        """The last window time (ticks) a window may have: the programme's end plus the margin."""
        if self.end_ms is None:
            return None
        return (self.end_ms + END_MARGIN_MS) // packet.TICK_MS

    def k_windows(self) -> list[klayer.KWindow | None]:
        """The K windows in sequence order (None: lost, refused for its MAC, or refused by a bound).

        Times are unwrapped (``unwrap_times``), then the windows kept are the longest chain whose
        times never go back and advance at most ``KEEPALIVE_MS`` per sequence number (the encoder
        sends a K window at least that often), none after the programme's end when it is known;
        the others are refused ("K time"), as are windows that break a bound of their own
        (``klayer.check_span``)."""
        wins = self.windows(packet.T_K)
        self._counts_reset(packet.T_K)
        rep = self.report
        recv = [(s, p) for s, p in wins if p is not None]
        ticks = unwrap_times([p.time for _, p in recv])
        cand = []
        end = self._end_ticks()
        for (s, p), t in zip(recv, ticks):
            if t < 0 or (end is not None and t > end):
                self._refuse(packet.T_K, StreamError(f"K packet {s} at {t * packet.TICK_MS} ms: off the "
                                                     f"programme's clock", field="K time"), True)
                continue
            w = self._decode_k(s, t, p)
            if isinstance(w, StreamError):
                self._refuse(packet.T_K, w, w.field is not None and w.field != "K flags")
                continue
            cand.append((s, t, w))
        step = KEEPALIVE_MS // packet.TICK_MS
        keep = longest_chain(cand, lambda a, b: 0 <= b[1] - a[1] <= (b[0] - a[0]) * step)
        for i, _c in enumerate(cand):
            if i not in keep:
                self._refuse(packet.T_K, StreamError("K time off the stream's clock", field="K time"), True)
        by_seq = {cand[i][0]: cand[i][2] for i in keep}
        self._k_end_ms = max((w.t_ms for w in by_seq.values()), default=None)
        refused = self._mac_rejected[packet.T_K]
        out: list[klayer.KWindow | None] = []
        ref = None
        rows = self._rows[packet.T_K]
        for s, p in wins:
            w = by_seq.get(s)
            if w is not None:
                ref = w.t_ms
                if rows[s][2] and (packet.T_K, s) in self._recv and self._recv[(packet.T_K, s)] > w.t_ms:
                    rep.repaired_late += 1
            elif p is None and s not in refused:
                rep.lost += 1
                if ref is not None:
                    rep.lost_windows_ms.append(ref)
            out.append(w)
        self._counts_total()
        return out

    def score(self):
        """The K layer's score (phoneme indices and groups renumbered across losses)."""
        return klayer.join_windows(self.k_windows())

    def programme_end_ms(self) -> int | None:
        """The programme's end as this decoder knows it: ``end_ms``, else the K layer's last window
        kept plus ``KEEPALIVE_MS`` (None without either)."""
        if self.end_ms is not None:
            return self.end_ms
        if self._k_end_ms is None and self._rows[packet.T_K]:
            self.k_windows()
        return None if self._k_end_ms is None else self._k_end_ms + KEEPALIVE_MS

    def p_track(self, n_frames: int | None = None, end_ms: int | None = None) -> PTrack:
        """The P layer's track: its windows decoded, refused when they break a bound (the payload's,
        a frame rate or model other than the layer's, a first frame before the programme, windows
        that overlap or jump further than their lost neighbours could fill, frames after the
        programme's end), placed, and lost windows holding the last frame.

        ``end_ms``: the programme's end (default ``programme_end_ms()``); the track never runs past
        it by more than ``END_MARGIN_MS``; ``n_frames`` cuts or extends it to that length."""
        from . import player
        end_ms = self.programme_end_ms() if end_ms is None else end_ms
        wins = self.windows(packet.T_P)
        self._counts_reset(packet.T_P)
        L = packet.T_P
        recv = [(s, p) for s, p in wins if p is not None]
        ticks = unwrap_times([p.time for _, p in recv])
        dec = []
        for (s, p), t in zip(recv, ticks):
            try:
                cfg, f0, y = player.decode_window(p.payload)
            except StreamError as e:
                self._refuse(L, e, False)
                continue
            dec.append((s, t, cfg, f0, y))
        # the layer's frame rate and model: those of most of its windows
        modes = {}
        for d in dec:
            modes[(d[2].fps, d[2].model_version)] = modes.get((d[2].fps, d[2].model_version), 0) + 1
        fps, mv = max(modes, key=lambda m: (modes[m], -m[0])) if modes else (None, None)
        end_f = None if end_ms is None or fps is None else (end_ms + END_MARGIN_MS) * fps // 1000
        cand = []
        for s, t, cfg, f0, y in dec:
            first = player.unwrap_frame(f0, t * packet.TICK_MS * cfg.fps // 1000)
            what = ("P fps" if cfg.fps != fps else "P model version" if cfg.model_version != mv else
                    "P first frame" if first < 0 else "P time" if end_f is not None and first >= end_f else None)
            if what:
                self._refuse(L, StreamError(f"P packet {s}: {what} out of bounds", field=what), True)
                continue
            cand.append((s, first, first + len(y), y))
        mx = player.MAX_WINDOW_FRAMES
        keep = longest_chain(cand, lambda a, b: b[0] - a[0] - 1 <= b[1] - a[2] <= (b[0] - a[0] - 1) * mx)
        parts = []
        for i, (s, first, _last, y) in enumerate(cand):
            if i in keep:
                parts.append((first, y))
            else:
                self._refuse(L, StreamError(f"P packet {s}: overlaps or jumps", field="P first frame"), True)
        refused = self._mac_rejected[L]
        self.report.p_lost = sum(1 for s, p in wins if p is None and s not in refused)
        self.report.p_windows = len(parts)
        self._counts_total()
        n = n_frames
        if n is None:
            n = max((a + len(y) for a, y in parts), default=0)
            if end_f is not None:
                n = min(n, end_f)
        return PTrack(player.place_windows(parts, n), fps, [(a, len(y)) for a, y in parts], end_f)


def p_track_from(reasm: Reassembler, n_frames: int | None = None, fps: int | None = None):
    """The P layer's track from a Reassembler's packets (lost windows hold the last frame)."""
    return reasm.p_track(n_frames).params
