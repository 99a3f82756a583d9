"""The longest functions of the products' packages, and the rule they keep.

`python -m bench.funclen [--top N] [--limit L]` prints the N longest functions (and methods) of
``codec``, ``encoder`` and ``decoder`` (lines from ``def`` to the last line of the body, the
docstring and comments included), then each one over L lines (default ``LIMIT``); exit status 1
if any. The laboratory (``lab``), ``bench``, ``cuecast`` and the tests are not held to it.
"""

from __future__ import annotations

import argparse
import ast
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("codec", "encoder", "decoder")
#: no function of PACKAGES is longer (issue 26: one screen, read at once)
LIMIT = 80


@dataclass(frozen=True)
class Function:
    path: str          # relative to the root, posix
    line: int
    name: str          # Class.method for methods
    lines: int


def functions(root: Path = ROOT, packages=PACKAGES) -> list[Function]:
    """Every function and method of ``packages`` under ``root``, longest first."""
    out: list[Function] = []
    for pkg in packages:
        for path in sorted((root / pkg).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
            rel = path.relative_to(root).as_posix()
            out += _walk(tree, rel, "")
    return sorted(out, key=lambda f: (-f.lines, f.path, f.line))


def _walk(node, rel: str, prefix: str) -> list[Function]:
    found = []
    for child in ast.iter_child_nodes(node):
        if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
            name = prefix + child.name
            found.append(Function(rel, child.lineno, name, child.end_lineno - child.lineno + 1))
            found += _walk(child, rel, name + ".")
        elif isinstance(child, ast.ClassDef):
            found += _walk(child, rel, prefix + child.name + ".")
        else:
            found += _walk(child, rel, prefix)
    return found


def too_long(found: list[Function], limit: int = LIMIT) -> list[Function]:
    return [f for f in found if f.lines > limit]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.funclen", description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=10, help="how many of the longest to list (default 10)")
    ap.add_argument("--limit", type=int, default=LIMIT, help=f"the most lines a function may have (default {LIMIT})")
    a = ap.parse_args(argv)
    found = functions()
    print(f"the {a.top} longest functions of {', '.join(PACKAGES)} ({len(found)} in all):")
    for f in found[:a.top]:
        print(f"  {f.lines:4d}  {f.path}:{f.line} {f.name}")
    bad = too_long(found, a.limit)
    for f in bad:
        print(f"{f.path}:{f.line}: {f.name} is {f.lines} lines (at most {a.limit})")
    print(f"{len(bad)} function(s) over {a.limit} lines")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
