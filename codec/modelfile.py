"""The shipped model files' one loader: an ``.npz`` with a JSON ``meta`` naming its format and version.

``load_npz(path, format, version, what, remedy, build)`` opens the file, checks that its ``meta``
names this format and version, and hands the arrays and the meta to ``build``; the object it builds
is kept per path (a second call costs nothing). Whatever goes wrong is a ``ModelError`` that names
the file and says how to make it again (``remedy``): missing, unreadable, of another format or version.
The cuer models (``codec.cuer.models``) and the synthesis dictionary (``codec.synth.dictionary``) load so.
"""

from __future__ import annotations

import json
import pathlib
from typing import Callable, TypeVar

import numpy as np

from .errors import ModelError

T = TypeVar("T")

_CACHE: dict[tuple[str, str], object] = {}


def load_npz(path, fmt: str, version: int, what: str, remedy: str,
             build: Callable[[np.lib.npyio.NpzFile, dict], T]) -> T:
    """``build(arrays, meta)`` of the model file at ``path`` (cached per format and path)."""
    p = pathlib.Path(path)
    key = (fmt, str(p))
    if key in _CACHE:
        return _CACHE[key]
    if not p.is_file():
        raise ModelError(f"{p}: no {what}; run {remedy}")
    try:
        with np.load(p, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("format") != fmt or int(meta.get("version", 0)) != version:
                raise ModelError(f"{p}: {what} of format {meta.get('format')} v{meta.get('version')}, "
                                 f"this cuecast reads {fmt} v{version}; run {remedy} again")
            obj = build(z, meta)
    except (OSError, KeyError, ValueError, IndexError) as e:
        raise ModelError(f"{p}: unreadable {what} ({e}); run {remedy} again") from None
    _CACHE[key] = obj
    return obj
