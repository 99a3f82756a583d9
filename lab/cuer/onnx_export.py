"""The generative direction of the models as an ONNX graph (parameters -> markers).

input: trained Models; output: an ONNX model with one input ``params``
(N, 29) float32 and one output ``markers`` (N, 113, 3) float32 in mm, built
node by node with ``onnx.helper`` (MatMul, Add, Mul, Cos, Sin, Gather,
Reshape...), so the decoder can run it with onnxruntime and no Python model
code. ``run(path, params)`` evaluates it; the result matches
``Models.generate`` within 0.01 mm (float32 arithmetic).
"""

from __future__ import annotations

import numpy as np

from codec.cuer import PARAM_SLICES
from codec.cuer.facemodel import ROT_SCALE as FACE_ROT
from codec.cuer.handmodel import ROT_SCALE as HAND_ROT, _PI, _PJ

OPSET = 17


class _G:
    def __init__(self):
        self.nodes, self.inits, self.n = [], [], 0

    def const(self, value, dtype=np.float32, name=None):
        from onnx import numpy_helper
        self.n += 1
        name = name or f"c{self.n}"
        self.inits.append(numpy_helper.from_array(np.asarray(value, dtype=dtype), name))
        return name

    def op(self, kind, *inputs, **attrs):
        from onnx import helper
        self.n += 1
        out = f"{kind.lower()}{self.n}"
        self.nodes.append(helper.make_node(kind, list(inputs), [out], **attrs))
        return out

    def slice(self, x, start, end, axis):
        return self.op("Slice", x, self.const([start], np.int64), self.const([end], np.int64),
                       self.const([axis], np.int64))

    def rodrigues(self, r):
        """(..., 3) rotation vectors -> (..., 3, 3) matrices."""
        th2 = self.op("Add", self.op("ReduceSum", self.op("Mul", r, r), self.const([-1], np.int64), keepdims=1),
                      self.const(1e-12))
        th = self.op("Sqrt", th2)
        a = self.op("Div", self.op("Sin", th), th)
        b = self.op("Div", self.op("Sub", self.const(1.0), self.op("Cos", th)), th2)
        rx, ry, rz = (self.slice(r, i, i + 1, -1) for i in range(3))
        zero = self.op("Mul", rx, self.const(0.0))
        neg = lambda v: self.op("Neg", v)
        rows = [self.op("Concat", zero, neg(rz), ry, axis=-1), self.op("Concat", rz, zero, neg(rx), axis=-1),
                self.op("Concat", neg(ry), rx, zero, axis=-1)]
        k = self.op("Concat", *[self.op("Unsqueeze", x, self.const([-2], np.int64)) for x in rows], axis=-2)
        kk = self.op("MatMul", k, k)
        a3 = self.op("Unsqueeze", a, self.const([-1], np.int64))
        b3 = self.op("Unsqueeze", b, self.const([-1], np.int64))
        return self.op("Add", self.op("Add", self.const(np.eye(3)), self.op("Mul", a3, k)), self.op("Mul", b3, kk))


def build(models):
    """The onnx.ModelProto of models.generate."""
    from onnx import TensorProto, helper
    g = _G()
    H, F = models.hand.a, models.face.a
    x = "params"
    sl = lambda name: g.slice(x, PARAM_SLICES[name].start, PARAM_SLICES[name].stop, 1)
    # hand: motion
    mvt = g.op("Add", g.op("MatMul", sl("pmH"), g.const(H["eigv_mH"])), g.const(H["mean_mH"]))
    rv = g.op("Mul", g.slice(mvt, 0, 3, 1), g.const(1.0 / HAND_ROT))
    t = g.slice(mvt, 3, 6, 1)
    R = g.op("MatMul", g.const(H["R_mean"]), g.rodrigues(rv))                 # (N, 3, 3)
    # hand: shape
    W = H["eigv_A"] @ H["E"]
    ae = g.op("Add", g.op("MatMul", sl("paH"), g.const(W)), g.const(H["mean_A"] @ H["E"]))
    trig = g.op("Concat", g.op("Cos", ae), g.op("Sin", ae), axis=1)
    prod = g.op("Mul", g.op("Gather", trig, g.const(_PI, np.int64), axis=1),
                g.op("Gather", trig, g.const(_PJ, np.int64), axis=1))
    feats = g.op("Concat", trig, prod, axis=1)
    loc = g.op("Add", g.op("MatMul", feats, g.const(H["Xang"][1:])), g.const(H["Xang"][0]))
    loc = g.op("Reshape", loc, g.const([-1, 50, 3], np.int64))
    hand = g.op("Add", g.op("MatMul", loc, g.op("Transpose", R, perm=[0, 2, 1])),
                g.op("Unsqueeze", t, g.const([1], np.int64)))
    # face: per-marker weighted head motion applied to the articulated shape
    mv = g.op("Add", g.op("MatMul", sl("pmF"), g.const(F["eigv_mF"])), g.const(F["mean_mF"]))   # (N, 6)
    mw = g.op("Mul", g.op("Unsqueeze", mv, g.const([1], np.int64)), g.const(F["wmF"][:, None]))  # (N, 63, 6)
    Rf = g.rodrigues(g.op("Mul", g.slice(mw, 0, 3, 2), g.const(1.0 / FACE_ROT)))                 # (N, 63, 3, 3)
    shp = g.op("Add", g.op("MatMul", sl("paF"), g.const(F["eigv_F"])), g.const(F["mean_F"]))
    shp = g.op("Reshape", shp, g.const([-1, 63, 3, 1], np.int64))
    moved = g.op("Add", g.op("Squeeze", g.op("MatMul", Rf, shp), g.const([-1], np.int64)), g.slice(mw, 3, 6, 2))
    face = g.op("Add", g.op("MatMul", moved, g.const(F["R_ref"].T)), g.const(F["t_ref"]))
    out = g.op("Concat", hand, face, axis=1)
    g.nodes.append(helper.make_node("Identity", [out], ["markers"]))
    graph = helper.make_graph(g.nodes, "cuecast_cuer", [helper.make_tensor_value_info("params", TensorProto.FLOAT, ["N", 29])],
                              [helper.make_tensor_value_info("markers", TensorProto.FLOAT, ["N", 113, 3])], g.inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="cuecast")
    model.ir_version = 8
    import onnx
    onnx.checker.check_model(model)
    return model


def export(models, path) -> None:
    import onnx
    onnx.save(build(models), str(path))


def session(path):
    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def run(path_or_session, params) -> np.ndarray:
    s = session(path_or_session) if not hasattr(path_or_session, "run") else path_or_session
    return s.run(["markers"], {"params": np.asarray(params, np.float32)})[0]


def max_difference_mm(models, path, params) -> float:
    """Largest marker difference between onnxruntime and numpy on these parameters."""
    return float(np.max(np.abs(run(path, params).astype(float) - models.generate(params))))
