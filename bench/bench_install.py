"""The set-top install: `pip install '.[decoder]'` in a fresh venv decodes the demo's programme.

    python -m bench install        (bench/results/install.md, install.json)

1. marks the demo's short programme with this checkout's full install (both carriers);
2. makes a fresh virtual environment under bench/results/install/, installs the
   package from this checkout with the ``decoder`` extra only (from PyPI: needs the
   registry), and lists what got installed;
3. runs that venv's ``cuecast decode --json`` on the marked programme, and its
   ``cuecast cues`` (an encoder command, which must say which extra it needs).

The table: packages installed, the set-top's forbidden ones found (Dask, matplotlib,
onnx, espeak-ng, phonemizer: none may be there), the keys decoded against the keys
sent, and the encoder command's refusal.
"""

from __future__ import annotations

import json
import pathlib
import shutil
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: what a set-top install must not pull in
FORBIDDEN = ("dask", "distributed", "matplotlib", "onnx", "phonemizer", "espeakng-loader", "torch")


def _run(cmd, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


def marked_programme(folder: pathlib.Path) -> tuple[pathlib.Path, int]:
    """The demo's short programme marked with both carriers, and the number of keys sent."""
    from cuecast.cli import main as cli_main
    from cuecast.demo import SHORT, build_sample
    s = build_sample(SHORT, folder / "samples", (640, 360))
    marked = folder / "short.cs.mp4"
    report = folder / "encode.json"
    with open(report, "w") as f:
        out, sys.stdout = sys.stdout, f
        try:
            rc = cli_main(["-q", "encode", str(s.media), "--subs", str(s.srt), "-o", str(marked),
                           "--carriers", "audio,video", "--video-preset", "veryfast", "--json"])
        finally:
            sys.stdout = out
    if rc not in (0, 4):
        raise RuntimeError(f"encode failed ({rc}); see {report}")
    return marked, int(json.loads(report.read_text())["keys"])


def fresh_decoder_venv(folder: pathlib.Path) -> tuple[pathlib.Path, list[dict], float]:
    venv = folder / "venv-decoder"
    shutil.rmtree(venv, ignore_errors=True)
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    r = _run([str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check", f"{ROOT}[decoder]"])
    if r.returncode:
        raise RuntimeError(f"pip install '.[decoder]' failed: {r.stderr.strip().splitlines()[-3:]}")
    packages = json.loads(_run([str(py), "-m", "pip", "list", "--format", "json"], check=True).stdout)
    return venv, packages, time.monotonic() - t0


def main(results: pathlib.Path) -> None:
    folder = results / "install"
    folder.mkdir(parents=True, exist_ok=True)
    marked, sent = marked_programme(folder)
    venv, packages, install_s = fresh_decoder_venv(folder)
    names = {p["name"].lower() for p in packages}
    cuecast = venv / "bin" / "cuecast"
    dec = _run([str(cuecast), "-q", "decode", str(marked), "-o", str(folder / "short.cued.mp4"), "--json"],
               cwd=folder)
    decoded = json.loads(dec.stdout)["keys"] if dec.returncode == 0 else None
    enc = _run([str(cuecast), "cues", "bonjour"], cwd=folder)
    row = {"packages installed": len(packages), "install s": round(install_s),
           "forbidden found": ", ".join(sorted(names & set(FORBIDDEN))) or "none",
           "decode exit": dec.returncode, "keys decoded": decoded, "keys sent": sent,
           "`cuecast cues` exit": enc.returncode, "its message": enc.stderr.strip()[:160]}
    from bench.tables import md_table
    (folder.parent / "install.json").write_text(json.dumps({"row": row, "packages": packages}, indent=1))
    (folder.parent / "install.md").write_text(
        "# The set-top install (`pip install '.[decoder]'`, fresh venv)\n\n" + md_table([row]) + "\n")
    print(md_table([row]))
    if dec.returncode or decoded != sent or names & set(FORBIDDEN) or enc.returncode != 2:
        raise RuntimeError(f"the decoder install is not as it should be: {row}")


if __name__ == "__main__":
    main(ROOT / "bench" / "results")
