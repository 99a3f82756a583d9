"""K layer: the gestural score of one time window <-> an arithmetic-coded payload.

input (encoder): a ``KWindow`` -- the phonemes, keys and events of a stretch of
programme (about a second), with window-relative phoneme indices and groups;
output: payload bytes (one K packet's). The decoder inverts it exactly, times
on a 10 ms grid (every time within [-4, +5] ms of the original).

What is coded, in this order (``docs/stream.md`` has every bit):

(the phasing model, ``score.timing``, travels in the packet header)
1. the phonemes: symbols by a trigram table trained on French, with NEWGROUP
   (a new breath group: group step, pause before it) and END symbols; for each
   phoneme its gap to the previous one (0 inside a group) and its duration
   (10 ms units) by a table per phoneme and tempo (how long the window's last
   three phonemes were against their means);
2. a hint on the key that opens the next window (gap, kind; duration for
   ``attina``), so the last key's offsets are predicted as well as the others;
3. the non-speech events (kind, start, duration; not their text);
4. the keys, as an edit of the keys the chart predicts from the phonemes
   (``codec.keys.keys_for_group`` per breath group, rest keys where
   ``codec.phasing`` puts them): a predicted key costs a fraction of a bit;
5. the six gesture times of every key, as residuals (10 ms) against
   ``codec.phasing.phase`` run on the decoded keys and phonemes, or, for keys
   it cannot phase, against the previous key; optionally differenced from the
   previous residual of the same field (one flag per window, the encoder picks
   the cheaper).

Not carried: the written words, subtitle texts and cue list, event texts, the
score's total duration.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from typing import Callable, Sequence

from .. import chart, phasing
from ..errors import StreamError
from ..keys import Key, Word, keys_for_group
from ..score import DEFAULT_TIMING, Event, EVENT_KINDS, KeyGesture, PhonemeTime, TIMINGS
from .arith import BitContext, Decoder, Encoder, FreqTable

TICK_MS = 10                      #: time resolution of the K layer
PHONEMES: tuple[str, ...] = tuple(chart.inventory())
NEWGROUP = len(PHONEMES)          #: symbol 36
END = NEWGROUP + 1                #: symbol 37
CTX_START = END                   #: trigram context at the start of a window (both symbols)
N_TEMPO = 5                       #: tempo classes of the duration tables
TEMPO_BOUNDS = (75, 90, 110, 130)  #: percent of the phonemes' mean durations
N_SYMBOLS = END + 1
DUR_DIRECT = 40                   #: durations 0..39 ticks coded directly, then an escape
MAX_PHONEMES = 255
MAX_KEYS = 255
MAX_EVENTS = 16
MAX_KEY_PHONEMES = 8
#: every time a K window decodes to lies within this many ticks of the window's time T (half the
#: header's wrap, 327.67 s: further than that a time could not be placed on the programme's clock);
#: a window outside is refused (``docs/stream.md``, Decoder bounds)
MAX_SPAN_TICKS = (1 << 15) - 1
TIMING_CODES = TIMINGS            #: index = code (2 values of uniform(4); 2, 3 reserved)
N_TIMING_CODES = 4
FIELDS = ("shape_onset_ms", "shape_target_ms", "shape_offset_ms",
          "placement_onset_ms", "placement_target_ms", "placement_offset_ms")
KINDS = ("CV", "C", "V", "rest")

#: adaptive binary contexts: name -> number of contexts (their trained initial P(1) ship in
#: codec/data/stream_k_contexts.tsv); the order is the specification's
CONTEXTS: dict[str, int] = {
    "first_z": 1, "first_s": 1, "first_m": 4,
    "gap_z": 1, "gap_s": 1, "gap_m": 4,
    "pause_z": 1, "pause_s": 1, "pause_m": 8,
    "group_m": 3,
    "dur_m": 4,
    "ev_more": 1, "ev_start_z": 1, "ev_start_s": 1, "ev_start_m": 8, "ev_dur_m": 12,
    "op_match": 3, "op_end": 1, "op_ins": 1, "op_del": 1,
    "k_nph_m": 3, "k_first_has": 1, "k_first_z": 1, "k_first_s": 1, "k_first_m": 4,
    "k_grp_z": 1, "k_grp_s": 1, "k_grp_m": 3,
    "t_diff": 1, "t_z": 12, "t_s": 12, "t_m": 6,
    "nx_has": 1, "nx_gap_z": 1, "nx_gap_s": 1, "nx_gap_m": 4, "nx_k": 2, "nx_d_m": 5,
}


def tick(ms: int) -> int:
    """Milliseconds -> the nearest 10 ms tick (halves up): every time on air."""
    return (int(ms) + TICK_MS // 2) // TICK_MS


@dataclass
class KWindow:
    """One K packet's content. Times in ms of programme time (on the 10 ms grid once decoded).

    ``phonemes[i].group`` and ``keys[j].group`` are relative to the group the
    window opens in (0 = the group of the last phoneme before the window);
    ``keys[j].first_phoneme`` indexes ``phonemes`` (-1: none).
    """
    t_ms: int
    timing: str = DEFAULT_TIMING
    phonemes: list[PhonemeTime] = field(default_factory=list)
    keys: list[KeyGesture] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    #: the key opening the next window: (kind, A1 ms, D ms), or None
    next_key: tuple[str, int, int] | None = None


# --- tables --------------------------------------------------------------------------

@dataclass(frozen=True)
class Tables:
    trigram: tuple[FreqTable, ...]     # per context pair: index c2 * 38 + c1
    durations: tuple[FreqTable, ...]   # per phoneme and tempo: index s * N_TEMPO + tempo
    mean16: tuple[int, ...]            # per phoneme: mean duration in 1/16 tick
    contexts: dict[str, tuple[int, ...]]

    def fresh_contexts(self) -> dict[str, list[BitContext]]:
        return {k: [BitContext(p) for p in v] for k, v in self.contexts.items()}


def _read(name: str) -> list[list[str]]:
    text = resources.files("codec").joinpath(f"data/{name}").read_text("utf-8")
    return [ln.split("\t") for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]


@lru_cache(maxsize=1)
def tables() -> Tables:
    """The trained tables shipped in codec/data (see ``lab.stream.train_tables``)."""
    try:
        names = [*PHONEMES, "NEWGROUP", "START"]
        tri = {(r[0], r[1]): [int(x) for x in r[2:]] for r in _read("stream_k_trigram.tsv")}
        dur = {(r[0], int(r[1])): (int(r[2]), [int(x) for x in r[3:]]) for r in _read("stream_k_durations.tsv")}
        ctx: dict[str, list[int]] = {k: [2048] * n for k, n in CONTEXTS.items()}
        for r in _read("stream_k_contexts.tsv"):
            ctx[r[0]][int(r[1])] = int(r[2])
        return Tables(tuple(FreqTable(tri[(a, b)]) for a in names for b in names),
                      tuple(FreqTable(dur[(p, t)][1]) for p in PHONEMES for t in range(N_TEMPO)),
                      tuple(dur[(p, 0)][0] for p in PHONEMES),
                      {k: tuple(v) for k, v in ctx.items()})
    except (OSError, KeyError, IndexError, ValueError) as e:
        from ..errors import ModelError
        raise ModelError(f"codec/data/stream_k_*.tsv: the K-layer tables are missing or corrupt ({e}); "
                         f"reinstall cuecast or run `python -m lab.stream.train_tables`") from None


def default_tables(mean16: Sequence[int] | None = None) -> Tables:
    """Flat tables (the trainer's starting point)."""
    return Tables(tuple(FreqTable([1] * N_SYMBOLS) for _ in range(N_SYMBOLS * N_SYMBOLS)),
                  tuple(FreqTable([1] * (DUR_DIRECT + 1)) for _ in range(len(PHONEMES) * N_TEMPO)),
                  tuple(mean16 or [16 * 8] * len(PHONEMES)),
                  {k: (2048,) * n for k, n in CONTEXTS.items()})


# --- predictions shared by both sides ------------------------------------------------

def _ident(k: KeyGesture) -> tuple:
    return (k.shape, k.placement, k.kind, tuple(k.phonemes), k.first_phoneme, k.group)


_VIRTUAL = {"CV": ("t", "a"), "C": ("t",), "V": ("a",)}


def _virtual(nxt: tuple[str, int, int] | None, group: int) -> tuple[list[Key], list[PhonemeTime]]:
    """A stand-in for the next window's first key: its kind, A1 and D are all phasing needs."""
    if nxt is None:
        return [], []
    kind, a1, d = nxt
    syms = _VIRTUAL[kind]
    cut = a1 + d // 2 if len(syms) == 2 else a1 + d
    times = [(a1, cut), (cut, a1 + d)] if len(syms) == 2 else [(a1, a1 + d)]
    k = Key(*keys_for_group([Word("", syms)])[0].__dict__.values())
    return [k], [PhonemeTime(s_, a, b, group) for s_, (a, b) in zip(syms, times)]


def _phase(keys: list[Key], phs: list[PhonemeTime], timing: str,
           nxt: tuple[str, int, int] | None) -> list[KeyGesture]:
    """codec.phasing.phase with the next window's first key appended, then dropped."""
    vk, vp = _virtual(nxt, phs[-1].group if phs else 0)
    g = phasing.phase(keys + vk, phs + vp, timing)
    if vk:
        n_speech = 0
        for i, kg in enumerate(g):
            if kg.kind != "rest":
                n_speech += 1
                if n_speech > len(keys):
                    return g[:i]
    return g


def predicted_keys(phonemes: Sequence[PhonemeTime], timing: str,
                   nxt: tuple[str, int, int] | None = None) -> list[KeyGesture]:
    """The keys the chart and the phasing model give for a window's phonemes."""
    keys: list[Key] = []
    i, n = 0, len(phonemes)
    while i < n:
        j = i
        while j < n and phonemes[j].group == phonemes[i].group:
            j += 1
        g = phonemes[i].group
        base = len(keys)
        for k in keys_for_group([Word("", tuple(p.symbol for p in phonemes[i:j]))], g):
            keys.append(Key(k.shape, k.placement, k.phonemes, "", k.kind, base + k.position, g, 0))
        i = j
    if not keys:
        return []
    return _phase(keys, list(phonemes), timing, nxt)


def _phase_predictions(keys: Sequence[KeyGesture], phonemes: Sequence[PhonemeTime],
                       timing: str, nxt: tuple[str, int, int] | None = None) -> list[tuple[int, ...] | None]:
    """Per key, the six times ``codec.phasing`` gives (None where it cannot say)."""
    out: list[tuple[int, ...] | None] = [None] * len(keys)
    speech = [(i, k) for i, k in enumerate(keys) if k.kind != "rest"]
    if not speech or timing not in phasing.MODELS:
        return out
    phs: list[PhonemeTime] = []
    ks: list[Key] = []
    for _, k in speech:
        f, m = k.first_phoneme, len(k.phonemes)
        if m == 0 or f < 0 or f + m > len(phonemes) or k.kind not in ("CV", "C", "V"):
            return out
        for s, p in zip(k.phonemes, phonemes[f:f + m]):
            if s != p.symbol:
                return out
        phs.extend(phonemes[f:f + m])
        ks.append(Key(k.shape, k.placement, tuple(k.phonemes), "", k.kind, 0, k.group, 0))
    try:
        g = _phase(ks, phs, timing, nxt)
    except (ValueError, KeyError, IndexError):
        return out
    # walk both lists: speech keys match one to one, a rest follows the same speech key
    gi = 0
    si = -1
    rest_after: dict[int, KeyGesture] = {}
    sp: list[KeyGesture] = []
    for kg in g:
        if kg.kind == "rest":
            rest_after[si] = kg
        else:
            sp.append(kg)
            si += 1
    si = -1
    for i, k in enumerate(keys):
        if k.kind == "rest":
            r = rest_after.get(si)
            if r is not None:
                out[i] = tuple(getattr(r, f) for f in FIELDS)
        else:
            si += 1
            out[i] = tuple(getattr(sp[si], f) for f in FIELDS)
        gi += 1
    return out


def _fallback(prev: tuple[int, ...] | None, t_ms: int) -> tuple[int, ...]:
    if prev is None:
        return (t_ms,) * 6
    return (prev[2], prev[2] + 200, prev[2] + 200, prev[5], prev[5] + 200, prev[5] + 200)


def _order(v: list[int]) -> tuple[int, ...]:
    """Decoded times keep onset <= target <= offset (a tie broken by a 10 ms grid)."""
    for a in (0, 3):
        if v[a] > v[a + 1]:
            v[a] = v[a + 1]
        if v[a + 2] < v[a + 1]:
            v[a + 2] = v[a + 1]
    return tuple(v)


# --- the coder -------------------------------------------------------------------------

class _Enc:
    """Encoder side of the symmetric routines below (same call pattern as _Dec)."""

    def __init__(self, tabs: Tables, counter: Callable | None = None):
        self.e = Encoder()
        self.t = tabs
        self.c = tabs.fresh_contexts()
        self.count = counter

    def bit(self, name: str, i: int, b: int) -> int:
        if self.count:
            self.count(name, i, b)
        self.e.bit(self.c[name][i], b)
        return b

    def uint(self, name: str, v: int) -> int:
        ctx = self.c[name]
        if self.count:
            x = v + 1
            n = x.bit_length() - 1
            for k in range(n):
                self.count(name, min(k, len(ctx) - 1), 1)
            self.count(name, min(n, len(ctx) - 1), 0)
        self.e.uint(v, ctx)
        return v

    def sint(self, pre: str, v: int) -> int:
        self.bit(f"{pre}_z", 0, 1 if v == 0 else 0)
        if v:
            self.bit(f"{pre}_s", 0, 1 if v < 0 else 0)
            self.uint(f"{pre}_m", abs(v) - 1)
        return v

    def sint_i(self, z: str, s: str, m: str, i: int, v: int) -> int:
        self.bit(z, i, 1 if v == 0 else 0)
        if v:
            self.bit(s, i, 1 if v < 0 else 0)
            self.uint(m, abs(v) - 1)
        return v

    def symbol(self, table: FreqTable, s: int, what: str = "") -> int:
        if self.count:
            self.count(what, -1, s)
        self.e.symbol(table, s)
        return s

    def uniform(self, v: int, n: int) -> int:
        self.e.uniform(v, n)
        return v


class _Dec:
    def __init__(self, tabs: Tables, data: bytes):
        self.d = Decoder(data)
        self.t = tabs
        self.c = tabs.fresh_contexts()

    def bit(self, name: str, i: int, b=None) -> int:
        return self.d.bit(self.c[name][i])

    def uint(self, name: str, v=None) -> int:
        return self.d.uint(self.c[name])

    def sint(self, pre: str, v=None) -> int:
        return self.d.sint(self.c[f"{pre}_z"][0], self.c[f"{pre}_s"][0], self.c[f"{pre}_m"])

    def sint_i(self, z: str, s: str, m: str, i: int, v=None) -> int:
        return self.d.sint(self.c[z][i], self.c[s][i], self.c[m])

    def symbol(self, table: FreqTable, s=None, what: str = "") -> int:
        return self.d.symbol(table)

    def uniform(self, v, n: int) -> int:
        return self.d.uniform(n)


def encode(win: KWindow, tabs: Tables | None = None, counter: Callable | None = None) -> bytes:
    """KWindow -> payload bytes (the cheaper of the two residual modes)."""
    tabs = tabs or tables()
    check_span(win)
    best = None
    for diff in (0, 1):
        c = _Enc(tabs)
        _code(c, win, diff)
        data = c.e.finish()
        if best is None or len(data) < len(best[0]):
            best = (data, diff)
    if counter is not None:
        _code(_Enc(tabs, counter), win, best[1])
    return best[0]


def decode(payload: bytes, t_ms: int, timing: str = DEFAULT_TIMING, tabs: Tables | None = None) -> KWindow:
    """Payload bytes -> KWindow; any bytes either decode or raise StreamError."""
    tabs = tabs or tables()
    c = _Dec(tabs, bytes(payload))
    win = KWindow(t_ms, timing)
    try:
        _code(c, win, None)
    except (ValueError, IndexError, KeyError) as e:
        raise StreamError(f"K packet at {t_ms} ms: undecodable payload ({e})") from None
    check_span(win)
    return win


def window_times(win: KWindow):
    """(what, ms) of every time a window carries: phonemes, the next-key hint, events, gestures."""
    for p in win.phonemes:
        yield "phoneme", p.start_ms
        yield "phoneme", p.end_ms
    if win.next_key is not None:
        yield "next-key hint", win.next_key[1]
        yield "next-key hint", win.next_key[1] + win.next_key[2]
    for e in win.events:
        yield "event", e.start_ms
        yield "event", e.end_ms
    for k in win.keys:
        for f in FIELDS:
            yield "key gesture", getattr(k, f)


def check_span(win: KWindow) -> None:
    """StreamError (field "K span") when a time of the window is more than MAX_SPAN_TICKS from its
    time, or a key's first phoneme is not one of the window's."""
    lim = MAX_SPAN_TICKS * TICK_MS
    for what, t in window_times(win):
        if abs(t - win.t_ms) > lim:
            raise StreamError(f"K packet at {win.t_ms} ms: its {what} time {t} ms is {abs(t - win.t_ms) / 1000:.1f} s "
                              f"from the window's time (at most {lim / 1000:.2f} s)", field="K span")
    for k in win.keys:
        if k.first_phoneme >= len(win.phonemes):
            raise StreamError(f"K packet at {win.t_ms} ms: a key's first phoneme {k.first_phoneme} is past the "
                              f"window's {len(win.phonemes)} phonemes", field="K key first phoneme")


def _code(c, win: KWindow, diff: int | None) -> None:
    """The K payload, written (c = _Enc) or read (c = _Dec) by the same code: phonemes, the next
    window's first key, events, keys (an edit of the predicted keys), gesture times."""
    enc = isinstance(c, _Enc)
    T = tick(win.t_ms)
    if win.timing not in TIMING_CODES:
        raise StreamError(f"timing {win.timing!r} cannot be carried (use one of {', '.join(TIMING_CODES)})")
    phon, prev_end = _code_phonemes(c, win, enc, T)
    nxt = _code_next_key(c, win, enc, phon, prev_end)
    _code_events(c, win, enc, T)
    keys, actual = _code_keys(c, win, enc, phon, nxt)
    _code_times(c, win, enc, T, diff, phon, nxt, keys, actual)


def _code_phonemes(c, win: KWindow, enc: bool, T: int) -> tuple[list[PhonemeTime], int | None]:
    """2. The phonemes (a trigram model of symbols, breath-group marks, pauses, durations by tempo):
    (the phonemes as the decoder reads them, the last one's end in ticks)."""
    src = win.phonemes if enc else None
    out: list[PhonemeTime] = []
    ctx = CTX_START
    ctx2 = CTX_START
    group = 0
    prev_end: int | None = None
    pending_pause: int | None = None
    i = 0
    while True:
        if enc:
            if i < len(src):
                p = src[i]
                sym = NEWGROUP if p.group != group else PHONEMES.index(chart.normalize(p.symbol))
            else:
                sym = END
        s = c.symbol(c.t.trigram[ctx2 * N_SYMBOLS + ctx], sym if enc else None, f"tri{ctx2}_{ctx}")
        if s == END:
            if ctx == NEWGROUP:
                raise StreamError(f"K packet at {win.t_ms} ms: a breath group with no phoneme")
            break
        if s == NEWGROUP:
            if ctx == NEWGROUP:
                raise StreamError(f"K packet at {win.t_ms} ms: two group marks in a row")
            step = c.uint("group_m", (src[i].group - group - 1) if enc else None) + 1
            group += step
            if out:  # the pause from the previous phoneme (none before the window's first)
                pending_pause = c.sint("pause", (tick(src[i].start_ms) - prev_end) if enc else None)
            ctx2, ctx = ctx, NEWGROUP
            continue
        if len(out) >= MAX_PHONEMES:
            raise StreamError(f"K packet at {win.t_ms} ms: more than {MAX_PHONEMES} phonemes")
        sym_s = PHONEMES[s]
        if not out:
            start = T + c.sint("first", (tick(src[i].start_ms) - T) if enc else None)
        elif pending_pause is not None:
            start = prev_end + pending_pause
        else:
            start = prev_end + c.sint("gap", (tick(src[i].start_ms) - prev_end) if enc else None)
        pending_pause = None
        if enc:
            d = tick(src[i].end_ms) - tick(src[i].start_ms)
        tempo = _tempo(out, c.t.mean16)
        dv = c.symbol(c.t.durations[s * N_TEMPO + tempo], min(d, DUR_DIRECT) if enc else None,
                      f"dur{s}_{tempo}")
        if dv == DUR_DIRECT:
            dv += c.uint("dur_m", (d - DUR_DIRECT) if enc else None)
        out.append(PhonemeTime(sym_s, start * TICK_MS, (start + dv) * TICK_MS, group))
        prev_end = start + dv
        ctx2, ctx = ctx, s
        i += 1
    if enc and len(out) != len(src):
        raise StreamError("internal: phoneme count mismatch")
    win.phonemes = out if not enc else win.phonemes
    return out, prev_end   # the decoder's view, shared by both sides from here on



def _code_next_key(c, win: KWindow, enc: bool, phon: list[PhonemeTime], prev_end: int | None):
    """2b. The next window's first key (kind, start ms, duration ms), or None."""
    timing = win.timing
    nxt = None
    if phon:
        nk = win.next_key if enc else None
        if c.bit("nx_has", 0, (1 if nk is not None else 0) if enc else None):
            a1 = prev_end + c.sint("nx_gap", (tick(nk[1]) - prev_end) if enc else None)
            is_cv = c.bit("nx_k", 0, (1 if nk[0] == "CV" else 0) if enc else None)
            kind = "CV" if is_cv else ("V" if c.bit("nx_k", 1, (1 if nk[0] == "V" else 0) if enc else None) else "C")
            d = c.uint("nx_d_m", max(0, tick(nk[1] + nk[2]) - tick(nk[1])) if enc else None) \
                if timing == "attina" else 15
            nxt = (kind, a1 * TICK_MS, d * TICK_MS)
    if not enc:
        win.next_key = nxt
    return nxt


def _code_events(c, win: KWindow, enc: bool, T: int) -> None:
    """3. The events (music, laughter...)."""
    evs = win.events if enc else []
    n_ev = 0
    dec_events: list[Event] = []
    while True:
        more = c.bit("ev_more", 0, (1 if n_ev < len(evs) else 0) if enc else None)
        if not more:
            break
        if n_ev >= MAX_EVENTS:
            raise StreamError(f"K packet at {win.t_ms} ms: more than {MAX_EVENTS} events")
        if enc:
            ev = evs[n_ev]
            if ev.kind not in EVENT_KINDS:
                raise StreamError(f"event kind {ev.kind!r} cannot be carried (use one of {', '.join(EVENT_KINDS)})")
        kind = EVENT_KINDS[c.uniform(EVENT_KINDS.index(ev.kind) if enc else None, len(EVENT_KINDS))]
        st = T + c.sint("ev_start", (tick(ev.start_ms) - T) if enc else None)
        du = c.uint("ev_dur_m", (tick(ev.end_ms) - tick(ev.start_ms)) if enc else None)
        dec_events.append(Event(kind, st * TICK_MS, (st + du) * TICK_MS, ""))
        n_ev += 1
    if not enc:
        win.events = dec_events



def _code_keys(c, win: KWindow, enc: bool, phon: list[PhonemeTime], nxt):
    """4. The keys, as an edit of those predicted from the phonemes: (keys, the window's own keys when
    writing)."""
    timing = win.timing
    pred = predicted_keys(phon, timing, nxt) if phon else []
    actual = win.keys if enc else None
    ops: list[tuple[str, int]] = []
    if enc:
        ops = _edit_script([_ident(k) for k in pred], [_ident(_norm_key(k)) for k in actual])
    keys: list[KeyGesture] = []
    pi = 0
    oi = 0
    n_ops = 0
    while True:
        n_ops += 1
        if n_ops > 2 * MAX_KEYS + 2:
            raise StreamError(f"K packet at {win.t_ms} ms: too many key edits")
        op = ops[oi][0] if enc else None
        if pi < len(pred):
            sel = 1 if pred[pi].kind == "rest" else 0
            if pi == len(pred) - 1 and sel:
                sel = 2
            if c.bit("op_match", sel, (1 if op == "match" else 0) if enc else None):
                keys.append(_copy_key(pred[pi]))
                pi += 1
                oi += 1
            elif c.bit("op_ins", 0, (1 if op == "insert" else 0) if enc else None):
                keys.append(_key_explicit(c, actual[ops[oi][1]] if enc else None, keys, win))
                oi += 1
            elif c.bit("op_del", 0, (1 if op == "delete" else 0) if enc else None):
                pi += 1
                oi += 1
            else:
                keys.append(_key_explicit(c, actual[ops[oi][1]] if enc else None, keys, win))
                pi += 1
                oi += 1
        else:
            if c.bit("op_end", 0, (1 if op == "end" else 0) if enc else None):
                break
            keys.append(_key_explicit(c, actual[ops[oi][1]] if enc else None, keys, win))
            oi += 1
        if len(keys) > MAX_KEYS:
            raise StreamError(f"K packet at {win.t_ms} ms: more than {MAX_KEYS} keys")
    return keys, actual


def _code_times(c, win: KWindow, enc: bool, T: int, diff: int | None, phon: list[PhonemeTime], nxt,
                keys: list[KeyGesture], actual) -> None:
    """5. The keys' gesture times, as residuals from the phasing model's predictions (optionally
    differenced from key to key: ``diff``)."""
    timing = win.timing
    dflag = c.bit("t_diff", 0, diff if enc else None)
    preds = _phase_predictions(keys, phon, timing, nxt)
    last_r = [0] * 6
    prev_dec: tuple[int, ...] | None = None
    for j, k in enumerate(keys):
        base = preds[j] if preds[j] is not None else _fallback(prev_dec, T * TICK_MS)
        rs = 6 if k.kind == "rest" else 0
        vals = []
        for f in range(6):
            if enc:
                r = (getattr(actual[j], FIELDS[f]) - base[f] + TICK_MS // 2) // TICK_MS
                v = r - last_r[f] if dflag else r
            v = c.sint_i("t_z", "t_s", "t_m", rs + f, v if enc else None)
            r = v + last_r[f] if dflag else v
            last_r[f] = r
            vals.append(base[f] + TICK_MS * r)
        prev_dec = _order(vals)
        for f in range(6):
            setattr(k, FIELDS[f], prev_dec[f])
    if not enc:
        win.keys = keys


def _tempo(out: Sequence[PhonemeTime], mean16: Sequence[int]) -> int:
    """Tempo class from the window's last three phonemes: their durations against their means."""
    if not out:
        return N_TEMPO // 2
    last = out[-3:]
    num = 1600 * sum((p.end_ms - p.start_ms) // TICK_MS for p in last)
    den = sum(mean16[PHONEMES.index(p.symbol)] for p in last)
    r = num // max(1, den)
    for t, b in enumerate(TEMPO_BOUNDS):
        if r < b:
            return t
    return N_TEMPO - 1


def _norm_key(k: KeyGesture) -> KeyGesture:
    ph = [chart.normalize(p) for p in k.phonemes]
    if ph != list(k.phonemes):
        return KeyGesture(**{**k.__dict__, "phonemes": ph})
    return k


def _copy_key(k: KeyGesture) -> KeyGesture:
    return KeyGesture(k.shape, k.placement, k.kind, list(k.phonemes), "", k.first_phoneme, k.group)


def _key_explicit(c, k: KeyGesture | None, keys: list[KeyGesture], win: KWindow) -> KeyGesture:
    enc = k is not None
    if enc:
        k = _norm_key(k)
        if not (0 <= k.shape <= chart.N_SHAPES and 0 <= k.placement <= chart.N_PLACEMENTS) or k.kind not in KINDS:
            raise StreamError(f"key ({k.shape}, {k.placement}, {k.kind}) cannot be carried")
        if len(k.phonemes) > MAX_KEY_PHONEMES:
            raise StreamError(f"a key covering {len(k.phonemes)} phonemes cannot be carried (max {MAX_KEY_PHONEMES})")
    shape = c.uniform(k.shape if enc else None, chart.N_SHAPES + 1)
    placement = c.uniform(k.placement if enc else None, chart.N_PLACEMENTS + 1)
    kind = KINDS[c.uniform(KINDS.index(k.kind) if enc else None, len(KINDS))]
    n = c.uint("k_nph_m", len(k.phonemes) if enc else None)
    if n > MAX_KEY_PHONEMES:
        raise StreamError(f"K packet at {win.t_ms} ms: a key with {n} phonemes")
    phs = [PHONEMES[c.uniform(PHONEMES.index(k.phonemes[q]) if enc else None, len(PHONEMES))] for q in range(n)]
    cursor = 0
    gref = 0
    for q in reversed(keys):
        if q.first_phoneme >= 0:
            cursor = q.first_phoneme + len(q.phonemes)
            break
    if keys:
        gref = keys[-1].group
    has = c.bit("k_first_has", 0, (1 if k.first_phoneme >= 0 else 0) if enc else None)
    first = -1
    if has:
        first = cursor + c.sint("k_first", (k.first_phoneme - cursor) if enc else None)
        if first < 0:
            raise StreamError(f"K packet at {win.t_ms} ms: a key before the window's phonemes")
    group = gref + c.sint("k_grp", (k.group - gref) if enc else None)
    return KeyGesture(shape, placement, kind, phs, "", first, group)


def _edit_script(pred: list[tuple], act: list[tuple]) -> list[tuple[str, int]]:
    """Ops turning pred into act: (match|subst|insert|delete|end, index in act)."""
    ops: list[tuple[str, int]] = []
    sm = difflib.SequenceMatcher(None, pred, act, autojunk=False)
    for tag, i1, i2, j1, j2 in sm.get_opcodes():
        if tag == "equal":
            ops += [("match", j) for j in range(j1, j2)]
        elif tag == "delete":
            ops += [("delete", -1)] * (i2 - i1)
        elif tag == "insert":
            ops += [("insert", j) for j in range(j1, j2)]
        else:
            m = min(i2 - i1, j2 - j1)
            ops += [("subst", j1 + q) for q in range(m)]
            ops += [("delete", -1)] * ((i2 - i1) - m)
            ops += [("insert", j1 + m + q) for q in range((j2 - j1) - m)]
    ops.append(("end", -1))
    # after the predicted keys run out, only insert/end are codable: already so (end last)
    return ops


# --- a score <-> its windows ---------------------------------------------------------

DEFAULT_WINDOW_MS = 1250
#: an empty K packet at least this often, so a decoder always knows the programme time
KEEPALIVE_MS = 30000


def split_score(score, window_ms: int = DEFAULT_WINDOW_MS) -> list[KWindow]:
    """Cut a score into K windows of about ``window_ms``, on key boundaries.

    A window holds whole predicted keys (so the decoder predicts the same keys
    from its phonemes alone), prefers to end at a breath-group boundary once
    it is half full, keeps a rest key with the key before it, and holds the
    events that start in it; long stretches without speech get event-only or
    empty windows (at least every ``KEEPALIVE_MS``, up to the score's ``duration_ms``).
    """
    phs = score.phonemes
    win_start = _phoneme_windows(phs, _key_cuts(phs), window_ms)
    wins = [KWindow(tick(phs[a].start_ms) * TICK_MS, score.timing) for a in win_start]
    _next_keys(wins, phs, win_start)
    kw = _key_windows(score.keys, phs, win_start)
    if not wins and score.keys:
        wins.append(KWindow(min(tick(k.shape_onset_ms) for k in score.keys) * TICK_MS, score.timing))
    _fill_windows(wins, phs, win_start, score.keys, kw)
    extra = _place_events(wins, score.events, window_ms, score.timing)
    allw = sorted(wins + extra, key=lambda x: x.t_ms)
    lim = MAX_SPAN_TICKS * TICK_MS
    for x in allw:                    # an event longer than the span a window can carry: cut at its end
        x.events = [e if e.end_ms - x.t_ms <= lim else Event(e.kind, e.start_ms, x.t_ms + lim, e.text)
                    for e in x.events]
    return _with_keepalives(allw, score.duration_ms, score.timing)


def _key_cuts(phs: Sequence[PhonemeTime]) -> list[int]:
    """The phoneme indices where a predicted key starts (never across a breath group)."""
    n = len(phs)
    cuts: list[int] = []
    i = 0
    while i < n:
        j = i
        while j < n and phs[j].group == phs[i].group:
            j += 1
        syms = tuple(chart.normalize(p.symbol) for p in phs[i:j])
        pos = i
        for k in keys_for_group([Word("", syms)]):
            cuts.append(pos)
            pos += len(k.phonemes)
        i = j
    return cuts


def _phoneme_windows(phs: Sequence[PhonemeTime], cuts: list[int], window_ms: int) -> list[int]:
    """The first phoneme index of each window: a new one at a key start once ``window_ms`` is full (half
    of it at a breath group's start), or before it holds too many phonemes."""
    win_start: list[int] = []
    t0 = None
    for c in cuts:
        t = phs[c].start_ms
        new_group = c > 0 and phs[c].group != phs[c - 1].group
        if t0 is None or t - t0 >= window_ms or (new_group and t - t0 >= window_ms // 2) \
                or c - win_start[-1] >= MAX_PHONEMES - MAX_KEY_PHONEMES:
            win_start.append(c)
            t0 = t
    return win_start


def _window_of_phoneme(n: int, win_start: list[int]) -> list[int]:
    wp = [0] * n
    for w, a in enumerate(win_start):
        b = win_start[w + 1] if w + 1 < len(win_start) else n
        for q in range(a, b):
            wp[q] = w
    return wp


def _next_keys(wins: list[KWindow], phs: Sequence[PhonemeTime], win_start: list[int]) -> None:
    """Each window's hint of the next window's first key, when it follows closely."""
    for w in range(len(win_start) - 1):
        a = win_start[w + 1]
        k0 = keys_for_group([Word("", tuple(chart.normalize(p.symbol) for p in phs[a:a + 2]))])[0]
        b = a + len(k0.phonemes) - 1
        if phs[a].start_ms - phs[a - 1].end_ms < phasing.REST_MIN_GAP_MS * 4:
            wins[w].next_key = (k0.kind, phs[a].start_ms, phs[b].end_ms - phs[a].start_ms)


def _key_windows(keys, phs: Sequence[PhonemeTime], win_start: list[int]) -> list[int]:
    """Each key's window: its first phoneme's; others with the key before (or after, at the start)."""
    n = len(phs)
    wp = _window_of_phoneme(n, win_start)
    kw = [wp[k.first_phoneme] if 0 <= k.first_phoneme < n else -1 for k in keys]
    last = -1
    for q in range(len(kw)):
        if kw[q] < 0:
            kw[q] = last
        last = max(last, kw[q])
        kw[q] = last
    first_known = next((w for w in kw if w >= 0), 0)
    return [w if w >= 0 else first_known for w in kw]


def _fill_windows(wins: list[KWindow], phs: Sequence[PhonemeTime], win_start: list[int], keys,
                  kw: list[int]) -> None:
    """The windows' phonemes and keys, with groups and phoneme indices relative to the window."""
    nw, n = len(wins), len(phs)
    g_in = [0] * nw
    for w, a in enumerate(win_start):
        g_in[w] = phs[a - 1].group if a > 0 else -1
        b = win_start[w + 1] if w + 1 < nw else n
        wins[w].phonemes = [PhonemeTime(p.symbol, p.start_ms, p.end_ms, p.group - g_in[w]) for p in phs[a:b]]
    for k, w in zip(keys, kw):
        base = win_start[w] if w < len(win_start) else 0
        gi = g_in[w] if w < len(g_in) else -1
        rel = KeyGesture(**{**k.__dict__})
        rel.word = ""
        rel.first_phoneme = k.first_phoneme - base if k.first_phoneme >= 0 else -1
        rel.group = k.group - gi
        wins[w].keys.append(rel)


def _place_events(wins: list[KWindow], events, window_ms: int, timing: str) -> list[KWindow]:
    """Events go with the window they start in, or in windows of their own when far from speech
    (returned)."""
    nw = len(wins)
    extra: list[KWindow] = []
    for ev in sorted(events, key=lambda e: (e.start_ms, e.end_ms)):
        host = None
        for w in range(nw - 1, -1, -1):
            if wins[w].t_ms <= ev.start_ms:
                host = w
                break
        if host is None and nw and wins[0].t_ms - ev.start_ms < window_ms:
            host = 0
        if host is not None and ev.start_ms - _window_end(wins[host]) < window_ms:
            wins[host].events.append(ev)
            continue
        ex = next((x for x in extra if 0 <= ev.start_ms - x.t_ms < window_ms), None)
        if ex is None:
            ex = KWindow(tick(ev.start_ms) * TICK_MS, timing)
            extra.append(ex)
        ex.events.append(ev)
    return extra


def _with_keepalives(allw: list[KWindow], duration_ms: int, timing: str) -> list[KWindow]:
    """Empty windows in long silences, and through the programme's end: a decoder takes the programme to
    end within KEEPALIVE_MS of the last K window (a P layer running on after the last speech stays on its
    clock)."""
    out: list[KWindow] = []
    for x in allw:
        while out and x.t_ms - out[-1].t_ms > KEEPALIVE_MS:
            out.append(KWindow(out[-1].t_ms + KEEPALIVE_MS, timing))
        out.append(x)
    while out and duration_ms - out[-1].t_ms > KEEPALIVE_MS:
        out.append(KWindow(out[-1].t_ms + KEEPALIVE_MS, timing))
    return out


def _key_starts(phs: Sequence[PhonemeTime]) -> list[int]:
    """Indices of the phonemes where a predicted key starts (never across a breath group)."""
    cuts, i, n = [], 0, len(phs)
    while i < n:
        j = i
        while j < n and phs[j].group == phs[i].group:
            j += 1
        pos = i
        for k in keys_for_group([Word("", tuple(chart.normalize(p.symbol) for p in phs[i:j]))]):
            cuts.append(pos)
            pos += len(k.phonemes)
        i = j
    return cuts


def split_window(w: KWindow) -> tuple[KWindow, KWindow] | None:
    """A window cut in two (encoder side, for a payload over a packet's limit): at the predicted key
    boundary nearest its middle phoneme, or, without phonemes, between the two halves of its keys.
    The two decode to the window's score (groups stay relative to the phoneme before each, the
    first gets the second's first key as its hint). None when it holds a single key."""
    phs, keys = w.phonemes, w.keys
    cand = [c for c in _key_starts(phs) if c > 0]
    if cand:
        c = min(cand, key=lambda x: abs(x - len(phs) // 2))
        last_before = max((q for q, k in enumerate(keys) if 0 <= k.first_phoneme < c), default=-1)
        # rest keys stay with the key before them, as split_score keeps them
        q = next((i for i in range(last_before + 1, len(keys)) if keys[i].first_phoneme >= c), len(keys))
        if any(k.first_phoneme >= c for k in keys[:q]):
            return None                    # keys out of phoneme order: no clean cut
        t2 = tick(phs[c].start_ms) * TICK_MS
        g_in = phs[c - 1].group
        k0 = keys_for_group([Word("", tuple(chart.normalize(p.symbol) for p in phs[c:c + 2]))])[0]
        b = c + len(k0.phonemes) - 1
        hint = (k0.kind, phs[c].start_ms, phs[b].end_ms - phs[c].start_ms) \
            if phs[c].start_ms - phs[c - 1].end_ms < phasing.REST_MIN_GAP_MS * 4 else None
        second_ph = [PhonemeTime(p.symbol, p.start_ms, p.end_ms, p.group - g_in) for p in phs[c:]]
        second_k = [KeyGesture(**{**k.__dict__, "first_phoneme": k.first_phoneme - c if k.first_phoneme >= 0 else -1,
                                  "group": k.group - g_in}) for k in keys[q:]]
        first_ph, first_k = list(phs[:c]), list(keys[:q])
    elif len(keys) > 1 and not phs:
        q = len(keys) // 2
        t2, hint = w.t_ms, None
        first_ph, first_k, second_ph, second_k = [], keys[:q], [], list(keys[q:])
    else:
        return None
    evs1 = [e for e in w.events if e.start_ms < t2 or t2 == w.t_ms]
    evs2 = [e for e in w.events if not (e.start_ms < t2 or t2 == w.t_ms)]
    return (KWindow(w.t_ms, w.timing, first_ph, first_k, evs1, hint),
            KWindow(t2, w.timing, second_ph, second_k, evs2, w.next_key))


def _window_end(w: KWindow) -> int:
    ends = [w.t_ms] + [p.end_ms for p in w.phonemes] + [k.placement_offset_ms for k in w.keys]
    return max(ends)


def join_windows(windows: Sequence[KWindow | None], timing: str | None = None):
    """Decoded windows in order -> a Score (None: a lost window; indices stay consistent).

    Phoneme indices and group numbers are rebuilt by counting; after a lost
    window the group number steps by one, so the groups of the decoded score
    stay distinct (they match the original exactly when nothing was lost).
    """
    from ..score import Score
    s = Score(timing=timing or next((w.timing for w in windows if w is not None), DEFAULT_TIMING))
    group = -1
    lost_before = False
    for w in windows:
        if w is None:
            lost_before = True
            continue
        g_in = group + 1 if lost_before and w.phonemes and w.phonemes[0].group == 0 else group
        lost_before = False
        base = len(s.phonemes)
        for p in w.phonemes:
            s.phonemes.append(PhonemeTime(p.symbol, p.start_ms, p.end_ms, g_in + p.group))
        for k in w.keys:
            q = KeyGesture(**{**k.__dict__})
            q.first_phoneme = base + k.first_phoneme if k.first_phoneme >= 0 else -1
            q.group = g_in + k.group
            s.keys.append(q)
        s.events.extend(Event(e.kind, e.start_ms, e.end_ms, e.text) for e in w.events)
        if s.phonemes:
            group = s.phonemes[-1].group
        elif w.keys:
            group = max(group, s.keys[-1].group)
    ends = [0] + [p.end_ms for p in s.phonemes] + [e.end_ms for e in s.events] + \
        [max(k.shape_offset_ms, k.placement_offset_ms) for k in s.keys]
    s.duration_ms = max(ends)
    return s
