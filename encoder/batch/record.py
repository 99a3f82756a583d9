"""The sidecar record of a finished programme: what makes a rerun skip it.

input:  an output file that was encoded and verified, the inputs and options it came from;
output: ``OUT.cuecast.json`` next to it (written atomically) with
            the input programme's and subtitles' size, mtime (ns) and SHA-256,
            the options, the key's fingerprint (a hash, never the key),
            the output's size and SHA-256, and the self-check's figures;
        ``is_done`` reads it back: done when the record is there, the inputs
        are the same (size and mtime, or the same SHA-256 when only the mtime
        moved), the options and the key are the same, and the output's
        SHA-256 is the one recorded — an output edited, truncated or replaced
        since is encoded again.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

VERSION = 1
SUFFIX = ".cuecast.json"
_BLOCK = 1 << 20


def sidecar_path(out: str | os.PathLike) -> Path:
    out = Path(out)
    return out.with_name(out.name + SUFFIX)


def sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            b = f.read(_BLOCK)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def key_id(key: bytes) -> str:
    """A fingerprint of the key that tells keys apart without revealing them."""
    return hashlib.sha256(b"cuecast-batch-key-id\0" + key).hexdigest()[:16]


def file_facts(path: str | os.PathLike, digest: bool = True) -> dict:
    st = os.stat(path)
    d = {"size": st.st_size, "mtime_ns": st.st_mtime_ns}
    if digest:
        d["sha256"] = sha256(path)
    return d


def write_atomic(path: str | os.PathLike, text: str) -> None:
    """Write TEXT to PATH so that PATH is either the old file or the whole new one."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)                 # mkstemp makes it private; a record is not
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def make(name: str, programme: str, subtitles: str | None, options: dict, key: bytes,
         out: str | os.PathLike, output_sha256: str, verified: dict, figures: dict) -> dict:
    return {
        "version": VERSION, "name": name,
        "input": {"path": str(programme), **file_facts(programme)},
        "subtitles": {"path": str(subtitles), **file_facts(subtitles)} if subtitles else None,
        "options": options, "key_id": key_id(key),
        "output": {"path": Path(out).name, "size": os.stat(out).st_size, "sha256": output_sha256},
        "verified": verified, "figures": figures,
    }


def save(out: str | os.PathLike, rec: dict) -> Path:
    p = sidecar_path(out)
    write_atomic(p, json.dumps(rec, ensure_ascii=False, indent=1, sort_keys=True) + "\n")
    return p


def load(out: str | os.PathLike) -> dict | None:
    try:
        return json.loads(sidecar_path(out).read_text(encoding="utf-8"))
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None


def _same_input(rec: dict | None, path: str | None) -> bool:
    if path is None or rec is None:
        return path is None and rec is None
    if rec.get("path") != str(path):
        return False
    try:
        st = os.stat(path)
    except OSError:
        return False
    if st.st_size != rec.get("size"):
        return False
    if st.st_mtime_ns == rec.get("mtime_ns"):
        return True
    return sha256(path) == rec.get("sha256")          # touched, perhaps not changed


def is_done(out: str | os.PathLike, programme: str, subtitles: str | None, options: dict,
            key: bytes) -> tuple[bool, str, dict | None]:
    """(done and verified?, why not (or "done"), the record)."""
    out = Path(out)
    rec = load(out)
    if rec is None:
        return False, "no record", None
    if rec.get("version") != VERSION:
        return False, "record of another version", rec
    if not (rec.get("verified") or {}).get("ok"):
        return False, "not verified", rec
    if rec.get("options") != options:
        return False, "options changed", rec
    if rec.get("key_id") != key_id(key):
        return False, "another key", rec
    if not _same_input(rec.get("input"), programme):
        return False, "programme changed", rec
    if not _same_input(rec.get("subtitles"), subtitles):
        return False, "subtitles changed", rec
    o = rec.get("output") or {}
    try:
        if os.stat(out).st_size != o.get("size"):
            return False, "output changed", rec
    except OSError:
        return False, "no output", rec
    if sha256(out) != o.get("sha256"):
        return False, "output changed", rec
    return True, "done", rec
