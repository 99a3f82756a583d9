"""pysrt 1.1.2's and webvtt-py 0.6.0's test files through `cuecast cues` and `cuecast encode`.

    python -m bench peers

Each of the 49 files (``tests/encoder/data/peers/``, sources and licences in its README) goes through
``cuecast cues --subs FILE --json`` and ``cuecast encode PROG --subs FILE --json --score S
--allow-undelivered`` on a generated 8 s programme (the issue's: most files run past its end),
each a process of its own. Measured per file: exit status (70: an internal error), whether a refusal
names the file, the peer's captions, the cues read and sent, the words the peer reads that cuecast
neither cues nor warns of (``bench.peer_subtitles.unaccounted``), and the encode's CPU time
(its process's user + sys). Writes ``bench/results/peers.md``, ``peers.csv``, ``peers.json``.
"""

from __future__ import annotations

import json
import pathlib
import resource
import subprocess
import sys
import tempfile

from bench import peer_subtitles as P
from bench.tables import md_table, write_csv

PROGRAMME_S = 8


def _cli(args: list[str], timeout: int = 1800) -> tuple[int, str, str, float]:
    """(exit status, stdout, stderr, CPU s of the process)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    r = subprocess.run([sys.executable, "-m", "cuecast", "-q", *args], capture_output=True, text=True,
                       timeout=timeout)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.returncode, r.stdout, r.stderr, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def programme(d: pathlib.Path) -> pathlib.Path:
    from cuecast.demo import short_programme
    from cuecast.material import programmes
    programmes.PROGRAMMES["peers8"] = short_programme("peers8", PROGRAMME_S, 1)
    try:
        return programmes.build("peers8", d, size=(320, 180)).media
    finally:
        programmes.PROGRAMMES.pop("peers8", None)


def _cues_row(path: pathlib.Path, peer) -> dict:
    rc, out, err, _ = _cli(["cues", "--subs", str(path), "--json"])
    row = {"cues exit": rc, "cues refusal names the file": None, "cues read": None, "unaccounted (cues)": None}
    if rc == 0:
        d = json.loads(out)
        got = P.Reading(warnings=d["warnings"], cues=[
            P.CuecastCue(c["index"], c["start_ms"], c["end_ms"],
                         set(P.words(c["text"])) | set(P.words(" ".join(e["text"] for e in c["events"]))))
            for c in d["cues"]])
        row["cues read"] = len(got.cues)
        row["unaccounted (cues)"] = len(P.unaccounted(path, peer or [], got))
        row["_missing"] = P.unaccounted(path, peer or [], got)
    elif rc == 2:
        row["cues refusal names the file"] = P.names_the_file(path, err)
        row["_refusal"] = err.strip().splitlines()[-1] if err.strip() else ""
    return row


def _encode_row(path: pathlib.Path, peer, prog: pathlib.Path, td: pathlib.Path) -> dict:
    from codec.score import Score
    score = td / "sent.json"
    score.unlink(missing_ok=True)
    rc, out, err, cpu = _cli(["encode", str(prog), "--subs", str(path), "-o", str(td / "out.mp4"), "--json",
                              "--score", str(score), "--allow-undelivered"])
    row = {"encode exit": rc, "encode CPU s": round(cpu, 1), "encode refusal names the file": None,
           "cues sent": None, "unaccounted (encode)": None}
    if rc in (0, 4) and score.exists():
        rep = json.loads(out)
        got = P.read_from_score(Score.load(str(score)), rep["warnings"], rep["duration_ms"])
        row["cues sent"] = len(got.cues)
        miss = P.unaccounted(path, peer or [], got)
        row["unaccounted (encode)"] = len(miss)
        row["_missing"] = row.get("_missing", []) + miss
    elif rc == 2:
        row["encode refusal names the file"] = P.names_the_file(path, err)
        row["_refusal_encode"] = err.strip().splitlines()[-1] if err.strip() else ""
    return row


def main(results_dir: pathlib.Path) -> None:
    results = pathlib.Path(results_dir)
    results.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="cuecast-peers-") as t:
        td = pathlib.Path(t)
        prog = programme(td)
        for k, path in enumerate(P.files()):
            peer = P.peer_captions(path)
            row = {"file": f"{path.parent.name}/{path.name}", "peer captions": None if peer is None else len(peer)}
            row.update(_cues_row(path, peer))
            enc = _encode_row(path, peer, prog, td)
            row["_missing"] = row.get("_missing", []) + enc.pop("_missing", [])
            row.update(enc)
            rows.append(row)
            print(f"peers: {k + 1}/{len(P.files())} {row['file']}: cues {row['cues exit']}, encode "
                  f"{row['encode exit']} ({row['encode CPU s']} s)", flush=True)
    internal = sum(r["cues exit"] == 70 or r["encode exit"] == 70 for r in rows)
    unnamed = sum(r["cues refusal names the file"] is False or r["encode refusal names the file"] is False for r in rows)
    lost = sum((r["unaccounted (cues)"] or 0) + (r["unaccounted (encode)"] or 0) for r in rows)
    summary = {"files": len(rows), "internal_errors": internal, "refusals_not_naming_the_file": unnamed,
               "captions_with_words_unaccounted": lost,
               "encode_cpu_max_s": max(r["encode CPU s"] for r in rows)}
    cols = [c for c in rows[0] if not c.startswith("_")]
    refusals = [{"file": r["file"], "refusal": r.get("_refusal") or r.get("_refusal_encode")} for r in rows
                if r.get("_refusal") or r.get("_refusal_encode")]
    missing = [m for r in rows for m in r["_missing"]]
    md = ["# Other parsers' test files through `cuecast cues` and `cuecast encode` (`python -m bench peers`)", "",
          f"{len(rows)} files (pysrt 1.1.2: 11, webvtt-py 0.6.0: 38), encode on a generated {PROGRAMME_S} s "
          f"programme. Internal errors: **{internal}**; refusals not naming the file: **{unnamed}**; captions "
          f"with a word the peer reads neither cued nor warned of: **{lost}**; encode CPU at most "
          f"{summary['encode_cpu_max_s']} s.", "", md_table(rows, cols), "", "Refusals:", "",
          md_table(refusals) if refusals else "(none)", ""]
    if missing:
        md += ["Words unaccounted:", "", md_table(missing[:200]), ""]
    (results / "peers.md").write_text("\n".join(md), "utf-8")
    write_csv(results / "peers.csv", rows, cols)
    (results / "peers.json").write_text(json.dumps({"summary": summary, "files": [
        {k: v for k, v in r.items()} for r in rows]}, indent=1, ensure_ascii=False), "utf-8")
    print("\n".join(md[:4]))


if __name__ == "__main__":
    main(pathlib.Path(__file__).resolve().parent / "results")
    sys.exit(0)
