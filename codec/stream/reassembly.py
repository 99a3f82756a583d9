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


@dataclass
class Report:
    packets: int = 0            #: packets (or damaged chunks) pushed
    damaged: int = 0            #: failed to parse (CRC, length, version)
    good: int = 0               #: data packets received intact
    repaired: int = 0           #: data packets restored by the FEC
    repaired_late: int = 0      #: ... of which after their window's time
    lost: int = 0               #: data packets neither received nor restored
    undecodable: int = 0        #: intact packets whose payload did not decode
    duplicates: int = 0
    mac_ok: int = 0             #: MAC groups verified
    mac_failed: int = 0
    mac_unverified: int = 0     #: groups with a packet missing, or no MAC received
    rejected: int = 0           #: data packets dropped for want of a valid MAC (require_mac)
    lost_windows_ms: list[int] = field(default_factory=list)

    def to_json(self) -> dict:
        d = dict(self.__dict__)
        d["lost_windows_ms"] = list(self.lost_windows_ms[:1000])
        return d


class Reassembler:
    """Collects packets of one programme; K layer to a score (P layer: ``codec.stream.player``)."""

    def __init__(self, key: bytes | None = None, require_mac: bool = False, tabs=None):
        self.key = key
        self.require_mac = require_mac and key is not None
        self.tabs = tabs
        self.report = Report()
        self._rows: dict[int, dict[int, tuple[Packet, bytes, bool]]] = {L: {} for L in packet.LAYERS}
        self._parity: dict[tuple[int, int], dict] = {}
        self._mac: dict[tuple[int, int], tuple[int, bytes]] = {}
        self._seq_ref: dict[int, int | None] = {L: None for L in packet.LAYERS}
        self._recv: dict[tuple[int, int], int] = {}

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
            return out
        try:
            if p.ptype == packet.T_PARITY:
                layer, j, m, k, row, tag = packet.parity_info(p)
                u = self._useq(layer, p.seq)
                if tag is not None:
                    self._mac[(layer, u)] = (k, tag)
                g = self._parity.setdefault((layer, u), {"k": k, "m": m, "rows": {}, "recv": recv_ms})
                if g["k"] != k or g["m"] != m:
                    raise StreamError("parity packets of one group disagree")
                g["rows"][j] = row
                if recv_ms is not None:
                    g["recv"] = recv_ms
                return self._try_restore(layer, u, recv_ms)
            if p.ptype == packet.T_MAC:
                layer, k, tag = packet.mac_info(p)
                u = self._useq(layer, p.seq)
                self._mac[(layer, u)] = (k, tag)
        except StreamError:
            self.report.damaged += 1
        return []

    def _try_restore(self, layer: int, first: int, recv_ms: int | None = None) -> list[tuple[int, Packet]]:
        """Restore what the group starting at ``first`` can; restored packets count as received at
        ``recv_ms`` (the arrival that completed the group)."""
        g = self._parity[(layer, first)]
        k, m = g["k"], g["m"]
        rows = self._rows[layer]
        have = {i: rows[first + i][1] for i in range(k) if first + i in rows}
        if len(have) == k or len(have) + len(g["rows"]) < k:
            return []
        try:
            got = packet.restore(have, g["rows"], k, m)
        except StreamError:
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
            for k in [k for k in self._recv if k[0] == layer and k[1] < cut]:
                del self._recv[k]
        return dropped

    # --- output ----------------------------------------------------------------------------
    def _verify_macs(self, layer: int) -> set[int]:
        """Sequence numbers of data packets covered by a valid MAC."""
        ok: set[int] = set()
        rows = self._rows[layer]
        for (L, first), (k, tag) in self._mac.items():
            if L != layer:
                continue
            grp = [rows.get(first + i) for i in range(k)]
            if any(r is None for r in grp):
                self.report.mac_unverified += 1
                continue
            if packet.mac_ok(self.key, [r[1] for r in grp], tag):
                self.report.mac_ok += 1
                ok.update(first + i for i in range(k))
            else:
                self.report.mac_failed += 1
        return ok

    def windows(self, layer: int = packet.T_K) -> list[tuple[int, Packet | None]]:
        """(unwrapped seq, packet or None when lost) from the first to the last seen."""
        rows = self._rows[layer]
        if not rows:
            return []
        self.report.mac_ok = self.report.mac_failed = self.report.mac_unverified = self.report.rejected = 0
        lo, hi = min(rows), max(rows)
        allowed = self._verify_macs(layer) if self.key is not None else None
        out = []
        for s in range(lo, hi + 1):
            r = rows.get(s)
            if r is not None and self.require_mac and s not in allowed:
                self.report.rejected += 1
                r = None
            out.append((s, r[0] if r else None))
        return out

    def k_windows(self) -> list[klayer.KWindow | None]:
        rep = self.report
        rep.lost = rep.undecodable = rep.repaired_late = 0
        rep.lost_windows_ms = []
        out: list[klayer.KWindow | None] = []
        ref = None
        for s, p in self.windows(packet.T_K):
            if p is None:
                rep.lost += 1
                out.append(None)
                if ref is not None:
                    rep.lost_windows_ms.append(ref * packet.TICK_MS)
                continue
            t = p.time if ref is None else packet.unwrap(p.time, ref)
            ref = t
            timing = klayer.TIMING_CODES[p.flags] if p.flags < len(klayer.TIMING_CODES) else None
            if timing is None:
                rep.undecodable += 1
                out.append(None)
                continue
            try:
                w = klayer.decode(p.payload, t * packet.TICK_MS, timing, self.tabs)
            except StreamError:
                rep.undecodable += 1
                out.append(None)
                continue
            rows = self._rows[packet.T_K]
            if rows[s][2] and (packet.T_K, s) in self._recv and self._recv[(packet.T_K, s)] > w.t_ms:
                rep.repaired_late += 1
            out.append(w)
        return out

    def score(self):
        """The K layer's score (phoneme indices and groups renumbered across losses)."""
        return klayer.join_windows(self.k_windows())


def p_track_from(reasm: Reassembler, n_frames: int | None = None, fps: int | None = None):
    """The P layer's track from a Reassembler's packets (lost windows hold the last frame)."""
    from . import player
    wins = []
    ref = None
    for s, p in reasm.windows(packet.T_P):
        if p is None:
            continue
        t = p.time if ref is None else packet.unwrap(p.time, ref)
        ref = t
        try:
            cfg, f0, _ = player.decode_window(p.payload)
        except StreamError:
            reasm.report.undecodable += 1
            continue
        approx = t * packet.TICK_MS * cfg.fps // 1000
        wins.append((approx, p.payload))
    return player.decode_track(wins, n_frames)
