"""The native replay tier: a spec's whole replay (CSV reader, monitor, JSON writer) compiled
to C by the system compiler, for large offline work; byte-identical output to `argus replay`.

    argus replay SPEC TRACE.csv --out OUT.jsonl --native

`replay_native` raises `NativeUnavailable` (naming the construct, the cell or the build
problem) whenever it cannot give exactly the Python path's output; `argus replay --native`
then says so on stderr and runs the Python path. What the tier covers: `cgen.py`; how it is
built and cached: `build.py`. Why C through the system compiler and ctypes: it needs no new
dependency (cffi, maturin and numba were not measured here), the compiler is already what
the Python build uses, and the generated unit can fall back on CPython's own
`PyOS_double_to_string` where its own shortest-digits printer cannot tell (a case the tests
never met), so floats come out exactly as Python prints them.

`replay_cached` is the start-up shortcut: a spec text whose replay was compiled before (by
this compiler, keyed by `build.fast_key`) runs without importing the spec compiler at all;
this module and `build.py` import nothing heavier than ctypes for that reason.
"""

from __future__ import annotations

import ctypes
import os
import sys
import time

from .build import BuildError, load, recall, remember

TYPE_CHECKING = False  # pathlib is not imported on a cached start (see build.py)
if TYPE_CHECKING:
    from pathlib import Path


class NativeUnavailable(Exception):
    """Why this replay cannot run on the native tier (the Python path can)."""


def native_source(spec) -> tuple[str, list[str]]:
    """(C source, input column names) for a compiled spec; NativeUnavailable if not covered."""
    from .cgen import Unsupported, generate

    try:
        return generate(spec.plan)
    except Unsupported as err:
        raise NativeUnavailable(f"not covered: {err}") from None


def replay_native(spec, trace: Path, out: str | Path, only_fired: bool = False,
                  time_field: str | None = None) -> tuple[int, set[str]]:
    """Replay `trace` (CSV) through `spec` into the file `out`: (instants written, the
    trace's top-level columns: a dotted header counts as its first part, as the Python path
    nests it). The file is complete when this returns; on NativeUnavailable it may
    hold a partial output, which the Python path then overwrites."""
    trace = os.fspath(trace)
    _csv_only(trace)
    source, cols = native_source(spec)
    try:
        lib, so = load(source)
    except BuildError as err:
        raise NativeUnavailable(f"build: {err}") from None
    remember(spec.plan.source, so, cols)
    return _run(lib, cols, trace, out, only_fired, time_field)


_FAILED: set[tuple] = set()  # cached replays that could not run here (not tried twice)


def replay_cached(spec_source: str, trace: Path, out: str | Path, only_fired: bool = False,
                  time_field: str | None = None) -> tuple[int, set[str]] | None:
    """`replay_native` for a spec text compiled before (None when it was not, or when this
    run cannot take the native tier: the caller then compiles and goes the usual way; a run
    that failed here is not tried again in this process)."""
    trace = os.fspath(trace)
    key = (spec_source, str(trace), str(out), only_fired, time_field)
    if key in _FAILED:
        return None
    try:
        _csv_only(trace)
        hit = recall(spec_source)
        if hit is None:
            return None
        lib, cols = hit
        return _run(lib, cols, trace, out, only_fired, time_field)
    except (NativeUnavailable, BuildError, OSError):
        _FAILED.add(key)
        return None


def cached_command(argv: list[str], own_process: bool) -> int | None:
    """`argus replay SPEC TRACE --native --out F [--only-fired] [--quiet] [--time-field C]`
    (`argv` after `replay`) for a spec compiled before, read and run before argparse and the
    command modules are imported (they were ~12 ms of a ~80 ms cached run: parser building,
    argparse's own import and its gettext lookups). None for anything else — another option,
    an `--opt=value` spelling, an abbreviation, a value or name starting with '-', a spec not
    in the cache, a run the tier cannot take — and `services.cli.main` then parses the line
    with argparse and runs `cmd_replay` as always (the same outcome, the same messages)."""
    values = {"--out": None, "--time-field": None}
    flags = {"--native": False, "--only-fired": False, "--quiet": False}
    names: list[str] = []
    it = iter(argv)
    for a in it:
        if a in flags:
            flags[a] = True
        elif a in values:
            v = next(it, None)
            if v is None or v.startswith("-"):
                return None
            values[a] = v
        elif a.startswith("-"):
            return None
        else:
            names.append(a)
    if len(names) != 2 or not flags["--native"] or not values["--out"]:
        return None
    try:
        with open(names[0], encoding="utf-8") as fh:
            src = fh.read()
    except (OSError, UnicodeDecodeError):
        return None  # cmd_replay says why
    started = time.monotonic()
    hit = replay_cached(src, names[1], values["--out"], flags["--only-fired"],
                        values["--time-field"])
    if hit is None:
        return None
    if not flags["--quiet"]:
        print(progress_line(hit[0], time.monotonic() - started), file=sys.stderr)
    if own_process:  # as cmd_replay: the exit need not sweep start-up's objects for cycles
        import gc

        gc.freeze()
    return 0


def progress_line(n: int, dt: float) -> str:
    """What `argus replay` says on stderr when it is done (unless --quiet)."""
    return f"replayed {n} instants in {dt:.2f} s ({n / dt if dt else 0:,.0f} instants/s)"


def _csv_only(trace: str) -> None:
    suffix = os.path.splitext(trace)[1]
    if suffix.lower() != ".csv":
        raise NativeUnavailable(f"{suffix or 'this'} traces (only .csv)")


def _run(lib, cols: list[str], trace: str, out: str | Path, only_fired: bool,
         time_field: str | None) -> tuple[int, set[str]]:
    with open(trace, newline="", encoding="utf-8") as fh:
        line = fh.readline()
    if '"' in line or "\0" in line:  # quoting (or a NUL csv refuses): the csv module reads it
        import csv

        header = next(csv.reader([line]), None) or []
    else:  # what csv.reader gives for a line without quotes, without importing csv
        line = line.rstrip("\r\n")
        header = line.split(",") if line else []
    if len(set(header)) != len(header):
        raise NativeUnavailable("a CSV header with a repeated column")
    tcol = time_field or ("time" if "time" in header else
                          "timestamp" if "timestamp" in header else None)
    if tcol is None or tcol not in header:
        raise NativeUnavailable("a trace without a time column (instants numbered by index)")
    missing = [c for c in cols if c not in header]
    if missing:
        raise NativeUnavailable(f"inputs without a column ({', '.join(missing)})")
    if any("." in h for h in header):  # dotted headers nest into maps (traces.nest_columns)
        nested = [c for c in {tcol, *cols} if any(h.startswith(c + ".") for h in header)
                  or any(c.startswith(h + ".") for h in header if "." in h)]
        if nested:  # the Python path reads such a column as a map, or a map as its field
            raise NativeUnavailable(f"columns {', '.join(sorted(nested))} beside dotted "
                                    "columns that nest into or under them")
    idx = [header.index(tcol)] + [header.index(c) for c in cols]
    arr = (ctypes.c_int * len(idx))(*idx)
    rc = lib.argus_replay(trace.encode(), os.fspath(out).encode(), arr, len(header),
                          1 if only_fired else 0)
    if rc == -1:
        raise OSError(f"native replay: cannot read {trace} or write {out}")
    if rc == -2:
        line, col = lib.argus_fail_line(), lib.argus_fail_col()
        what = "time" if col == 0 else cols[col - 1]
        raise NativeUnavailable(f"{trace}:{line}: a row the native tier does not read "
                                f"(column {what}: empty, integer-looking in a Double column, "
                                "not a number, a time going back, a tick time it cannot "
                                "divide exactly, or a cell count off)")
    return int(rc), {h.partition(".")[0] for h in header}  # top-level names, as nested


__all__ = ["NativeUnavailable", "cached_command", "native_source", "progress_line",
           "replay_cached", "replay_native"]
