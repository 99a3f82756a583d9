"""The tables every bench writes: rows (dicts) as CSV and as Markdown.

    write_csv(path, rows, cols=None)    CSV with a header; nothing written for no rows
    md_table(rows, cols=None, fmt=cell)  a Markdown table (no trailing newline)

Columns are ``cols`` or, without it, every key of the rows in the order first seen; a cell a row
lacks is empty, a key not in ``cols`` is left out.
"""

from __future__ import annotations

import csv
import pathlib
from typing import Callable, Iterable


def _columns(rows: list[dict], cols: Iterable[str] | None) -> list[str]:
    return list(cols) if cols is not None else list(dict.fromkeys(k for r in rows for k in r))


def cell(v) -> str:
    """A value as a table cell: None is empty."""
    return "" if v is None else str(v)


def write_csv(path: pathlib.Path, rows: list[dict], cols: Iterable[str] | None = None) -> None:
    if not rows:
        return
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=_columns(rows, cols), extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)


def md_table(rows: list[dict], cols: Iterable[str] | None = None, fmt: Callable[[object], str] = cell) -> str:
    cols = _columns(rows, cols)
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    out += ["| " + " | ".join(fmt(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(out)
