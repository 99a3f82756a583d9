"""Fuzzing the stream decoder with whole streams: real streams, damaged or with hostile packets.

input: a case -- the bytes of a stream the project's own scheduler built
(``seeds``: K alone, with FEC, with P at 120 and 25 Hz, with a MAC with and
without FEC, interleaved, repeated), changed by one of two fuzzers:

- **byte mutations** (``mutate``, seeded ``random``): bit flips, truncation,
  duplicated, reordered and dropped packets, random bytes, length fields, and
  valid-CRC changes to headers, payloads and parity;
- **hostile packets** (``hostile``, hypothesis): packets whose CRC is valid
  and whose fields take extreme values -- K windows with times far from
  their own, thousands of seconds long, 255 phonemes or keys; P windows of
  any model, rate, first frame and length, coefficients at and past the
  bound; parity and MAC packets claiming any group; headers at the edges of
  the sequence number and the time -- inserted into a real stream.

output: per case (``run``), what each path a decoder takes made of it --
``cuecast stream unpack -o --track-out`` (the Reassembler, score, P track,
the .npz), ``cuecast decode`` (the carriers' timed packets, the recording's
end, the per-layer report) and the daemon (``decoder.serve.cues.CueTrack``
fed frame by frame) -- with the CPU time, the largest allocation (traced
with tracemalloc on the cases asked for) and any exception that is not a
``CuecastError``: an internal error, the bug this hunts. A track or score
longer than the programme plus ``END_MARGIN_MS`` is one too.

Used by ``tests/lab/stream/test_fuzz.py`` (a short run) and
``bench/bench_fuzz.py`` (20,000 cases).
"""

from __future__ import annotations

import io
import json
import random
import time
import tracemalloc
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from codec.errors import CuecastError, StreamError
from lab.stream import fuzz as packet_fuzz
from codec.stream import klayer, packet, player, reassembly, scheduler

MUTATIONS = ("bit flips", "truncation", "duplicated packets", "reordered packets", "dropped packets",
             "random bytes", "length field", "valid-CRC header", "valid-CRC payload", "valid-CRC parity")
#: the key the MAC seeds are signed with (a decoder with it verifies them)
KEY = b"cuecast fuzz: the broadcaster's key"


@dataclass(frozen=True)
class Seed:
    """A real stream: its packets (bytes, in transmission order) and how a decoder reads it."""
    name: str
    packets: tuple[bytes, ...]
    end_ms: int                    #: the programme's duration (a recording's end for the decode path)
    key: bytes | None = None
    require_mac: bool = False


def _track(score, fps: int, seed: int) -> np.ndarray:
    n = max(1, score.duration_ms * fps // 1000)
    return np.cumsum(np.random.default_rng(seed).normal(0, 0.02, (n, player.N_PARAMS)), axis=0)


@lru_cache(maxsize=1)
def seeds() -> tuple[Seed, ...]:
    """Nine real streams of six-second programmes (generated French, the test split)."""
    from lab.stream import corpus
    S = scheduler.StreamConfig
    specs = [("K", S(fec_m=0), None, False), ("K FEC 8+2", S(), None, False),
             ("K+P 120 Hz", S(), (120, 96), False), ("K+P 25 Hz FEC 4+1", S(fec_k=4, fec_m=1), (25, 12), False),
             ("K MAC", S(mac_key=KEY), None, True), ("K MAC no FEC", S(fec_m=0, mac_key=KEY), None, True),
             ("K+P MAC", S(mac_key=KEY), (25, 12), True), ("K interleave 3", S(fec_k=2, fec_m=1, interleave=3),
                                                            None, False),
             ("K repeat attina", S(repeat_lead_ms=0), None, False)]
    out = []
    for i, (name, cfg, p, mac) in enumerate(specs):
        timing = "attina" if "attina" in name else "gibert2005"
        sc = corpus.french_score(6, seed=40 + i, split="test", timing=timing)
        track = pcfg = None
        if p is not None:
            track, pcfg = _track(sc, p[0], i), player.PConfig(fps=p[0], window_frames=p[1])
        outs = scheduler.build_all(sc, track, cfg, pcfg, rate_bps=8000)
        out.append(Seed(name, tuple(o.data for o in outs), sc.duration_ms, KEY if mac else None, mac))
    return tuple(out)


# --- byte mutations --------------------------------------------------------------------------------

def _valid_crc_change(pk: bytearray, rnd: random.Random, lo: int, hi: int) -> bytes:
    for _ in range(rnd.randint(1, 3)):
        if hi > lo:
            i = rnd.randrange(lo, hi)
            pk[i] = rnd.choice((0, 0xFF, pk[i] ^ (1 << rnd.randrange(8)), rnd.randrange(256)))
    return packet_fuzz.refresh_crc(bytes(pk))


def mutate(pkts: list[bytes], kind: str, rnd: random.Random) -> bytes:
    """One byte-level mutation of a stream (its packets, in order) -> the stream's bytes."""
    pk = list(pkts)
    i = rnd.randrange(len(pk))
    if kind == "bit flips":
        data = bytearray(b"".join(pk))
        for _ in range(rnd.randint(1, 24)):
            data[rnd.randrange(len(data))] ^= 1 << rnd.randrange(8)
        return bytes(data)
    if kind == "truncation":
        data = b"".join(pk)
        return data[:rnd.randrange(len(data))] if rnd.random() < 0.5 else data[rnd.randrange(len(data)):]
    if kind == "duplicated packets":
        for _ in range(rnd.randint(1, 8)):
            j = rnd.randrange(len(pk))
            pk.insert(rnd.randrange(len(pk) + 1), pk[j])
    elif kind == "reordered packets":
        if rnd.random() < 0.3:
            rnd.shuffle(pk)
        else:
            for _ in range(rnd.randint(1, 8)):
                a, b = rnd.randrange(len(pk)), rnd.randrange(len(pk))
                pk[a], pk[b] = pk[b], pk[a]
    elif kind == "dropped packets":
        keep = rnd.random()
        pk = [p for p in pk if rnd.random() < keep] or pk[:1]
    elif kind == "random bytes":
        junk = bytes(rnd.randrange(256) for _ in range(rnd.randint(1, 600)))
        if rnd.random() < 0.5:
            pk[i] = junk
        else:
            pk.insert(i, junk)
    elif kind == "length field":
        b = bytearray(pk[i])
        b[4] = rnd.choice((0, 255, (b[4] + rnd.choice((-1, 1))) % 256, rnd.randrange(256)))
        pk[i] = packet_fuzz.refresh_crc(bytes(b)) if rnd.random() < 0.5 else bytes(b)
        if rnd.random() < 0.5 and len(pk[i]) >= packet.OVERHEAD:     # CRC over the bytes the field claims
            body = bytes(b[:min(len(b), packet.HEADER_BYTES + b[4])])
            pk[i] = body + packet_fuzz.fec.crc16(body).to_bytes(2, "big")
    elif kind == "valid-CRC header":
        pk[i] = _valid_crc_change(bytearray(pk[i]), rnd, 0, 4)
    elif kind == "valid-CRC payload":
        pk[i] = _valid_crc_change(bytearray(pk[i]), rnd, packet.HEADER_BYTES, len(pk[i]) - packet.CRC_BYTES)
    elif kind == "valid-CRC parity":
        par = [j for j, p in enumerate(pk) if len(p) > 1 and (p[0] >> 2) & 7 == packet.T_PARITY] or [i]
        j = rnd.choice(par)
        pk[j] = _valid_crc_change(bytearray(pk[j]), rnd, packet.HEADER_BYTES, len(pk[j]) - packet.CRC_BYTES)
    else:
        raise ValueError(f"unknown mutation {kind!r}")
    return b"".join(pk)


def mutated_case(n: int, base_seed: int = 0) -> tuple[Seed, str, bytes]:
    """Case n of the byte-mutation fuzzer (the same every run): (seed stream, mutation, bytes)."""
    rnd = random.Random(base_seed * 1_000_003 + n)
    sd = seeds()[n % len(seeds())]
    kind = MUTATIONS[(n // len(seeds())) % len(MUTATIONS)]
    return sd, kind, mutate(list(sd.packets), kind, rnd)


# --- hostile packets (hypothesis) ------------------------------------------------------------------

def _frame(ptype: int, flags: int, seq: int, t: int, payload: bytes) -> bytes:
    return packet_fuzz.framed(ptype, flags, payload[:packet.MAX_PAYLOAD], seq, t)


#: the extreme values hypothesis picks from: tick counts at the edges of the fields and of the wrap
EXTREME_TICKS = (0, 1, 39, 40, 41, 3276, 32767, 32768, 100_000, (1 << 24) - 2)


def hostile_k_payload(draw, st) -> bytes:
    """A K payload the encoder never sends: times far off, long phonemes, many phonemes, keys or events.

    Hypothesis picks the window's shape and its extreme values; a seeded generator fills the bulk
    (phoneme symbols, durations), so that an example is a few dozen choices, not thousands."""
    from codec.score import EVENT_KINDS, Event, KeyGesture, PhonemeTime
    big = draw(st.sampled_from(EXTREME_TICKS)) * 10
    sign = draw(st.sampled_from([1, -1]))
    T = draw(st.integers(0, 65535)) * 10
    n_ph, n_keys, n_ev = (draw(st.sampled_from(v)) for v in ([0, 1, 3, 60, 255], [0, 1, 8, 255], [0, 1, 16]))
    every = draw(st.sampled_from([1, 7, 1000]))          # which phonemes and keys take the extreme value
    rnd = random.Random(draw(st.integers(0, 2 ** 32 - 1)))
    ph, t, g = [], T + draw(st.sampled_from([0, sign * big])), 0
    for i in range(n_ph):
        g += rnd.choice((0, 0, 0, 1)) + (1000 if i % every == every - 1 else 0)
        d = big if i % every == every - 1 else rnd.choice((10, 50, 390, 400))
        ph.append(PhonemeTime(rnd.choice(klayer.PHONEMES), t, t + d, g))
        t += d
    keys = []
    for i in range(n_keys):
        off = sign * big if i % every == 0 else rnd.randrange(-600, 600)
        times = sorted(T + off + rnd.randrange(0, 400) for _ in range(3))
        keys.append(KeyGesture(rnd.randrange(9), rnd.randrange(6), rnd.choice(klayer.KINDS),
                               [rnd.choice(klayer.PHONEMES)] * rnd.randrange(9), "",
                               draw(st.sampled_from([-1, 0, 3, 254, 10_000])) if i == 0 else rnd.randrange(-1, n_ph + 2),
                               draw(st.sampled_from([0, -5, 10_000])) if i == 0 else rnd.randrange(-2, 3),
                               *times, *times))
    evs = [Event(rnd.choice(EVENT_KINDS), T + sign * big, T + sign * big + big + 10 * rnd.randrange(100), "")
           for _ in range(n_ev)]
    w = klayer.KWindow(T, draw(st.sampled_from(klayer.TIMING_CODES)), ph, keys, evs)
    c = klayer._Enc(klayer.tables())            # the encoder's own checks bypassed
    try:
        klayer._code(c, w, draw(st.integers(0, 1)))
    except (StreamError, ValueError, IndexError, KeyError):
        return rnd.randbytes(rnd.randrange(256))
    return c.e.finish()


def hostile_p_payload(draw, st) -> bytes:
    """A P payload with every header field at any value and coefficients at and past the bound."""
    from codec.stream.arith import Encoder
    e = Encoder()
    e.uniform(draw(st.sampled_from([2, 3, 2, 3, 0, 1, 4, 255])), 256)   # model version + 2 (0, 1: format 1)
    e.uniform(draw(st.integers(0, 7)), len(player.FPS_CODES))
    e.uniform(draw(st.integers(0, player.N_QUALITY - 1)), player.N_QUALITY)
    e.uniform(draw(st.integers(0, 255)), player.FRAME_MOD)
    n = draw(st.sampled_from([1, 2, 96, 254, 255]))
    e.uniform(n - 1, player.MAX_WINDOW_FRAMES)
    q = np.zeros((n, player.N_PARAMS), np.int64)
    v = draw(st.sampled_from([1, -1, 2, 3, player.MAX_COEF, -player.MAX_COEF, player.MAX_COEF + 1, (1 << 24) - 1]))
    rnd = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    k = draw(st.sampled_from([0, 1, 30, 400]))
    q[rnd.integers(0, n, k), rnd.integers(0, player.N_PARAMS, k)] = v * rnd.choice([1, -1], k)
    player._code_coefficients(e, q, player._contexts())
    return e.finish()


def hostile_packet(draw, st, sd: Seed) -> bytes:
    """One valid-CRC packet with extreme fields, placed near the seed stream's sequence numbers or not."""
    real = [packet.parse(p) for p in sd.packets]
    ref = draw(st.sampled_from(real))
    seq = draw(st.sampled_from([ref.seq, (ref.seq + 1) % 256, (ref.seq + 127) % 256, (ref.seq + 128) % 256, 0, 255]))
    t = draw(st.sampled_from([ref.time, (ref.time + 32767) % 65536, (ref.time + 32768) % 65536, 0, 65535,
                              (ref.time + 3000) % 65536]))
    kind = draw(st.sampled_from(["K", "P", "parity", "MAC", "header"]))
    if kind == "K":
        return _frame(packet.T_K, draw(st.sampled_from([0, 1, 0, 1, 2, 3])), seq, t, hostile_k_payload(draw, st))
    if kind == "P":
        return _frame(packet.T_P, draw(st.integers(0, 3)), seq, t, hostile_p_payload(draw, st))
    if kind == "parity":
        b0 = draw(st.integers(0, 255))
        b1 = draw(st.sampled_from([0, 1, 2, 8, 32, 33, 127, 128 | 8, 128 | 32, 255]))
        row = draw(st.sampled_from([b"", bytes(8), bytes(255)])) or draw(st.binary(max_size=253))
        return _frame(packet.T_PARITY, draw(st.integers(0, 3)), seq, t, bytes([b0, b1]) + row)
    if kind == "MAC":
        pl = bytes([draw(st.integers(0, 255)), draw(st.integers(0, 255))]) + draw(st.binary(min_size=0, max_size=12))
        return _frame(packet.T_MAC, 0, seq, t, pl)
    p = ref
    return _frame(draw(st.integers(0, 7)), draw(st.integers(0, 3)), seq, t, p.payload)


def hostile_case(draw, st) -> tuple[Seed, str, bytes]:
    """A seed stream with one to four hostile packets put in (or put in place of its own)."""
    sd = draw(st.sampled_from(seeds()))
    pk = list(sd.packets)
    for _ in range(draw(st.integers(1, 4))):
        h = hostile_packet(draw, st, sd)
        i = draw(st.integers(0, len(pk)))
        if draw(st.booleans()) and i < len(pk):
            pk[i] = h
        else:
            pk.insert(i, h)
    return sd, "hostile packets", b"".join(pk)


# --- running a case through every decoder path -----------------------------------------------------

class InternalError(Exception):
    """A case made a decoder path fail in a way other than a CuecastError, or break a bound."""


@dataclass
class Outcome:
    seed: str
    kind: str
    cpu_s: float = 0.0
    peak_bytes: int | None = None
    error: str | None = None             #: an internal error (None: the case was handled)
    refused: str | None = None           #: a CuecastError a path ended with (a one-line refusal)
    rejections: dict[str, int] = field(default_factory=dict)


def _check_track(params: np.ndarray, fps: int | None, end_ms: int | None, what: str) -> None:
    if end_ms is not None and fps and len(params) > (end_ms + reassembly.END_MARGIN_MS) * fps // 1000 + 1:
        raise InternalError(f"{what}: a track of {len(params)} frames for a programme of {end_ms} ms")


def unpack_path(data: bytes, sd: Seed) -> dict[str, int]:
    """What ``cuecast stream unpack -o score.json --track-out t.npz`` does with the bytes."""
    r = reassembly.Reassembler(sd.key, sd.require_mac)
    r.push_stream(data)
    score = r.score()
    json.dumps(score.to_json())
    end = r.programme_end_ms()
    if end is not None and score.duration_ms > end + reassembly.END_MARGIN_MS + klayer.MAX_SPAN_TICKS * 10:
        raise InternalError(f"unpack: a score of {score.duration_ms} ms for a programme of {end} ms")
    if r.held(packet.T_P):
        tr = r.p_track()
        _check_track(tr.params, tr.fps, end, "unpack")
        if tr.windows:
            np.savez(io.BytesIO(), params=tr.params, fps=tr.fps)
    return r.report.rejections


def decode_path(data: bytes, sd: Seed) -> None:
    """What ``cuecast decode`` does with the packets of an audio carrier (28-byte frames, 0.96 s each)."""
    from decoder import pipeline
    chunks = [(960 * (i // 28 + 1), data[i:i + 28]) for i in range(0, len(data), 28)]
    pk, damaged = pipeline.split_timed(chunks)
    layers = pipeline.reassemble([pipeline.Received("audio", packets=pk, damaged=damaged)], sd.key,
                                 sd.require_mac, sd.end_ms)
    rk, rp = layers[packet.T_K], layers[packet.T_P]
    score = rk.score()
    if score.duration_ms > sd.end_ms + reassembly.END_MARGIN_MS + klayer.MAX_SPAN_TICKS * 10:
        raise InternalError(f"decode: a score of {score.duration_ms} ms for a recording of {sd.end_ms} ms")
    pipeline._layer_report(rk, packet.T_K)
    if rp.held(packet.T_P):
        tr = rp.p_track(end_ms=sd.end_ms)
        _check_track(tr.params, tr.fps, sd.end_ms, "decode")
        pipeline._layer_report(rp, packet.T_P)


def serve_path(data: bytes, sd: Seed) -> None:
    """What the daemon does with an audio carrier's frames as they come."""
    from decoder.serve.cues import CueTrack
    tr = CueTrack(sd.key)
    for i in range(0, len(data), 28):
        tr.audio_payload(960 * (i // 28 + 1), data[i:i + 28], 960 * (i // 28))
        tr.take_new_windows()
    tr.clock_disagreement_ms()


def run(sd: Seed, kind: str, data: bytes, trace: bool = False) -> Outcome:
    """One case through the three paths: CPU time, peak allocation (``trace``), internal error."""
    out = Outcome(sd.name, kind)
    if trace:
        tracemalloc.start()
    t0 = time.process_time()
    try:
        for path in (unpack_path, decode_path, serve_path):
            try:
                got = path(data, sd)
                if got:
                    out.rejections = dict(got)
            except CuecastError as e:
                out.refused = f"{path.__name__}: {e}"
    except Exception as e:                  # noqa: BLE001 -- what the fuzzer hunts
        out.error = f"{type(e).__name__}: {e}"
    out.cpu_s = time.process_time() - t0
    if trace:
        out.peak_bytes = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return out
