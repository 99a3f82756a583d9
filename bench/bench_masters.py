"""Masters as broadcasters deliver them: 5.1 and 7.1, E-AC-3, one mono track per channel, two languages.

    python -m bench masters      # CUECAST_BENCH_MASTERS_ONLY=journal-5.1-aac (a comma list) for some

Each master (cuecast/material/masters.py: a sample programme's speech alone in the centre, its music
bed on the front pair, the surrounds and the LFE) is encoded with the audio carrier alone
(`cuecast encode --json`, the track chosen by cuecast), then decoded (`cuecast decode --score`) as it
is and, for the multichannel ones, from the stereo downmix a viewer's box makes (ffmpeg's standard
matrix, AAC 128 kbit/s). Keys decoded equal to the keys sent (bench_mainjob.agreement).

Writes masters.md, masters.csv, masters.json.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from bench.bench_mainjob import _cli, agreement
from bench.tables import md_table, write_csv

#: (name, programme, layout, codec, container, mono tracks, languages)
MASTERS = [
    ("journal-5.1-aac", "journal", "5.1", "aac", "mp4", False, ("fra",)),
    ("journal-5.1-eac3", "journal", "5.1(side)", "eac3", "ts", False, ("fra",)),
    ("journal-7.1-aac", "journal", "7.1", "aac", "mkv", False, ("fra",)),
    ("dialogue-5.1-ac3", "dialogue", "5.1", "ac3", "mp4", False, ("fra",)),
    ("journal-5.1-two-languages", "journal", "5.1", "aac", "mp4", False, ("eng", "fra")),
    ("journal-mono-tracks-pcm", "journal", "5.1", "pcm_s24le", "mov", True, ("fra",)),
]


def _decode(path: Path, work: Path, tag: str, sent) -> dict:
    from codec.score import Score
    got = work / f"{tag}.got.json"
    dec, wall, cpu = _cli(["decode", str(path), "--score", str(got)])
    return {**agreement(sent, Score.load(got)), "K_lost": dec["K"]["lost"],
            "frames_found": dec["carriers"]["audio"]["frames"], "decode_cpu_s": round(cpu, 1)}


def run(spec, work: Path) -> list[dict]:
    from codec.score import Score
    from cuecast.material.masters import downmix, master
    name, prog, layout, codec, container, mono, langs = spec
    m = master(prog, work, layout, codec, container, mono_tracks=mono, languages=langs)
    marked = work / f"{name}.cs.{container}"
    sent_p = work / f"{name}.sent.json"
    enc, wall, cpu = _cli(["encode", str(m.media), "--subs", str(m.srt), "-o", str(marked), "--score", str(sent_p)])
    sent = Score.load(sent_p)
    a = enc["layers"]["audio"]
    base = {"master": name, "layout": layout, "codec": codec, "container": container,
            "audio_track": enc["audio_track"]["index"], "chosen": enc["audio_track"]["chosen"],
            "marked_channels": " ".join(enc["audio_track"]["marked_channels"]),
            "capacity_bps": a["capacity_bps"], "K_bps": a["K"]["bits_per_s"],
            "cues_undelivered": len(enc["cues_undelivered"]), "encode_cpu_s": round(cpu, 1)}
    rows = [{**base, "decoded_from": f"the master ({layout})", **_decode(marked, work, name, sent)}]
    if not mono and layout != "stereo":
        dm = downmix(marked, work / f"{name}.stereo.mp4", track=enc["audio_track"]["index"])
        rows.append({**base, "decoded_from": "its stereo downmix, AAC 128k", **_decode(dm, work, name + "-dm", sent)})
    return rows


def main(results_dir: Path) -> None:
    results_dir = Path(results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    only = [x for x in os.environ.get("CUECAST_BENCH_MASTERS_ONLY", "").split(",") if x]
    rows = []
    with tempfile.TemporaryDirectory(prefix="cuecast-masters-") as td:
        for spec in MASTERS:
            if only and spec[0] not in only:
                continue
            print(f"  {spec[0]}", flush=True)
            for r in run(spec, Path(td)):
                rows.append(r)
                print(f"    {r['decoded_from']}: keys {r['keys_equal']}/{r['keys_sent']} "
                      f"({100 * r['keys_equal_share']:.1f} %)", flush=True)
    cols = ["master", "decoded_from", "audio_track", "marked_channels", "keys_sent", "keys_equal", "keys_equal_share",
            "time_err_max_ms", "K_lost", "capacity_bps", "K_bps", "cues_undelivered", "encode_cpu_s",
            "decode_cpu_s", "chosen"]
    write_csv(results_dir / "masters.csv", rows, cols)
    (results_dir / "masters.json").write_text(json.dumps(rows, indent=1, ensure_ascii=False), encoding="utf-8")
    md = ["# Masters: multichannel, E-AC-3, mono tracks, two languages", "",
          "`python -m bench masters` (bench/bench_masters.py): encoded with the audio carrier alone, decoded "
          "from the master and from its stereo downmix (AAC 128 kbit/s).", "", md_table(rows, cols), ""]
    (results_dir / "masters.md").write_text("\n".join(md), encoding="utf-8")
