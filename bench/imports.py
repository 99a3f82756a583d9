"""The import graph between cuecast's packages, and the rules it must keep.

`python -m bench.imports [--json]` prints, for each pair of packages, how many
modules of the first import the second (at the top or inside a function: a lazy
import is an edge too), then each import that breaks a rule; exit status 1 if any.

The rules (docs/models.md and the README say why):
- ``codec`` (what goes on air and what both sides compute identically) imports
  nothing of cuecast above it;
- ``encoder`` and ``decoder`` import ``codec`` only, never each other nor the lab;
- a package's ``__main__.py`` may start the CLI (``python -m encoder`` is
  ``cuecast`` with the encoder's commands);
- ``lab`` (the simulated reference cuer, corpora, training, analysis, fuzzers,
  plots) and the test material kept in ``cuecast/material`` (``LAB_SIDE``: counted
  as the lab) are imported only by ``bench``, ``tests`` and the CLI's laboratory
  commands (``LAB_COMMANDS``); products never import them.
"""

from __future__ import annotations

import argparse
import ast
import json
import subprocess
import sys
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("codec", "encoder", "decoder", "cuecast", "lab", "bench", "tests")
#: what each package may import of the others (besides itself)
ALLOWED = {
    "codec": set(),
    "encoder": {"codec"},
    "decoder": {"codec"},
    "lab": {"codec", "encoder", "decoder"},     # it trains and measures what the products run
    "cuecast": {"codec", "encoder", "decoder"},
    "bench": set(PACKAGES) - {"tests"},
    "tests": set(PACKAGES),
}
#: the CLI's laboratory commands: they drive the lab and may import it (``synth``: its ``build``
#: fits the reference cuer's corpora, its ``--json``/``--png`` read a synthesis with the lab's
#: recognizer; ``cuecast.demo`` builds the sample programme from the test material)
LAB_COMMANDS = ("cuecast/commands/models.py", "cuecast/commands/analyze.py", "cuecast/commands/samples.py",
                "cuecast/commands/synth.py", "cuecast/demo.py")
#: modules kept in another package's tree that are the lab's: the test material (generated
#: programmes, voices, music, captures) lives in ``cuecast/material`` (dotted: ``cuecast.material``)
LAB_SIDE = ("cuecast/material/",)


@dataclass(frozen=True)
class Edge:
    module: str             # path of the importing file, from the repository's root
    line: int
    imported: str           # the dotted name imported
    source: str             # its package
    target: str             # the imported package


def _package_of(path: Path, root: Path) -> str | None:
    rel = path.relative_to(root).as_posix()
    if rel.startswith(LAB_SIDE):
        return "lab"
    top = rel.split("/")[0]
    return top if top in PACKAGES else None


def _target_of(name: str) -> str:
    """The package a dotted import name belongs to (``cuecast.material.x`` is the lab's)."""
    if any(name == p.rstrip("/").replace("/", ".") or name.startswith(p.replace("/", ".")) for p in LAB_SIDE):
        return "lab"
    return name.split(".")[0]


def _absolute(node: ast.ImportFrom, path: Path, root: Path) -> str:
    if not node.level:
        return node.module or ""
    parts = list(path.relative_to(root).with_suffix("").parts)
    base = parts[:len(parts) - node.level]
    return ".".join(base + ([node.module] if node.module else []))


def _sources(root: Path) -> list[Path]:
    """The Python files of the tree: those git tracks or would track (not venvs, results, builds)."""
    r = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "*.py"], cwd=root,
                       capture_output=True, text=True)
    if r.returncode == 0 and r.stdout.strip():
        return sorted(root / line for line in r.stdout.splitlines() if (root / line).is_file())
    return sorted(root.glob("*/**/*.py"))


def edges(root: Path = ROOT) -> list[Edge]:
    """Every import from one of cuecast's packages into another."""
    out = []
    for path in _sources(root):
        source = _package_of(path, root)
        if source is None:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [_absolute(node, path, root)]
            else:
                continue
            for name in names:
                target = _target_of(name)
                if target in PACKAGES and target != source:
                    out.append(Edge(path.relative_to(root).as_posix(), node.lineno, name, source, target))
    return out


def violations(found: list[Edge]) -> list[Edge]:
    bad = []
    for e in found:
        if e.target in ALLOWED[e.source]:
            continue
        if e.target == "lab" and e.module in LAB_COMMANDS:
            continue
        if e.target == "cuecast" and e.module.endswith("/__main__.py") and e.imported == "cuecast.cli":
            continue
        bad.append(e)
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.imports", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="the edges and the violations as JSON")
    args = ap.parse_args(argv)
    found = edges()
    bad = violations(found)
    if args.json:
        json.dump({"edges": [asdict(e) for e in found], "violations": [asdict(e) for e in bad]},
                  sys.stdout, indent=1)
        print()
        return 1 if bad else 0
    counts = Counter((e.source, e.target) for e in found)
    modules = {pair: len({e.module for e in found if (e.source, e.target) == pair}) for pair in counts}
    print("importing -> imported: modules (imports)")
    for (s, t), n in sorted(counts.items()):
        print(f"  {s:8s} -> {t:8s} {modules[s, t]:4d} ({n})")
    for e in bad:
        print(f"{e.module}:{e.line}: {e.source} imports {e.imported} ({e.target}): not allowed")
    print(f"{len(bad)} violation(s)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
