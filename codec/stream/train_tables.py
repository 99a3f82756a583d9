"""Train the K layer's tables on French and write them to codec/data (run by hand).

    python -m codec.stream.train_tables [--hours 2]

input: generated French subtitles of the "train" split (``codec.stream.corpus``:
vocabulary and templates disjoint from the "test" split every figure is
measured on), phonetized with espeak-ng, timed at 4-7 syllables a second with
noisy durations, phased by both models; output:

- ``stream_k_bigram.tsv``: per context symbol (36 phonemes, NEWGROUP, START)
  the frequencies of the next symbol (36 phonemes, NEWGROUP, END), counts + 0.5,
  scaled to a total of about 16384;
- ``stream_k_durations.tsv``: per phoneme the frequencies of its duration in
  10 ms ticks 0..39 and of the escape (40), counts mixed with a broad
  log-normal prior (10 %) so that other speaking styles stay cheap;
- ``stream_k_contexts.tsv``: each adaptive context's initial P(1) in 1/4096,
  (ones + 1) / (bits + 2) over the training windows.
"""

from __future__ import annotations

import argparse
import math
import pathlib
from collections import defaultdict

import numpy as np

from . import corpus, klayer
from .arith import FreqTable, PROB_MAX, PROB_MIN


def train(hours: float = 2.0, seed: int = 7) -> tuple[list[str], list[str], list[str]]:
    counts_sym: dict[str, np.ndarray] = defaultdict(lambda: np.zeros(klayer.N_SYMBOLS))
    counts_dur: dict[str, np.ndarray] = defaultdict(lambda: np.zeros(klayer.DUR_DIRECT + 1))
    bits: dict[tuple[str, int], list[int]] = defaultdict(lambda: [0, 0])

    def count(name: str, i: int, b: int) -> None:
        if i < 0:
            if name.startswith("bigram"):
                counts_sym[name[6:]][b] += 1
            else:
                counts_dur[name[3:]][b] += 1
        else:
            bits[(name, i)][b] += 1

    tabs = klayer.default_tables()
    n_chunks = max(2, int(hours * 3600 / 600))
    for q in range(n_chunks):
        timing = ("gibert2005", "attina")[q % 2]
        lo = 4.0 + 3.0 * (q % 5) / 5
        sc = corpus.french_score(600, seed * 1000 + q, "train", timing, syl_rate=(lo, lo + 1.2),
                                 jitter=0.2 + 0.05 * (q % 3))
        for w in klayer.split_score(sc):
            klayer.encode(w, tabs, count)
    names = [*klayer.PHONEMES, "NEWGROUP", "START"]
    big = ["# K layer: next-symbol frequencies per context (columns: the 36 phonemes in chart order, NEWGROUP, END)"]
    for ci, name in enumerate(names):
        c = counts_sym[str(ci)] + 0.5
        if name == "NEWGROUP":
            c[klayer.NEWGROUP] = c[klayer.END] = 0.0   # impossible after a group mark: smallest frequency
        big.append("\t".join([name] + [str(x) for x in FreqTable.from_counts(list(c), 16384).freq]))
    dur = ["# K layer: duration frequencies per phoneme (columns: 0..39 ticks of 10 ms, escape)"]
    for si, p in enumerate(klayer.PHONEMES):
        c = counts_dur[p]
        n = c.sum()
        ticks = np.arange(klayer.DUR_DIRECT + 1)
        med = float(np.average(ticks, weights=c)) if n else 8.0
        prior = np.exp(-0.5 * ((np.log(np.maximum(ticks, 0.5)) - math.log(max(med, 1.0))) / 0.6) ** 2)
        prior[-1] = prior[-2] * 3
        prior /= prior.sum()
        mix = c + 0.1 * max(n, 100) * prior
        dur.append("\t".join([p] + [str(x) for x in FreqTable.from_counts(list(mix), 8192).freq]))
    ctx = ["# K layer: initial P(1) of the adaptive contexts, in 1/4096 (name, index, p1)"]
    for name, k in klayer.CONTEXTS.items():
        for i in range(k):
            n0, n1 = bits[(name, i)]
            p = int(round(4096 * (n1 + 1) / (n0 + n1 + 2)))
            ctx.append(f"{name}\t{i}\t{min(PROB_MAX, max(PROB_MIN, p))}")
    return big, dur, ctx


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=2.0)
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path(__file__).resolve().parent.parent / "data")
    a = ap.parse_args(argv)
    big, dur, ctx = train(a.hours)
    for name, lines in (("stream_k_bigram.tsv", big), ("stream_k_durations.tsv", dur),
                        ("stream_k_contexts.tsv", ctx)):
        (a.out / name).write_text("\n".join(lines) + "\n", encoding="utf-8")
        print(f"wrote {a.out / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
