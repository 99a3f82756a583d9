"""One programme of the batch, as a worker runs it.

    encode_entry(entry, out_dir, key_file) -> result dict

input:  a manifest ``Entry`` (as JSON), the output folder, the key file's path
        (read on the worker: the key never travels through the scheduler);
output: ``status`` one of
            skipped   the sidecar record says it is done and verified, and it still is
            encoded   encoded, read back and verified, then moved under its final name
                      with its sidecar record
            failed    a ``CuecastError`` (bad input, unmarkable programme, self-check
                      failed): deterministic, so returned with its reason, not retried
        with per-stage seconds and figures. Any other exception is raised, so
        that Dask retries the task (``retries=``); a worker dying under it makes
        the scheduler run it elsewhere.

The output appears only complete and verified: the encoder writes a hidden
part file next to it (``.NAME.<random>.part.EXT``), the self-check reads that
file, and only then is it renamed (``os.replace``, atomic on one file system)
and the record written (atomically). A rerun after a crash finds no record,
or a record whose output hash does not match, and encodes again.
"""

from __future__ import annotations

import os
import socket
import time
import uuid
from pathlib import Path

from codec.errors import CuecastError, InputError, WatermarkError

from . import record
from .manifest import Entry


def _options(entry: Entry, key: bytes):
    from codec.stream.scheduler import StreamConfig
    from codec.mediawrite import VideoSettings
    from encoder.pipeline import EncodeOptions
    o = entry.options
    return EncodeOptions(carriers=tuple(o["carriers"].split(",")), timing=o["timing"], key=key,
                         stream=StreamConfig(window_ms=o["window_ms"]), audio_stream=o["audio_track"],
                         subtitle_stream=o["subtitle_track"],
                         video_settings=VideoSettings(preset=o["video_preset"]) if o.get("video_preset") else None)


def _where() -> str:
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):
        return socket.gethostname()


def encode_entry(entry: dict | Entry, out_dir: str, key_file: str | None = None) -> dict:
    from codec import rng
    from encoder.pipeline import encode

    from .verify import self_check
    e = entry if isinstance(entry, Entry) else Entry.from_json(entry)
    t0 = time.monotonic()
    res = {"name": e.name, "line": e.line, "programme": e.programme, "output": e.output,
           "worker": _where(), "started": time.time()}
    out = Path(out_dir) / e.output
    part = None
    try:
        key = rng.load_key(key_file)
        done, why, rec = record.is_done(out, e.programme, e.subtitles, e.options, key)
        if done:
            res.update(status="skipped", reason="done and verified", figures=rec.get("figures", {}),
                       verified=rec.get("verified"), seconds={"check": round(time.monotonic() - t0, 3)})
            return res
        res["redo_because"] = why
        if not os.path.isfile(e.programme):
            raise InputError(f"manifest line {e.line}: {e.programme}: no such programme file")
        if e.subtitles is not None and not os.path.isfile(e.subtitles):
            raise InputError(f"manifest line {e.line}: {e.subtitles}: no such subtitle file")
        out.parent.mkdir(parents=True, exist_ok=True)
        part = out.with_name(f".{out.stem}.{uuid.uuid4().hex[:12]}.part{out.suffix}")
        opts = _options(e, key)
        t = time.monotonic()
        report, sent = encode(e.programme, part, e.subtitles, opts)
        rep = report.to_json()
        t_enc = time.monotonic() - t
        t = time.monotonic()
        chk = self_check(part, sent, key, opts.carriers, opts.audio_stream)
        t_chk = time.monotonic() - t
        figures = {"duration_ms": rep["duration_ms"], "cues": rep["cues"], "keys": rep["keys"],
                   "speech_keys": rep["speech_keys"], "k_windows": rep["k_windows"],
                   "cues_undelivered": len(rep["cues_undelivered"]), "cues_late": len(rep["cues_late"]),
                   "audio_k_bits_per_s": rep["layers"]["audio"]["K"]["bits_per_s"],
                   "audio_capacity_bps": rep["layers"]["audio"]["capacity_bps"],
                   "encode_stages_s": rep["seconds"]}
        res.update(figures=figures, verified=chk.to_json())
        if not chk.ok:
            raise WatermarkError(f"{e.name}: the self-check failed: {chk.reason}")
        t = time.monotonic()
        digest = record.sha256(part)
        os.replace(part, out)
        part = None
        record.save(out, record.make(e.name, e.programme, e.subtitles, e.options, key, out, digest,
                                     chk.to_json(), figures))
        res.update(status="encoded", reason="encoded and verified", output_sha256=digest,
                   seconds={"encode": round(t_enc, 3), "self_check": round(t_chk, 3),
                            "commit": round(time.monotonic() - t, 3), "total": round(time.monotonic() - t0, 3)})
        return res
    except CuecastError as ex:
        res.update(status="failed", reason=str(ex), error=type(ex).__name__,
                   seconds={"total": round(time.monotonic() - t0, 3)})
        return res
    finally:
        if part is not None:
            try:
                os.unlink(part)
            except FileNotFoundError:
                pass
