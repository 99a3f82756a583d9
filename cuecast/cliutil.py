"""Small helpers every subcommand shares: JSON output, progress, options."""

from __future__ import annotations

import json
import sys
import time
from typing import Any, Iterable, Iterator, TypeVar

T = TypeVar("T")

#: set once by ``cuecast.cli.main`` from -q: no progress bar anywhere
_quiet = False


def set_quiet(quiet: bool) -> None:
    global _quiet
    _quiet = bool(quiet)


def is_quiet() -> bool:
    return _quiet


def on_terminal() -> bool:
    """Is stderr a terminal a person watches (where progress bars go)?"""
    return sys.stderr.isatty()


def check_output(path, what: str = "output") -> None:
    """Refuse, before any work, an output path that is a folder or whose folder does not exist."""
    if path is None:
        return
    import os
    full = os.path.abspath(os.fspath(path))
    if os.path.isdir(full):
        from codec.errors import InputError
        raise InputError(f"{path}: is a folder; give the {what} file to write in it")
    if not os.path.isdir(os.path.dirname(full)):
        from codec.errors import InputError
        raise InputError(f"{path}: the folder {os.path.dirname(full)} does not exist")


def add_json(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print the result as JSON for scripts")


def print_json(obj: Any) -> None:
    sys.stdout.write(json.dumps(obj, ensure_ascii=False, indent=1, default=_default) + "\n")


def _default(o):
    import numpy as np
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serializable")


class Progress:
    """A progress bar on stderr, shown only on a terminal and without -q (or when forced).

    with Progress(total, "encoding") as p: ... p.update(n)
    """

    def __init__(self, total: float | None, label: str, unit: str = "", enabled: bool | None = None):
        self.total, self.label, self.unit = total, label, unit
        self.done = 0.0
        self.enabled = (on_terminal() and not _quiet) if enabled is None else enabled
        self._t0 = time.monotonic()
        self._last = 0.0

    def __enter__(self):
        return self

    def update(self, n: float = 1) -> None:
        self.done += n
        now = time.monotonic()
        if self.enabled and (now - self._last > 0.1 or (self.total and self.done >= self.total)):
            self._last = now
            self._draw(now)

    def _draw(self, now: float) -> None:
        el = now - self._t0
        if self.total:
            frac = min(1.0, self.done / self.total)
            bar = "#" * int(frac * 30)
            eta = el / frac - el if frac > 0 else 0
            msg = f"\r{self.label} [{bar:<30}] {frac*100:5.1f}% {el:5.1f}s eta {eta:5.1f}s"
        else:
            msg = f"\r{self.label} {self.done:g}{self.unit} {el:5.1f}s"
        sys.stderr.write(msg)
        sys.stderr.flush()

    def __exit__(self, *exc):
        if self.enabled:
            self._draw(time.monotonic())
            sys.stderr.write("\n")
            sys.stderr.flush()
        return False


def track(items: Iterable[T], total: int | None, label: str) -> Iterator[T]:
    with Progress(total, label) as p:
        for it in items:
            yield it
            p.update(1)


class StageBar:
    """One progress bar per stage of a long job: ``say(stage, done, total)``."""

    def __init__(self):
        self.stage, self.bar = None, None

    def __call__(self, stage: str, done: float, total: float | None) -> None:
        if stage != self.stage:
            self.close()
            self.stage = stage
            self.bar = Progress(total, f"{stage:<14}").__enter__()
        self.bar.update(done - self.bar.done)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None
