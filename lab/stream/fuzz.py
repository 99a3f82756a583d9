"""The parser's fuzz target: any bytes through everything a decoder does with a packet.

``one(data)`` parses a packet and decodes its payload (K window, P window,
parity or MAC fields); it must return or raise StreamError -- any other
exception, a hang or an allocation beyond ``MAX_ALLOC`` is a bug. Used by
tests/lab/stream/test_fuzz.py (short) and bench/bench_stream.py (10^6 inputs).
"""

from __future__ import annotations

from functools import lru_cache

from codec import fec
from codec.errors import StreamError
from codec.stream import klayer, packet, player

#: allocation bound per input, checked by the bench with tracemalloc
MAX_ALLOC = 4 << 20


def one(data: bytes) -> None:
    try:
        p = packet.parse(data)
        if p.ptype == packet.T_K:
            if p.flags >= len(klayer.TIMING_CODES):
                raise StreamError("unknown timing")
            w = klayer.decode(p.payload, p.time * packet.TICK_MS, klayer.TIMING_CODES[p.flags])
            w.phonemes and klayer.join_windows([w])
        elif p.ptype == packet.T_P:
            player.decode_window(p.payload)
        elif p.ptype == packet.T_PARITY:
            packet.parity_info(p)
        elif p.ptype == packet.T_MAC:
            packet.mac_info(p)
    except StreamError:
        pass


def framed(ptype: int, flags: int, payload: bytes, seq: int = 0, time: int = 0) -> bytes:
    """A well-formed packet around any payload (valid CRC), bypassing the writer's checks."""
    head = bytes([(packet.FORMAT_VERSION << 5) | ((ptype & 7) << 2) | (flags & 3), seq & 0xFF,
                  (time >> 8) & 0xFF, time & 0xFF, len(payload) & 0xFF])
    body = head + payload[:255]
    return body + fec.crc16(body).to_bytes(2, "big")


def refresh_crc(data: bytes) -> bytes:
    if len(data) < packet.OVERHEAD:
        return data
    body = bytearray(data[:-2])
    body[4] = len(body) - packet.HEADER_BYTES if len(body) - packet.HEADER_BYTES <= 255 else body[4]
    return bytes(body) + fec.crc16(bytes(body)).to_bytes(2, "big")


@lru_cache(maxsize=1)
def seed_packets() -> tuple[bytes, ...]:
    """Real packets of every type to mutate (from a small generated score and track)."""
    import numpy as np
    from codec.keys import Word, keys_for_groups
    from codec.phasing import phase
    from codec.score import PhonemeTime, Score
    from codec.stream import scheduler
    words = [[Word("bonjour", ("b", "ɔ̃", "ʒ", "u", "ʁ")), Word("les", ("l", "e", "z")),
              Word("amis", ("a", "m", "i"))], [Word("merci", ("m", "ɛ", "ʁ", "s", "i"))]]
    ph, t = [], 500
    for g, ws in enumerate(words):
        for w in ws:
            for s in w.phonemes:
                ph.append(PhonemeTime(s, t, t + 70 + 13 * (len(ph) % 4), g))
                t = ph[-1].end_ms
        t += 700
    sc = Score(duration_ms=t, phonemes=ph, keys=phase(keys_for_groups(words), ph))
    x = np.cumsum(np.random.default_rng(0).normal(0, 0.05, (150, player.N_PARAMS)), axis=0)
    outs = scheduler.build_all(sc, x, scheduler.StreamConfig(window_ms=500, fec_k=2, fec_m=1,
                                                             mac_key=b"k" * 16), rate_bps=4000)
    return tuple(o.data for o in outs) + (packet.mac_packet(b"k" * 16, 0, [outs[0].data], 0, 0).to_bytes(),)
