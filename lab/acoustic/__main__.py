"""`python -m lab.acoustic train [--programmes N] [--epochs E] [-o FILE]`: rebuild the acoustic model."""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lab.acoustic", description=__doc__)
    ap.add_argument("command", choices=("train",))
    ap.add_argument("--programmes", type=int, default=150, help="40 s training programmes to generate")
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--freq-mask", type=int, default=None, help="widest frequency mask in mel bands (0: none)")
    ap.add_argument("--cache", help="keep the generated corpus in this .npz (and reuse it)")
    here = pathlib.Path(__file__).resolve().parents[2]
    ap.add_argument("-o", "--output", default=str(here / "encoder" / "data" / "acoustic_fr.onnx"))
    ap.add_argument("--json", action="store_true", help="print the training record as JSON")
    a = ap.parse_args(argv)
    from threadpoolctl import threadpool_limits

    from cuecast.material.voices import espeak_split
    from encoder import acoustic

    from . import corpus, train
    voices = list(espeak_split()[0])
    texts = corpus.sentences()
    t0 = time.process_time()
    pieces = corpus.load(a.cache) if a.cache and pathlib.Path(a.cache).exists() else []
    with threadpool_limits(limits=1):
        for k in range(len(pieces), a.programmes):
            pieces.append(corpus.programme(1000 * a.seed + k, voices, texts))
            if (k + 1) % 10 == 0:
                print(f"corpus: {k + 1}/{a.programmes} programmes", file=sys.stderr, flush=True)
        if a.cache:
            corpus.save(a.cache, pieces)
        n_val = max(2, a.programmes // 12)
        tr, va = pieces[n_val:], pieces[:n_val]
        gen_s = time.process_time() - t0
        net = train.train([p.feats for p in tr], [p.labels for p in tr],
                          ([p.feats for p in va], [p.labels for p in va]), epochs=a.epochs, seed=a.seed,
                          log=lambda s: print(s, file=sys.stderr, flush=True),
                          freq_mask=train.FREQ_MASK if a.freq_mask is None else a.freq_mask)
    meta = {"classes": list(acoustic.CLASSES), "training_voices": len(voices),
            "training_frames": int(sum(len(p.labels) for p in tr)), "programmes": a.programmes,
            "history": net.history, "corpus_cpu_s": round(gen_s, 1)}
    train.to_onnx(net, a.output, meta)
    rec = dict(meta, output=a.output, cpu_s=round(time.process_time() - t0, 1))
    print(json.dumps(rec, ensure_ascii=False) if a.json else
          f"{a.output}: {rec['training_frames']} frames from {len(voices)} voices, "
          f"validation frames right {net.history[-1]['val_frame_accuracy']:.1%}, {rec['cpu_s']} s CPU")
    return 0


if __name__ == "__main__":
    sys.exit(main())
