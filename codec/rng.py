"""One key, named random streams.

Every random choice in cuecast comes from a single key (bytes) and the name of
a stream, so adding a stream never shifts the others (audiowmark's
``enum class Stream``). Both sides derive the same generator from the same
key and name.
"""

from __future__ import annotations

import hashlib

import numpy as np

DEFAULT_KEY = b"cuecast-public-test-key"


def seed_bytes(key: bytes, stream: str, *index: int, size: int = 32) -> bytes:
    h = hashlib.blake2b(digest_size=size, key=key[:64] if key else b"", person=b"cuecast-rng")
    h.update(stream.encode("utf-8"))
    for i in index:
        h.update(int(i).to_bytes(8, "little", signed=True))
    return h.digest()


def generator(key: bytes, stream: str, *index: int) -> np.random.Generator:
    """A numpy Generator for (key, stream name, optional indices); PCG64, stable across versions."""
    seed = int.from_bytes(seed_bytes(key, stream, *index), "little")
    return np.random.Generator(np.random.PCG64(seed))


def load_key(path: str | None) -> bytes:
    """Read a key file (any bytes; a trailing newline is ignored); None gives the public test key."""
    if path is None:
        return DEFAULT_KEY
    from .errors import InputError
    try:
        with open(path, "rb") as f:
            data = f.read(4096)
    except OSError as e:
        raise InputError(f"{path}: cannot read the key file ({e.strerror}); give a readable file with --key") from None
    data = data.rstrip(b"\r\n")
    if not data:
        raise InputError(f"{path}: the key file is empty; put at least 16 random bytes in it")
    return data
