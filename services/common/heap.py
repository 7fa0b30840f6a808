"""Give glibc's free heap pages back to the kernel now and then (a long-running service).

Why: a worker's steady state frees as much as it allocates, yet its RSS crept by 4-7 MB over
a 10-minute soak (benchmarks/soak, issue 13) while the bytes in use stayed flat: glibc keeps
freed memory in its arenas (one per thread that allocated, Zenoh's Rust threads included)
and returns only the top of each. `malloc_trim(0)` releases every arena's free pages
(madvise); it moves nothing and frees nothing in use, so it is safe at any time, and ctypes
drops the GIL around the call. Not glibc (musl, macOS): a no-op.

The trim alone did not hold the soak under 5 MB (session 7, memtrace: Python's blocks and
glibc's bytes in use flat, RSS growing with glibc's *free* bytes in the thread arenas, pieces
smaller than a page that `malloc_trim` cannot give back). Each thread that allocates gets its
own arena (up to 8 per core), so Zenoh's runtime threads and the worker's own each fragment
one: `limit_arenas` caps them (mallopt M_ARENA_MAX; `ARGUS_MALLOC_ARENAS`, default 2, 0 =
glibc's default; a `MALLOC_ARENA_MAX` in the environment wins, glibc read it already). Called
before the process starts its threads (the worker's `cmd_monitor`, before its Zenoh session).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import time
from collections.abc import Callable
from typing import Any

TRIM_EVERY_S = float(os.environ.get("ARGUS_HEAP_TRIM_S", "30"))  # 0 turns it off


def glibc_function(name: str, argtypes: list[Any], restype: Any) -> Callable[..., Any] | None:
    """The C library's `name` with its signature set, None when this libc has none (musl,
    macOS, a glibc too old for it): the one lookup behind the trim, the arena cap and
    memtrace's mallinfo2."""
    try:
        fn = getattr(ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6"), name)
    except (OSError, AttributeError):
        return None
    fn.argtypes = argtypes
    fn.restype = restype
    return fn


_TRIM = glibc_function("malloc_trim", [ctypes.c_size_t], ctypes.c_int)
_M_ARENA_MAX = -8  # glibc's malloc.h
ARENAS = int(os.environ.get("ARGUS_MALLOC_ARENAS", "2"))


def limit_arenas(n: int = ARENAS) -> bool | None:
    """Cap glibc's arenas at `n` for the threads started from now on: True when set, False
    when left as it is (n <= 0, or MALLOC_ARENA_MAX given), None without glibc."""
    if n <= 0 or os.environ.get("MALLOC_ARENA_MAX"):
        return False
    mallopt = glibc_function("mallopt", [ctypes.c_int, ctypes.c_int], ctypes.c_int)
    return None if mallopt is None else bool(mallopt(_M_ARENA_MAX, n))


def trim() -> bool | None:
    """Return free heap memory to the kernel: True if some was, None without glibc."""
    return bool(_TRIM(0)) if _TRIM is not None else None


class Trimmer:
    """Calls `trim` at most every `every` seconds from a loop that already wakes up often."""

    def __init__(self, every: float = TRIM_EVERY_S) -> None:
        self.every = every
        self.last = time.monotonic()
        self.trims = 0

    def maybe(self, now: float) -> None:
        if self.every > 0 and now - self.last >= self.every:
            self.last = now
            trim()
            self.trims += 1
