"""The C allocator of a daemon that runs for days (glibc; with another C library every call is a no-op).

    cap_arenas(n)     at start: at most ``n`` malloc arenas (glibc makes up to 8 per core, one per
                      thread that meets contention, and seldom gives one back)
    trim()            give the free pages held in every arena back to the system (``malloc_trim(0)``)
    held_free_bytes() bytes freed by the program that the allocator still holds (``mallinfo2``)
    in_use_bytes()    bytes the program has allocated and not freed (``mallinfo2``): a leak in C code
                      (a library's) shows here, where resident memory also moves with fragmentation

Why trim: glibc serves a request of at least the mmap threshold (128 KiB) with a mapping of its own,
given back when freed, but each such free raises the threshold to that size (up to 32 MiB). After the
first pictures are freed, every later 640x360 picture (675 KiB) comes from an arena instead; when a
stall fills the output queue and it drains again, those pages stay in the arena, pinned by the small
objects made between the pictures: resident memory rises a step at each new worst stall and never
comes back down. ``malloc_trim(0)`` hands back every whole free page inside the arenas as well as at
their tops.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

#: glibc's mallopt parameter numbers (malloc.h)
M_ARENA_MAX = -8

_LIBC: "ctypes.CDLL | None | bool" = False     # False: not looked up yet; None: not glibc


def _glibc():
    global _LIBC
    if _LIBC is False:
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
            _ = libc.gnu_get_libc_version           # glibc only: mallopt(-8) means something else elsewhere
            libc.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
            libc.mallopt.restype = ctypes.c_int
            libc.malloc_trim.argtypes = [ctypes.c_size_t]
            libc.malloc_trim.restype = ctypes.c_int
            _LIBC = libc
        except (OSError, AttributeError):
            _LIBC = None
    return _LIBC


def cap_arenas(n: int) -> bool:
    """``mallopt(M_ARENA_MAX, n)``; True if applied. ``MALLOC_ARENA_MAX`` in the environment (the
    systemd unit sets it) wins: left alone, False."""
    libc = _glibc()
    if libc is None or os.environ.get("MALLOC_ARENA_MAX"):
        return False
    return libc.mallopt(M_ARENA_MAX, int(n)) == 1


def trim() -> bool:
    """``malloc_trim(0)``: True if some memory was given back."""
    libc = _glibc()
    return bool(libc is not None and libc.malloc_trim(0))


class _Mallinfo2(ctypes.Structure):
    _fields_ = [(f, ctypes.c_size_t) for f in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                                "fsmblks", "uordblks", "fordblks", "keepcost")]


def _mallinfo2() -> "_Mallinfo2 | None":
    libc = _glibc()
    f = getattr(libc, "mallinfo2", None) if libc is not None else None
    if f is None:
        return None
    f.restype = _Mallinfo2
    return f()


def held_free_bytes() -> int | None:
    """Free bytes inside the arenas, all arenas (``mallinfo2().fordblks``, glibc >= 2.33); None if unknown."""
    m = _mallinfo2()
    return None if m is None else int(m.fordblks)


def in_use_bytes() -> int | None:
    """Bytes allocated and not freed, all arenas (``mallinfo2().uordblks``); None if unknown."""
    m = _mallinfo2()
    return None if m is None else int(m.uordblks)
