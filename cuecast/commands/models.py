"""`cuecast models train|evaluate|corpus`: the virtual cuer's hand and face models.

train     corpora of the reference cuer (or your C3D recordings) -> models
          (``codec/data/models/cuer.npz`` and its ONNX graph ``cuer.onnx``)
evaluate  mean absolute marker error on the 170 test sentences of corpus 3,
          with noise, occlusion and mislabelled markers, and with 20 % of
          each frame's markers hidden; variance explained; ONNX vs numpy
corpus    write the reference cuer's corpora as C3D files (+ ground truth)
"""

from __future__ import annotations

import argparse
import pathlib
import tempfile

from codec.errors import InputError
from cuecast.cli import Command
from cuecast.cliutil import Progress, add_json, print_json


def _add_key(p):
    p.add_argument("--key", metavar="FILE", help="random key file (default: the public test key); "
                                                 "the same key gives the same corpora and models")


def _recordings(directory, name_map):
    from codec.cuer import c3d_io
    d = pathlib.Path(directory)
    if not d.is_dir():
        raise InputError(f"{d}: not a folder; give the folder that holds the .c3d recordings")
    files = sorted(d.rglob("*.c3d"))
    if not files:
        raise InputError(f"{d}: no .c3d files in it")
    from codec.cuer.markers import MARKERS
    out = []
    with Progress(len(files), "reading C3D") as pr:
        for f in files:
            r = c3d_io.read_recording(f, name_map)
            r.markers = c3d_io.select(r.markers, r.labels, MARKERS)
            r.labels = MARKERS
            if r.rate_hz != 120:
                raise InputError(f"{f}: recorded at {r.rate_hz} Hz; the models expect 120 Hz, resample it first")
            out.append(r)
            pr.update(1)
    return out


def _train_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--c3d", metavar="DIR", help="train from the C3D recordings in DIR (labels hand:<marker>, "
                                                "face:<marker>, or mapped with --name-map) instead of the reference cuer")
    p.add_argument("--name-map", metavar="TSV", help="recording marker name <TAB> cuecast name, one per line")
    p.add_argument("--out", metavar="DIR", help="where to write cuer.npz and cuer.onnx (default: the package's models)")
    p.add_argument("--sentences", type=int, default=68, help="training sentences of corpus 3 (default 68, the paper's)")
    _add_key(p)
    add_json(p)


def _train(args) -> int:
    from codec import rng
    from codec.cuer import models
    from lab.cuer import models as lab_models, onnx_export
    key = rng.load_key(args.key)
    out = pathlib.Path(args.out) if args.out else models.default_dir()
    out.mkdir(parents=True, exist_ok=True)
    if args.c3d:
        recs = _recordings(args.c3d, args.name_map)
        m = lab_models.train_from_recordings(recs, recs, recs, meta={"source": f"C3D recordings in {args.c3d}",
                                                                    "files": [r.name for r in recs]})
    else:
        with Progress(args.sentences, "corpus 3 (training sentences)") as pr:
            m = lab_models.train_reference(key, args.sentences, progress=pr.update)
    m.save(out / models.MODEL_NAME)
    onnx_export.export(m, out / models.ONNX_NAME)
    from codec.cuer import recognize               # the recognizer of `encode --capture`, on the same cuer
    from codec.errors import ModelError
    from lab.cuer import recognize as lab_recognize
    try:
        if args.c3d:
            rec = lab_recognize.train(recs, m)         # needs the keys given (<name>.truth.npz beside each file)
        else:
            with Progress(68, "recognizer (corpus 3)") as pr:
                rec = lab_recognize.train_reference(m, key, progress=pr.update)
        recognize.save(rec, out / recognize.RECOGNIZER_NAME)
    except ModelError as e:
        print(f"warning: no recognizer trained ({e}); `encode --capture` keeps the shipped one")
    res = {"models": str(out / models.MODEL_NAME), "onnx": str(out / models.ONNX_NAME), **m.meta,
           "hand_variance_explained": m.hand.variance_explained, "face_variance_explained": m.face.variance_explained}
    if args.json:
        print_json(res)
    else:
        print(f"models written to {res['models']} and {res['onnx']} "
              f"(hand: {res['n_hand_train']} training frames, face: {res['n_face_train']})")
    return 0


def _eval_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--models", metavar="NPZ", help="models file (default: the shipped ones)")
    p.add_argument("--c3d", metavar="DIR", help="evaluate on C3D recordings with ground truth beside them "
                                                "(<name>.truth.npz) instead of the reference test sentences")
    p.add_argument("--name-map", metavar="TSV", help="marker-name map for --c3d")
    p.add_argument("--first", type=int, default=68, help="first test sentence of corpus 3 (default 68)")
    p.add_argument("--count", type=int, default=170, help="number of test sentences (default 170)")
    p.add_argument("--stride", type=int, default=10, help="evaluate every N-th frame (default 10: 12 Hz)")
    _add_key(p)
    add_json(p)


def _evaluate(args) -> int:
    from codec import rng
    import numpy as np
    from codec.cuer import models
    from lab.cuer import corpus, models as lab_models, onnx_export
    key = rng.load_key(args.key)
    m = models.load(args.models)
    if args.c3d:
        recs = _recordings(args.c3d, args.name_map)
        recs = [r for r in recs if "markers" in r.truth]
        if not recs:
            raise InputError(f"{args.c3d}: no recording has its ground truth (<name>.truth.npz) beside it")
        it, n = iter(recs), len(recs)
    else:
        idx = range(args.first, min(args.first + args.count, len(corpus.sentences())))
        it, n = corpus.corpus3(idx, key), len(idx)
    if args.stride < 1:
        raise InputError("--stride must be at least 1")
    with Progress(n, "evaluating") as pr:
        res = lab_models.evaluate(m, it, stride=args.stride, key=key, progress=pr.update)
    # ONNX against numpy on parameters fitted to real frames and on random ones
    g = rng.generator(key, "models-evaluate-onnx")
    sample = corpus.corpus3_sentence(args.first if not args.c3d else 0, key).markers[::15]
    params = m.fit(sample)
    params = np.concatenate([params, params + g.normal(0, 1, params.shape) * 0.5 * np.r_[
        m.hand.a["sd_mH"], m.hand.a["sd_A"], m.face.a["sd_mF"], m.face.a["sd_F"]]])
    onnx_path = pathlib.Path(args.models).with_suffix(".onnx") if args.models else models.default_dir() / models.ONNX_NAME
    with tempfile.TemporaryDirectory() as td:
        if not onnx_path.is_file():
            onnx_path = pathlib.Path(td) / models.ONNX_NAME
            onnx_export.export(m, onnx_path)
        res["onnx_max_diff_mm"] = onnx_export.max_difference_mm(m, onnx_path, params)
    if args.json:
        print_json(res)
    else:
        print(f"hand {res['hand_mae_mm']:.2f} mm, face {res['face_mae_mm']:.2f} mm (missing markers: hand "
              f"{res['hand_missing_mae_mm']:.2f}, face {res['face_missing_mae_mm']:.2f}) on {res['n_sentences']} "
              f"sentences, {res['n_frames']} frames; ONNX max diff {res['onnx_max_diff_mm']:.2g} mm")
    return 0


def _corpus_args(p):
    p.add_argument("out", metavar="DIR", help="folder for the .c3d files and their .truth.npz")
    p.add_argument("--which", default="1,2,3", help="corpora to write, e.g. 1,2 or 3 (default 1,2,3)")
    p.add_argument("--sentences", default="0:238", help="corpus 3 sentences as FIRST:END (default 0:238)")
    _add_key(p)


def _corpus(args) -> int:
    from codec import rng
    from codec.cuer import c3d_io
    from lab.cuer import corpus
    key = rng.load_key(args.key)
    which = {w.strip() for w in args.which.split(",")}
    try:
        a, b = (int(x) for x in args.sentences.split(":"))
    except ValueError:
        raise InputError(f"--sentences {args.sentences!r}: give FIRST:END, e.g. 0:68") from None
    out = pathlib.Path(args.out)
    recs = []
    if "1" in which:
        recs += corpus.corpus1(key)
    if "2" in which:
        recs += corpus.corpus2(key)
    for r in recs:
        c3d_io.write_recording(out, r)
    if "3" in which:
        with Progress(b - a, "corpus 3") as pr:
            for r in corpus.corpus3(range(a, b), key):
                c3d_io.write_recording(out, r)
                pr.update(1)
    return 0


COMMANDS = [
    Command(name="models train", help="train the hand and face models (reference cuer or C3D recordings)",
            add_arguments=_train_args, run=_train, side="any", description=__doc__),
    Command(name="models evaluate", help="marker errors of the models on the test sentences, ONNX check",
            add_arguments=_eval_args, run=_evaluate, side="any", description=__doc__),
    Command(name="models corpus", help="write the reference cuer's corpora as C3D with ground truth",
            add_arguments=_corpus_args, run=_corpus, side="any", description=__doc__),
]
