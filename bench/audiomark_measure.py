"""Per-piece measures of the audio carrier on the held-out-style corpus (``cuecast.material.carrier_corpus``).

    capacity_row(modem, piece)            -> dict: mean bit/s, and per second of speech: min, median
    loss_rows(modem, piece, attacks, seed) -> list[dict]: frames embedded / found / false per attack

A frame is counted found when its payload comes back whole (beacons, frames of no bytes, are
not counted); after a speed or tempo change the payload is what counts, not where it is.
"""

from __future__ import annotations

import numpy as np

from cuecast.material.carrier_corpus import SR, Piece


def slot_bytes(cap) -> list[int]:
    """Bytes each slot of a capacity profile carries (0: none)."""
    if hasattr(cap, "slot_bytes"):
        return list(cap.slot_bytes)
    return [cap.payload_bytes if u else 0 for u in cap.usable]


def speech_seconds(piece: Piece, share: float = 0.5) -> np.ndarray:
    """Whole seconds of the piece that are at least ``share`` speech."""
    m = piece.speech_mask()
    secs = len(m) // SR
    return np.array([s for s in range(secs) if m[s * SR:(s + 1) * SR].mean() >= share], int)


def capacity_row(modem, piece: Piece) -> dict:
    cap = modem.capacity(piece.audio)
    per = np.asarray(cap.per_second_bps)
    sp = speech_seconds(piece)
    sp = sp[sp < len(per)]
    during = per[sp] if len(sp) else np.zeros(1)
    return {"piece": piece.name, "kind": piece.kind, "lufs": piece.lufs, "seconds": round(piece.seconds, 1),
            "mean_bps": round(cap.mean_bps, 1),
            "speech_bps_min": round(float(during.min()), 1), "speech_bps_median": round(float(np.median(during)), 1),
            "speech_bps_mean": round(float(during.mean()), 1),
            "slots": len(cap.slot_starts), "slots_carrying": int(sum(b > 0 for b in slot_bytes(cap)))}


def embed_random(modem, x: np.ndarray, seed: int):
    """x marked with random payloads in every slot that carries bytes, beacons in the others:
    (marked, [(start, payload)])."""
    cap = modem.capacity(x)
    rng = np.random.default_rng(seed)
    frames = [(s, rng.bytes(b)) for s, b in zip(cap.slot_starts, slot_bytes(cap)) if b > 0]
    y = modem.embed_frames(x, modem.with_beacons(cap, frames))
    return y, frames


def loss_rows(modem, piece: Piece, attacks: dict, seed: int = 0, marked=None) -> list[dict]:
    y, frames = marked or embed_random(modem, piece.audio, seed)
    want = {pl for _, pl in frames}
    rows = []
    for name, att in attacks.items():
        z = att(y, SR, np.random.default_rng(seed + 7))
        got = {f.payload for f in modem.detect(z) if f.payload}
        rows.append({"piece": piece.name, "attack": name, "frames": len(want), "found": len(want & got),
                     "loss_pct": round(100 * (1 - len(want & got) / len(want)), 2) if want else None,
                     "false": len(got - want),
                     "bps_delivered": round(8 * sum(len(p) for p in want & got) / piece.seconds, 1)})
    return rows


FIELDS = ("shape_onset_ms", "shape_target_ms", "shape_offset_ms",
          "placement_onset_ms", "placement_target_ms", "placement_offset_ms")


def key_agreement(sent, got, tol_ms: int = 10) -> tuple[float, int, int]:
    """(share of the sent speech keys decoded identically in order with every time within tol_ms,
    keys matched, worst time error ms among the matched)."""
    import difflib
    a = [(k.shape, k.placement, k.kind) for k in sent.keys if k.kind != "rest"]
    ks = [k for k in sent.keys if k.kind != "rest"]
    kg = [k for k in got.keys if k.kind != "rest"]
    b = [(k.shape, k.placement, k.kind) for k in kg]
    sm = difflib.SequenceMatcher(a=a, b=b, autojunk=False)
    good, worst = 0, 0
    for bl in sm.get_matching_blocks():
        for i in range(bl.size):
            x, y = ks[bl.a + i], kg[bl.b + i]
            err = max(abs(getattr(x, f) - getattr(y, f)) for f in FIELDS)
            worst = max(worst, err)
            good += err <= tol_ms
    return good / max(1, len(a)), good, worst
