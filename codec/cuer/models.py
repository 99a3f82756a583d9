"""The trained hand and face models as one object: 29 parameters <-> 113 markers.

input:  a frame's 29 parameters (``codec.cuer.PARAM_SLICES``: pmH 5, paH 12,
        pmF 5, paF 7), or its 113 markers (50 hand then 63 face, mm, NaN
        where not seen);
output: the markers, or the parameters fitted to the visible markers.

``load()`` reads the shipped ``codec/data/models/cuer.npz`` (``make models``
rebuilds it; the training and the evaluation are ``lab.cuer.models``).
"""

from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from . import N_PARAMS, PARAM_SLICES
from .facemodel import FaceModel
from .handmodel import HandModel

FORMAT = "cuecast-cuer-models"
VERSION = 1
MODEL_NAME = "cuer.npz"
ONNX_NAME = "cuer.onnx"


def default_dir() -> pathlib.Path:
    return pathlib.Path(str(resources.files("codec").joinpath("data/models")))


@dataclass
class Models:
    hand: HandModel
    face: FaceModel
    meta: dict = field(default_factory=dict)

    def generate(self, params) -> np.ndarray:
        """(..., 29) parameters -> (..., 113, 3) markers (hand then face)."""
        p = np.asarray(params, float)
        h = self.hand.generate(p[..., PARAM_SLICES["pmH"]], p[..., PARAM_SLICES["paH"]])
        f = self.face.generate(p[..., PARAM_SLICES["pmF"]], p[..., PARAM_SLICES["paF"]])
        return np.concatenate([h, f], -2)

    def fit(self, markers) -> np.ndarray:
        """(n, 113, 3) markers with NaN -> (n, 29) parameters."""
        m = np.asarray(markers, float)
        out = np.zeros((len(m), N_PARAMS))
        hx = self.hand.fit(m[:, :50])
        fx = self.face.fit(m[:, 50:])
        out[:, :17], out[:, 17:] = hx, fx
        return out

    def save(self, path) -> None:
        arrays = {f"hand_{k}": v for k, v in self.hand.a.items()}
        arrays.update({f"face_{k}": v for k, v in self.face.a.items()})
        meta = dict(self.meta, format=FORMAT, version=VERSION)
        np.savez_compressed(path, meta=np.array(json.dumps(meta)), **{k: np.asarray(v, np.float64) for k, v in arrays.items()})


def load(path=None) -> Models:
    """The trained models (the shipped ones by default)."""
    from ..modelfile import load_npz
    p = pathlib.Path(path) if path is not None else default_dir() / MODEL_NAME

    def build(z, meta) -> Models:
        return Models(HandModel({k[5:]: z[k] for k in z.files if k.startswith("hand_")}),
                      FaceModel({k[5:]: z[k] for k in z.files if k.startswith("face_")}), meta)
    return load_npz(p, FORMAT, VERSION, "trained cuer models", "`make models` (or `cuecast models train`)", build)
