"""`argus check` and `argus replay`: the compiler's front door on the command line.

check:  exit 1 on any error (printed FILE:LINE:COL: error: ...); on success per-spec streams,
        values/bytes kept per stream, total memory bound and cost per instant.
replay: runs a spec over a JSONL/CSV/MCAP trace (or a .tlog/.bin/.ulg autopilot log, read by
        services/logger into the bridge's telemetry topics) and prints one JSON object per instant:
        {"seq": N, "time": T, "streams": {output: value, ...}} plus, only when present,
        "triggers": [{"name": ..., "with": {...}|null}], "actuations": [{"verb": ..., "value":
        ...}], "log": true (with "snapshot": {...every input/output/define...}).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time as _time
from itertools import chain, compress, repeat
from operator import is_
from pathlib import Path

TYPE_CHECKING = False  # neither typing nor orjson is imported by a cached native replay's start
if TYPE_CHECKING:
    from typing import Any

BATCH = 50_000
# MAVLink telemetry logs, ArduPilot DataFlash, PX4 ULog: read by services/logger/autopilot_logs.py
AUTOPILOT_LOGS = (".tlog", ".bin", ".ulg")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help="check Lola specs: names, types, well-formedness, bounds")
    p.add_argument("specs", nargs="+", metavar="SPEC")
    p.add_argument("--show", choices=["ast", "hir", "plan", "code"],
                   help="also print an intermediate form")
    p.add_argument("--max-memory", type=_size, metavar="BYTES",
                   help="fail (exit 1) when a spec's memory bound is above this budget "
                   "(e.g. 4096, 64k, 2M)")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("replay", help="run a spec over a recorded trace (.jsonl, .csv, .mcap) or an "
                       "autopilot log (.tlog, .bin, .ulg)")
    p.add_argument("spec", metavar="SPEC")
    p.add_argument("trace", metavar="TRACE")
    p.add_argument("--out", help="write the JSON lines here instead of stdout")
    p.add_argument("--time-field", help="trace field holding the source time "
                   "(default: time, else timestamp, else the instant index)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--only-fired", action="store_true",
                   help="print only instants where a trigger, actuation or log fired")
    p.add_argument("--strict", action="store_true",
                   help="exit 1 on warnings too: an input the trace never carries, rows without --time-field")
    p.add_argument("--native", action="store_true",
                   help="CSV to --out through the native tier (services/lola/native: the same "
                   "bytes, compiled C); what it does not cover runs on the Python path, said on stderr")
    p.set_defaults(func=cmd_replay)


def _size(text: str) -> int:
    """`4096`, `64k`, `2M` -> bytes (k = 1024)."""
    t = text.strip().lower().removesuffix("b")
    scale = {"k": 1024, "m": 1024**2, "g": 1024**3}.get(t[-1:], 1)
    try:
        n = int(float(t[:-1] if scale > 1 else t) * scale)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a size: {text!r} (write 4096, 64k or 2M)") \
            from None
    if n <= 0:
        raise argparse.ArgumentTypeError("a memory budget must be positive")
    return n


def _read(path: str) -> str | None:
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        print(f"{path}: error: cannot read: {err}", file=sys.stderr)
        return None


def describe(spec) -> str:
    """The success report of `argus check` for one compiled spec."""
    plan = spec.plan
    lines = [f"{plan.filename}: ok — spec '{spec.name}', {len(spec.inputs)} inputs, "
             f"{len(spec.outputs)} outputs, {len(plan.streams)} streams, clock: "
             + (f"{spec.clock_hz:g} Hz" if spec.clock_hz else "event")]
    if spec.pacing:  # per-stream clocks (services/lola/clocks.py): who runs on which
        groups: dict[str, list[str]] = {}
        for n, p in spec.pacing.items():
            key = "arrivals" if p is None else f"{p[0]:g} Hz phase {p[1]:g} s"
            base, _, part = n.partition("#")  # a parameterized stream's slots (spawn.py)
            if part:
                slots = sum(1 for m in spec.pacing if m.startswith(base + "#") and
                            m[len(base) + 1:].isdigit())
                n = f"{base}(…) [{slots} slots]"
                if n in groups.get(key, []):
                    continue
            groups.setdefault(key, []).append(n)
        lines[0] += " + per-stream clocks"
        lines += [f"  paced by {k}: {', '.join(v)}" for k, v in groups.items()]
    if plan.max_delay:
        lines.append(f"  output delay: {plan.max_delay} instant(s) (future offsets)")
    width = max(len(s) for s in plan.streams)
    kw = max(5, *(len(str(v)) for v, _ in plan.memory.per_stream.values()))
    bw = max(7, *(len(str(b)) for _, b in plan.memory.per_stream.values()))
    lines.append(f"  {'stream':<{width}}  {'kind':<13} {'type':<18} {'kept':>{kw}} "
                 f"{'bytes':>{bw}}")
    for sid, s in plan.streams.items():
        values, nbytes = plan.memory.per_stream[sid]
        lines.append(f"  {sid:<{width}}  {s.kind:<13} {s.ty!s:<18} {values:>{kw}} "
                     f"{nbytes:>{bw}}")
    from .printer import show
    for sid, s in plan.streams.items():
        if s.window is not None:
            n, width, skip = s.window_layout
            if s.window.kind == "values":
                what = f"the last {n} values"
            else:
                what = f"{n} buckets of {float(width) / 1e9:g} s" + (
                    f", newest {skip} left out" if skip else "")
            lines.append(f"  {sid} = {show(s.window, plan.calls, s.env)}: {what}")
    lines.append(f"  memory bound: {plan.memory.total_bytes} bytes "
                 f"({plan.memory.total_values} values)")
    upkeep = plan.cost.upkeep
    lines.append(f"  cost per instant: {spec.cost} operations"
                 + (f" ({upkeep} keeping past values)" if upkeep else ""))
    return "\n".join(lines)


def cmd_check(args: argparse.Namespace) -> int:
    from . import LolaError, compile_spec, parse, plan
    failed = False
    for path in args.specs:
        src = _read(path)
        if src is None:
            failed = True
            continue
        try:
            spec = compile_spec(src, path)
        except LolaError as err:
            print(str(err), file=sys.stderr)
            failed = True
            continue
        from .diagnostics import render
        if spec.warnings:
            print(render(spec.warnings, src, path), file=sys.stderr)
        from services.common.budget import Budget

        over = Budget.from_env().problems(spec, spec.name)
        if over:  # what every worker would refuse (services/common/budget.py)
            for problem in over:
                print(f"{path}: error: over budget: {problem}", file=sys.stderr)
            failed = True
        budget = getattr(args, "max_memory", None)
        if budget is not None and spec.memory.total_bytes > budget:
            print(f"{path}: warning: memory bound {spec.memory.total_bytes} bytes is above "
                  f"--max-memory {budget} bytes\n  = help: the largest: " + ", ".join(
                      f"{sid} {b} bytes" for sid, (_, b) in sorted(
                          spec.memory.per_stream.items(), key=lambda kv: (-kv[1][1], kv[0]))[:3]),
                  file=sys.stderr)
            failed = True
        print(describe(spec))
        if args.show == "ast":
            for d in parse(src, path).decls:
                print(f"  {d}")
        elif args.show == "hir":
            from . import check as check_spec
            from .printer import show_hir
            typed = check_spec(src, path)
            for line in show_hir(typed.hir, typed.calls):
                print(f"  {line}")
        elif args.show == "plan":
            from .printer import show
            p = plan(src, path)
            for s in p.streams.values():
                body = "" if s.expr is None else " = " + show(s.expr, p.calls, s.env, s.calls)
                print(f"  {s.id}: {s.kind} {s.ty} delay={s.delay} depth={s.depth}{body}")
            print("  schedule: " + ", ".join(s.id for s in p.schedule))
            print(f"  output delay: {p.max_delay}")
        elif args.show == "code":
            print(spec.generated.source)
    return 1 if failed else 0


MAX_SKIP_REPORTS = 20  # skipped rows reported one by one; the rest only counted
_SPECIAL = ("None", "nan", "inf", "-inf")
_FIX = dict.fromkeys(_SPECIAL, "null")
_BOOLS = {True: "true", False: "false", None: "null"}


def _column_text(ty, col, to_json, records=None) -> list[str]:
    """One column of values -> their JSON texts, column-wise.

    Numbers go through one orjson call per column (shortest round-trip floats, NaN/inf and
    None as null) and a split: float `repr` one value at a time was the replay's bottleneck.
    Records of scalar fields are written field by field (`_record_texts`)."""
    n = ty.name
    if n in ("Double", "Int"):
        import orjson

        try:
            return orjson.dumps(col).decode()[1:-1].split(",") if col else []
        except TypeError:  # an Int beyond 64 bits: orjson refuses it, repr does not
            texts = list(map(repr, col))
            fix = _FIX.get
            return [fix(x, x) for x in texts]
    if n == "Bool":
        return list(map(_BOOLS.__getitem__, col))
    if records is not None and ty.is_record:
        texts = _record_texts(col, ty, records)
        if texts is not None:
            return texts
    dumps = json.dumps
    return [dumps(to_json(v)) for v in col]


def _record_texts(col: list, ty, records) -> list[str] | None:
    """`json.dumps(to_json(v))` of every record of a column, built field by field: one
    column of texts per field (`_value_texts`, as the trigger fields), then one %-template
    per record. None when a field is neither Double, Int, Bool, String nor such a record
    (lists: the caller dumps value by value)."""
    from operator import attrgetter

    from .types import py_field

    fields = records[ty.name]
    present = [v for v in col if v is not None]
    try:
        values = [list(map(attrgetter(py_field(f)), present)) for f, _t in fields]
    except AttributeError:  # not this spec's record class: the generic path decides
        return None
    texts = []
    for (_f, t), vals in zip(fields, values, strict=True):
        if t.name in ("Double", "Int", "Bool"):
            texts.append(_value_texts(vals, t.name == "Double"))
        elif t.name == "String":
            texts.append([json.dumps(v) for v in vals])
        elif t.is_record and not t.is_list:
            sub = _record_texts(vals, t, records)
            if sub is None:
                return None
            texts.append(sub)
        else:
            return None
    tmpl = "{" + ", ".join(json.dumps(f).replace("%", "%%") + ": %s" for f, _t in fields) + "}"
    got = list(map(tmpl.__mod__, zip(*texts, strict=True))) if fields else ["{}"] * len(present)
    if len(present) == len(col):
        return got
    it = iter(got)
    return ["null" if v is None else next(it) for v in col]


def _scatter(dst: list, idx: list[int], vals) -> None:
    """dst[idx[k]] = vals[k] for every k (one C-level pass)."""
    for _ in map(dst.__setitem__, idx, vals):
        pass


class _Writer:
    """Rows -> JSON lines (the replay output shape in the module docstring), column-wise.

    A chunk's text is one `str.join` over the pieces of every line, laid out in one flat
    list by slice assignment (constant text, then each column's value texts, then the side
    text and the line end): no formatting per line."""

    def __init__(self, monitor, out, only_fired: bool = False):
        self.m = monitor
        self.out = out
        self.count = 0
        self.only_fired = only_fired
        plan = monitor.spec.plan
        self.records = plan.records
        self.slots = [(i + 2, plan.streams[name].ty, j) for name, i, j in monitor._out_slots]
        names = [json.dumps(name) for name, _i, _j in monitor._out_slots]
        # the text before each value of a line (seq, time, each output), then the close of
        # "streams" (joined to the side text and the line end, one piece per line)
        heads = ['{"seq": ', ', "time": ']
        if names:
            heads += [', "streams": {' + names[0] + ": "] + [", " + nm + ": " for nm in names[1:]]
            self.close = "}"
        else:
            self.close = ', "streams": {}'
        self.heads = heads
        self.end = self.close + "}\n"
        self.flags = [i + 2 for _, i, _f in monitor._trig_slots] + [
            i + 2 for i in monitor._log_slots]
        self.acts = bool(monitor._act_slots)
        self.time_ty = plan.streams["time"].ty
        self.side_text = _side_text(monitor)

    def _firing(self, rows: list[tuple], cols: list[tuple] | None) -> list[int]:
        """Indices of rows where a trigger, log (or, if any, an actuation) may have fired."""
        if self.acts:
            return list(range(len(rows)))
        found: set[int] = set()
        for i in self.flags:
            col = cols[i] if cols is not None else [r[i] for r in rows]
            found.update(k for k, v in enumerate(col) if v is True)
        return sorted(found)

    def _text(self, cols: list[tuple], n: int, sides: list[str]) -> str:
        """The JSON lines of n rows (their columns), each ended by its piece of `sides`."""
        texts = [list(map(str, cols[0])), _column_text(self.time_ty, cols[1], None)]
        texts += [_column_text(ty, cols[i], j, self.records) for i, ty, j in self.slots]
        stride = 2 * len(self.heads) + 1
        flat = [""] * (n * stride)
        for k, (head, col) in enumerate(zip(self.heads, texts, strict=True)):
            flat[2 * k::stride] = [head] * n
            flat[2 * k + 1::stride] = col
        flat[stride - 1::stride] = sides
        return "".join(flat)

    def rows(self, rows: list[tuple]) -> None:
        if not rows:
            return
        n = len(rows)
        cols = list(zip(*rows, strict=True))
        close, end = self.close, self.end
        if self.side_text is not None:
            sides = self.side_text(rows, cols)
            if self.only_fired:
                picked = [k for k, x in enumerate(sides) if x]
                if picked:
                    sub = [rows[k] for k in picked]
                    self.out.write(self._text(list(zip(*sub, strict=True)), len(sub), [
                        f"{close}, \"triggers\": [{sides[k][2:]}]}}\n" for k in picked]))
                self.count += len(picked)
                return
            self.out.write(self._text(cols, n, [
                f"{close}, \"triggers\": [{x[2:]}]}}\n" if x else end for x in sides]))
            self.count += n
            return
        light = self.m.side_outputs
        if self.only_fired:
            picked = []
            for k in self._firing(rows, None):
                extra = light(rows[k])
                if extra:
                    picked.append((rows[k], f"{close}, {json.dumps(extra)[1:-1]}}}\n"))
            if picked:
                sub = [r for r, _ in picked]
                self.out.write(self._text(list(zip(*sub, strict=True)), len(sub),
                                          [x for _, x in picked]))
            self.count += len(picked)
            return
        sides = [end] * n
        for k in self._firing(rows, cols):
            extra = light(rows[k])
            if extra:
                sides[k] = f"{close}, {json.dumps(extra)[1:-1]}}}\n"
        self.out.write(self._text(cols, n, sides))
        self.count += n


def _value_text(v, double: bool) -> str:
    """A Bool/Int/Double value as json.dumps writes it after to_json (nan, inf -> null)."""
    if v is None:
        return "null"
    if v is True:
        return "true"
    if v is False:
        return "false"
    if double:
        v = float(v)
        return repr(v) if v - v == 0 else "null"
    return repr(v)


_FLOAT, _INT = {float}, {int}
_INF = float("inf")
_SMALL, _BIG = 1e-4, 1e16


def _value_texts(col: list, double: bool) -> list[str]:
    """`_value_text` of every value of a column. A column of floats goes through one orjson
    call (its digits are repr's; the spellings differ only where repr writes an exponent, below
    1e-4 or from 1e16, and those values are written by repr), a column of ints through
    `map(repr)`; nulls, bools and mixed columns value by value."""
    kinds = set(map(type, col))
    if double and kinds == _FLOAT:
        import orjson

        texts = orjson.dumps(col).decode()[1:-1].split(",")  # nan, inf: null, as wanted
        mags = list(map(abs, col))  # candidates found in C: |v| < 1e-4, |v| >= 1e16
        for k in chain(compress(range(len(col)), map(_SMALL.__gt__, mags)),
                       compress(range(len(col)), map(_BIG.__le__, mags))):
            if mags[k] != 0 and mags[k] != _INF:
                texts[k] = repr(col[k])
        return texts
    if not double and kinds == _INT:
        return list(map(repr, col))
    return [_value_text(v, double) for v in col]


def _json_str_body(text: str) -> str:
    """json.dumps(text) without its quotes (escaping is per character: pieces concatenate)."""
    return json.dumps(text)[1:-1]


def _shown_texts(col: list, j, fmt: str, is_int: bool = False) -> list[str]:
    """`_show(j(v), fmt)` of every value of a column, escaped for a JSON string: floats with a
    format spec through one `format` each, an Int stream's ints without one through `str`,
    everything else value by value."""
    from .runtime import _show

    texts = None
    kinds = set(map(type, col))
    if fmt and kinds == _FLOAT:
        try:
            texts = list(map(format, col, repeat(fmt)))
        except (ValueError, TypeError):
            texts = None
        else:  # nan and the infinities are null after to_json
            if not all(map(math.isfinite, col)):
                for k, v in enumerate(col):
                    if v - v != 0:
                        texts[k] = "null"
    elif is_int and not fmt and kinds == _INT:  # _show of an int without a spec: str
        texts = list(map(str, col))
    if texts is None:
        texts = [_show(j(v), fmt) for v in col]
    plain = "".join(texts)
    if plain.isascii() and plain.isprintable() and '"' not in plain and "\\" not in plain:
        return texts
    return list(map(_json_str_body, texts))


def _side_text(monitor):
    """Rows (and their columns) -> their side-output texts: per row the text of each trigger
    that fired, each after ", " (the caller writes `"triggers": [` + text[2:] + `]`), or ""
    when nothing fired; column-wise from text precomputed per trigger: no dict and no
    json.dumps per firing (a message with `with` fields is still formatted by the runtime,
    row by row). None when actuations, logs or
    record/list trigger fields need the generic path (`Monitor.side_outputs` + json.dumps)."""
    if monitor._act_slots or monitor._log_slots:
        return None
    plan = monitor.spec.plan
    trigs = []
    for (name, i, with_), tp in zip(monitor._trig_slots, plan.triggers, strict=True):
        shown = [sid for f, sid in tp.fields if not f.startswith("#msg")]
        kinds = []
        for (_f, k, _j), sid in zip(with_.fields, shown, strict=True):
            ty = plan.streams[sid].ty.name
            if ty not in ("Double", "Int", "Bool"):
                return None
            kinds.append((k + 2, ty == "Double"))
        head = '{"name": ' + json.dumps(name) + ', "with": '
        # one %-template per trigger: head, {"f": %s, ...}} (a '%' in a name doubled)
        tmpl = (", " + head.replace("%", "%%") + "{" + ", ".join(
            json.dumps(f).replace("%", "%%") + ": %s" for f, _k, _j in with_.fields) + "}}")
        if with_.message and not with_.fields:  # a message alone: column-wise, {"message": %s}
            tmpl = ", " + head.replace("%", "%%") + '{"message": "' + "".join(
                _json_str_body(part).replace("%", "%%") if isinstance(part, str) else "%s"
                for part in with_.message) + '"}}'
            sids = dict(tp.fields)
            shown = [(with_.shown[part[0]][0] + 2, with_.shown[part[0]][1], part[1],
                      plan.streams[sids[part[0]]].ty.name == "Int")
                     for part in with_.message if not isinstance(part, str)]
            trigs.append((i + 2, head, None, tmpl, shown))
            continue
        trigs.append((i + 2, head, kinds, tmpl, with_ if with_.message else None))
    dumps = json.dumps

    def texts(rows: list[tuple], cols: list[tuple]) -> list[str]:
        n = len(rows)
        fired = []
        for i, head, kinds, tmpl, message in trigs:
            hit = list(compress(range(n), map(is_, cols[i], repeat(True))))
            if not hit:
                continue
            if kinds is None:  # a message alone
                got = [_shown_texts(list(map(cols[c].__getitem__, hit)), j, fmt, is_int)
                       for c, j, fmt, is_int in message]
                got = (list(map(tmpl.__mod__, zip(*got, strict=True))) if got
                       else [tmpl % ()] * len(hit))
            elif message is not None:
                got = [f", {head}{dumps(message(rows[k][2:-1]))}}}" for k in hit]
            elif kinds:
                got = [_value_texts(list(map(cols[c].__getitem__, hit)), d) for c, d in kinds]
                got = list(map(tmpl.__mod__, zip(*got, strict=True)))
            else:
                got = [", " + head + "null}"] * len(hit)
            col = [""] * n
            _scatter(col, hit, got)
            fired.append(col)
        if not fired:
            return [""] * n
        return fired[0] if len(fired) == 1 else list(map("".join, zip(*fired, strict=True)))
    return texts


def side_json(inst) -> dict[str, Any]:
    """The side-output part of an instant's JSON object (empty when nothing fired)."""
    obj: dict[str, Any] = {}
    if inst.triggers:
        obj["triggers"] = [{"name": n, "with": w} for n, w in inst.triggers]
    if inst.actuations:
        obj["actuations"] = [{"verb": v, "value": x} for v, x in inst.actuations]
    if inst.log:
        obj["log"] = True
        obj["snapshot"] = inst.snapshot()
    return obj


def instant_json(inst) -> dict[str, Any]:
    return {"seq": inst.seq, "time": inst.time, "streams": inst.outputs, **side_json(inst)}


def cmd_replay(args: argparse.Namespace) -> int:
    src = _read(args.spec)
    if src is None:
        return 1
    started = _time.monotonic()
    if getattr(args, "native", False) and args.out:
        # a spec whose replay was compiled before runs before the compiler is even imported
        from .native import replay_cached

        hit = replay_cached(src, Path(args.trace), args.out, args.only_fired, args.time_field)
        if hit is not None:
            _replayed(args, hit[0], started)
            if getattr(args, "own_process", False):
                # the process ends now: its exit need not sweep start-up's objects for
                # cycles (every file is closed; nothing here has a finalizer to run),
                # 7-8 ms of a 0.08 s replay (30 alternating runs, medians)
                import gc

                gc.freeze()
            return 0
    from . import LolaError, compile_spec
    from .runtime import InputError
    from .traces import TraceError

    try:
        spec = compile_spec(src, args.spec)
    except LolaError as err:
        print(str(err), file=sys.stderr)
        return 1
    started = _time.monotonic()
    skipped: list[int] = []
    clamped: list[int] = []
    seen: dict[str, Any] = {}
    n = _native(spec, args, seen) if getattr(args, "native", False) else None
    if n is None:
        out = open(args.out, "w", encoding="utf-8") if args.out else sys.stdout
        try:
            n = replay(spec, Path(args.trace), out, args.time_field,
                       progress=None if args.quiet else sys.stderr, only_fired=args.only_fired,
                       skipped=skipped, clamped=clamped, facts=seen)
        except (TraceError, InputError, OSError) as err:
            print(f"{args.trace}: error: {err}", file=sys.stderr)
            return 1
        except LolaError as err:
            print(str(err), file=sys.stderr)
            return 1
        finally:
            if args.out:
                out.close()
    if clamped:
        print(f"{args.trace}: warning: {clamped[0]} row(s) stamped before the previous row; "
              "taken at the previous row's time (source time never goes back)", file=sys.stderr)
    if skipped:
        print(f"{args.trace}: {len(skipped)} row(s) skipped (undecodable, or values that do not fit the inputs)",
              file=sys.stderr)
    warned = False
    if seen.get("untimed"):
        warned = True
        print(f"{args.trace}: {'error' if args.strict else 'warning'}: {seen['untimed']} row(s) lack the time "
              f"field '{args.time_field}'; they took the row index as their time", file=sys.stderr)
    absent = missing_inputs(spec, seen.get("columns"))
    if absent is not None and absent:
        every = len(absent) == len(spec.inputs)
        level = "error" if (args.strict or every) else "warning"
        for inp, col in absent:
            print(f"{args.trace}: {level}: input '{inp}' reads column '{col}', which the trace never "
                  "carries: it was null at every instant", file=sys.stderr)
        if every:
            print(f"{args.trace}: error: the trace carries none of the spec's inputs (columns: "
                  f"{', '.join(sorted(seen['columns'])) or 'none'}): its verdicts say nothing", file=sys.stderr)
            return 1
        warned = True
    if warned and args.strict:
        return 1
    _replayed(args, n, started)
    return 0


def _replayed(args: argparse.Namespace, n: int, started: float) -> None:
    if not args.quiet:
        dt = _time.monotonic() - started
        print(f"replayed {n} instants in {dt:.2f} s ({n / dt if dt else 0:,.0f} instants/s)",
              file=sys.stderr)


def _native(spec, args: argparse.Namespace, seen: dict[str, Any]) -> int | None:
    """`--native`: instants written by the native tier, or None (said on stderr) when the
    Python path must run instead."""
    from .native import NativeUnavailable, replay_native

    if not args.out:
        print(f"{args.spec}: native tier: needs --out; running the Python path", file=sys.stderr)
        return None
    try:
        n, seen["columns"] = replay_native(spec, Path(args.trace), args.out, args.only_fired,
                                           args.time_field)
    except (NativeUnavailable, OSError) as err:
        print(f"{args.spec}: native tier: {err}; running the Python path", file=sys.stderr)
        return None
    return n


def missing_inputs(spec, columns: set[str] | None) -> list[tuple[str, str]] | None:
    """(input, column) for every input none of whose columns (its binding's trace name, or
    its own name) the trace carried; None when the reader did not tell which it carried."""
    if columns is None:
        return None
    out = []
    for inp in spec.inputs:
        col = inp.binding.trace_name
        if col not in columns and inp.name not in columns:
            out.append((inp.name, col))
    return out


def replay(spec, trace: Path, out, time_field: str | None = None, progress=None,
           only_fired: bool = False, skipped: list[int] | None = None,
           clamped: list[int] | None = None, facts: dict[str, Any] | None = None) -> int:
    """Run spec over a trace file, writing JSON lines to out; returns instants written.

    A row whose values do not fit the inputs' types is skipped (its 0-based index appended
    to `skipped`, the first few reported on stderr); the rows around it still run. `facts`
    gets `columns` (the top-level fields the trace carried, JSONL and CSV) and `untimed`
    (rows lacking `time_field`). A `time_field` the first row lacks is a TraceError."""
    skipped = [] if skipped is None else skipped
    facts = {} if facts is None else facts
    from .runtime import InputError
    from .traces import TraceError, nest_columns, read_csv_columns, read_jsonl, read_mcap

    m = spec.instantiate()
    w = _Writer(m, out, only_fired)
    suffix = trace.suffix.lower()

    def skip(index: int, err: Exception, unit: str = "line") -> None:
        """A row that does not fit the spec's inputs is reported, counted and skipped.
        `index` is 0-based; lines print as FILE:LINE, other units by name."""
        skipped.append(index)
        if len(skipped) <= MAX_SKIP_REPORTS:
            where = f"{trace}:{index + 1}" if unit == "line" else f"{trace}: {unit} {index + 1}"
            print(f"{where}: skipped: {err}", file=sys.stderr)

    def bad_line(message: str) -> None:
        """An undecodable trace line: reported, counted, skipped."""
        skipped.append(-1)
        if len(skipped) <= MAX_SKIP_REPORTS:
            print(f"{message} (skipped)", file=sys.stderr)
    last_report = _time.monotonic()

    def report(done: int) -> None:
        nonlocal last_report
        if progress is not None and _time.monotonic() - last_report > 1.0:
            last_report = _time.monotonic()
            print(f"  ... {done} instants", file=progress, flush=True)

    if suffix == ".csv":
        seen = 0
        facts["columns"] = set()
        for header, cols in read_csv_columns(trace):
            columns = nest_columns(header, cols)
            facts["columns"].update(columns)
            if time_field and time_field not in columns:
                raise TraceError(f"--time-field '{time_field}' is not a column of the trace "
                                 f"(columns: {', '.join(sorted(columns))})")
            n = len(cols[0]) if cols else 0
            times = _times_from(columns, time_field, seen, n)
            w.rows(_run_rows(m, times, columns, seen + 1, skip))  # +1: the header line
            seen += n
            report(seen)
    elif suffix in (".jsonl", ".ndjson", ".json"):
        batch: list[tuple[float, dict]] = []
        lines: list[int] = []  # file line of each row in the batch, for skip reports

        cols_seen: set[str] = set()
        facts["columns"] = cols_seen
        facts["untimed"] = 0

        def run_batch() -> None:
            w.rows(_run_batch(m, batch, lambda i, err: skip(lines[i] - 1, err), cols_seen))
            batch.clear()
            lines.clear()

        rows_in = 0
        for t, obj in read_jsonl(trace, time_field, on_bad=bad_line, lines=lines):
            if time_field and time_field not in obj:
                if not rows_in and not batch:
                    raise TraceError(f"{trace}:{lines[-1]}: --time-field '{time_field}' is not a field of the "
                                     f"trace (fields: {', '.join(sorted(obj)) or 'none'})")
                facts["untimed"] += 1
            batch.append((t, obj))
            if len(batch) >= BATCH:
                rows_in += len(batch)
                run_batch()
                report(rows_in)
        run_batch()
    elif suffix == ".mcap" or suffix in AUTOPILOT_LOGS:
        if suffix == ".mcap":
            source = read_mcap(trace, spec.inputs, time_field, on_bad=bad_line)
        else:  # services/logger reads autopilot logs: pymavlink and pyulog stay out of lola
            from services.logger.autopilot_logs import arrivals

            source = arrivals(trace, list(spec.inputs), time_field, on_bad=bad_line)
        for k, (t, updates) in enumerate(source):
            try:
                instants = m.step(t, updates)
            except InputError as err:
                skip(k, err, "message")
                continue
            for inst in instants:
                if not only_fired or inst.triggers or inst.actuations or inst.log:
                    out.write(json.dumps(instant_json(inst)) + "\n")
                    w.count += 1
            report(w.count)
    else:
        raise TraceError(f"unknown trace format '{suffix}' (expected .jsonl, .csv, .mcap, "
                         f"{', '.join(AUTOPILOT_LOGS)})")
    w.rows(m.finish_rows())
    if clamped is not None and m.time_clamped:
        clamped.append(m.time_clamped)
    return w.count


def _times_from(columns: dict[str, list], field: str | None, start: int, n: int) -> list:
    names = [field] if field else ["time", "timestamp"]
    for name in names:
        col = columns.get(name)
        if col is not None:
            if set(map(type, col)) == {float}:
                return col  # already source times (the numpy CSV path)
            return [float(v) if isinstance(v, int | float) and not isinstance(v, bool)
                    else float(start + i) for i, v in enumerate(col)]
    return [float(start + i) for i in range(n)]


def _run_batch(m, batch: list[tuple[float, dict]], skip, seen: set[str] | None = None) -> list[tuple]:
    if not batch:
        return []
    from .runtime import NULL

    times = [t for t, _ in batch]
    keys: set[str] = set()
    for _, obj in batch:
        keys.update(obj)
    if seen is not None:
        seen |= keys
    columns = {}
    for k in keys:
        col = [obj.get(k, _ABSENT) for _, obj in batch]
        if None in col:  # a present null: the input is null at that instant
            col = [NULL if v is None else v for v in col]
        if _ABSENT in col:  # an absent field: no update (sparse rows)
            col = [None if v is _ABSENT else v for v in col]
        columns[k] = col
    return _run_rows(m, times, columns, 0, skip)


_ABSENT = object()


def _run_rows(m, times: list, columns: dict[str, list], first: int, skip) -> list[tuple]:
    """run_columns over a chunk; on a bad value, row by row so only the bad rows are lost.

    Inputs and times are converted and checked before any state changes, so a failed chunk
    can be run again row by row."""
    from .runtime import InputError

    try:
        return m.run_columns(times, columns)
    except InputError:
        pass
    rows: list[tuple] = []
    for i, t in enumerate(times):
        try:
            rows += m.run_columns([t], {k: [c[i]] for k, c in columns.items()})
        except InputError as err:
            skip(first + i, err)
    return rows
