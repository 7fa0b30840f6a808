"""Reading recorded traces for `argus replay`: JSONL, CSV and MCAP -> (time, updates) arrivals
or, for the batch path, columns.

- JSONL: one object per instant; nested records as maps. Time: `--time-field`, else `time`,
  else `timestamp`, else the instant index.
- CSV: a header of trace names; dotted headers (`position.x`) build nested maps; cells are
  parsed as int, float, true/false, empty (= no value) or text.
- MCAP: one message = one arrival. A channel's topic is the Zenoh key; a channel feeds the
  inputs whose binding ends the same way (`telemetry/<topic>`, `event/<name>`,
  `monitor/<spec>`, or the full key of a `key` binding). Messages are JSON (`argus record`:
  channel encoding `json`) or msgpack maps; time is the payload's `time`, else the log time.
  A finished file whose channels lack a key a spec reads (telemetry, monitor, plan, key
  bindings; an event that never fired has no channel) is an error naming it. A file a killed
  recorder left (no summary) is read up to its last complete record, and `on_bad` is told.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable, Iterator
from itertools import chain, islice, repeat
from pathlib import Path
from typing import Any


class TraceError(ValueError):
    """A trace that cannot be read (line numbers included)."""


def _pick_time(obj: dict, field: str | None, index: int) -> float:
    if field is not None:
        v = obj.get(field)
    else:
        v = obj.get("time", obj.get("timestamp"))
    if isinstance(v, int | float) and not isinstance(v, bool):
        return float(v)
    return float(index)


def read_jsonl(path: Path, time_field: str | None = None,
               on_bad: Callable[[str], None] | None = None,
               lines: list[int] | None = None) -> Iterator[tuple[float, dict]]:
    """(time, object) per non-blank line. A line that is not a JSON object raises
    TraceError, or, with `on_bad`, is reported to it and skipped. With `lines`, the line
    number of each object yielded is appended to it (the caller clears it as it goes)."""
    with open(path, encoding="utf-8") as fh:
        i = 0
        for lineno, line in enumerate(fh, 1):
            if not line.strip():
                continue
            problem = None
            try:
                obj = json.loads(line)
                if not isinstance(obj, dict):
                    problem = f"{path}:{lineno}: expected one JSON object per line"
            except json.JSONDecodeError as err:
                problem = f"{path}:{lineno}: not JSON: {err.msg}"
            if problem:
                if on_bad is None:
                    raise TraceError(problem)
                on_bad(problem)
                continue
            if lines is not None:
                lines.append(lineno)
            yield _pick_time(obj, time_field, i), obj
            i += 1


def parse_cell(s: str) -> Any:
    if s == "":
        return None
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        pass
    low = s.lower()
    if low in ("true", "false"):
        return low == "true"
    if low == "null":  # an explicit null: the input is null at that instant
        from .runtime import NULL
        return NULL
    return s


def _numeric_chunks(path: Path, chunk: int) -> Iterator[tuple[list[str], list[list]]] | None:
    """Fast path for CSVs of numbers and true/false (split and float/int in C through `map`,
    numpy's C parser where that refuses a chunk; a small converter for Bool columns); None
    when the file is not one (the csv module then reads it)."""
    with open(path, encoding="utf-8") as fh:
        header = next(csv.reader([fh.readline()]), None)
        sample = [ln for ln in (fh.readline() for _ in range(50)) if ln.strip()]
    if not header or not sample:
        return None
    rows = [ln.rstrip("\r\n").split(",") for ln in sample]
    if any(len(r) != len(header) for r in rows):
        return None
    kinds = []
    for j in range(len(header)):
        cells = [r[j] for r in rows]
        if all(c in ("true", "false") for c in cells):
            kinds.append("bool")
        elif all(_is_number(c) for c in cells):
            ints = [c.strip().lstrip("-").isdigit() for c in cells]
            if any(ints) and not all(ints):
                return None  # ints among fractions: the csv module keeps each int exact
            kinds.append("int" if all(ints) else "float")
        else:
            return None
    bool_cols = {j: _bool_cell for j, k in enumerate(kinds) if k == "bool"}
    # one field per column: Int columns are parsed as int64 (never through float64: 2^53 + 1
    # stays exact); a cell that does not fit (a fraction, beyond 64 bits) sends its chunk of
    # `chunk` lines and the rest of the file (the whole file if in the first) to the csv module, where ints stay Python ints and the Int input converter rejects
    # values outside 64 bits
    def parse(lines: list[str]):
        """One chunk of lines -> its columns, or None when a cell does not fit its column's
        kind: `_plain_columns` when it can tell, else numpy's C parser."""
        cols = _plain_columns(lines, kinds)
        return cols if cols is not None else numpy_parse(lines)

    def numpy_parse(lines: list[str]):
        import numpy as np

        dtype = [(f"c{j}", np.int64 if k == "int" else np.float64) for j, k in enumerate(kinds)]
        try:
            data = np.loadtxt(lines, delimiter=",", dtype=dtype, ndmin=1,
                              converters=bool_cols or None)
        except (ValueError, OverflowError):
            return None
        cols = []
        for j, kind in enumerate(kinds):
            col = data[f"c{j}"]
            cols.append((col != 0).tolist() if kind == "bool" else col.tolist())
        return cols

    # the file is read `chunk` lines at a time (RSS flat with the trace's length); a chunk
    # numpy refuses goes, with the rest of the file, through the csv module's path
    fh = open(path, encoding="utf-8")
    fh.readline()
    first = list(islice(fh, chunk))
    cols = parse(first)
    if cols is None:  # as before: the whole file through the csv module
        fh.close()
        return None

    def chunks():
        with fh:
            done, current = 1 + len(first), cols
            yield header, current
            while True:
                lines = list(islice(fh, chunk))
                if not lines:
                    return
                parsed = parse(lines)
                if parsed is None:
                    yield from _csv_rows(path, chain(lines, fh), len(header), done + 1,
                                         header, chunk)
                    return
                done += len(lines)
                yield header, parsed
    return chunks()


# a chunk holding any of these is left to numpy (which skips blank and '#' lines, strips
# spaces): with none of them, and ASCII, float() and int() read a cell exactly as numpy's
# loadtxt does (both through CPython's correctly rounded strtod; ints: sign and digits),
# and a cell either refuses goes to numpy, which decides as before
_PLAIN_REFUSED = ("_", " ", "\t", "\r", "\f", "\v", "#", '"', "'", "n", "N", "i", "I")
_PLAIN_BOOLS = {"true": True, "false": False}
_INT64 = (-(2 ** 63), 2 ** 63 - 1)


def _plain_columns(lines: list[str], kinds: list[str]) -> list[list] | None:
    """One chunk of CSV lines -> its columns without numpy (its import is ~0.2 s of a
    replay's CPU, more than the parse of 10^5 rows), or None when numpy must decide: a
    refused character, a line of another width, a cell float()/int() refuses, an int beyond
    64 bits (numpy sends that chunk to the csv module's path, which keeps it exact)."""
    text = "".join(lines)
    if not text.isascii() or any(c in text for c in _PLAIN_REFUSED):
        return None
    width = len(kinds)
    if list(map(str.count, lines, repeat(","))).count(width - 1) != len(lines):
        return None
    body = text.rstrip("\n").replace("\n", ",")
    cols = _json_columns(body, kinds, len(lines))
    if cols is not None:
        return cols
    cells = body.split(",")
    if len(cells) != width * len(lines):  # an empty line (the last one without newline)
        return None
    cols = []
    try:
        for j, kind in enumerate(kinds):
            col = cells[j::width]
            if kind == "float":
                cols.append(list(map(float, col)))
            elif kind == "int":
                vals = list(map(int, col))
                if vals and (min(vals) < _INT64[0] or max(vals) > _INT64[1]):
                    return None
                cols.append(vals)
            else:
                cols.append(list(map(_PLAIN_BOOLS.__getitem__, col)))
    except (ValueError, KeyError):
        return None
    return cols


_KIND_TYPES = {"float": {float}, "int": {int}, "bool": {bool}}


def _json_columns(body: str, kinds: list[str], n: int) -> list[list] | None:
    """The chunk's cells (lines joined by commas) read as one JSON array by orjson: numbers
    straight to floats and ints with no string per cell (4x faster than split + float). Its
    numbers are correctly rounded, as float()'s (checked on 2.7 million halfway and
    near-halfway decimals: tests/lola/test_csv_plain.py keeps a sample). None unless every
    cell is JSON and of its column's kind: a float column's "5", "-0" or "5." and an int
    beyond 64 bits are left to `float`/`int` (and "-0" stays -0.0)."""
    import orjson

    try:
        flat = orjson.loads("[" + body + "]")
    except orjson.JSONDecodeError:
        return None
    width = len(kinds)
    if len(flat) != width * n:
        return None
    cols = [flat[j::width] for j in range(width)]
    for col, kind in zip(cols, kinds, strict=True):
        if col and set(map(type, col)) != _KIND_TYPES[kind]:
            return None
        if kind == "int" and col and (min(col) < _INT64[0] or max(col) > _INT64[1]):
            return None
    return cols


def _bool_cell(cell: str) -> float:
    if cell == "true":
        return 1.0
    if cell == "false":
        return 0.0
    raise ValueError(f"not a boolean: {cell!r}")


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return cell.strip() != "" and cell.strip().lower() not in ("nan", "inf", "-inf", "infinity")


def read_csv_columns(path: Path, chunk: int = 5_000) -> Iterator[tuple[list[str], list[list]]]:
    """(header, columns) per chunk of rows, cells parsed. 5,000 rows: `argus replay` of a
    trigger-heavy spec peaks at 60 MB (100,000 rows: 263 MB) for the same CPU time."""
    fast = _numeric_chunks(path, chunk)
    if fast is not None:
        yield from fast
        return
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            return
        yield from _csv_rows(path, fh, len(header), 2, header, chunk, reader)


def _csv_rows(path: Path, lines, width: int, first_line: int, header: list[str], chunk: int,
              reader=None) -> Iterator[tuple[list[str], list[list]]]:
    """(header, columns) per chunk through the csv module, from file line `first_line` on."""
    reader = csv.reader(lines) if reader is None else reader
    rows: list[list[str]] = []
    for lineno, row in enumerate(reader, first_line):
        if len(row) != width:
            if not row:
                continue
            raise TraceError(f"{path}:{lineno}: {len(row)} cells, header has {width}")
        rows.append(row)
        if len(rows) >= chunk:
            yield header, _columns(rows, width)
            rows = []
    if rows:
        yield header, _columns(rows, width)


_BOOL_CELLS = {"true": True, "false": False, "True": True, "False": False, "": None}


def _columns(rows: list[list[str]], width: int) -> list[list]:
    cols = []
    for raw in zip(*rows, strict=True):
        if raw[0] in _BOOL_CELLS and all(x in _BOOL_CELLS for x in raw):
            cols.append([_BOOL_CELLS[x] for x in raw])
            continue
        try:
            cols.append(list(map(int, raw)))
            continue
        except ValueError:
            pass
        if any(x.lstrip("-").isdigit() for x in raw):  # ints among other cells: each cell
            cols.append([parse_cell(x) for x in raw])  # on its own (ints stay exact)
            continue
        try:
            cols.append(list(map(float, raw)))
        except ValueError:
            cols.append([parse_cell(x) for x in raw])
    return cols


def nest_columns(header: list[str], cols: list[list]) -> dict[str, list]:
    """Dotted headers -> one column of nested maps per top-level name (others unchanged)."""
    out: dict[str, list] = {}
    groups: dict[str, list[tuple[list[str], list]]] = {}
    for name, col in zip(header, cols, strict=True):
        if "." in name:
            top, _, rest = name.partition(".")
            groups.setdefault(top, []).append((rest.split("."), col))
        else:
            out[name] = col
    for top, parts in groups.items():
        n = len(parts[0][1])
        maps: list[Any] = []
        for i in range(n):
            m: dict[str, Any] = {}
            for path, col in parts:
                v = col[i]
                if v is None:
                    continue
                d = m
                for p in path[:-1]:
                    d = d.setdefault(p, {})
                d[path[-1]] = v
            maps.append(m or None)
        out[top] = maps
    return out


def _suffix(binding) -> str | None:
    kind, target = binding.kind, binding.target
    if kind == "telemetry":
        return f"telemetry/{target}"
    if kind == "event":
        return f"event/{target}"
    if kind == "monitor":
        return f"monitor/{target.partition('.')[0]}"
    if kind == "plan":
        return f"plan/{target}"
    return None


def _needed(inputs) -> list[tuple[str, Any]]:
    """(what, matcher) for each binding whose key must have a channel in a finished file."""
    out = []
    for inp in inputs:
        b = inp.binding
        if b.kind == "key":
            out.append((f"key {b.target}", lambda topic, b=b: topic == b.target))
        elif b.kind in ("telemetry", "monitor", "plan"):
            suffix = _suffix(b)
            out.append((suffix, lambda topic, suffix=suffix: topic.endswith(suffix)))
    return out


def _mcap_messages(fh, path: Path, inputs, on_bad: Callable[[str], None] | None):
    """(channel, message) in log-time order; a file without a summary is read sequentially up
    to its last complete record."""
    from mcap.reader import NonSeekingReader, make_reader

    reader = make_reader(fh)
    try:
        summary = reader.get_summary()
    except Exception:  # no footer: the writer was killed
        summary = None
    if summary is not None:
        topics = {c.topic for c in summary.channels.values()}
        for what, hit in _needed(inputs):
            if not any(hit(t) for t in topics):
                raise TraceError(f"the spec reads {what} but the file has no such channel "
                                 f"(channels: {', '.join(sorted(topics)) or 'none'})")
        for _schema, channel, message in reader.iter_messages():
            yield channel, message
        return
    fh.seek(0)
    n = 0
    try:
        for _schema, channel, message in NonSeekingReader(fh).iter_messages(log_time_order=False):
            n += 1
            yield channel, message
    except Exception as err:
        message = (f"{path}: cut off after {n} messages ({type(err).__name__}); the rest is "
                   "replayed (`argus record --recover` writes a finished copy)")
        if on_bad is None:
            raise TraceError(message) from None
        on_bad(message)


def _mcap_decoder(channel):
    import orjson

    from services.common.codec import unpack

    if channel.message_encoding == "json":
        return orjson.loads
    return unpack


def read_mcap(path: Path, inputs, time_field: str | None = None,
              on_bad: Callable[[str], None] | None = None) -> Iterator[tuple[float, dict]]:
    """Arrivals from an MCAP file; each update maps trace names to extracted values."""
    from services.common.codec import CodecError

    with open(path, "rb") as fh:
        routes: dict[int, tuple[list[tuple[str, Any]], Any]] = {}
        last: float | None = None
        for channel, message in _mcap_messages(fh, path, inputs, on_bad):
            if channel.id not in routes:
                cols = []
                for inp in inputs:
                    b = inp.binding
                    suffix = _suffix(b)
                    hit = channel.topic == b.target if b.kind == "key" else (
                        suffix is not None and channel.topic.endswith(suffix))
                    if hit and all(c != b.trace_name for c, _ in cols):
                        cols.append((b.trace_name, _extractor(b)))
                routes[channel.id] = cols, _mcap_decoder(channel)
            cols, decode = routes[channel.id]
            if not cols:
                continue
            try:
                payload = decode(message.data)
            except (CodecError, ValueError) as err:
                raise TraceError(f"{path}: message on {channel.topic}: {err}") from None
            t = payload.get(time_field or "time") if isinstance(payload, dict) else None
            if not isinstance(t, int | float) or isinstance(t, bool) or t != t:
                t = last if last is not None else message.log_time / 1e9
            # the monitor worker's rule (monitor/runner.py): arrivals from several topics can
            # interleave, time never goes back
            last = t = float(t) if last is None or t >= last else last
            yield t, {c: ex(payload) for c, ex in cols}


def _extractor(binding):
    if binding.kind == "event" and binding.path[:1] != ("*",):
        return lambda p: p.get("value") if isinstance(p, dict) else None
    if binding.kind == "monitor":
        stream = binding.target.partition(".")[2]
        return lambda p: stream_value(p, stream)
    return lambda p: p


def stream_value(payload: Any, stream: str) -> Any:
    """One stream of a `monitor_output` payload as an input update: the runtime's NULL when
    the stream is present and null (the input is null at that instant), None when the payload
    has no such stream (no update). The monitor worker (services/monitor/binding.py) and the
    MCAP reader above share it, so online and replay read a null output alike."""
    streams = payload.get("streams") if isinstance(payload, dict) else None
    if not isinstance(streams, dict) or stream not in streams:
        return None
    v = streams[stream]
    if v is None:
        from .runtime import NULL
        return NULL
    return v
