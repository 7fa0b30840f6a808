"""Heap trimming (services/common/heap.py): freed memory in the middle of glibc's heap goes
back to the kernel, which `free` alone does not do."""

from __future__ import annotations

import ctypes

import psutil
import pytest

from services.common import heap

pytestmark = pytest.mark.skipif(heap.trim() is None, reason="not glibc: malloc_trim is absent, trim() is a no-op")


def test_trim_returns_the_free_pages_free_left_resident() -> None:
    libc = ctypes.CDLL("libc.so.6")
    libc.malloc.restype = ctypes.c_void_p
    libc.malloc.argtypes = [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    proc = psutil.Process()

    def rss() -> float:
        return proc.memory_info().rss / 2**20

    size, n = 16384, 2000  # 31 MB in blocks below the mmap threshold, each pinned by a neighbour
    blocks, pins = [], []
    for _ in range(n):
        b = libc.malloc(size)
        ctypes.memset(b, 1, size)
        blocks.append(b)
        pins.append(libc.malloc(64))
    for b in blocks:
        libc.free(b)
    before = rss()
    assert heap.trim() is True
    after = rss()
    for p in pins:
        libc.free(p)
    assert before - after > 0.5 * size * n / 2**20, (before, after)


def test_the_trimmer_waits_its_interval() -> None:
    t = heap.Trimmer(every=30.0)
    t.last = 100.0
    t.maybe(110.0)
    assert t.trims == 0
    t.maybe(131.0)
    t.maybe(140.0)
    assert t.trims == 1
    off = heap.Trimmer(every=0)
    off.maybe(1e9)
    assert off.trims == 0


ARENAS_CHILD = r"""
import ctypes, os, sys, tempfile, threading
from services.common import heap
print("set", heap.limit_arenas(int(sys.argv[1])))
libc = ctypes.CDLL("libc.so.6")
libc.malloc.restype = ctypes.c_void_p
libc.malloc.argtypes = [ctypes.c_size_t]
go = threading.Barrier(8)
def work():
    go.wait()  # all eight allocate at once: glibc gives each contended thread an arena
    for _ in range(2000):
        libc.malloc(256)
threads = [threading.Thread(target=work) for _ in range(8)]
[t.start() for t in threads]
[t.join() for t in threads]
libc.fopen.restype = ctypes.c_void_p
libc.fopen.argtypes = [ctypes.c_char_p, ctypes.c_char_p]
libc.malloc_info.argtypes = [ctypes.c_int, ctypes.c_void_p]
libc.fclose.argtypes = [ctypes.c_void_p]
fd, path = tempfile.mkstemp()
os.close(fd)
fh = libc.fopen(path.encode(), b"w")
libc.malloc_info(0, fh)
libc.fclose(fh)
print("arenas", open(path).read().count("<heap nr="))
os.unlink(path)
"""


def _arenas(n: int, env: dict[str, str] | None = None) -> tuple[str, int]:
    import os
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-c", ARENAS_CHILD, str(n)], capture_output=True, text=True, timeout=60,
                         env={**os.environ, **(env or {})}, check=True).stdout.split("\n")
    return out[0].split()[1], int(out[1].split()[1])


def test_limit_arenas_caps_the_arenas_of_threads_started_after_it() -> None:
    """Eight threads allocating at once get their own arenas under glibc's default (up to 8 per
    core); after `limit_arenas(2)` they share two (the worker's fix for the soak's RSS)."""
    env = {"MALLOC_ARENA_MAX": ""}
    assert _arenas(2, env) == ("True", 2)
    default = _arenas(0, env)
    assert default[0] == "False" and default[1] > 2, default
    # an operator's MALLOC_ARENA_MAX wins (glibc read it at start): left as it is
    assert _arenas(2, {"MALLOC_ARENA_MAX": "3"})[0] == "False"
