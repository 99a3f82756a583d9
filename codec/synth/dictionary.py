"""The unit dictionary: dikeys (hand and head) and diphones (lips), from recordings.

input (build, ``lab.synth.build``): recordings of corpus 3 (hand and face, cued sentences with
        their labelled key targets and phoneme times) and of corpus 2 (face
        only), and the trained models (``codec.cuer.models``);
output: a Dictionary: the recordings' parameter tracks (the models fitted to
        the recorded markers, noise, occlusions, mislabelled frames and all,
        as a lab would), and the units cut from them:

  dikey    the 29 parameters between two successive key targets, indexed by
           the key pair in the paper's notation (placement first: [00-24] is
           rest -> mouth with shape 4); the rest key 00 included;
  diphone  the 7 face parameters from the middle of a phoneme to the middle
           of the next ("_" for silence), indexed by the phoneme pair.

The build never looks at the generator's hidden variables: only the
markers, the labelled target times of the keys (``Recording.keys``: what a
lab labels by hand from the seven shape distances) and the phoneme times.
The middle of each transition (where the next key starts to dominate) is
measured on the fitted parameters: the time the parameters have covered half
of the way from one target to the next.

File ``codec/data/synth/units.npz``: parameters as int16 per take at a 25 ms
step (``STEP_MS``), with per-parameter offset and scale, tables of keys
(take, shape, placement, shape target ms, placement target ms) and phonemes
(take, symbol, start, end, group), and a JSON ``meta`` (format, version,
sentences used, the corpus's speed and acceleration percentiles).
"""

from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass
from importlib import resources

import numpy as np

from .. import chart
from ..errors import ModelError
from ..cuer import N_PARAMS, PARAM_SLICES, RATE_HZ

FORMAT = "cuecast-synth-units"
VERSION = 1
FILE_NAME = "units.npz"
#: fit every STRIDE-th frame of the 120 Hz recordings: one sample every STEP_MS
STRIDE = 3
STEP_MS = STRIDE * 1000 // RATE_HZ
SILENCE = "_"
#: a silence's "middle" is at most this far from the phoneme next to it
SILENCE_HALF_MS = 120
HAND = slice(0, 17)       # pmH + paH
MOTION = (PARAM_SLICES["pmH"], PARAM_SLICES["pmF"])
SHAPE = PARAM_SLICES["paH"]
FACE = PARAM_SLICES["paF"]
FIT_ITERS_HAND = 10
FIT_ITERS_FACE = 8


def models_fingerprint(models) -> str:
    """A hash of the models' arrays: a dictionary holds parameters of one model version only."""
    import hashlib
    h = hashlib.sha256()
    for part in (models.hand.a, models.face.a):
        for k in sorted(part):
            h.update(k.encode())
            h.update(np.ascontiguousarray(part[k], np.float64).tobytes())
    return h.hexdigest()[:16]


def check_models(dictionary: "Dictionary", models) -> None:
    """ModelError unless the dictionary was built with these models."""
    want = dictionary.meta.get("models_fingerprint")
    if want and models is not None and models_fingerprint(models) != want:
        raise ModelError("the synthesis dictionary was built with other hand/face models than the ones loaded "
                         f"(fingerprint {want}, models {models_fingerprint(models)}); run `cuecast synth build` "
                         "after `cuecast models train`")


def symbols() -> list[str]:
    """Phoneme inventory of the dictionary's tables (index 0 is silence)."""
    return [SILENCE] + sorted(chart.inventory())


def default_path() -> pathlib.Path:
    return pathlib.Path(str(resources.files("codec").joinpath("data/synth"))) / FILE_NAME


# --- units ---------------------------------------------------------------

@dataclass(frozen=True)
class Dikey:
    take: int
    first: tuple[int, int]        # (shape, placement) of the first key
    second: tuple[int, int]
    shape_ms: tuple[float, float, float]      # first target, transition middle, second target (take ms)
    place_ms: tuple[float, float, float]

    @property
    def code(self) -> str:
        return key_code(*self.first) + "-" + key_code(*self.second)

    @property
    def duration_ms(self) -> float:
        return self.place_ms[2] - self.place_ms[0]


@dataclass(frozen=True)
class Diphone:
    take: int
    first: str
    second: str
    times_ms: tuple[float, float, float]      # middle of first, boundary, middle of second (take ms)

    @property
    def duration_ms(self) -> float:
        return self.times_ms[2] - self.times_ms[0]


def key_code(shape: int, placement: int) -> str:
    """The paper's notation, placement first: key_code(4, 2) == "24"."""
    return f"{placement}{shape}"


@dataclass
class Take:
    name: str
    params: np.ndarray            # (n, 29) float64, one row every STEP_MS from 0
    has_hand: bool
    keys: list[tuple[int, int, int, int]]        # (shape, placement, shape target ms, placement target ms)
    phonemes: list[tuple[str, int, int, int]]    # (symbol, start ms, end ms, group)


class Dictionary:
    """Takes and the dikey / diphone units cut from them (see the module doc)."""

    def __init__(self, takes: list[Take], meta: dict | None = None):
        self.takes = takes
        self.meta = dict(meta or {})
        self.dikeys: list[Dikey] = []
        self.diphones: list[Diphone] = []
        for ti, tk in enumerate(takes):
            if tk.has_hand:
                self.dikeys += _cut_dikeys(ti, tk)
            self.diphones += _cut_diphones(ti, tk)
        self.by_keys: dict[tuple[tuple[int, int], tuple[int, int]], list[int]] = {}
        for i, u in enumerate(self.dikeys):
            self.by_keys.setdefault((u.first, u.second), []).append(i)
        self.by_phones: dict[tuple[str, str], list[int]] = {}
        for i, u in enumerate(self.diphones):
            self.by_phones.setdefault((u.first, u.second), []).append(i)
        hand_rows = [tk.params for tk in takes if tk.has_hand]
        allp = np.concatenate(hand_rows) if hand_rows else np.zeros((1, N_PARAMS))
        sd = allp.std(0)
        face_rows = np.concatenate([tk.params[:, FACE] for tk in takes])
        sd[FACE] = face_rows.std(0)
        self.param_sd = np.where(sd > 1e-9, sd, 1.0)
        # where each placement is, as the recordings show it: mean hand motion at the targets
        acc: dict[int, list[np.ndarray]] = {}
        for tk in takes:
            if not tk.has_hand:
                continue
            for _s, p, _ts, tp in tk.keys:
                acc.setdefault(p, []).append(sample_row(tk.params, tp)[PARAM_SLICES["pmH"]])
        self.placement_mean = {p: np.mean(v, 0) for p, v in sorted(acc.items())}

    def dikey_roughness(self) -> np.ndarray:
        """Per dikey, the largest second difference of its hand parameters between 25 ms samples,
        in parameter standard deviations (a jerky unit carries a fit glitch)."""
        if getattr(self, "_rough", None) is not None and len(self._rough) == len(self.dikeys):
            return self._rough
        out = np.zeros(len(self.dikeys))
        sd = self.param_sd[HAND]
        for i, u in enumerate(self.dikeys):
            p = self.takes[u.take].params
            a = max(1, int(np.floor(u.place_ms[0] / STEP_MS)))
            b = min(len(p) - 1, int(np.ceil(u.place_ms[2] / STEP_MS)) + 1)
            if b - a < 1:
                continue
            seg = p[a - 1:b + 1, HAND]
            d2 = np.abs(seg[2:] - 2.0 * seg[1:-1] + seg[:-2]) / sd
            out[i] = float(d2.max())
        self._rough = out
        return out

    def dikey_motion_at_targets(self) -> np.ndarray:
        """Per dikey, how fast its hand parameters still move at its two targets (RMS s.d. per 25 ms,
        summed over both ends): a target the recorded cuer only passed through is fast."""
        if getattr(self, "_hold", None) is not None and len(self._hold) == len(self.dikeys):
            return self._hold
        sd = self.param_sd[HAND]
        out = np.zeros(len(self.dikeys))
        h = STEP_MS / 2
        for i, u in enumerate(self.dikeys):
            p = self.takes[u.take].params
            v = 0.0
            for t in (u.place_ms[0], u.place_ms[2]):
                d = (sample_row(p, t + h)[HAND] - sample_row(p, t - h)[HAND]) / sd
                v += float(np.sqrt(np.mean(d * d)))
            out[i] = v
        self._hold = out
        return out

    def syllable_rate(self) -> float:
        """Syllables (vowels) per second of phoneme time in the cued recordings: the corpus cuer's tempo."""
        n, ms = 0, 0
        for tk in self.takes:
            if tk.has_hand:
                n += sum(1 for p in tk.phonemes if chart.is_vowel(p[0]))
                ms += sum(p[2] - p[1] for p in tk.phonemes)
        return 1000.0 * n / ms if ms else 0.0

    def placement_rest_row(self) -> np.ndarray:
        """Mean parameters at the recorded rest targets (a score with a single key holds there)."""
        rows = [sample_row(tk.params, tp) for tk in self.takes if tk.has_hand
                for s, p, ts, tp in tk.keys if s == 0 and p == 0]
        return np.mean(rows, 0) if rows else np.zeros(N_PARAMS)

    def shape_targets(self) -> dict[int, np.ndarray]:
        """Per hand shape (0-8), the mean hand-shape parameters at its recorded shape targets:
        the shape as the recorded cuer forms it, typically (``targets``: what a key's target holds)."""
        if getattr(self, "_shape_t", None) is None:
            acc: dict[int, list[np.ndarray]] = {}
            for tk in self.takes:
                if tk.has_hand:
                    for s, _p, ts, _tp in tk.keys:
                        acc.setdefault(int(s), []).append(sample_row(tk.params, ts)[SHAPE])
            self._shape_t = {s: np.mean(v, 0) for s, v in sorted(acc.items())}
        return self._shape_t

    def phone_targets(self) -> dict[str, np.ndarray]:
        """Per phoneme, the mean face parameters at the middles of its recordings (corpora 2 and 3)."""
        if getattr(self, "_phone_t", None) is None:
            acc: dict[str, list[np.ndarray]] = {}
            for tk in self.takes:
                for sym, a, b, _ in tk.phonemes:
                    acc.setdefault(sym, []).append(sample_row(tk.params, (a + b) / 2)[FACE])
            self._phone_t = {s: np.mean(v, 0) for s, v in sorted(acc.items())}
        return self._phone_t

    def neutral_face(self) -> np.ndarray:
        """Mean face parameters in the recorded silences."""
        rows = [sample_row(self.takes[u.take].params, u.times_ms[0])[FACE] for u in self.diphones if u.first == SILENCE]
        return np.mean(rows, 0) if rows else np.zeros(FACE.stop - FACE.start)

    def without(self, pairs) -> "Dictionary":
        """A copy that lacks the dikeys of the given key pairs (((s, p), (s, p)), ...): to show a replacement."""
        pairs = {(tuple(a), tuple(b)) for a, b in pairs}
        d = Dictionary.__new__(Dictionary)
        d.__dict__.update(self.__dict__)
        d.dikeys = list(self.dikeys)
        d.by_keys = {k: v for k, v in self.by_keys.items() if k not in pairs}
        return d

    # Table III of the paper
    def dikey_counts(self) -> dict[str, np.ndarray]:
        shp = np.zeros((chart.N_SHAPES + 1,) * 2, int)
        plc = np.zeros((chart.N_PLACEMENTS + 1,) * 2, int)
        for u in self.dikeys:
            shp[u.first[0], u.second[0]] += 1
            plc[u.first[1], u.second[1]] += 1
        return {"shape": shp, "placement": plc}

    def placement_distance(self, a: int, b: int) -> float:
        """Distance (in hand-motion parameters) between two placements as recorded."""
        if a == b:
            return 0.0
        pa, pb = self.placement_mean.get(a), self.placement_mean.get(b)
        if pa is None or pb is None:
            return 1e6
        d = (pa - pb) / self.param_sd[PARAM_SLICES["pmH"]]
        return float(np.sqrt(np.sum(d * d)))

    # --- file ------------------------------------------------------------
    def save(self, path) -> None:
        path = pathlib.Path(path)
        allp = np.concatenate([t.params for t in self.takes])
        lo, hi = allp.min(0), allp.max(0)
        off = (lo + hi) / 2
        scale = np.maximum((hi - lo) / 2, 1e-9) / 32000.0
        q = np.round((allp - off) / scale).astype(np.int16)
        sym = {s: i for i, s in enumerate(symbols())}
        lengths = np.array([len(t.params) for t in self.takes], np.int32)
        keys = np.array([(ti, s, p, a, b) for ti, t in enumerate(self.takes) for s, p, a, b in t.keys], np.int32).reshape(-1, 5)
        phon = np.array([(ti, sym[s], a, b, g) for ti, t in enumerate(self.takes) for s, a, b, g in t.phonemes],
                        np.int32).reshape(-1, 5)
        meta = dict(self.meta, format=FORMAT, version=VERSION, step_ms=STEP_MS, symbols=symbols(),
                    names=[t.name for t in self.takes], has_hand=[bool(t.has_hand) for t in self.takes])
        tmp = path.with_name(path.name + ".part.npz")
        np.savez_compressed(tmp, meta=np.array(json.dumps(meta, ensure_ascii=False)), q=q, offset=off, scale=scale,
                            lengths=lengths, keys=keys, phonemes=phon)
        tmp.replace(path)


def load(path=None) -> Dictionary:
    """The unit dictionary (the shipped one by default)."""
    from ..modelfile import load_npz
    p = pathlib.Path(path) if path is not None else default_path()

    def build(z, meta) -> Dictionary:
        if int(meta["step_ms"]) != STEP_MS:
            raise ModelError(f"{p}: dictionary sampled every {meta['step_ms']} ms, expected {STEP_MS}; rebuild it")
        allp = z["q"].astype(np.float64) * z["scale"] + z["offset"]
        sym = meta["symbols"]
        takes, start = [], 0
        keys, phon = z["keys"], z["phonemes"]
        for ti, n in enumerate(z["lengths"].tolist()):
            kt = [tuple(int(v) for v in r[1:]) for r in keys[keys[:, 0] == ti]]
            pt = [(sym[int(r[1])], int(r[2]), int(r[3]), int(r[4])) for r in phon[phon[:, 0] == ti]]
            takes.append(Take(meta["names"][ti], allp[start:start + n], bool(meta["has_hand"][ti]), kt, pt))
            start += n
        return Dictionary(takes, meta)
    return load_npz(p, FORMAT, VERSION, "synthesis dictionary", "`cuecast synth build` (or `make models`)", build)


# --- cutting units -------------------------------------------------------

def sample_row(params: np.ndarray, t_ms: float) -> np.ndarray:
    """Parameters at one time (linear between the 25 ms samples)."""
    x = min(max(t_ms / STEP_MS, 0.0), len(params) - 1.0)
    i = min(int(x), len(params) - 2)
    f = x - i
    return params[i] * (1 - f) + params[i + 1] * f


def transition_middle(params: np.ndarray, cols, t0: float, t1: float) -> float:
    """Time (ms) at which params[:, cols] have covered half of the way from their value at t0 to t1."""
    if t1 - t0 < 2 * STEP_MS:
        return (t0 + t1) / 2
    a, b = sample_row(params, t0)[cols], sample_row(params, t1)[cols]
    d = b - a
    dd = float(np.sum(d * d))
    sd = np.std(params[:, cols], 0) + 1e-9
    if np.sqrt(np.sum((d / sd) ** 2)) < 0.3:          # hardly any change: take the time mid-point
        return (t0 + t1) / 2
    i0, i1 = int(np.ceil(t0 / STEP_MS)), int(np.floor(t1 / STEP_MS))
    prev_t, prev_s = t0, 0.0
    for i in range(i0, i1 + 1):
        s = float(np.sum((params[i, cols] - a) * d)) / dd
        t = i * STEP_MS
        if s >= 0.5 and t > t0:
            if s == prev_s:
                return float(t)
            return float(prev_t + (0.5 - prev_s) / (s - prev_s) * (t - prev_t))
        prev_t, prev_s = t, s
    return (t0 + t1) / 2


def _cut_dikeys(ti: int, tk: Take) -> list[Dikey]:
    out = []
    hand_cols = np.r_[0:5]
    shape_cols = np.r_[5:17]
    end_ms = (len(tk.params) - 1) * STEP_MS
    for (s0, p0, ts0, tp0), (s1, p1, ts1, tp1) in zip(tk.keys, tk.keys[1:]):
        if not (0 <= ts0 < ts1 <= end_ms and 0 <= tp0 < tp1 <= end_ms):
            continue
        ms = transition_middle(tk.params, shape_cols, ts0, ts1)
        mp = transition_middle(tk.params, hand_cols, tp0, tp1)
        out.append(Dikey(ti, (s0, p0), (s1, p1), (float(ts0), ms, float(ts1)), (float(tp0), mp, float(tp1))))
    return out


def phone_centres(phonemes, end_ms: float) -> list[tuple[str, float, float, float]]:
    """(symbol, start, middle, end) of each phoneme, with silences ("_") before, between the groups
    (wherever the times leave a gap) and after; an edge silence's middle is SILENCE_HALF_MS from speech."""
    out = []
    prev_end = 0.0
    for j, (s, a, b, _g) in enumerate(phonemes):
        if j == 0:
            out.append((SILENCE, 0.0, max(0.0, a - SILENCE_HALF_MS), float(a)))
        elif a > prev_end:
            out.append((SILENCE, prev_end, (prev_end + a) / 2, float(a)))
        out.append((s, float(a), (a + b) / 2, float(b)))
        prev_end = float(b)
    last = max(float(end_ms), prev_end)
    out.append((SILENCE, prev_end, min(last, prev_end + SILENCE_HALF_MS), last))
    return out


def _cut_diphones(ti: int, tk: Take) -> list[Diphone]:
    end_ms = (len(tk.params) - 1) * STEP_MS
    cs = phone_centres(tk.phonemes, end_ms)
    out = []
    for (a, _, ma, ea), (b, sb, mb, _) in zip(cs, cs[1:]):
        if a == SILENCE and b == SILENCE:
            continue
        if 0 <= ma < mb <= end_ms:
            out.append(Diphone(ti, a, b, (ma, (ea + sb) / 2, mb)))
    return out
