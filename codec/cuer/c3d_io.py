"""C3D read/write with marker names (the format Vicon and every mocap suite use).

input/output: markers (T, N, 3) float32 in mm with NaN where a marker was not
seen, the N marker labels and the frame rate. Missing markers are written
with a residual of -1 (the C3D convention) and read back as NaN.

A real recording names its markers its own way: ``read(path, name_map)``
renames them (``{"RHand:IDX3": "hand:index_tip", ...}``, a dict or a two-
column TSV file) and ``select(markers, labels, wanted)`` puts them in the
order a model expects (NaN for markers the recording lacks).
Ground truth, when there is any, lives beside the C3D file as
``<name>.truth.npz`` (evaluation only).
"""

from __future__ import annotations

import pathlib
import warnings

import numpy as np

from ..errors import InputError


def write(path, markers, labels, rate_hz: int = 120) -> None:
    import c3d
    markers = np.asarray(markers, np.float32)
    t, n, _ = markers.shape
    if len(labels) != n:
        raise ValueError(f"{n} markers but {len(labels)} labels")
    w = c3d.Writer(point_rate=float(rate_hz), analog_rate=0.0, point_scale=-1.0)
    w.set_point_labels([str(l) for l in labels])
    bad = ~np.isfinite(markers).all(-1)
    pts = np.zeros((t, n, 5), np.float32)
    pts[..., :3] = np.where(bad[..., None], 0.0, markers)
    pts[..., 3] = np.where(bad, -1.0, 0.0)
    empty = np.zeros((0, 0), np.float32)
    w.add_frames([(pts[i], empty) for i in range(t)])
    with open(path, "wb") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        w.write(fh)


def read(path, name_map=None) -> tuple[np.ndarray, tuple[str, ...], int]:
    """(markers (T, N, 3) float32 with NaN, labels, rate in Hz)."""
    import c3d
    path = pathlib.Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such C3D file; give a .c3d recording")
    try:
        with open(path, "rb") as fh, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = c3d.Reader(fh)
            labels = tuple(l.strip() for l in r.point_labels)
            rate = int(round(r.point_rate))
            frames = [p[:, :4].astype(np.float32) for _, p, _ in r.read_frames(copy=True)]
    except (ValueError, KeyError, IndexError, OSError, AssertionError) as e:
        raise InputError(f"{path}: not a readable C3D file ({e}); export it again from the capture software") from None
    if not frames:
        raise InputError(f"{path}: the C3D file has no frames")
    a = np.stack(frames)
    m = a[..., :3].copy()
    m[a[..., 3] < 0] = np.nan
    if name_map is not None:
        mp = load_name_map(name_map)
        labels = tuple(mp.get(l, l) for l in labels)
    return m, labels, rate


def load_name_map(name_map) -> dict[str, str]:
    if isinstance(name_map, dict):
        return dict(name_map)
    p = pathlib.Path(name_map)
    out = {}
    try:
        text = p.read_text("utf-8")
    except OSError as e:
        raise InputError(f"{p}: cannot read the marker-name map ({e.strerror})") from None
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.startswith("#"):
            continue
        parts = line.split("\t")
        if len(parts) != 2:
            raise InputError(f"{p}:{i}: expected 'recording name<TAB>cuecast name'")
        out[parts[0].strip()] = parts[1].strip()
    return out


def select(markers, labels, wanted) -> np.ndarray:
    """Markers in the order of `wanted` (NaN where the recording has no such label)."""
    idx = {l: i for i, l in enumerate(labels)}
    out = np.full(markers.shape[:1] + (len(wanted), 3), np.nan, np.float32)
    for j, w in enumerate(wanted):
        if w in idx:
            out[:, j] = markers[:, idx[w]]
    return out


def write_recording(directory, rec) -> pathlib.Path:
    """A corpus Recording as <name>.c3d plus <name>.truth.npz (ground truth, keys and phonemes as JSON)."""
    import json
    d = pathlib.Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    p = d / f"{rec.name}.c3d"
    write(p, rec.markers, rec.labels, rec.rate_hz)
    from dataclasses import asdict
    meta = json.dumps({"keys": [asdict(k) for k in rec.keys], "phonemes": [asdict(x) for x in rec.phonemes]},
                      ensure_ascii=False)
    np.savez_compressed(d / f"{rec.name}.truth.npz", meta=np.array(meta), **rec.truth)
    return p


def read_recording(path, name_map=None):
    """A Recording back from <name>.c3d (+ truth and labels beside it when present)."""
    import json
    from ..score import KeyGesture, PhonemeTime
    from .markers import Recording
    path = pathlib.Path(path)
    m, labels, rate = read(path, name_map)
    truth, keys, phon = {}, [], []
    tp = path.parent / (path.stem + ".truth.npz")
    if tp.is_file():
        z = np.load(tp, allow_pickle=False)
        truth = {k: z[k] for k in z.files if k != "meta"}
        if "meta" in z.files:
            meta = json.loads(str(z["meta"]))
            keys = [KeyGesture(**k) for k in meta["keys"]]
            phon = [PhonemeTime(**p) for p in meta["phonemes"]]
    return Recording(path.stem, m, labels, rate, truth, phon, keys)
