"""The reference cuer's motion-capture corpora, recorded as a Vicon would.

input:  a random key (codec.rng) and a corpus number;
output: Recordings: markers (T, 113, 3) float32 mm at 120 Hz with NaN where a
        marker was not seen, the marker names, and, beside them for
        evaluation only, the ground truth (clean markers, joint angles, poses,
        articulations, phoneme times, key gestures).

Corpus 1 (hand only): every transition between the rest fist and the eight
shapes, twice, in free space (cameras all around: few occlusions).
Corpus 2 (face only): isolated French vowels and VCV items with V in [a],
[i], [u], the head free.
Corpus 3 (hand and face): the 238 sentences of ``lab/data/corpus3_sentences.txt``
cued by the reference cuer.

What the recording does to the clean markers: Gaussian noise (0.3 mm per
axis, about 0.5 mm in 3D); occlusion seen from the cameras in front of the
cuer (the hand hides face markers behind it; fingers hide each other);
random tracking gaps of 40-400 ms; and a small share of mislabelled frames
where two neighbouring markers swap labels for a few frames (the semi-
automatic labelling is not error-free).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from codec import rng as crng
from codec.cuer.markers import FACE, HAND, MARKERS, Recording

from . import performer

NOISE_SD_MM = 0.3
GAP_RATE_PER_S = 0.06        # per marker
SWAP_RATE_PER_S = 0.25       # per recording second
N_TRAIN_SENTENCES = 68

VCV_CONSONANTS = ("p", "b", "m", "f", "v", "t", "d", "n", "s", "z", "ʃ", "ʒ", "k", "ɡ", "l", "ʁ", "ɲ", "j", "w", "ɥ")
VOWELS = ("a", "i", "u", "y", "e", "ɛ", "o", "ɔ", "ø", "œ", "ə", "ɑ̃", "ɔ̃", "ɛ̃", "œ̃")


@dataclass(frozen=True)
class Sentence:
    text: str
    groups: tuple[tuple[str, ...], ...]


@lru_cache(maxsize=1)
def sentences() -> tuple[Sentence, ...]:
    """The 238 sentences of corpus 3 with their phonemes (precomputed, one breath group per '|')."""
    text = resources.files("lab").joinpath("data/corpus3_sentences.txt").read_text("utf-8")
    out = []
    for line in text.splitlines():
        if not line.strip() or line.startswith("#"):
            continue
        sent, ph = line.split("\t")
        groups = tuple(tuple(g.split()) for g in ph.split("|") if g.strip())
        out.append(Sentence(sent, groups))
    return tuple(out)


def record(perf: performer.Performance, rng: np.random.Generator, *, hand=True, face=True,
           occlusion=True, gaps=True, swaps=True, noise_sd=NOISE_SD_MM, name="") -> Recording:
    """What the capture system delivers for a performance."""
    clean = perf.markers
    if clean.shape[1] != 113:       # one part only: the other is not captured at all
        full = np.full((len(clean), 113, 3), np.nan)
        full[:, HAND if hand else FACE] = clean
        clean = full
    n = len(clean)
    labels = MARKERS
    hidx = slice(0, 50) if hand else None
    fidx = slice(50, 113) if face else None
    m = clean + rng.normal(0, noise_sd, clean.shape)
    hide = np.zeros(clean.shape[:2], bool)
    if occlusion:
        hide |= occluded(clean, hidx, fidx)
    if gaps:
        rate = perf.rate_hz
        for j in range(clean.shape[1]):
            k = rng.poisson(GAP_RATE_PER_S * n / rate)
            for _ in range(k):
                s = rng.integers(0, n)
                L = int(rng.uniform(0.04, 0.4) * rate)
                hide[s:s + L, j] = True
    swapped = np.zeros(clean.shape[:2], bool)
    if swaps:
        # two neighbouring markers exchange labels for a few frames
        k = rng.poisson(SWAP_RATE_PER_S * n / perf.rate_hz)
        ref = clean[n // 2]
        for _ in range(k):
            cand = np.nonzero(np.isfinite(ref).all(-1))[0]
            j = int(cand[rng.integers(0, len(cand))])
            dd = np.linalg.norm(ref - ref[j], axis=-1)
            dd[j] = np.inf
            dd[~np.isfinite(dd)] = np.inf
            i = int(np.argsort(dd)[rng.integers(0, 3)])
            s = rng.integers(0, n)
            L = int(rng.integers(3, 30))
            a, b = m[s:s + L, j].copy(), m[s:s + L, i].copy()
            m[s:s + L, j], m[s:s + L, i] = b, a
            swapped[s:s + L, [i, j]] = True
    m[hide] = np.nan
    clean = np.where(np.isfinite(clean), clean, np.nan)
    truth = {"markers": clean.astype(np.float32), "angles": perf.angles.astype(np.float32),
             "palm": perf.palm.astype(np.float32), "articulation": perf.articulation.astype(np.float32),
             "head": perf.head.astype(np.float32), "head_share": np.array(perf.head_share),
             "swapped": swapped & ~hide}
    return Recording(name, m.astype(np.float32), labels, perf.rate_hz, truth, perf.phonemes, perf.keys)


#: camera directions (toward the cameras, head/world frame): in front, to either side, from above
VIEWS = np.array([[1.0, 0.0, 0.0], [0.77, 0.64, 0.0], [0.77, -0.64, 0.0], [0.8, 0.0, 0.6]])
OCCLUDER_RADIUS_MM = 8.0


def occluded(clean, hidx, fidx, views=VIEWS, min_views: int = 2) -> np.ndarray:
    """(T, N) True where fewer than `min_views` camera directions see a marker.

    A marker is hidden in a view by a hand marker in front of it (along the
    view) within OCCLUDER_RADIUS_MM across it: fingers hide one another and
    the hand hides the face; the face never hides the hand.
    """
    n_all, nm = clean.shape[:2]
    if hidx is None:
        return np.zeros((n_all, nm), bool)
    step = 3     # occlusion changes slowly: decide it every 25 ms
    clean = np.asarray(clean[::step], np.float32)
    n = len(clean)
    seen = np.zeros((n, nm), int)
    for v in views:
        v = (v / np.linalg.norm(v)).astype(np.float32)
        depth_all = clean @ v
        across = clean - depth_all[..., None] * v
        hacross, hdepth = across[:, hidx], depth_all[:, hidx]
        d2 = ((across * across).sum(-1)[:, :, None] + (hacross * hacross).sum(-1)[:, None, :]
              - 2 * np.einsum("tic,tjc->tij", across, hacross))
        front = hdepth[:, None, :] > depth_all[:, :, None] + 5.0
        hid = ((d2 < OCCLUDER_RADIUS_MM ** 2) & front).any(-1)
        seen += ~hid
    return np.repeat(seen < min_views, step, axis=0)[:n_all]


def corpus1(key: bytes = crng.DEFAULT_KEY, repeats: int = 2) -> list[Recording]:
    """Hand only: an Eulerian tour through every ordered pair of shapes 0-8, `repeats` times."""
    out = []
    for r in range(repeats):
        g = crng.generator(key, "cuer-corpus1", r)
        seq = _euler_tour(9, g)
        perf = performer.perform_shapes(seq, g)
        out.append(record(perf, g, face=False, occlusion=False, name=f"corpus1-{r:02d}"))
    return out


def _euler_tour(n: int, g) -> list[int]:
    """A closed walk using every ordered pair (a, b), a != b, once (Hierholzer)."""
    adj = {a: [b for b in g.permutation(n).tolist() if b != a] for a in range(n)}
    stack, tour = [0], []
    while stack:
        v = stack[-1]
        if adj[v]:
            stack.append(adj[v].pop())
        else:
            tour.append(stack.pop())
    return tour[::-1]


def corpus2_items() -> list[tuple[str, list[str]]]:
    items = [(v, [v]) for v in VOWELS]
    for v in ("a", "i", "u"):
        for c in VCV_CONSONANTS:
            items.append((f"{v}{c}{v}", [v, c, v]))
    return items


def corpus2(key: bytes = crng.DEFAULT_KEY) -> list[Recording]:
    """Face only: isolated vowels and VCV items, head free, every marker mostly visible."""
    out = []
    for i, (name, ph) in enumerate(corpus2_items()):
        g = crng.generator(key, "cuer-corpus2", i)
        perf = performer.perform_face(ph, g)
        out.append(record(perf, g, hand=False, name=f"corpus2-{name}"))
    return out


def corpus3_sentence(i: int, key: bytes = crng.DEFAULT_KEY, groups=None) -> Recording:
    """Sentence i of corpus 3 (0-based), cued and recorded; deterministic per (key, i)."""
    g = crng.generator(key, "cuer-corpus3", i)
    if groups is None:
        groups = [list(x) for x in sentences()[i].groups]
    perf = performer.perform(groups, g)
    return record(perf, g, name=f"corpus3-{i:03d}")


def corpus3(indices, key: bytes = crng.DEFAULT_KEY):
    """Sentences of corpus 3, one Recording at a time (a generator: the whole corpus is > 200k frames)."""
    for i in indices:
        yield corpus3_sentence(int(i), key)
