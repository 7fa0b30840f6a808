"""A permanent memory diagnostic for a worker: where does its RSS go?

`ARGUS_MEMTRACE=SECONDS` (off when unset or 0) starts `tracemalloc` in the worker and, every
SECONDS, writes one report to the `argus.monitor.memtrace` logger (stderr by default): the
process RSS, the bytes tracemalloc traces (Python objects), glibc's heap figures (in use,
free but kept, mmapped) when the C library is glibc, and the allocation sites that grew most
since the first report. The first report is the baseline, so run it past the warm-up.

Three figures tell a leak from a heap that only looks like one: Python bytes that grow with
the sites that hold them (a real leak: the top lines name it); RSS that grows while the
traced bytes stay flat and glibc's free bytes grow (fragmentation or arenas: memory freed
but not returned); RSS that grows with neither (native memory: Zenoh's Rust side).
`ARGUS_MEMTRACE_FRAMES` (default 1) sets the traceback depth, 0 = no tracemalloc at all (the
RSS and glibc figures only: free, for a long run); `ARGUS_MEMTRACE_TOP` (15) the number of
sites. tracemalloc slows every allocation (about 2x on a worker's hot path) and a snapshot
holds the GIL for a while (at 200 Hz x 20 specs, long enough to trip the freeze fence on a
loaded host): the sites are for diagnosis, not for a production run.
"""

from __future__ import annotations

import ctypes
import logging
import os
import sys
import threading
import tracemalloc

import psutil

from services.common import heap

log = logging.getLogger("argus.monitor.memtrace")


class _Mallinfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in
                ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
                 "fordblks", "keepcost")]


_MALLINFO = heap.glibc_function("mallinfo2", [], _Mallinfo2)


def mapping_rss(path: str = "/proc/self/smaps") -> dict[str, float]:
    """Resident MB by kind of mapping: `heap` (brk: glibc's main arena), `anon` (anonymous
    mappings: CPython's object arenas, glibc's thread arenas and large blocks, thread stacks,
    native allocators; the kernel merges neighbours, so their sizes say little), `file`
    (code and data of libraries)."""
    out = dict.fromkeys(("heap", "anon", "file"), 0.0)
    try:
        fh = open(path)  # closed below; no /proc gives {}
    except OSError:
        return {}
    kind = "anon"
    with fh:
        for line in fh:
            head = line.split(None, 6)
            if "-" in head[0] and len(head) >= 5 and not head[0].endswith(":"):
                name = head[5].strip() if len(head) > 5 else ""
                kind = "heap" if name == "[heap]" else "file" if name.startswith("/") else "anon"
            elif head[0] == "Rss:":
                out[kind] += int(head[1]) / 1024
    return out


def heap_figures(maps: bool = True) -> dict[str, float]:
    """RSS, traced Python bytes, CPython's allocated blocks, glibc's heap and the resident
    size by kind of mapping, in MB (blocks in thousands; what is known here)."""
    mb = 2**20
    out = {"rss": psutil.Process().memory_info().rss / mb}
    if tracemalloc.is_tracing():
        out["traced"] = tracemalloc.get_traced_memory()[0] / mb
    out["py_kblocks"] = sys.getallocatedblocks() / 1000
    if _MALLINFO is not None:
        m = _MALLINFO()
        out["malloc_used"] = m.uordblks / mb
        out["malloc_free"] = m.fordblks / mb
        out["malloc_mmap"] = m.hblkhd / mb
    if maps:
        out.update({f"rss_{k}": v for k, v in mapping_rss().items()})
    return out


class MemTrace:
    """A daemon thread writing one report every `every` seconds (see the module docstring)."""

    def __init__(self, every: float, frames: int = 1, top: int = 15) -> None:
        self.every = every
        self.top = top
        self.frames = frames
        if frames > 0 and not tracemalloc.is_tracing():
            tracemalloc.start(frames)
        self._base: tracemalloc.Snapshot | None = None
        self._base_figures: dict[str, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="monitor:memtrace", daemon=True)
        self._thread.start()

    def report(self) -> str:
        figures = heap_figures()
        lines = ["memtrace: " + " ".join(
            f"{k} {v:.2f} ({v - self._base_figures.get(k, v):+.2f})" for k, v in figures.items())]
        if not self._base_figures:
            self._base_figures = figures
            lines[0] += " [baseline]"
        if not tracemalloc.is_tracing() or self.top <= 0:
            return lines[0]
        snap = tracemalloc.take_snapshot()  # (Snapshot.filter_traces is fnmatch per trace: seconds)
        if self._base is None:
            self._base = snap
            return lines[0]
        group = "traceback" if self.frames > 1 else "lineno"
        for stat in snap.compare_to(self._base, group)[: self.top]:
            where = " <- ".join(f"{f.filename.rpartition('/')[2]}:{f.lineno}" for f in stat.traceback)
            lines.append(f"  {stat.size_diff / 1024:+10.1f} KiB {stat.count_diff:+8d} blocks  {where}")
        return "\n".join(lines)

    def _run(self) -> None:
        while not self._stop.wait(self.every):
            try:
                log.info("%s", self.report())
            except Exception:  # a diagnostic never takes the worker down
                log.exception("memtrace report failed")

    def close(self) -> None:
        self._stop.set()


def from_env() -> MemTrace | None:
    every = float(os.environ.get("ARGUS_MEMTRACE", "0") or 0)
    if every <= 0:
        return None
    return MemTrace(every, int(os.environ.get("ARGUS_MEMTRACE_FRAMES", "1")), int(os.environ.get("ARGUS_MEMTRACE_TOP", "15")))
