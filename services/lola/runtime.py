"""Stage: running a compiled spec. `CompiledSpec` holds the plan and the generated module;
`Monitor` feeds instants to the generated coroutine and turns its rows into `Instant`s.

Inputs are converted at this edge (JSON-like values -> record objects, tuples, floats); a value
that does not fit the input's type raises `InputError` and the instant is not consumed.
"""

from __future__ import annotations

import builtins as _py
import itertools
import math
import operator
from collections.abc import Callable, Iterable, Sequence
from decimal import ROUND_HALF_EVEN, Decimal
from fractions import Fraction
from typing import Any

from .codegen import Generated, generate
from .diagnostics import Diagnostic, LolaRuntimeError, Span
from .plan import InputInfo, Plan
from .stdlib import runtime_namespace
from .types import STRING_BYTES, Ty, py_field

_NAN, _INF = float("nan"), float("inf")


def _div0(a, b):
    """Double division by zero, IEEE style."""
    if a != a or a == 0:
        return _NAN
    return math.copysign(_INF, a) * math.copysign(1.0, b)


def _pow(a, b):
    try:
        r = float(a) ** b
    except OverflowError:
        return _INF
    except ZeroDivisionError:
        return _INF
    return _NAN if isinstance(r, complex) else r


def _wrap(x: int) -> int:
    """Int overflow rule: 64-bit two's complement wrap-around (as Rust's wrapping ops)."""
    return ((x + (1 << 63)) & ((1 << 64) - 1)) - (1 << 63)


def _ipow(a, b):
    """Int ^ Int: null for a negative exponent, else the power wrapped to 64 bits."""
    if b < 0:
        return None
    return _wrap(pow(a, b, 1 << 64))


def _ring_dump(ring: list, now: int) -> list:
    """A ring buffer between steps (`now`: the step of the newest value, held outside the
    ring) -> its values at lags 1..len, newest first. Step k's value sits at k % len."""
    n = len(ring)
    return [ring[(now - lag) % n] for lag in range(1, n + 1)]


def _ring_load(vals: Sequence, now: int) -> tuple[list, int]:
    """Values newest first (lag 0 first, the step `now`) -> the ring of lags 1..len, and the
    last step whose value is null (the fast body's switch test)."""
    n = len(vals) - 1
    ring = [None] * n
    last_null = -1
    for lag in range(1, n + 1):
        ring[(now - lag) % n] = vals[lag]
        if vals[lag] is None:
            last_null = max(last_null, now - lag)
    return ring, last_null


def _idx(lst, i):
    if lst is None or i is None or i < 0 or i >= len(lst):
        return None
    return lst[i]


_SAFE_BUILTINS = {"range": range, "zip": zip, "type": type, "hash": hash, "getattr": getattr,
                  "__build_class__": _py.__build_class__, "len": len}


def runtime_names() -> dict[str, Any]:
    """The only names generated code can see."""
    ns: dict[str, Any] = dict(runtime_namespace())
    ns.update({"_div0": _div0, "_pow": _pow, "_ipow": _ipow, "_wrap": _wrap,
               "_ring_dump": _ring_dump, "_ring_load": _ring_load, "_idx": _idx, "_NAN": _NAN,
               "_INF": _INF, "_NULL": NULL, "FAST_OK": True, "__builtins__": _SAFE_BUILTINS,
               "__name__": "lola_generated"})
    return ns


class InputError(ValueError):
    """An input value that does not fit its declared type (counted and skipped by callers)."""


class _Null:
    """An explicit null in a trace row: the input *is* null at that instant (the paper's
    semantics), unlike None, which means the row has no value for it (no update)."""

    __slots__ = ()

    def __repr__(self) -> str:
        return "NULL"

    def __reduce__(self):
        return "NULL"


NULL = _Null()


# ---- conversions at the edge ---------------------------------------------------------------

def make_converter(ty: Ty, records: dict, classes: dict[str, type], where: str) -> Callable:
    n = ty.name
    if n == "Double":
        def conv(v):
            if v is None:
                return None
            if type(v) is float:
                return v
            if isinstance(v, int) and not isinstance(v, bool):
                try:
                    return float(v)
                except OverflowError:
                    raise InputError(f"{where}: number out of range") from None
            raise InputError(f"{where}: expected a number, got {v!r:.40}")
        return conv
    if n == "Int":
        def conv(v):
            if v is None:
                return None
            if isinstance(v, int) and not isinstance(v, bool) and -2**63 <= v < 2**63:
                return v
            if isinstance(v, float) and v.is_integer() and -2**53 <= v <= 2**53:
                return int(v)  # beyond 2^53 a float is not an exact integer: refused
            raise InputError(f"{where}: expected an integer, got {v!r:.40}")
        return conv
    if n == "Bool":
        def conv(v):
            if v is None or isinstance(v, bool):
                return v
            raise InputError(f"{where}: expected true or false, got {v!r:.40}")
        return conv
    if n == "String":
        def conv(v):
            if v is None:
                return None
            if isinstance(v, str) and len(v.encode()) <= STRING_BYTES:
                return v
            raise InputError(f"{where}: expected a string of at most {STRING_BYTES} bytes, "
                             f"got {v!r:.40}")
        return conv
    if ty.is_list:
        elem = make_converter(ty.elem, records, classes, where + "[]")
        cap = ty.cap

        def conv(v):
            if v is None:
                return None
            if not isinstance(v, list | tuple):
                raise InputError(f"{where}: expected a list, got {v!r:.40}")
            if len(v) > cap:
                raise InputError(f"{where}: list of {len(v)} elements exceeds capacity {cap}")
            return tuple(elem(x) for x in v)
        return conv
    fields = records[n]
    cls = classes[n]
    convs = [(f, make_converter(t, records, classes, f"{where}.{f}")) for f, t in fields]

    def conv(v):
        if v is None:
            return None
        if isinstance(v, cls):
            return v
        if not isinstance(v, dict):
            raise InputError(f"{where}: expected a {n} record (a map), got {v!r:.40}")
        args = []
        for f, c in convs:
            x = v.get(f)
            if x is None:
                raise InputError(f"{where}: field '{f}' of {n} is missing or null")
            args.append(c(x))
        return cls(*args)
    return conv


def make_json(ty: Ty, records: dict) -> Callable:
    """Value -> JSON-like (nan and infinities -> None, records -> dicts, lists -> lists)."""
    n = ty.name
    if n == "Double":
        def j(v):
            if v is None:
                return None
            v = float(v)
            return v if v - v == 0 else None
        return j
    if ty.is_list:
        e = make_json(ty.elem, records)
        return lambda v: None if v is None else [e(x) for x in v]
    if ty.is_record:
        fs = [(f, py_field(f), make_json(t, records)) for f, t in records[n]]
        return lambda v: None if v is None else {f: c(getattr(v, a)) for f, a, c in fs}
    if n == "Null":
        return lambda v: None
    return lambda v: v


# ---- results ---------------------------------------------------------------------------------

class Instant:
    """One emitted instant: published outputs and side outputs."""

    __slots__ = ("_snap", "actuations", "log", "outputs", "seq", "time", "triggers")

    def __init__(self, seq, time, outputs, triggers, actuations, log, snap):
        self.seq: int = seq
        self.time: float = time
        self.outputs: dict[str, Any] = outputs
        self.triggers: list[tuple[str, dict | None]] = triggers
        self.actuations: list[tuple[str, Any]] = actuations
        self.log: bool = log
        self._snap = snap

    def snapshot(self) -> dict[str, Any]:
        """Every input, output and define at this instant (taken when a trigger or log fired;
        otherwise the outputs)."""
        return dict(self._snap) if self._snap is not None else dict(self.outputs)

    def __repr__(self) -> str:
        return f"Instant(seq={self.seq}, time={self.time}, outputs={self.outputs})"


class CompiledSpec:
    """A checked, planned and compiled spec; `instantiate()` gives independent monitors."""

    def __init__(self, plan: Plan, gen: Generated | None = None, *, allow_fast: bool = True):
        """`allow_fast=False` keeps every monitor on the slow body (for differential tests)."""
        self.plan = plan
        self.generated = gen or generate(plan)
        self.name = plan.name
        from .clocks import is_hidden_input
        self._all_inputs: list[InputInfo] = plan.input_infos  # + the merged timeline's
        self.inputs: list[InputInfo] = [i for i in self._all_inputs  # the spec's own inputs
                                        if not is_hidden_input(i.name)]
        self.outputs: list[str] = list(plan.outputs)
        hidden = ("trigger#", "actuate#", "log#")
        self.streams: list[str] = [s for s in plan.streams
                                   if s != "time" and not s.startswith(hidden)]
        self.clock_hz = plan.clock_hz
        # per-stream clocks: output/define -> None (every arrival / its event inputs) or
        # (hz, phase in s) of its clock; {} for a spec with one clock
        self.pacing: dict[str, tuple[float, float] | None] = {
            n: None if p == "arrival" else (plan.stream_clocks[p][0],
                                           float(plan.stream_clocks[p][2]) / 1e9)
            for n, p in plan.stream_pacing}
        self.memory = plan.memory
        self.cost = plan.cost.total
        self.triggers = list(plan.triggers)
        self.actuations = list(plan.actuations)
        self.logs = list(plan.logs)
        self.warnings = list(plan.warnings)  # Diagnostics (severity 'warning'); see check
        self._filename = f"<lola:{plan.name}>"
        ns = runtime_names()
        ns["FAST_OK"] = allow_fast
        code = compile(self.generated.source, self._filename, "exec")
        exec(code, ns)  # the generated module sees only runtime_names()
        self._ns = ns
        classes = {r: ns[f"R_{_ident(r)}"] for r in plan.records}
        self.record_classes = classes
        self._converters = [make_converter(i.ty, plan.records, classes, f"input {i.name}")
                            for i in self._all_inputs]
        self._json = {sid: make_json(plan.streams[sid].ty, plan.records)
                      for sid in list(self.generated.emit_layout) + list(self.generated.snapshot_ids)}
        self._hashes: dict[str, str] | None = None

    @property
    def definition_hashes(self) -> dict[str, str]:
        """Stream id -> definition hash (what `Monitor.restore` compares)."""
        if self._hashes is None:
            from .checkpoint import definition_hashes
            self._hashes = definition_hashes(self.plan)
        return self._hashes

    @property
    def spec_hash(self) -> str:
        from .checkpoint import spec_hash
        return spec_hash(self.plan)

    def instantiate(self) -> Monitor:
        return Monitor(self)

    def runtime_error(self, err: BaseException) -> LolaRuntimeError:
        """Map an exception raised in generated code to the spec span it came from."""
        span, tb = None, err.__traceback__
        while tb is not None:
            if tb.tb_frame.f_code.co_filename == self._filename:
                ln = tb.tb_lineno - 1
                if 0 <= ln < len(self.generated.line_spans):
                    span = self.generated.line_spans[ln] or span
            tb = tb.tb_next
        diag = Diagnostic(f"runtime error: {type(err).__name__}: {err}", span or Span.none())
        return LolaRuntimeError([diag], self.plan.source, self.plan.filename)


def _ident(s: str) -> str:
    import re
    return re.sub(r"[^A-Za-z0-9_]", "_", s)


def _make_window(ps):
    """The aggregation state of a window stream (windows.py)."""
    from .windows import TimeWindow, ValuesWindow

    w = ps.window
    n, width, skip = ps.window_layout
    is_int = ps.ty.name == "Int"
    if w.kind == "values":
        return ValuesWindow(w.agg, n, is_int)
    return TimeWindow(w.agg, width, n, skip, is_int)


def time_ns(t: float | int) -> int:
    """Source time in seconds -> integer nanoseconds, through the shortest decimal that
    reads back as the same float (12.47 is 12_470_000_000 ns, not 12.4699999...), so
    periodic ticks land exactly on samples stamped at their time."""
    if type(t) is int:
        return t * 1_000_000_000
    r = repr(float(t))
    if "e" not in r and "n" not in r:  # plain decimal: split it (5x faster than Decimal)
        whole, _, frac = r.lstrip("-").partition(".")
        if len(frac) <= 9:
            ns = int(whole) * 1_000_000_000 + int(frac.ljust(9, "0"))
            return -ns if r[0] == "-" else ns
    return int(Decimal(r).scaleb(9).to_integral_value(ROUND_HALF_EVEN))


class Monitor:
    """A running instance of a compiled spec (independent state).

    Source time: an arrival whose time is not a finite number raises InputError (not
    consumed); a time earlier than the previous arrival's is taken at the previous time
    (counted in `time_clamped`). Replay and the worker run this same code, so both follow
    the same rule."""

    # a periodic spec refuses an arrival that would emit more ticks than this at once
    MAX_TICKS_PER_ARRIVAL = 10_000_000

    def __init__(self, spec: CompiledSpec):
        self.spec = spec
        self._windows = [_make_window(spec.plan.streams[sid]) for sid, _ in
                         spec.generated.windows]
        self._fed = [(w, i) for w, (_, i) in zip(self._windows, spec.generated.windows,
                                                  strict=True) if i is not None]
        self._gen = spec._ns["monitor"](self._windows)
        self._gen.send(None)
        self._finished = False
        self._n_in = 0
        self._last_time: float | None = None
        self.time_clamped = 0  # arrivals stamped before the previous one (taken at its time)
        plan = spec.plan
        # where each input's value is found in an update: (key, field path) candidates
        self._keys: list[tuple[tuple[str, tuple[str, ...]], ...]] = []
        for i in spec._all_inputs:
            path = i.binding.path if i.binding.path != ("*",) else ()
            keys = [(i.binding.trace_name, path)]
            if i.binding.trace_name != i.name:
                keys.append((i.name, ()))
            self._keys.append(tuple(keys))
        self._events = [i.event for i in spec._all_inputs]
        # periodic clock state: tick k at t0 + k * period, all in integer ns (period rational)
        self._hz = plan.clock_hz
        period = plan.clock_period_ns if plan.clock_period_ns is not None else (
            Fraction(10**9) / Fraction(plan.clock_hz) if plan.clock_hz else None)
        self._pnum, self._pden = (period.numerator, period.denominator) if period else (1, 1)
        phase = plan.clock_phase_ns
        if phase.denominator != 1:  # t0 is integer ns; a phase finer than 1 ns is rounded
            phase = Fraction(round(phase))
        self._phase = int(phase)
        self._t0: int | None = None  # ns
        self._last_ns: int | None = None
        self._k = 0
        self._pending: list[Any] = [None] * len(spec._all_inputs)
        # per-stream clocks (clocks.py): the merged timeline of arrivals and ticks
        self._mixed = bool(plan.stream_clocks)
        if self._mixed:
            from .clocks import ARRIVAL, tick_name
            names = [i.name for i in spec._all_inputs]
            self._arrival_ix = names.index(ARRIVAL)
            self._tick_ix = [names.index(tick_name(k)) for k in range(len(plan.stream_clocks))]
            # clock c: tick k at t0 + phase_c + k * num_c / den_c ns (exact rationals)
            self._mclocks = []
            for _hz, period, cphase in plan.stream_clocks:
                cphase = Fraction(round(cphase)) if cphase.denominator != 1 else cphase
                self._mclocks.append((period.numerator, period.denominator, int(cphase)))
            self._mk = [0] * len(plan.stream_clocks)  # next tick index per clock
        layout = spec.generated.emit_layout
        self._layout = layout
        self._out_slots = [(name, layout.index(name), spec._json[name]) for name in plan.outputs]
        self._trig_slots = [(t.name, layout.index(t.cond), _TriggerWith(
            [(f, layout.index(sid), spec._json[sid]) for f, sid in t.fields], t.message))
                            for t in plan.triggers]
        self._act_slots = [(a.verb, layout.index(a.value), spec._json[a.value],
                            None if a.cond is None else layout.index(a.cond))
                           for a in plan.actuations]
        self._log_slots = [layout.index(x) for x in plan.logs]
        self._snap_ids = spec.generated.snapshot_ids
        self._snap_json = [spec._json[s] for s in self._snap_ids]

    # ---- input side
    def _extract(self, updates: dict[str, Any]) -> list[Any]:
        vals = []
        for keys, conv, event in zip(self._keys, self.spec._converters, self._events,
                                     strict=True):
            v = None
            for k, path in keys:
                if k in updates:
                    v = updates[k]
                    for p in path:
                        if v is None or v is NULL:  # no value / null at this instant
                            break
                        if not isinstance(v, dict):
                            raise InputError(f"'{k}' has no field path {'.'.join(path)}")
                        v = v.get(p)
                    break
            if v is NULL:
                vals.append(None if event else NULL)  # an event that is null did not happen
            else:
                vals.append(conv(v))
        return vals

    def _run(self, times: Sequence, cols: Sequence[Sequence], n: int, last=None) -> list[tuple]:
        try:
            return self._gen.send((times, cols, n, last))
        except StopIteration as err:  # pragma: no cover - the coroutine never returns
            raise RuntimeError("monitor coroutine ended") from err
        except Exception as err:
            self._finished = True
            raise self.spec.runtime_error(err) from None

    def step(self, time: float, updates: dict[str, Any]) -> list[Instant]:
        """One arrival (event clock: one instant). Returns the instants now determined."""
        if self._finished:
            raise RuntimeError("monitor already finished")
        vals = self._extract(updates)
        time = self._source_time(time)
        if self._mixed:
            return self._instants(self._merged(time, vals))
        if self._hz is None:
            rows = self._run((time,), tuple((v,) for v in vals), 1)
            self._n_in += 1
            self._last_time = time
            return self._instants(rows)
        return self._instants(self._periodic(time, vals))

    def _source_time(self, time: Any) -> float:
        """The time rule (class docstring): finite, and never earlier than the last one."""
        if isinstance(time, bool) or not isinstance(time, int | float) or not math.isfinite(time):
            raise InputError(f"source time must be a finite number of seconds, got {time!r:.40}")
        time = float(time)
        if self._last_time is not None and time < self._last_time:
            self.time_clamped += 1
            return self._last_time
        return time

    def _tick_time(self, k: int) -> float:
        return (self._t0 * self._pden + k * self._pnum) / (self._pden * 1_000_000_000)

    def _periodic(self, time: float | None, vals: list[Any] | None,
                  until_ns: int | None = None) -> list[tuple]:
        """An arrival at `time` (vals) emits every tick strictly before it; the end of the
        trace (vals None) emits every tick up to `until_ns` inclusive."""
        rows: list[tuple] = []
        now = time_ns(time) if vals is not None else until_ns
        if self._t0 is None:
            if vals is None:
                return rows
            self._t0 = now + self._phase  # tick 0 (RTLola: one period after the start)
        # ticks k with t0 + k*p < now (arrival) or <= now (end): k*num < (now - t0)*den
        span = (now - self._t0) * self._pden
        k_end = -(-span // self._pnum) if vals is not None else span // self._pnum + 1
        k_end = max(k_end, 0)  # before the first tick (a phase): none yet
        if k_end - self._k > self.MAX_TICKS_PER_ARRIVAL:
            raise InputError(f"source time {time!r} is {k_end - self._k} ticks after the last "
                             f"tick (more than {self.MAX_TICKS_PER_ARRIVAL}); sample skipped")
        if k_end > self._k:  # ticks due (most arrivals of a fast input have none)
            times, cols = [], [[] for _ in self._pending]
            for k in range(self._k, k_end):
                times.append(self._tick_time(k))
                for j, v in enumerate(self._pending):
                    cols[j].append(v)
                    if self._events[j]:
                        self._pending[j] = None
            self._k = k_end
            # the ticks before this arrival, then the arrival
            self._n_in += len(times)
            rows = self._run(times, cols, len(times))
        if vals is not None:
            for j, v in enumerate(vals):
                if v is not None:  # held: last value wins; event: arrived since last tick
                    self._pending[j] = v
            for w, j in self._fed:  # windows over an input see every arrival
                if vals[j] is not None and vals[j] is not NULL:
                    w.feed_ns(now, vals[j])
            self._last_time, self._last_ns = time, now
        return rows

    def _merged(self, time: float | None, vals: list[Any] | None,
                until_ns: int | None = None) -> list[tuple]:
        """Per-stream clocks: an arrival at `time` first emits the ticks (of every clock,
        one instant per distinct tick time) strictly before it, then its own instant; the
        end of the trace (vals None) emits the ticks up to `until_ns` inclusive. A tick
        instant updates no input (held ones keep their values, event ones are null) and
        sets tick#k of the clocks ticking there; an arrival sets arrival#."""
        now = time_ns(time) if vals is not None else until_ns
        if self._t0 is None:
            if vals is None:
                return []
            self._t0 = now
        due: dict[Fraction, list[int]] = {}
        ends = []
        for c, (num, den, ph) in enumerate(self._mclocks):
            span = (now - self._t0 - ph) * den
            k_end = -(-span // num) if vals is not None else span // num + 1
            k_end = max(k_end, self._mk[c])
            ends.append(k_end)
            if k_end - self._mk[c] > self.MAX_TICKS_PER_ARRIVAL:
                raise InputError(f"source time {time!r} is {k_end - self._mk[c]} ticks after "
                                 f"the last tick (more than {self.MAX_TICKS_PER_ARRIVAL}); "
                                 "sample skipped")
        for c, (num, den, ph) in enumerate(self._mclocks):
            for k in range(self._mk[c], ends[c]):
                due.setdefault(Fraction(self._t0 + ph) + Fraction(k * num, den), []).append(c)
            self._mk[c] = ends[c]
        rows: list[tuple] = []
        n_in = len(self._pending)
        if due:
            times, cols = [], [[None] * len(due) for _ in range(n_in)]
            for j, t in enumerate(sorted(due)):
                times.append(t.numerator / (t.denominator * 1_000_000_000))
                for c in due[t]:
                    cols[self._tick_ix[c]][j] = True
            self._n_in += len(times)
            rows = self._run(times, cols, len(times))
        if vals is not None:
            vals = list(vals)
            vals[self._arrival_ix] = True
            for j in self._tick_ix:
                vals[j] = None
            for w, j in self._fed:  # windows over an input see every arrival of it
                if vals[j] is not None and vals[j] is not NULL:
                    w.feed_ns(now, vals[j])
            rows = rows + self._run((time,), tuple((v,) for v in vals), 1)
            self._n_in += 1
            self._last_time, self._last_ns = time, now
        return rows

    def finish(self, until: float | None = None) -> list[Instant]:
        """End of the trace: remaining ticks (up to the last arrival's time, or `until` when
        the trace is known to run longer), then instants waiting on the future (defaults)."""
        return self._instants(self.finish_rows(until))

    # ---- batch path
    def run_columns(self, times: Sequence[float], columns: dict[str, Sequence[Any]],
                    *, convert: bool = True) -> list[tuple]:
        """Many instants at once (event clock): columns by input name or trace name, None
        where a value did not arrive. Returns raw rows; `instant(row)` / `row_json(row)` read
        them. Much faster than step() per row."""
        if self._hz is not None or self._mixed:  # all rows checked before any state changes
            checked, clamped = self._checked_times(times)
            cols = self._input_columns(len(times), columns, convert)
            prev = self._last_time if self._last_time is not None else (
                checked[0] if checked else 0.0)
            hz = self._hz or max(c[0] for c in self.spec.plan.stream_clocks)
            for k, t in enumerate(checked):  # the tick limit, before any state changes
                if (t - prev) * hz > self.MAX_TICKS_PER_ARRIVAL:
                    raise InputError(f"source time {t!r} (row {k}) is more than "
                                     f"{self.MAX_TICKS_PER_ARRIVAL} ticks after the last one")
                prev = t
            out = []
            periodic = self._merged if self._mixed else self._periodic
            for t, *vals in zip(checked, *cols, strict=True):
                out += periodic(t, vals)
            self.time_clamped += clamped
            return out
        times, clamped = self._checked_times(times)
        n = len(times)
        cols = self._input_columns(n, columns, convert)
        self._n_in += n
        self.time_clamped += clamped
        if n:
            self._last_time = float(times[-1])
        return self._run(times, cols, n)

    def _input_columns(self, n: int, columns: dict[str, Sequence[Any]],
                       convert: bool) -> list[Sequence]:
        """One converted column per input (trace names or input names, field paths walked;
        explicit nulls kept for held inputs, dropped for event inputs)."""
        cols = []
        for keys, conv, ty, ty_event in zip(self._keys, self.spec._converters,
                                            [i.ty for i in self.spec._all_inputs], self._events,
                                            strict=True):
            col = None
            for k, path in keys:
                if k in columns:
                    col = columns[k]
                    if path:
                        col = [_walk(v, path) for v in col]
                    break
            if col is None:
                col = [None] * n
            elif NULL in col:  # explicit nulls (replay): null at that instant
                col = [v if v is NULL else conv(v) for v in col] if convert else col
                if ty_event:
                    col = [None if v is NULL else v for v in col]
            elif convert and (not set(map(type, col)) <= _NATIVE.get(ty.name, set()) or (
                    ty.name == "Int" and not _in_int64(col))):
                col = [conv(v) for v in col]
            cols.append(col)
        return cols

    def _checked_times(self, times: Sequence) -> tuple[Sequence, int]:
        """The time rule over a batch (cheap when the times are already fine): the times to
        run and how many were clamped. Changes no state (the caller commits after the
        inputs converted)."""
        last = self._last_time
        try:
            ok = all(map(math.isfinite, times)) and (last is None or not times or
                                                    times[0] >= last) and all(
                map(operator.le, times, itertools.islice(times, 1, None)))
        except TypeError:
            ok = False
        clamped = 0
        if not ok:
            out = []
            for t in times:  # raises InputError before any state changes
                if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
                    raise InputError(f"source time must be a finite number of seconds, got "
                                     f"{t!r:.40}")
            for t in times:
                t = float(t)
                if last is not None and t < last:
                    clamped += 1
                    t = last
                out.append(t)
                last = t
            times = out
        return times, clamped

    def finish_rows(self, until: float | None = None) -> list[tuple]:
        """finish() as raw rows."""
        if self._finished:
            return []
        rows: list[tuple] = []
        if self._hz is not None and self._last_ns is not None:
            end = self._last_ns
            if until is not None and math.isfinite(until):
                end = max(end, time_ns(until))
            rows += self._periodic(None, None, end)
        if self._mixed and self._last_ns is not None:
            end = self._last_ns
            if until is not None and math.isfinite(until):
                end = max(end, time_ns(until))
            rows += self._merged(None, None, end)
        d = self.spec.plan.max_delay
        if d:
            n = len(self.spec._all_inputs)
            rows += self._run([None] * d, tuple([None] * d for _ in range(n)), d, self._n_in - 1)
        self._finished = True
        return rows

    # ---- output side
    def _instants(self, rows: Iterable[tuple]) -> list[Instant]:
        return [self.instant(r) for r in rows]

    def instant(self, row: tuple) -> Instant:
        vals = row[2:-1]
        outputs = {name: j(vals[i]) for name, i, j in self._out_slots}
        trig = [(name, fields(vals)) for name, i, fields in self._trig_slots if vals[i] is True]
        acts = [(verb, j(vals[i])) for verb, i, j, c in self._act_slots
                if (vals[c] is True if c is not None else vals[i] is not None)]
        log = any(vals[i] is True for i in self._log_slots)
        snap = row[-1]
        if snap is not None:
            snap = {sid: j(v) for sid, j, v in zip(self._snap_ids, self._snap_json, snap,
                                                   strict=True)}
        return Instant(row[0], row[1], outputs, trig, acts, log, snap)

    def outputs_of(self, row: tuple) -> dict[str, Any]:
        """The published outputs of a raw row (JSON-like)."""
        vals = row[2:-1]
        return {name: j(vals[i]) for name, i, j in self._out_slots}

    def side_outputs(self, row: tuple) -> dict[str, Any]:
        """Only the side outputs of a raw row, in the replay JSON shape (cheap: no outputs)."""
        vals = row[2:-1]
        obj: dict[str, Any] = {}
        trig = [{"name": name, "with": fields(vals)}
                for name, i, fields in self._trig_slots if vals[i] is True]
        if trig:
            obj["triggers"] = trig
        acts = [{"verb": verb, "value": j(vals[i])} for verb, i, j, c in self._act_slots
                if (vals[c] is True if c is not None else vals[i] is not None)]
        if acts:
            obj["actuations"] = acts
        if any(vals[i] is True for i in self._log_slots):
            obj["log"] = True
            obj["snapshot"] = self.instant(row).snapshot()
        return obj

    def state_size(self) -> int:
        """Values currently kept by the monitor (never exceeds spec.memory.total_values)."""
        if self._finished:
            return 0
        state = self._run(None, None, -1)
        return sum(1 for vals in state[2::2] for v in vals if v is not None)

    # ---- checkpoint / restore (services/lola/checkpoint.py; LANGUAGE.md)
    def checkpoint(self) -> dict[str, Any]:
        """The monitor's whole state as plain data (str/int/float/bool/None/list/dict)."""
        from . import checkpoint as ck

        if self._finished:
            raise RuntimeError("monitor already finished")
        plan = self.spec.plan
        state = self._run(None, None, -1)
        hashes = self.spec.definition_hashes
        streams = {}
        for j, (sid, _kept) in enumerate(self.spec.generated.state_layout):
            ty = plan.streams[sid].ty
            vals = state[2 + 2 * j]
            streams[sid] = {"hash": hashes[sid], "start": state[3 + 2 * j],
                            "values": [ck.to_data(v, ty, plan.records) for v in vals]}
        clock = None
        if self._hz is not None:
            clock = {"t0_ns": self._t0, "next_tick": self._k, "last_ns": self._last_ns,
                     "pending": [ck.to_data(v, i.ty, plan.records)
                                 for v, i in zip(self._pending, self.spec._all_inputs, strict=True)]}
        if self._mixed:
            clock = {"t0_ns": self._t0, "next_ticks": list(self._mk), "last_ns": self._last_ns}
        windows = {sid: w.state() for (sid, _), w in zip(self.spec.generated.windows,
                                                          self._windows, strict=True)}
        return {"format": ck.FORMAT, "spec": self.spec.name, "spec_hash": self.spec.spec_hash,
                "windows": windows,
                "clock": ck.clock_text(plan),
                "max_delay": plan.max_delay, "instants": state[0], "warm_from": state[1],
                "last_time": self._last_time, "time_clamped": self.time_clamped,
                "streams": streams, "clock_state": clock}

    def restore(self, cp: dict[str, Any]):
        """Continue from a checkpoint: every stream whose definition hash matches gets its
        kept values back, the others restart (their past reads defaults until they have a
        history of their own). Returns a `RestoreReport`; raises LolaError, changing
        nothing, when the checkpoint cannot apply (other clock or output delay, malformed)."""
        from . import checkpoint as ck

        if self._finished:
            raise RuntimeError("monitor already finished")
        plan = self.spec.plan
        ck.check_header(plan, cp)
        m = cp["instants"]
        hashes = self.spec.definition_hashes
        state: list[Any] = [m, 0]
        restored, restarted = [], []
        warm = cp.get("warm_from", 0)
        if not isinstance(warm, int) or isinstance(warm, bool) or warm < 0:
            raise ck.refuse(plan, "'warm_from' must be a non-negative integer")
        classes = self.spec.record_classes
        for sid, kept in self.spec.generated.state_layout:
            ps = plan.streams[sid]
            old = cp["streams"].get(sid)
            if isinstance(old, dict) and old.get("hash") == hashes[sid]:
                vals, start = old.get("values"), old.get("start")
                if not isinstance(vals, list) or not vals or not ck._is_int(start) or start < 0:
                    raise ck.refuse(plan, f"stream '{sid}': malformed state")
                try:
                    got = [ck.from_data(v, ps.ty, plan.records, classes) for v in vals[:kept]]
                except ck._Bad as err:
                    raise ck.refuse(plan, f"stream '{sid}': {err}") from None
                # lag L holds instant m - 1 - delay - L; beyond the old buffer nothing is known
                start = max(start, m - 1 - ps.delay - (len(vals) - 1))
                state += [tuple(got + [None] * (kept - len(got))), max(0, start)]
                restored.append(sid)
            else:
                state += [(None,) * kept, m]
                restarted.append(sid)
        starts = state[3::2]
        state[1] = max([warm, *starts])
        clock = cp.get("clock_state")
        pending = None
        if self._hz is not None:
            if not isinstance(clock, dict) or not all(
                    (ck._is_int(clock.get(k)) or clock.get(k) is None)
                    for k in ("t0_ns", "next_tick", "last_ns")) or not isinstance(
                    clock.get("pending"), list) or len(clock["pending"]) != len(self._pending):
                raise ck.refuse(plan, "malformed periodic clock state")
            try:
                pending = [ck.from_data(v, i.ty, plan.records, classes)
                           for v, i in zip(clock["pending"], self.spec._all_inputs, strict=True)]
            except ck._Bad as err:
                raise ck.refuse(plan, f"pending input: {err}") from None
        if self._mixed:
            ticks = clock.get("next_ticks") if isinstance(clock, dict) else None
            if not isinstance(clock, dict) or not all(
                    (ck._is_int(clock.get(k)) or clock.get(k) is None)
                    for k in ("t0_ns", "last_ns")) or not isinstance(ticks, list) or len(
                    ticks) != len(self._mk) or not all(ck._is_int(k) and k >= 0 for k in ticks):
                raise ck.refuse(plan, "malformed per-stream clock state")
        last = ck.finite_or_none(cp.get("last_time"))
        fresh = [_make_window(plan.streams[sid]) for sid, _ in self.spec.generated.windows]
        saved = cp.get("windows") if isinstance(cp.get("windows"), dict) else {}
        for (sid, _), w in zip(self.spec.generated.windows, fresh, strict=True):
            if sid in restored and sid in saved:
                try:
                    w.load(saved[sid])
                except (ValueError, KeyError, TypeError) as err:
                    raise ck.refuse(plan, f"window '{sid}': {err}") from None
        for old, new in zip(self._windows, fresh, strict=True):  # the coroutine holds these
            for slot in type(new).__slots__:
                if slot != "put":  # a method bound to its own window
                    setattr(old, slot, getattr(new, slot))
        self._run(None, tuple(state), -2)
        self._n_in = m
        self._last_time = last
        clamped = cp.get("time_clamped")
        self.time_clamped = clamped if ck._is_int(clamped) else 0
        if pending is not None:
            self._t0, self._k, self._last_ns = (clock["t0_ns"], clock["next_tick"] or 0,
                                                clock["last_ns"])
            self._pending = pending
        if self._mixed:
            self._t0, self._mk, self._last_ns = (clock["t0_ns"], list(clock["next_ticks"]),
                                                 clock["last_ns"])
        return ck.RestoreReport(tuple(restored), tuple(restarted), m)

    def state_values(self) -> dict[str, list[Any]]:
        """Stream id -> the values it keeps now, newest first (raw run-time values)."""
        if self._finished:
            return {}
        state = self._run(None, None, -1)
        return {sid: list(state[2 + 2 * j])
                for j, (sid, _) in enumerate(self.spec.generated.state_layout)}


_NATIVE = {"Double": {float, type(None)}, "Int": {int, type(None)}, "Bool": {bool, type(None)}}


class _TriggerWith:
    """A firing trigger's map: its `with` fields and, for a trigger with a message, the
    formatted text under "message" (placeholders `{expr[:fmt]}`; null prints as null)."""

    __slots__ = ("fields", "message", "shown")

    def __init__(self, fields: list, message: tuple):
        self.fields = [f for f in fields if not f[0].startswith("#msg")]
        self.shown = {f: (k, j) for f, k, j in fields if f.startswith("#msg")}
        self.message = message

    def __call__(self, vals) -> dict | None:
        out = {f: j(vals[k]) for f, k, j in self.fields}
        if self.message:
            text = []
            for part in self.message:
                if isinstance(part, str):
                    text.append(part)
                    continue
                k, j = self.shown[part[0]]
                text.append(_show(j(vals[k]), part[1]))
            out["message"] = "".join(text)
        return out if (self.fields or self.message) else None


def _show(v: Any, fmt: str) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if fmt:
        try:
            return format(v, fmt)
        except (ValueError, TypeError):
            pass
    if isinstance(v, float):
        return f"{v:g}" if abs(v) < 1e16 else repr(v)
    if isinstance(v, dict | list):
        import json
        return json.dumps(v)
    return str(v)


def _in_int64(col: Sequence) -> bool:
    """Every value of an Int column (ints and None) fits in 64 bits."""
    try:
        return -(2**63) <= min(col) and max(col) < 2**63
    except TypeError:  # None in the column
        vals = [v for v in col if v is not None]
        return not vals or (-(2**63) <= min(vals) and max(vals) < 2**63)
    except ValueError:  # empty
        return True


def _walk(v, path):
    for p in path:
        if v is NULL:
            return NULL
        if not isinstance(v, dict):
            return None
        v = v.get(p)
    return v


__all__ = ["NULL", "CompiledSpec", "InputError", "Instant", "Monitor", "runtime_names"]
