"""Run the benchmarks: `python -m bench [NAME ...]` (default: all bench_*.py modules).

Each module defines ``main(results_dir: pathlib.Path) -> None`` and writes its
tables (Markdown/CSV/JSON) and plots (PNG) under ``bench/results/``.
"""

from __future__ import annotations

import importlib
import pathlib
import pkgutil
import sys
import time


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0
    here = pathlib.Path(__file__).resolve().parent
    results = here / "results"
    results.mkdir(exist_ok=True)
    names = [m.name for m in pkgutil.iter_modules([str(here)]) if m.name.startswith("bench_")]
    if argv:
        names = [n for n in names if n in argv or n.removeprefix("bench_") in argv]
    failed = []
    for name in sorted(names):
        t0 = time.monotonic()
        print(f"== {name}", flush=True)
        try:
            importlib.import_module(f"bench.{name}").main(results)
        except Exception:  # one benchmark failing does not stop the others
            import traceback
            traceback.print_exc()
            failed.append(name)
        print(f"== {name}: {time.monotonic() - t0:.1f} s", flush=True)
    print(f"results in {results}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
