"""The evaluation plan -> one C translation unit: CSV reader, monitor and JSON writer.

The native replay tier covers a subset of the language, chosen so that every value the Python
path computes is computed by the same IEEE operations in the same order (so its output is
byte-identical, floats printed shortest round-trip as repr and orjson print them: its own
printer, `fast_repr` in TEMPLATE, with CPython's routine behind it for what it cannot tell):

- an event clock or one periodic clock (`@ N Hz [phase P]`: ticks as Monitor._periodic emits
  them; not per-stream clocks), no future offsets; held inputs (no `event`), read from CSV
  columns of numbers or true/false with a value in every cell (an input bound to a field,
  `from telemetry position.rel_alt`, reads the dotted column `position.rel_alt`);
- Bool, Int (64-bit, wrapping as the Python path does) and Double streams, and records of
  those (flattened to one C variable per field);
- null: a scalar value carries a null flag beside it (`null` literals, null defaults, empty
  windows, Int `/ %` by zero), with the Python path's rules (arithmetic and `< <= > >=` null
  when an operand is, `== !=` comparing nulls as values, Kleene `&& || =>`, a null condition
  counting as false); records are never null;
- literals, stream offsets into the past with their default, `if`/`elsif`, `let`, `+ - *` on
  any numbers, `/` on Doubles, Int `/ %` (floor), comparisons, `&& || => !`, unary `-`, field
  access, record construction, calls of user `fun`s (prim parameters and result), constants;
- sliding windows (windows.py): count/sum/avg/min/max/last/all/any over time (the same
  buckets, combined in the same order) and over values; not integral;
- triggers with `with` fields and messages (placeholders without a format spec, or `.Nf`).
- logs (`log when ...`): `"log": true` and the snapshot of every input, output and define,
  as the Python path writes it (not beside parameterized streams).

Anything else raises `Unsupported` naming the construct and where it is: the caller falls
back to the Python path and says so. Where the Python path's runtime type of a Double value
could be an int (an Int expression in a Double position), the construct is refused too: the
Python path would print `1` where C prints `1.0`.
"""

from __future__ import annotations

import json
import re
from fractions import Fraction

from ..hir import (
    HBinary,
    HCall,
    HConst,
    HExpr,
    HField,
    HFun,
    HIf,
    HLet,
    HLit,
    HLocal,
    HRecord,
    HStream,
    HUnary,
    HWindow,
)
from ..plan import Plan, PStream

CTYPE = {"Double": "double", "Int": "int64_t", "Bool": "int"}

# the float printer's constants (TEMPLATE's fast_repr): floor(log10(2^q)) = (q * M) >> S and
# floor(log10(3/4 2^q)) = (q * M - LOG10_3Q) >> S for every exponent q of a double
# (tests/lola/test_native.py checks both over the whole range, exactly)
LOG10_2 = (1262611, 22)
LOG10_3Q = 524031
G10_EMIN, G10_EMAX = -292, 324  # 10^e for e = -k: k from floor(log10(2^q)), q in [-1074, 971]


def column_of(binding) -> str:
    """The CSV column an input reads: its trace name, or for a field path the dotted header
    the Python path nests into a map (`position.rel_alt`: traces.nest_columns; the
    reader checks no other header makes it something else)."""
    path = () if binding.path == ("*",) else binding.path
    return ".".join((binding.trace_name, *path))


def pow10_entry(e: int) -> tuple[int, int, bool]:
    """(g, floor(log2(10^e)), exact): g = 10^e 2^(125 - floor(log2(10^e))), 2^125 <= g <
    2^126, exactly when that is an integer, else rounded up (floor + 1)."""
    if e >= 0:
        n = 10 ** e
        lg = n.bit_length() - 1
        if lg <= 125:
            return n << (125 - lg), lg, True
        d = 1 << (lg - 125)
        return n // d + (n % d != 0), lg, n % d == 0
    d = 10 ** -e
    lg = -d.bit_length()  # 2^lg <= 10^e < 2^(lg + 1): 10^-e is no power of two
    return (1 << (125 - lg)) // d + 1, lg, False


def pow10_table() -> str:
    """G10 (10^e to 126 bits, two 64-bit words), G10_H (floor(log2(10^e)) + 2: the shift that
    scales the printer's multiplier) and G10_EXACT_MAX (10^e is exact for 0 <= e <= it)."""
    rows, hs, exact_max = [], [], None
    for e in range(G10_EMIN, G10_EMAX + 1):
        g, lg, exact = pow10_entry(e)
        assert 1 << 125 <= g < 1 << 126, e
        rows.append(f"{{{g >> 64:#x}, {g & (1 << 64) - 1:#x}}}")
        hs.append(str(lg + 2))
        if exact and e == (exact_max + 1 if exact_max is not None else 0):
            exact_max = e
    assert all(pow10_entry(e)[2] == (0 <= e <= exact_max) for e in range(G10_EMIN, G10_EMAX + 1))
    return (f"#define G10_EMIN ({G10_EMIN})\n#define G10_EXACT_MAX {exact_max}\n"
            f"static const uint64_t G10[{len(rows)}][2] = {{\n    " + ",\n    ".join(rows)
            + "};\n"
            f"static const int16_t G10_H[{len(hs)}] = {{" + ", ".join(hs) + "};")
CTYPE_PY = {"float": "double", "int": "int64_t", "bool": "int"}


def _nul(v: _Val) -> str:
    return v.null or "0"


def _or_null(a: _Val, b: _Val) -> str | None:
    if a.null is None and b.null is None:
        return None
    return f"({_nul(a)} || {_nul(b)})"


# builtin -> (arity, C for Double arguments, C for Int arguments (None: not for Ints),
#            result type); {0} {1} {2} are the arguments
BUILTIN_C = {
    "abs": (1, "fabs({0})", "({{ int64_t a_ = {0}; a_ < 0 ? (int64_t)(UINT64_C(0) - (uint64_t)a_) : a_; }})",
            None),
    "min": (2, "({{ double a_ = {0}, b_ = {1}; b_ < a_ ? b_ : a_; }})",
            "({{ int64_t a_ = {0}, b_ = {1}; b_ < a_ ? b_ : a_; }})", None),
    "max": (2, "({{ double a_ = {0}, b_ = {1}; b_ > a_ ? b_ : a_; }})",
            "({{ int64_t a_ = {0}, b_ = {1}; b_ > a_ ? b_ : a_; }})", None),
    "clamp": (3, "({{ double x_ = {0}, l_ = {1}, h_ = {2}; x_ < l_ ? l_ : x_ > h_ ? h_ : x_; }})",
              "({{ int64_t x_ = {0}, l_ = {1}, h_ = {2}; x_ < l_ ? l_ : x_ > h_ ? h_ : x_; }})",
              None),
    "sqrt": (1, "({{ double x_ = {0}; x_ >= 0 ? sqrt(x_) : NAN; }})", None, "float"),
    "sin": (1, "sin({0})", None, "float"),
    "cos": (1, "cos({0})", None, "float"),
    "tan": (1, "tan({0})", None, "float"),
    "atan": (1, "atan({0})", None, "float"),
    "atan2": (2, "atan2({0}, {1})", None, "float"),
    "asin": (1, "asin({0})", None, "float"),
    "acos": (1, "acos({0})", None, "float"),
    "exp": (1, "exp({0})", None, "float"),
    "log": (1, "({{ double x_ = {0}; x_ > 0 ? log(x_) : x_ == 0 ? -INFINITY : NAN; }})", None,
            "float"),
    "deg2rad": (1, "({0} * (M_PI / 180.0))", None, "float"),
    "rad2deg": (1, "({0} * (180.0 / M_PI))", None, "float"),
    "to_double": (1, "((double){0})", None, "float"),
    "floor": (1, "", None, "int"),
    "ceil": (1, "", None, "int"),
    "round": (1, "", None, "int"),
}


LIBM = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "exp", "log")


class Unsupported(Exception):
    """A construct the native tier does not compile (the message names it)."""


def _where(plan: Plan, e: HExpr | None) -> str:
    if e is None or getattr(e, "span", None) is None:
        return plan.filename
    sp = e.span
    line = getattr(sp, "line", None)
    col = getattr(sp, "col", None)
    return f"{plan.filename}:{line}:{col}" if line is not None else plan.filename


def c_string(text: str) -> str:
    """A C string literal holding exactly these bytes (UTF-8)."""
    out = []
    for b in text.encode("utf-8"):
        ch = chr(b)
        if ch in '"\\':
            out.append("\\" + ch)
        elif 32 <= b < 127 and ch != "?":
            out.append(ch)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


class _Val:
    """A compiled expression: C code per field ('' for a scalar) and its Python type."""

    __slots__ = ("null", "parts", "py")

    def __init__(self, parts: dict[str, str], py: str, null: str | None = None):
        self.parts = parts
        self.py = py  # 'float' | 'int' | 'bool' | 'null' (the literal) | a record name
        self.null = null  # a C int expression, 1 where the value is null; None: never null

    @property
    def code(self) -> str:
        return self.parts[""]


class CGen:
    def __init__(self, plan: Plan):
        self.plan = plan
        self.n = 0
        self.var: dict[str, str] = {}
        self.lags: dict[str, int] = {}
        self.funs: list[str] = []
        self.fun_names: dict[str, str] = {}

    # ---- checks ------------------------------------------------------------------------
    def refuse(self, what: str, e: HExpr | None = None) -> Unsupported:
        return Unsupported(f"{what} ({_where(self.plan, e)})")

    def ty(self, e: HExpr):
        t = self.plan.types.get(id(e))
        if t is None:
            raise self.refuse("an expression without a type", e)
        return t

    def fields(self, ty_name: str) -> list[tuple[str, str]]:
        """[(field, prim)] of a flat record type."""
        rec = self.plan.records.get(ty_name)
        if rec is None:
            raise Unsupported(f"values of type {ty_name}")
        out = []
        for f, fty in rec:
            if fty.name not in CTYPE:
                raise Unsupported(f"record {ty_name}: field {f} of type {fty} (nested or "
                                  "non-numeric record fields)")
            out.append((f, fty.name))
        return out

    def shape(self, ty_name: str) -> list[tuple[str, str]]:
        """[(field suffix, prim)] of a value of this type ('' for a scalar)."""
        if ty_name in CTYPE:
            return [("", ty_name)]
        return [(f, p) for f, p in self.fields(ty_name)]

    @staticmethod
    def py_of(ty_name: str) -> str:
        return {"Double": "float", "Int": "int", "Bool": "bool"}.get(ty_name, ty_name)

    def check_plan(self) -> None:
        p = self.plan
        if p.stream_clocks:
            raise Unsupported("per-stream clocks (streams paced by their own @ ... Hz)")
        if p.max_delay:
            raise Unsupported("future offsets (s[+k|d])")
        if p.actuations:
            raise Unsupported("actuations")
        if p.logs and any(s.kind in ("instance", "template", "param") for s in p.schedule):
            raise Unsupported("log declarations beside parameterized streams (their snapshot)")
        for s in p.inputs:
            if s.input.event:
                raise Unsupported(f"event input {s.id}")
            if s.ty.name not in CTYPE:
                raise Unsupported(f"input {s.id} of type {s.ty} (only Bool, Int, Double inputs)")
            b = s.input.binding
            if "." in b.trace_name or any("." in part for part in b.path):
                raise Unsupported(f"input {s.id} bound to a column whose name has a dot "
                                  f"({'.'.join((b.trace_name, *b.path))})")
        for s in p.schedule:
            if s.kind not in ("output", "define", "trigger", "trigger_field", "log", "instance",
                              "template", "param", "window"):
                raise Unsupported(f"stream {s.id} of kind {s.kind}")
            if s.delay:
                raise Unsupported(f"stream {s.id} with a delay")
            self.shape(s.ty.name)
        for f in p.funs:
            for _pn, pty in f.params:
                if pty.name not in CTYPE:
                    raise Unsupported(f"fun {f.name}: parameter of type {pty}")
            if f.ret.name not in CTYPE:
                raise Unsupported(f"fun {f.name}: result of type {f.ret}")
        for t in p.triggers:
            for part in t.message:
                if isinstance(part, tuple) and part[1] and not re.fullmatch(r"\.\d{1,2}f", part[1]):
                    raise Unsupported(f"trigger {t.name}: message format '{part[1]}' (only "
                                      "none and .Nf)")

    # ---- expressions -------------------------------------------------------------------
    def fresh(self, base: str) -> str:
        self.n += 1
        return f"{base}{self.n}"

    def expr(self, e: HExpr, s: PStream | None, env: dict[str, _Val]) -> _Val:
        fn = getattr(self, "x_" + type(e).__name__, None)
        if fn is None:
            raise self.refuse(f"{type(e).__name__[1:].lower()} expressions", e)
        return fn(e, s, env)

    def x_HLit(self, e: HLit, s, env):
        if e.kind == "double":
            v = float(e.value)
            if v != v or v in (float("inf"), float("-inf")):
                return _Val({"": "NAN" if v != v else ("INFINITY" if v > 0 else "(-INFINITY)")},
                            "float")
            return _Val({"": f"({v.hex()})"}, "float")
        if e.kind == "int":
            v = ((e.value + (1 << 63)) & ((1 << 64) - 1)) - (1 << 63)
            code = "INT64_MIN" if v == -(1 << 63) else f"INT64_C({v})"
            return _Val({"": f"({code})"}, "int")
        if e.kind == "bool":
            return _Val({"": "1" if e.value else "0"}, "bool")
        if e.kind == "null":
            return _Val({"": "0"}, "null", "1")
        raise self.refuse(f"{e.kind} literals", e)

    def x_HLocal(self, e: HLocal, s, env):
        if e.name not in env:
            raise self.refuse(f"local {e.name}", e)
        return env[e.name]

    def x_HConst(self, e: HConst, s, env):
        return self.consts_val[e.name]

    def read(self, sid: str, lag: int) -> _Val:
        """Stream sid's value `lag` instants ago (0: this instant's)."""
        st = self.plan.streams[sid]
        self.lags[sid] = max(self.lags.get(sid, 0), lag)
        v = self.var[sid]
        parts = {}
        for f, _p in self.shape(st.ty.name):
            name = f"{v}{'_' + f if f else ''}"
            parts[f] = f"c_{name}" if lag == 0 else f"H_{name}[(m - {lag}) % D_{v}]"
        null = None
        if self.stream_null.get(sid):
            null = f"n_{v}" if lag == 0 else f"HN_{v}[(m - {lag}) % D_{v}]"
        return _Val(parts, self.stream_py[sid], null)

    def x_HStream(self, e: HStream, s, env):
        target = e.name if e.owner == "global" else s.env[e.name]
        if target not in self.var:
            raise self.refuse(f"stream {target}", e)
        if e.offset > 0:
            raise self.refuse("future offsets", e)
        if e.offset == 0:
            return self.read(target, 0)
        k = -e.offset
        past = self.read(target, k)
        if e.default is None:
            raise self.refuse("an offset without a default", e)
        d = self.expr(e.default, s, env)
        if d.py == "null":
            if len(past.parts) != 1:
                raise self.refuse("a null default of a record stream", e)
            d = _Val({"": "0"}, past.py, "1")
        if d.py != past.py:
            raise self.refuse(f"a default of another runtime type ({d.py}) than the stream "
                              f"({past.py})", e)
        null = None
        if d.null is not None or past.null is not None:
            null = f"(m < {k} ? {_nul(d)} : {_nul(past)})"
        return _Val({f: f"(m < {k} ? {d.parts[f]} : {c})" for f, c in past.parts.items()},
                    past.py, null)

    def x_HField(self, e: HField, s, env):
        t = self.expr(e.target, s, env)
        if t.null is not None:
            raise self.refuse("a field of a record that may be null", e)
        if e.name not in t.parts:
            raise self.refuse(f"field {e.name}", e)
        fty = dict(self.fields(t.py))[e.name]
        return _Val({"": t.parts[e.name]}, self.py_of(fty))

    def x_HRecord(self, e: HRecord, s, env):
        decl = dict(self.fields(e.name))
        parts = {}
        for fname, fx in e.fields:
            v = self.expr(fx, s, env)
            if v.py != self.py_of(decl[fname]) or v.null is not None:
                raise self.refuse(f"record field {fname} given a {v.py} value (or one that "
                                  "may be null)", fx)
            parts[fname] = v.code
        return _Val(parts, e.name)

    def x_HUnary(self, e: HUnary, s, env):
        v = self.expr(e.operand, s, env)
        if e.op == "!" and v.py == "bool":
            return _Val({"": f"(!{v.code})"}, "bool", v.null)
        if e.op == "-":
            if v.py == "int":
                return _Val({"": f"((int64_t)(UINT64_C(0) - (uint64_t){v.code}))"}, "int",
                            v.null)
            if v.py == "float":
                return _Val({"": f"(-{v.code})"}, "float", v.null)
        if e.op == "+" and v.py in ("int", "float"):
            return v
        raise self.refuse(f"unary {e.op} on {v.py}", e)

    def x_HBinary(self, e: HBinary, s, env):
        a = self.expr(e.left, s, env)
        b = self.expr(e.right, s, env)
        op = e.op
        if op in ("==", "!=") and "null" in (a.py, b.py):
            other = b if a.py == "null" else a
            isnull = "1" if other.py == "null" else (other.null or "0")
            return _Val({"": f"({isnull})" if op == "==" else f"(!{isnull})"}, "bool")
        if op in ("&&", "||", "=>"):
            if a.py != "bool" or b.py != "bool":
                raise self.refuse(f"{op} on {a.py}/{b.py}", e)
            if a.null is None and b.null is None:
                if op == "=>":
                    return _Val({"": f"(!{a.code} || {b.code})"}, "bool")
                return _Val({"": f"({a.code} {op} {b.code})"}, "bool")
            an, bn = _nul(a), _nul(b)
            if op == "&&":  # Kleene: false wins, then null
                decided = f"((!{an} && !{a.code}) || (!{bn} && !{b.code}))"
                return _Val({"": f"(!{decided} && !({an} || {bn}))"}, "bool",
                            f"(!{decided} && ({an} || {bn}))")
            lhs_true = f"(!{an} && !{a.code})" if op == "=>" else f"(!{an} && {a.code})"
            decided = f"({lhs_true} || (!{bn} && {b.code}))"
            return _Val({"": decided}, "bool", f"(!{decided} && ({an} || {bn}))")
        nums = ("int", "float")
        null = _or_null(a, b)
        if op in ("==", "!="):
            v = self.compare(a, b, op, e)
            if null is None:
                return v
            # nulls compare as values: null == null, null != anything else
            an, bn = _nul(a), _nul(b)
            eq = f"(({an} && {bn}) || (!{an} && !{bn} && {v.code}))" if op == "==" else \
                f"(({an} || {bn}) ? !({an} && {bn}) : {v.code})"
            return _Val({"": eq}, "bool")
        if op in ("<", "<=", ">", ">="):
            v = self.compare(a, b, op, e)
            return _Val(v.parts, "bool", null)
        if a.py not in nums or b.py not in nums:
            raise self.refuse(f"{op} on {a.py}/{b.py}", e)
        if a.py == b.py == "int":
            if op in "+-*":
                return _Val({"": f"((int64_t)((uint64_t){a.code} {op} (uint64_t){b.code}))"},
                            "int", null)
            if op in "/%":  # floor division and its modulo; a zero divisor gives null
                fn = "idiv" if op == "/" else "imod"
                bv = self.fresh("d")
                code = f"({{ int64_t {bv} = {b.code}; {bv} ? {fn}({a.code}, {bv}) : 0; }})"
                z = f"({{ int64_t {bv} = {b.code}; {bv} == 0; }})"
                return _Val({"": code}, "int", z if null is None else f"({null} || {z})")
            raise self.refuse(f"Int {op}", e)
        if op in "+-*/":
            ac = f"(double){a.code}" if a.py == "int" else a.code
            bc = f"(double){b.code}" if b.py == "int" else b.code
            return _Val({"": f"({ac} {op} {bc})"}, "float", null)
        raise self.refuse(f"Double {op}", e)

    def compare(self, a: _Val, b: _Val, op: str, e: HBinary) -> _Val:
        nums = ("int", "float")
        if a.py == b.py and a.py in (*nums, "bool"):
            return _Val({"": f"({a.code} {op} {b.code})"}, "bool")
        if a.py in nums and b.py in nums:
            # Python compares an int and a float exactly; C would round the int first.
            # Equal only for ints a double holds exactly: literals below 2^53
            for side in (e.left, e.right):
                if self.ty(side).name == "Int" and not (
                        isinstance(side, HLit) and abs(side.value) < 2 ** 53):
                    raise self.refuse("a comparison of an Int stream with a Double", e)
            return _Val({"": f"({a.code} {op} {b.code})"}, "bool")
        raise self.refuse(f"{op} on {a.py}/{b.py}", e)

    def x_HIf(self, e: HIf, s, env):
        conds = [self.expr(c, s, env) for c, _ in e.branches]
        thens = [self.expr(t, s, env) for _, t in e.branches]
        other = self.expr(e.orelse, s, env)
        for c in conds:
            if c.py != "bool":
                raise self.refuse("a non-Bool condition", e)
        arms = [*thens, other]
        typed = [t.py for t in arms if t.py != "null"]
        if not typed:
            raise self.refuse("an if whose every branch is null", e)
        py = typed[0]
        if any(t != py for t in typed):
            raise self.refuse(f"if branches of different runtime types ({', '.join(typed)})", e)
        if "null" in [t.py for t in arms] and py not in CTYPE_PY:
            raise self.refuse("a record or null if", e)
        arms = [_Val({"": "0"}, py, "1") if t.py == "null" else t for t in arms]
        thens, other = arms[:-1], arms[-1]
        cc = [c.code if c.null is None else f"(!{c.null} && {c.code})" for c in conds]
        parts = {}
        for f, code in other.parts.items():
            for c, t in zip(reversed(cc), reversed(thens), strict=True):
                code = f"({c} ? {t.parts[f]} : {code})"
            parts[f] = code
        null = None
        if any(t.null is not None for t in arms):
            null = _nul(other)
            for c, t in zip(reversed(cc), reversed(thens), strict=True):
                null = f"({c} ? {_nul(t)} : {null})"
        return _Val(parts, py, null)

    def x_HLet(self, e: HLet, s, env):
        v = self.expr(e.value, s, env)
        if v.py == "null":
            raise self.refuse("a let bound to null", e)
        name = self.fresh("l")
        decls = []
        local = {}
        for f, code in v.parts.items():
            prim = "Bool" if v.py == "bool" else "Int" if v.py == "int" else "Double" \
                if v.py == "float" else dict(self.fields(v.py))[f]
            n = f"{name}{'_' + f if f else ''}"
            decls.append(f"{CTYPE[prim]} {n} = {code};")
            local[f] = n
        lnull = None
        if v.null is not None:
            decls.append(f"int {name}_n = {v.null};")
            lnull = f"{name}_n"
        body = self.expr(e.body, s, {**env, e.name: _Val(local, v.py, lnull)})
        wrap = {f: f"({{ {' '.join(decls)} {c}; }})" for f, c in body.parts.items()}
        null = None if body.null is None else f"({{ {' '.join(decls)} {body.null}; }})"
        return _Val(wrap, body.py, null)

    def x_HWindow(self, e: HWindow, s, env):
        if s is None:
            raise self.refuse("a window in a fun", e)
        return self.read(s.calls[id(e)], 0)

    def x_HCall(self, e: HCall, s, env):
        target = self.plan.calls.get(id(e))
        if isinstance(target, HFun) and target.kind == "template":
            inst = s.calls[id(e)]
            return self.read(inst, 0)
        if not isinstance(target, HFun):
            return self.builtin(e, target, s, env)
        args = [self.expr(a, s, env) for a in e.args]
        conv = []
        for (pn, pty), a in zip(target.params, args, strict=True):
            want = self.py_of(pty.name)
            if a.null is not None:
                raise self.refuse(f"fun {e.name}: an argument that may be null", e)
            if a.py != want:
                if want == "float" and a.py == "int":
                    raise self.refuse(f"fun {e.name}: an Int argument for Double {pn}", e)
                raise self.refuse(f"fun {e.name}: argument {pn}", e)
            conv.append(a.code)
        name = self.fun(target)
        return _Val({"": f"{name}({', '.join(conv)})"}, self.fun_py[target.key])

    def builtin(self, e: HCall, target, s, env) -> _Val:
        """The math builtins (stdlib/math_fns.py) the C library computes with the same IEEE
        operations: libm's functions are the ones CPython's math module calls, min/max/clamp
        compare as Python's do (the first argument wins unless the other is strictly
        smaller/greater). A null argument gives null, as for every builtin that is not
        null-safe."""
        name = getattr(target, "name", None)
        if name not in BUILTIN_C or getattr(target, "null_safe", False):
            raise self.refuse(f"builtin {e.name}()", e)
        args = [self.expr(a, s, env) for a in e.args]
        kinds = [a.py for a in args]
        if any(k not in ("int", "float") for k in kinds):
            raise self.refuse(f"builtin {e.name}() of {'/'.join(kinds)}", e)
        spec = BUILTIN_C[name]
        if len(args) != spec[0]:
            raise self.refuse(f"builtin {e.name}() with {len(args)} arguments", e)
        if name in ("min", "max", "clamp", "abs"):
            if len(set(kinds)) != 1:  # Python would return the int or the float argument
                raise self.refuse(f"builtin {e.name}() of Int and Double together", e)
            py = kinds[0]
            template = spec[1] if py == "float" else spec[2]
        elif name == "to_double":
            if kinds != ["int"]:
                raise self.refuse("to_double() of a Double", e)
            py, template = "float", spec[1]
        else:
            py, template = spec[3], spec[1]
        if name in ("floor", "ceil", "round") and kinds != ["float"]:
            raise self.refuse(f"{name}() of an Int (Python keeps it exact)", e)
        if name in LIBM and not any(re.search(r"\b(c_|H_|W\d|K_|p_|l\d)", a.code)
                                    for a in args):
            # the compiler would fold it with its own arithmetic, not libm's
            raise self.refuse(f"builtin {e.name}() of constants", e)
        codes = [a.code if a.py == "float" or py == "int" or name == "to_double"
                 else f"(double){a.code}" for a in args]
        if template is None:
            raise self.refuse(f"builtin {e.name}() of {'/'.join(kinds)}", e)
        code = template.format(*codes)
        null = None
        for a in args:
            if a.null is not None:
                null = a.null if null is None else f"({null} || {a.null})"
        if name in ("floor", "ceil", "round"):  # null outside 64 bits (and for nan, inf)
            arg = codes[0]
            v = self.fresh("f")
            conv = {"floor": "floor({})", "ceil": "ceil({})", "round": "floor({} + 0.5)"}[name]
            inner = conv.format(v)
            code = f"({{ double {v} = {arg}; double {v}r = {inner}; (int64_t)({v}r >= -0x1p63 && {v}r < 0x1p63 ? {v}r : 0); }})"
            out = f"({{ double {v} = {arg}; double {v}r = {inner}; !({v}r >= -0x1p63 && {v}r < 0x1p63); }})"
            null = out if null is None else f"({null} || {out})"
        return _Val({"": code}, py, null)

    def fun(self, f: HFun) -> str:
        if f.key in self.fun_names:
            return self.fun_names[f.key]
        name = f"f_{len(self.fun_names)}"
        self.fun_names[f.key] = name
        env = {pn: _Val({"": f"p_{pn}"}, self.py_of(pty.name)) for pn, pty in f.params}
        body = self.expr(f.body, None, env)
        if body.py != self.py_of(f.ret.name) or body.null is not None:
            raise self.refuse(f"fun {f.name}: result of runtime type {body.py} (or one that "
                              "may be null)", f.body)
        self.fun_py[f.key] = body.py
        params = ", ".join(f"{CTYPE[pty.name]} p_{pn}" for pn, pty in f.params) or "void"
        self.funs.append(f"static inline {CTYPE[f.ret.name]} {name}({params}) "
                         f"{{ return {body.code}; }}")
        return name

    # ---- the translation unit ----------------------------------------------------------
    def generate(self) -> tuple[str, list[str]]:
        """(C source, [input column names in order]); raises Unsupported."""
        self.check_plan()
        p = self.plan
        for k, s in enumerate([*p.inputs, *p.schedule]):
            self.var[s.id] = f"s{k}"
        self.stream_py: dict[str, str] = {}
        for s in [*p.inputs, *p.schedule]:  # the declared type; each expression must agree
            self.stream_py[s.id] = self.py_of(s.ty.name)
        # which streams may be null: grow the set until the compiled bodies agree with it
        self.stream_null: dict[str, bool] = {}
        for _ in range(len(p.schedule) + 2):
            body = self.bodies()
            if not self.grew:
                break
        else:
            raise Unsupported("stream nullability that does not settle")
        # history rings: D = deepest lag read + 1 (at least 1)
        rings, stores = [], []
        for s in [*p.inputs, *p.schedule]:
            lag = self.lags.get(s.id, 0)
            if lag == 0:
                continue
            v = self.var[s.id]
            rings.append(f"#define D_{v} {lag + 1}")
            for f, prim in self.shape(s.ty.name):
                n = f"{v}{'_' + f if f else ''}"
                rings.append(f"static {CTYPE[prim]} H_{n}[D_{v}];")
                stores.append(f"H_{n}[m % D_{v}] = c_{n};")
            if self.stream_null.get(s.id):
                rings.append(f"static int HN_{v}[D_{v}];")
                stores.append(f"HN_{v}[m % D_{v}] = n_{v};")
        cols = [column_of(s.input.binding) for s in p.inputs]
        inputs, parse = [], []
        for k, s in enumerate(p.inputs):
            n = self.var[s.id]
            inputs.append(f"static {CTYPE[s.ty.name]} c_{n};")
            parse.append(f"if (!cell_{s.ty.name}(cells[{k + 1}], cend[{k + 1}], &c_{n})) "
                         f"return fail(lineno, {k + 1});")
        feed = []
        for j, (_sid, fed) in enumerate(self.wins):
            if fed is not None:
                feed.append(f"W{j}_feed(now, c_{self.var[p.inputs[fed].id]});")
        write = self.writer()
        instant = INSTANT.format(body="\n    ".join(body), stores="\n    ".join(stores),
                                 write=write)
        if p.clock_hz is None:
            row = EVENT_ROW.format(parse="\n    ".join(parse),
                                   ns="" if not self.need_ns else TIME_NS_ROW)
        else:
            period = p.clock_period_ns if p.clock_period_ns is not None else (
                Fraction(10**9) / Fraction(p.clock_hz))
            phase = p.clock_phase_ns
            if phase.denominator != 1:
                phase = Fraction(round(phase))
            if (period.numerator >= 1 << 53 or period.denominator * 10**9 >= 1 << 53
                    or not 0 <= phase < 1 << 62):
                raise Unsupported(f"a clock period of {period} ns or phase of {phase} ns "
                                  "(beyond what a double divides exactly)")
            row = PERIODIC_ROW.format(parse="\n    ".join(parse), feed="\n    ".join(feed),
                                      pnum=period.numerator, pden=period.denominator,
                                      phase=int(phase))
        src = TEMPLATE.format(
            consts="\n".join(self.const_lines), rings="\n".join(rings),
            funs="\n".join(self.funs), inputs="\n".join(inputs),
            windows="\n".join(self.win_code),
            reset="\n    ".join([f"W{j}_reset();" for j in range(len(self.wins))]
                              + (["RESET_CLOCK();"] if p.clock_hz is not None else [])),
            const_init="\n    ".join(self.const_init),
            ncols=len(cols) + 1, instant=instant, row=row, pow10=pow10_table(),
            l10_mul=LOG10_2[0], l10_shift=LOG10_2[1], l10_3q=LOG10_3Q,
            periodic=1 if p.clock_hz is not None else 0)
        return src, cols

    def bodies(self) -> list[str]:
        """One pass over the schedule: the C statements of an instant; `grew` tells whether
        a stream turned out nullable that the pass took as never null."""
        p = self.plan
        self.grew = False
        self.n = 0
        self.lags = {}
        self.funs, self.fun_names, self.fun_py = [], {}, {}
        self.consts_val: dict[str, _Val] = {}
        self.const_lines, self.const_init = [], []
        self.win_code, self.wins, self.need_ns = [], [], False
        for c in p.consts:
            v = self.expr(c.expr, None, {})
            if c.ty.name not in CTYPE or len(v.parts) != 1 or v.null is not None:
                raise Unsupported(f"constant {c.name} of type {c.ty}")
            if v.py != self.py_of(c.ty.name):
                raise Unsupported(f"constant {c.name}: a {v.py} value for {c.ty}")
            cname = f"K_{len(self.consts_val)}"
            self.const_lines.append(f"static {CTYPE[c.ty.name]} {cname};")
            self.consts_val[c.name] = _Val({"": cname}, v.py)
            self.const_init.append(f"{cname} = {v.code};")
        body = []
        for s in p.schedule:
            if s.kind == "window":
                v = self.window(s, body)
            else:
                v = self.expr(s.expr, s, {})
            want = self.py_of(s.ty.name)
            if v.py == "null" and want in CTYPE_PY:
                v = _Val({"": "0"}, want, "1")
            if v.py != want:
                raise Unsupported(f"stream {s.id}: a {v.py} value for its type {s.ty} "
                                  f"({_where(p, s.expr)})")
            if v.null is not None:
                if len(v.parts) != 1:
                    raise Unsupported(f"stream {s.id}: a record value that may be null")
                if not self.stream_null.get(s.id):
                    self.stream_null[s.id] = True
                    self.grew = True
            for f, prim in self.shape(s.ty.name):
                n = f"{self.var[s.id]}{'_' + f if f else ''}"
                body.append(f"{CTYPE[prim]} c_{n} = {v.parts[f]};")
            if self.stream_null.get(s.id):
                body.append(f"int n_{self.var[s.id]} = {_nul(v)};")
        return body

    # ---- windows -----------------------------------------------------------------------
    def window(self, s: PStream, body: list[str]) -> _Val:
        """A window stream: its state and update functions (C), the statement computing it at
        an instant, and its value (windows.py, the same arithmetic in the same order)."""
        p = self.plan
        w = s.window
        j = len(self.wins)
        x = s.expr
        inputs = [i.id for i in p.inputs]
        fed = None
        if p.clock_hz is not None and isinstance(x, HStream) and x.offset == 0:
            src = x.name if x.owner == "global" else s.env[x.name]
            if src in inputs:
                fed = inputs.index(src)
        self.wins.append((s.id, fed))
        operand = None
        if fed is not None:
            py = self.stream_py[inputs[fed]]
        else:
            operand = self.expr(x, s, {})
            py = operand.py
        agg = w.agg
        if agg == "integral":
            raise self.refuse("integral windows", w)
        if agg in ("sum", "avg") and py != "float":
            raise self.refuse(f"{agg} of {py} values (only Double)", w)
        if agg in ("all", "any") and py != "bool":
            raise self.refuse(f"{agg} of {py} values", w)
        if agg in ("min", "max", "last") and py not in ("float", "int"):
            raise self.refuse(f"{agg} of {py} values", w)
        out_py = {"count": "int", "avg": "float", "all": "bool", "any": "bool"}.get(agg, py)
        if out_py != self.stream_py[s.id]:
            raise self.refuse(f"a {agg} window of runtime type {out_py} for {s.ty}", w)
        n, width, skip = s.window_layout
        T = CTYPE_PY[py]
        OT = CTYPE_PY[out_py]
        if w.kind == "values":
            code = VALUES_WINDOW
            fmt = {"j": j, "T": T, "OT": OT, "N": n}
        else:
            self.need_ns = True
            num, den = width.numerator, width.denominator
            if num >= 1 << 62 or den >= 1 << 40 or n <= skip:
                raise self.refuse(f"a window of {n} buckets of {width} ns", w)
            code = TIME_WINDOW
            fmt = {"j": j, "T": T, "OT": OT, "N": n, "NUM": num, "DEN": den, "SKIP": skip}
        fmt["PUT"] = PUTS[agg].format(j=j)
        combine = COMBINES[agg]
        if w.kind == "values" and agg == "last":  # the newest value, not the ring's last slot
            combine = ("int has = W{j}_len > 0; {T} acc = has ? W{j}_v[W{j}_len < {N} ? "
                       "W{j}_len - 1 : (W{j}_i + {N} - 1) % {N}] : 0;", "(void)i;",
                       "W{j}_null = !has; W{j}_out = acc;")
        fmt["INIT"], fmt["BODY"], fmt["FINAL"] = (c.format(j=j, T=T, N=n) for c in combine)
        self.win_code.append(code.format(**fmt))
        if fed is not None:
            body.append(f"W{j}_value(tns);")
        else:
            body.append(f"W{j}_add(tns, {operand.code}, {_nul(operand)});")
        null = f"W{j}_null" if agg in ("avg", "min", "max", "last") else None
        return _Val({"": f"W{j}_out"}, out_py, null)

    def put_value(self, code: str, py: str, style: str, out: list[str]) -> None:
        """C statements writing a value: style 'orjson' (stream values) or 'repr' (json.dumps:
        record members and `with` fields)."""
        if py == "bool":
            out.append(f'if ({code}) PUT("true"); else PUT("false");')
        elif py == "int":
            out.append(f"put_int({code});")
        elif py == "float":
            out.append(f"put_{style}({code});")
        else:
            fields = self.fields(py)
            raise AssertionError(fields)

    def put_stream(self, sid: str, style: str, out: list[str]) -> None:
        st = self.plan.streams[sid]
        v = self.var[sid]
        py = self.stream_py[sid]
        if st.ty.name in CTYPE:
            if self.stream_null.get(sid):
                out.append(f'if (n_{v}) PUT("null"); else {{')
            self.put_value(f"c_{v}", py, style, out)
            if self.stream_null.get(sid):
                out.append("}")
            return
        for k, (f, prim) in enumerate(self.fields(st.ty.name)):
            out.append(f"PUT({c_string(('{' if k == 0 else ', ') + json.dumps(f) + ': ')});")
            self.put_value(f"c_{v}_{f}", self.py_of(prim), "repr", out)
        out.append('PUT("}");')

    def fires(self, sid: str) -> str:
        v = self.var[sid]
        return f"(!n_{v} && c_{v})" if self.stream_null.get(sid) else f"c_{v}"

    def writer(self) -> str:
        """C statements writing one instant's line (seq, time, streams, side outputs)."""
        p = self.plan
        w: list[str] = []
        fired = " || ".join(self.fires(t.cond) for t in p.triggers) or "0"
        logged = " || ".join(self.fires(x) for x in p.logs) or "0"
        w.append(f"int logged = {logged};")
        w.append(f"int fired = {fired} || logged;")
        w.append("if (only_fired && !fired) goto next;")
        w.append('PUT("{\\"seq\\": "); put_int((int64_t)m); PUT(", \\"time\\": "); '
                 "put_time(t);")
        w.append('PUT(", \\"streams\\": {");')
        # `with` fields that copy a Double output: its text is written once and copied
        # (the spellings differ only in exponent forms, which are written again)
        copies: dict[str, str] = {}
        for t in p.triggers:
            for f, sid in t.fields:
                x = p.streams[sid].expr
                if (not f.startswith("#msg") and isinstance(x, HStream) and x.offset == 0
                        and x.owner == "global" and x.name in p.outputs
                        and self.stream_py.get(x.name) == "float"
                        and p.streams[x.name].ty.name == "Double"
                        and not self.stream_null.get(x.name) and not self.stream_null.get(sid)):
                    copies[sid] = x.name
        self.copies = copies
        reused = set(copies.values())
        for k, name in enumerate(p.outputs):
            w.append(f"PUT({c_string((', ' if k else '') + json.dumps(name) + ': ')});")
            if name in reused:
                v = self.var[name]
                w.append(f"size_t at_{v} = on; long long fl_{v} = nflush;")
            self.put_stream(name, "orjson", w)
            if name in reused:
                w.append(f"size_t len_{v} = on - at_{v};")
        w.append('PUT("}");')
        if p.triggers:
            w.append(f"if ({' || '.join(self.fires(t.cond) for t in p.triggers)}) {{")
            w.append('PUT(", \\"triggers\\": ["); int nt = 0;')
            for t in p.triggers:
                w.append(f"if ({self.fires(t.cond)}) {{")
                w.append(f'if (nt++) PUT(", "); PUT({c_string(json.dumps({"name": t.name})[:-1])});')
                shown = [(f, sid) for f, sid in t.fields if not f.startswith("#msg")]
                if not shown and not t.message:
                    w.append('PUT(", \\"with\\": null}");')
                else:
                    w.append('PUT(", \\"with\\": {");')
                    for k, (f, sid) in enumerate(shown):
                        w.append(f"PUT({c_string((', ' if k else '') + json.dumps(f) + ': ')});")
                        src = self.copies.get(sid)
                        if src is not None:
                            v, x = self.var[src], f"c_{self.var[sid]}"
                            w.append(f"if (fl_{v} == nflush && same_spelling({x})) "
                                     f"put_copy(at_{v}, len_{v}); else put_repr({x});")
                        else:
                            self.put_stream(sid, "repr", w)
                    if t.message:
                        sids = dict(t.fields)
                        lead = (", " if shown else "") + '"message": "'
                        w.append(f"PUT({c_string(lead)});")
                        for part in t.message:
                            if isinstance(part, str):
                                w.append(f"PUT({c_string(json.dumps(part)[1:-1])});")
                                continue
                            sid = sids[part[0]]
                            v = f"c_{self.var[sid]}"
                            py = self.stream_py[sid]
                            if py not in ("bool", "int", "float"):
                                raise Unsupported(f"trigger {t.name}: a record in its message")
                            fmt = part[1]
                            if self.stream_null.get(sid):
                                w.append(f'if (n_{self.var[sid]}) PUT("null"); else')
                            if py == "bool":
                                w.append(f'if ({v}) PUT("true"); else PUT("false");')
                            elif fmt:
                                w.append(f"put_fixed((double){v}, {int(fmt[1:-1])});")
                            elif py == "int":
                                w.append(f"put_int({v});")
                            else:
                                w.append(f"put_g({v});")
                        w.append('PUT("\\"");')
                    w.append('PUT("}}");')
                w.append("}")
            w.append('PUT("]");')
            w.append("}")
        if p.logs:  # "log": true and every input, output and define (json.dumps, as with)
            w.append("if (logged) {")
            w.append('PUT(", \\"log\\": true, \\"snapshot\\": {");')
            snap = [s.id for s in p.inputs] + list(p.outputs) + list(p.defines)
            for k, sid in enumerate(snap):
                w.append(f"PUT({c_string((', ' if k else '') + json.dumps(sid) + ': ')});")
                self.put_stream(sid, "repr", w)
            w.append('PUT("}");')
            w.append("}")
        w.append('PUT("}\\n"); written++;')
        w.append("next:;")
        return "\n        ".join(w)


TEMPLATE = r"""
/* generated by services/lola/native/cgen.py: one spec's replay (reader, monitor, writer) */
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

extern char *PyOS_double_to_string(double val, char format_code, int precision, int flags,
                                   int *type);
extern void PyMem_Free(void *p);

static char *ob; static size_t on; static FILE *of;
#define OCAP (1 << 20)
#define RCAP (1 << 20)  /* the reader's first block; a longer line doubles it */
static long long nflush;  /* flushes so far: a position in ob is valid while this holds */
static long long nout;     /* bytes handed to `of` so far */
static void flush_out(void) {{ if (on) fwrite(ob, 1, on, of); nout += (long long)on; on = 0; nflush++; }}
static inline void put(const char *s, size_t k) {{
    if (on + k > OCAP) flush_out();
    memcpy(ob + on, s, k); on += k;
}}
#define PUT(lit) put(lit, sizeof(lit) - 1)
static const char DIG2[201] =
    "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
    "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
    "8081828384858687888990919293949596979899";
static inline void put_int(int64_t v) {{
    char b[24]; int k = 24;
    uint64_t u = v < 0 ? UINT64_C(0) - (uint64_t)v : (uint64_t)v;
    for (; u >= 100; u /= 100) {{ k -= 2; memcpy(b + k, DIG2 + (u % 100) * 2, 2); }}
    if (u >= 10) {{ k -= 2; memcpy(b + k, DIG2 + u * 2, 2); }} else b[--k] = (char)('0' + u);
    if (v < 0) b[--k] = '-';
    put(b + k, (size_t)(24 - k));
}}
typedef unsigned __int128 u128;
static uint64_t P10[20], P5[24];
static void init_p10(void) {{
    uint64_t p = 1; for (int i = 0; i < 20; i++) {{ P10[i] = p; p *= 10; }}
    p = 1; for (int i = 0; i < 24; i++) {{ P5[i] = p; p *= 5; }}
}}
{pow10}
/* repr(x) (orjson's spelling if `orjson`) for every finite double: the shortest digits that
   read back as x, the nearest of them (the Schubfach way: R. Giulietti, "The Schubfach way to
   render doubles", 2020). Written anew here for this unit. x = c 2^q lies in its rounding
   interval R (the reals strtod reads back as x: both ends in iff c is even, as strtod rounds
   half to even; the gap below a power of two is half the gap above). With 10^k <= |R| <
   10^(k+1), R holds at most one multiple of 10^(k+1): when it does, that one is the shortest
   (its trailing zeros off); else the shortest are the multiples of 10^k in R, and the nearest
   of them is s 10^k or (s + 1) 10^k, the two around x. So three numbers decide: 4 x 10^-k and
   R's ends, each scaled by 4, as floor with its last bit set when inexact ("round to odd":
   then each comparison with an integer is exact). They come from one 64 x 128-bit product
   with G10 (10^e, e = -k, to 126 bits: exact where 10^e is an integer that fits, else rounded
   up, so the product exceeds the true value by less than the multiplier: when the remainder
   is at least that, floor and inexactness are certain, else it is computed exactly or, where
   that cannot matter in practice, left to CPython: 0). x halfway between s 10^k and (s + 1)
   10^k takes the even one, as CPython's dtoa rounds. */
static inline int rto(const uint64_t *g, uint64_t x, int exact, uint64_t *out) {{
    u128 lo = (u128)x * g[1];
    u128 s = (u128)x * g[0] + (uint64_t)(lo >> 64);   /* x g / 2^64 (floor) */
    uint64_t rem = (uint64_t)s & ((UINT64_C(1) << 63) - 1), rlo = (uint64_t)lo;
    uint64_t fl = (uint64_t)(s >> 63);                /* floor(x g / 2^127) */
    if (exact) {{ *out = fl | ((rem | rlo) != 0); return 1; }}
    if (rem == 0 && rlo < x) return 0;                /* within the margin: cannot tell */
    *out = fl | 1; return 1;
}}
static uint64_t rto_div(uint64_t x, int sh, uint64_t d) {{
    u128 n = (u128)x << sh;
    return (uint64_t)(n / d) | (n % d != 0);
}}
static int fast_repr(double x, char *out, int orjson) {{
    uint64_t bits; memcpy(&bits, &x, 8);
    int neg = (int)(bits >> 63), be = (int)((bits >> 52) & 0x7ff);
    uint64_t frac = bits & ((UINT64_C(1) << 52) - 1);
    char *o = out;
    if (be == 0 && frac == 0) {{ if (neg) *o++ = '-'; memcpy(o, "0.0", 3); return (int)(o - out) + 3; }}
    if (be == 0x7ff) return 0;
    uint64_t c = be ? frac | (UINT64_C(1) << 52) : frac;
    int q = be ? be - 1075 : -1074;
    int open = (int)(c & 1);                          /* R's ends are out: c odd */
    uint64_t cb = c << 2, cbr = cb + 2, cbl;
    int k;
    if (frac != 0 || be <= 1) {{ cbl = cb - 2; k = (q * {l10_mul}) >> {l10_shift}; }}
    else {{ cbl = cb - 1; k = (q * {l10_mul} - {l10_3q}) >> {l10_shift}; }}  /* a power of two */
    int ei = -k - G10_EMIN;
    const uint64_t *g = G10[ei];
    int h = q + G10_H[ei], exact = -k >= 0 && -k <= G10_EXACT_MAX;
    uint64_t vb, vbl, vbr;
    if (!rto(g, cb << h, exact, &vb) || !rto(g, cbl << h, exact, &vbl)
        || !rto(g, cbr << h, exact, &vbr)) {{
        /* |x| >= 2^53 (k >= 1), where x 10^-k is often an integer: the exact quotient
           (4c 2^(q-k)) / 5^k below 2^113; from k = 24 on 5^k divides no c, so no product
           is an integer and a miss is one within 2^-64 below one: CPython's */
        if (k < 1 || k > 23) return 0;
        vb = rto_div(cb, q - k, P5[k]); vbl = rto_div(cbl, q - k, P5[k]);
        vbr = rto_div(cbr, q - k, P5[k]);
    }}
    uint64_t s = vb >> 2, dig;                        /* s 10^k <= |x| < (s + 1) 10^k */
    int dexp = k;
    uint64_t sp = s / 10 * 10, tp = sp + 10;          /* the multiples of 10^(k+1) around */
    int sp_in = vbl + (uint64_t)open <= sp << 2, tp_in = (tp << 2) + (uint64_t)open <= vbr;
    if (sp_in != tp_in) {{
        dig = (sp_in ? sp : tp) / 10; dexp = k + 1;
        if (dig == 0) return 0;
        /* its trailing zeros off (at most 15: dig < 10^16): 8, 4, 2, 1 at a time, each test
           and division by a constant (multiplications; a zero at a time was ~15 of them for
           a short decimal such as 0.00286) */
        if (dig % 100000000 == 0) {{ dig /= 100000000; dexp += 8; }}
        if (dig % 10000 == 0) {{ dig /= 10000; dexp += 4; }}
        if (dig % 100 == 0) {{ dig /= 100; dexp += 2; }}
        if (dig % 10 == 0) {{ dig /= 10; dexp += 1; }}
    }} else {{
        uint64_t t = s + 1;
        int s_in = vbl + (uint64_t)open <= s << 2, t_in = (t << 2) + (uint64_t)open <= vbr;
        if (s_in && t_in)                             /* the nearer; halfway: the even */
            dig = vb < (s + t) << 1 ? s : vb > (s + t) << 1 ? t : (s & 1 ? t : s);
        else if (s_in) dig = s;
        else if (t_in) dig = t;
        else return 0;
    }}
    /* the digits into gd[0, nd), right to left: 8 at a time below the top (two independent
       halves of four, each two pairs: a short chain of constant divisions), then pairs */
    int nb = 64 - __builtin_clzll(dig), nd = (nb * 1233) >> 12;  /* floor(log10(2^nb)) */
    nd += dig >= P10[nd];                             /* digits of dig (> 0) */
    char gd[48]; char *d = gd + nd;
    uint64_t v = dig;
    while (v >= 100000000) {{
        uint32_t w8 = (uint32_t)(v % 100000000), hi4 = w8 / 10000, lo4 = w8 % 10000;
        v /= 100000000; d -= 8;
        memcpy(d, DIG2 + (hi4 / 100) * 2, 2); memcpy(d + 2, DIG2 + (hi4 % 100) * 2, 2);
        memcpy(d + 4, DIG2 + (lo4 / 100) * 2, 2); memcpy(d + 6, DIG2 + (lo4 % 100) * 2, 2);
    }}
    uint32_t w = (uint32_t)v;                         /* 1 <= w < 10^8 */
    for (; w >= 100; w /= 100) {{ d -= 2; memcpy(d, DIG2 + (w % 100) * 2, 2); }}
    if (w >= 10) {{ d -= 2; memcpy(d, DIG2 + w * 2, 2); }} else *--d = (char)('0' + w);
    int decpt = nd + dexp;                            /* x = 0.DIGITS 10^decpt */
    /* placed with copies of a fixed 16 or 17 bytes (moves, not calls; nd <= 17): at most
       40 bytes of `out` are written, the text is what the length says */
    if (neg) *o++ = '-';
    if (decpt > 16 || (decpt <= -4 && !(orjson && decpt == -4))) {{
        /* d.ddde+XX / d.ddde-XX (repr: two exponent digits at least; orjson: e-X, and
           e-5 positional) */
        o[0] = gd[0];
        if (nd > 1) {{ o[1] = '.'; memcpy(o + 2, gd + 1, 16); o += nd + 1; }} else o++;
        int ex = decpt - 1;
        *o++ = 'e'; *o++ = ex < 0 ? '-' : '+';
        if (ex < 0) ex = -ex;
        if (ex >= 100) {{ *o++ = (char)('0' + ex / 100); ex %= 100; *o++ = (char)('0' + ex / 10); }}
        else if (ex >= 10 || !orjson) *o++ = (char)('0' + ex / 10);
        *o++ = (char)('0' + ex % 10);
    }} else if (decpt <= 0) {{                       /* 0.000ddd: -decpt <= 4 zeros */
        memcpy(o, "0.0000", 6); o += 2 - decpt;
        memcpy(o, gd, 17); o += nd;
    }} else if (decpt >= nd) {{                      /* ddd000.0 */
        memcpy(o, gd, 17); memcpy(o + nd, "0000000000000000", 16);
        o += decpt; memcpy(o, ".0", 2); o += 2;
    }} else {{                                       /* ddd.ddd */
        memcpy(o, gd, 16); o[decpt] = '.';
        memcpy(o + decpt + 1, gd + decpt, 16); o += nd + 1;
    }}
    return (int)(o - out);
}}

/* Python's repr(float) (or orjson's spelling of the same digits): fast_repr where it
   answers (every finite double in the tests), else CPython's own shortest round-trip routine */
static void put_repr_finite(double x, int orjson) {{
    if (on + 40 > OCAP) flush_out();               /* fast_repr writes at most 40 bytes */
    int fk = fast_repr(x, ob + on, orjson);        /* straight into the writer's buffer */
    if (fk) {{ on += (size_t)fk; return; }}
    char *r = PyOS_double_to_string(x, 'r', 0, 2 /* Py_DTSF_ADD_DOT_0 */, NULL);
    size_t k = strlen(r);
    char *e = orjson ? memchr(r, 'e', k) : NULL;
    if (!e) {{ put(r, k); PyMem_Free(r); return; }}
    /* orjson: 1e-05 -> 0.00001 (exponent -5 positional), 1e-07 -> 1e-7 (no padding) */
    int ex = atoi(e + 1);
    if (ex == -5) {{
        char b[40]; size_t n = 0; const char *q = r;
        if (*q == '-') b[n++] = *q++;
        memcpy(b + n, "0.0000", 6); n += 6;
        for (; q < e; q++) if (*q != '.') b[n++] = *q;
        put(b, n);
    }} else {{
        put(r, (size_t)(e - r) + 2);          /* mantissa, 'e', sign */
        const char *d = e + 2;
        while (*d == '0' && d[1]) d++;
        put(d, strlen(d));
    }}
    PyMem_Free(r);
}}
static inline void put_orjson(double x) {{
    if (!isfinite(x)) {{ PUT("null"); return; }}
    put_repr_finite(x, 1);
}}
static inline void put_repr(double x) {{  /* to_json makes NaN and inf null */
    if (!isfinite(x)) {{ PUT("null"); return; }}
    put_repr_finite(x, 0);
}}
/* repr and orjson spell x alike (no exponent form; non-finite is null in both) */
static inline int same_spelling(double x) {{
    double a = fabs(x);
    return !(x != 0 && a < 1e-4) && !(a >= 1e16 && isfinite(x));
}}
/* the time of an event instant as repr/orjson spell it, from its CSV cell when the cell's
   digits are that spelling: a plain [-]D.D decimal of at most 15 significant digits is the
   shortest repr of its double (DBL_DIG: no other decimal that short reads back as it), so
   the leading and trailing zeros off is repr's text; below 1e-4 (an exponent form) and
   anything else: the printer. `tc0` is NULL at ticks of a periodic clock. */
static const char *tc0, *tc1;
static int cell_repr(const char *p, const char *end, char *out) {{
    const char *q = p;
    char *o = out;
    if (q < end && *q == '-') *o++ = *q++;
    const char *ip = q;
    while (q < end && *q >= '0' && *q <= '9') q++;
    const char *ie = q;
    if (ie == ip || q == end || *q != '.') return 0;
    const char *fp = ++q;
    while (q < end && *q >= '0' && *q <= '9') q++;
    if (q != end || q == fp) return 0;
    const char *fe = end;
    while (fe > fp && fe[-1] == '0') fe--;
    while (ip < ie - 1 && *ip == '0') ip++;
    long sig;
    if (ie - ip == 1 && *ip == '0') {{
        const char *z = fp;
        while (z < fe && *z == '0') z++;
        if (z < fe && z - fp > 3) return 0;          /* below 1e-4 */
        sig = fe - z;
    }} else sig = (ie - ip) + (fe - fp);
    if (sig > 15) return 0;
    memcpy(o, ip, (size_t)(ie - ip)); o += ie - ip;
    *o++ = '.';
    if (fe == fp) *o++ = '0';
    else {{ memcpy(o, fp, (size_t)(fe - fp)); o += fe - fp; }}
    return (int)(o - out);
}}
static inline void put_time(double t) {{
    if (tc0 && tc1 - tc0 < 40) {{
        char b[48]; int k = cell_repr(tc0, tc1, b);
        if (k) {{ put(b, (size_t)k); return; }}
    }}
    put_orjson(t);
}}
/* copy text written earlier in this buffer (memmove: a flush may have reset the cursor) */
static inline void put_copy(size_t at, size_t k) {{
    if (on + k > OCAP) flush_out();
    memmove(ob + on, ob + at, k); on += k;
}}
/* trigger messages: Python's f"{{v:g}}" below 1e16, else repr; format(v, ".Nf") */
static void put_g(double x) {{
    if (isnan(x)) {{ PUT("nan"); return; }}
    if (isinf(x)) {{ if (x > 0) PUT("inf"); else PUT("-inf"); return; }}
    if (fabs(x) >= 1e16) {{ put_repr_finite(x, 0); return; }}
    char b[40]; int k = snprintf(b, sizeof b, "%g", x); put(b, (size_t)k);
}}
/* format(x, ".Nf") for |x| < 1e9 and N <= 9 by exact integer arithmetic: x 10^N = m 10^N / 2^s
   rounded half to even (as CPython's correctly rounded dtoa and glibc do), the sign kept (-0.0);
   0 elsewhere (the caller then asks snprintf) */
static int fast_fixed(double x, int prec, char *out) {{
    uint64_t bits; memcpy(&bits, &x, 8);
    int neg = (int)(bits >> 63), be = (int)((bits >> 52) & 0x7ff);
    uint64_t frac = bits & ((UINT64_C(1) << 52) - 1);
    if (be == 0x7ff || prec < 0 || prec > 9 || !(fabs(x) < 1e9)) return 0;
    uint64_t m = be ? (frac | (UINT64_C(1) << 52)) : frac;
    int e = be ? be - 1075 : -1074;
    uint64_t q;                                    /* round(|x| 10^N) < 10^18 */
    if (e >= 0) q = (m << e) * P10[prec];          /* an integer below 1e9: e <= 30 */
    else if (-e >= 84) q = 0;                      /* m 10^N < 2^83 <= half the unit */
    else {{
        int sh = -e;
        u128 X = (u128)m * P10[prec];
        u128 fl = X >> sh, rem = X - (fl << sh), half = (u128)1 << (sh - 1);
        q = (uint64_t)fl;
        if (rem > half || (rem == half && (q & 1))) q++;
    }}
    char *o = out;
    if (neg) *o++ = '-';
    uint64_t ip = q / P10[prec], fp = q % P10[prec];
    char d[24]; int nd = 0;
    do {{ d[nd++] = (char)('0' + ip % 10); ip /= 10; }} while (ip);
    while (nd) *o++ = d[--nd];
    if (prec) {{
        *o++ = '.';
        for (int i = prec - 1; i >= 0; i--) {{ o[i] = (char)('0' + fp % 10); fp /= 10; }}
        o += prec;
    }}
    return (int)(o - out);
}}
static void put_fixed(double x, int prec) {{
    if (isnan(x)) {{ PUT("nan"); return; }}
    if (isinf(x)) {{ if (x > 0) PUT("inf"); else PUT("-inf"); return; }}
    char b[400]; int k = fast_fixed(x, prec, b);
    if (!k) k = snprintf(b, sizeof b, "%.*f", prec, x);
    put(b, (size_t)k);
}}

/* cells: a Double needs digits with '.', 'e' or 'E' (an integer-looking cell may be an int on
   the Python path), an Int only digits, a Bool true/false; anything else: the Python path */
static int cell_Double(const char *p, const char *end, double *out) {{
    if (p == end) return 0;
    {{  /* plain [-]d.ddd with at most 15 significant digits: the integer over a power of ten
           is one correctly rounded division (Clinger), which is what strtod returns; such a
           cell passes the check below (digits, one '.'), so it is read in this one pass */
        static const double P10D[23] = {{1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9,
            1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22}};
        const char *q = p; int neg = 0, sig = 0, nf = -1; uint64_t mant = 0;
        if (*q == '-') {{ neg = 1; q++; }}
        for (; q < end; q++) {{
            char c = *q;
            if (c == '.') {{ if (nf >= 0) break; nf = 0; continue; }}
            if (c < '0' || c > '9') break;
            if (sig || c != '0') sig++;
            mant = mant * 10 + (uint64_t)(c - '0');
            if (nf >= 0) nf++;
        }}
        if (q == end && nf >= 0 && sig <= 15 && nf <= 22 && q > p + neg + 1) {{
            double v = (double)mant / P10D[nf];
            *out = neg ? -v : v; return 1;
        }}
    }}
    int frac = 0;
    for (const char *q = p; q < end; q++) {{
        char c = *q;
        if (c == '.' || c == 'e' || c == 'E') frac = 1;
        else if (!((c >= '0' && c <= '9') || c == '-' || c == '+')) return 0;
    }}
    if (!frac) return 0;
    char *stop; errno = 0;
    double v = strtod(p, &stop);  /* ERANGE on a subnormal is fine; an overflow is not */
    if (stop != end || isinf(v)) return 0;
    *out = v; return 1;
}}
static int cell_Int(const char *p, const char *end, int64_t *out) {{
    if (p == end) return 0;
    for (const char *q = p; q < end; q++)
        if (!((*q >= '0' && *q <= '9') || (q == p && *q == '-'))) return 0;
    char *stop; errno = 0;
    long long v = strtoll(p, &stop, 10);
    if (stop != end || errno == ERANGE) return 0;
    *out = (int64_t)v; return 1;
}}
static int cell_Bool(const char *p, const char *end, int *out) {{
    size_t k = (size_t)(end - p);
    if (k == 4 && !memcmp(p, "true", 4)) {{ *out = 1; return 1; }}
    if (k == 5 && !memcmp(p, "false", 5)) {{ *out = 0; return 1; }}
    return 0;
}}

static long long fail_line; static int fail_col;
static int fail(long long line, int col) {{ fail_line = line; fail_col = col; return -2; }}

/* Python's floor division and modulo (Int `/` and `%`; INT64_MIN / -1 wraps to INT64_MIN) */
static inline int64_t idiv(int64_t a, int64_t b) {{
    if (b == -1) return (int64_t)(UINT64_C(0) - (uint64_t)a);
    int64_t q = a / b;
    if ((a % b != 0) && ((a < 0) != (b < 0))) q--;
    return q;
}}
static inline int64_t imod(int64_t a, int64_t b) {{
    if (b == -1) return 0;
    int64_t r = a % b;
    if (r != 0 && ((r < 0) != (b < 0))) r += b;
    return r;
}}
static inline __int128 floordiv128(__int128 a, __int128 b) {{  /* b > 0 */
    __int128 q = a / b;
    if (a % b != 0 && a < 0) q--;
    return q;
}}
static inline int64_t pymod(int64_t a, int64_t n) {{ int64_t r = a % n; return r < 0 ? r + n : r; }}

/* seconds -> integer ns as runtime.time_ns does: through repr(t), split at the point, more
   than 9 decimals rounded half to even; 0 (the Python path then) for an exponent form */
static int float_ns(double t, int64_t *out) {{
    if (!isfinite(t)) return 0;
    char fb[40]; int fk = fast_repr(t, fb, 0);
    char *r = fk ? NULL : PyOS_double_to_string(t, 'r', 0, 2, NULL);
    if (fk) {{ fb[fk] = 0; r = fb; }}
#define FREE_R() do {{ if (!fk) PyMem_Free(r); }} while (0)
    const char *q = r; int neg = 0;
    if (*q == '-') {{ neg = 1; q++; }}
    if (strchr(q, 'e')) {{ FREE_R(); return 0; }}
    int64_t whole = 0; int nd = 0;
    for (; *q && *q != '.'; q++) {{ whole = whole * 10 + (*q - '0'); if (++nd > 10) {{ FREE_R(); return 0; }} }}
    if (whole > 9000000000LL) {{ FREE_R(); return 0; }}
    int64_t frac = 0; int k = 0;
    if (*q == '.') q++;
    for (; *q && k < 9; q++, k++) frac = frac * 10 + (*q - '0');
    for (int z = k; z < 9; z++) frac *= 10;
    if (*q) {{  /* more than 9 decimals: half to even */
        int first = *q - '0', rest = 0;
        for (const char *p = q + 1; *p; p++) if (*p != '0') rest = 1;
        int64_t ns0 = whole * 1000000000LL + frac;
        if (first > 5 || (first == 5 && (rest || (ns0 & 1)))) frac++;
    }}
    FREE_R();
    int64_t ns = whole * 1000000000LL + frac;
    *out = neg ? -ns : ns;
    return 1;
#undef FREE_R
}}
/* the time cell as ns: a plain decimal of at most 15 significant digits and 9 decimals is the
   shortest repr of its double (so its digits are the ns), anything else through float_ns */
static int time_ns_cell(const char *p, const char *end, double t, int64_t *out) {{
    const char *q = p; int neg = 0, sig = 0, k = -1; int64_t whole = 0, frac = 0;
    if (q < end && *q == '-') {{ neg = 1; q++; }}
    if (q == end) return float_ns(t, out);
    for (; q < end; q++) {{
        char c = *q;
        if (c == '.') {{ if (k >= 0) return float_ns(t, out); k = 0; continue; }}
        if (c < '0' || c > '9') return float_ns(t, out);
        if (sig || c != '0') sig++;
        if (k < 0) whole = whole * 10 + (c - '0'); else {{ frac = frac * 10 + (c - '0'); k++; }}
        if (sig > 15 || k > 9) return float_ns(t, out);
    }}
    if (k < 0) k = 0;
    for (; k < 9; k++) frac *= 10;
    int64_t ns = whole * 1000000000LL + frac;
    *out = neg ? -ns : ns;
    return 1;
}}

static uint64_t m; static long long written; static int only_fired;

{consts}
{rings}
{funs}
{inputs}
{windows}

#define NCOLS {ncols}
{instant}
{row}
static void reset_state(void) {{  /* a second replay in this process starts afresh */
    {reset}
}}
/* one number spelled by the writer's `put` into `out` (the writer's buffer set aside) */
static int spell_into(void (*put)(double, int), double x, int arg, char *out) {{
    init_p10();
    char *save = ob; size_t save_n = on;
    char b[400]; ob = b; on = 0;
    put(x, arg);
    int k = (int)on; memcpy(out, b, on);
    ob = save; on = save_n;
    return k;
}}
/* the printer as the writer uses it (tests compare it with repr over many doubles) */
int argus_repr(double x, char *out, int orjson) {{ return spell_into(put_repr_finite, x, orjson, out); }}
/* the shortest-digits printer alone: 0 where it leaves x to CPython (tests count those) */
int argus_shortest(double x, char *out, int orjson) {{ init_p10(); return fast_repr(x, out, orjson); }}
/* format(x, ".Nf") as the writer spells it (tests compare it with Python's) */
int argus_fixed(double x, int prec, char *out) {{ return spell_into(put_fixed, x, prec, out); }}
long long argus_fail_line(void) {{ return fail_line; }}
int argus_fail_col(void) {{ return fail_col; }}

/* the output file, opened for writing from its start but not truncated: the old text is cut
   at the end, after this run's (argus_replay). Truncating a large file first and writing it
   anew costs the kernel freeing its pages and blocks and allocating them again (ext4 also
   writes a file truncated to zero back when it is closed, in this process): 1 GB by dd, 0.4-1.3
   s of system time against 0.1 s in place. The trace itself is truncated first, as fopen's
   "wb" would (reading it while writing over it would read this run's output). */
static FILE *open_out(const char *out_path, FILE *in) {{
    int fd = open(out_path, O_WRONLY | O_CREAT | O_CLOEXEC, 0666);
    if (fd < 0) return NULL;
    struct stat so, si;
    if (fstat(fd, &so) == 0 && fstat(fileno(in), &si) == 0 && so.st_dev == si.st_dev
        && so.st_ino == si.st_ino && ftruncate(fd, 0) != 0) {{ close(fd); return NULL; }}
    FILE *f = fdopen(fd, "wb");
    if (!f) close(fd);
    return f;
}}

/* run over the CSV at `path` (columns: `cols[k]` = position of the k-th needed column, time
   first); returns instants written, -1 on an I/O error, -2 on a cell the tier does not take
   (`argus_fail` tells where) */
long long argus_replay(const char *path, const char *out_path, const int *cols, int width,
                       int only_fired_) {{
    FILE *in = fopen(path, "rb");
    if (!in) return -1;
    of = open_out(out_path, in);
    if (!of) {{ fclose(in); return -1; }}
    ob = malloc(OCAP); on = 0; nout = 0;
    size_t cap = RCAP, have = 0, at = 0; int eof = 0;
    char *buf = malloc(cap), *line;
    const char *pos[256]; const char *pend[256];
    const char *cells[NCOLS]; const char *cend[NCOLS];
    long long lineno = 0; double prev = -INFINITY;
    long long rc = 0;
    m = 0; written = 0; only_fired = only_fired_; init_p10();
    reset_state();
    {const_init}
    if (!buf) {{ rc = -1; goto done; }}
    if (width > 256) {{ rc = fail(1, 0); goto done; }}
    for (;;) {{  /* lines read in place from blocks of the file (getline copied each one) */
        char *nl = memchr(buf + at, '\n', have - at);
        if (!nl && !eof) {{                               /* the block ends inside a line */
            memmove(buf, buf + at, have - at); have -= at; at = 0;
            if (have == cap) {{
                char *bigger = realloc(buf, cap * 2);
                if (!bigger) {{ rc = -1; goto done; }}
                buf = bigger; cap *= 2;
            }}
            size_t got = fread(buf + have, 1, cap - have, in);
            if (got == 0) {{ if (ferror(in)) {{ rc = -1; goto done; }} eof = 1; }}
            have += got;
            continue;
        }}
        if (!nl && at == have) break;                     /* the end of the file */
        line = buf + at;
        size_t n = (size_t)((nl ? nl : buf + have) - line);  /* the last line may lack '\n' */
        at = nl ? (size_t)(nl - buf) + 1 : have;
        lineno++;
        if (lineno == 1) continue;                        /* the header */
        if (n && line[n - 1] == '\r') n--;
        if (n == 0) continue;                             /* a blank line */
        int k = 0; const char *q = line, *stop = line + n;
        pos[0] = q;
        for (const char *c = q; c < stop; c++)
            if (*c == ',') {{ if (k + 1 >= width) {{ rc = fail(lineno, 0); goto done; }}
                             pend[k] = c; pos[++k] = c + 1; }}
        pend[k] = stop;
        if (k + 1 != width) {{ rc = fail(lineno, 0); goto done; }}
        for (int j = 0; j < NCOLS; j++) {{ cells[j] = pos[cols[j]]; cend[j] = pend[cols[j]]; }}
        double t;
        if (!cell_Double(cells[0], cend[0], &t) || t < prev) {{ rc = fail(lineno, 0); goto done; }}
        prev = t;
        rc = on_row(lineno, t, cells, cend);
        if (rc < 0) goto done;
    }}
    rc = on_end(lineno);
    if (rc >= 0) rc = written;
done:
    flush_out();
    free(ob); free(buf); fclose(in);
    if (fflush(of) != 0 && rc >= 0) rc = -1;
    struct stat st;  /* a regular file ends where this run's output ends (see open_out) */
    if (fstat(fileno(of), &st) == 0 && S_ISREG(st.st_mode) && st.st_size > nout
        && ftruncate(fileno(of), (off_t)nout) != 0 && rc >= 0) rc = -1;
    if (fclose(of) != 0 && rc >= 0) rc = -1;
    return rc;
}}
"""

INSTANT = r"""
static void instant(double t, int64_t tns) {{
    (void)tns;
    {body}
    {write}
    {stores}
    m++;
}}
"""

TIME_NS_ROW = "if (!time_ns_cell(cells[0], cend[0], t, &tns)) return fail(lineno, 0);"

EVENT_ROW = r"""
static long long on_row(long long lineno, double t, const char **cells, const char **cend) {{
    {parse}
    int64_t tns = 0;
    {ns}
    tc0 = cells[0]; tc1 = cend[0];
    instant(t, tns);
    return 0;
}}
static long long on_end(long long lineno) {{ (void)lineno; return 0; }}
"""

# the periodic clock as Monitor._periodic: tick 0 `phase` after the first arrival, every tick
# strictly before an arrival emitted before it (held inputs as they were), the ticks up to
# the last arrival inclusive at the end; a tick's time is the correctly rounded quotient
PERIODIC_ROW = r"""
#define PNUM ((__int128){pnum})
#define PDEN ((__int128){pden})
#define MAX_TICKS 1000000
static int has_t0; static int64_t t0, last_ns, K;
#define RESET_CLOCK() do {{ has_t0 = 0; K = 0; }} while (0)
static int tick(long long lineno, int64_t k) {{
    __int128 num = (__int128)t0 * PDEN + (__int128)k * PNUM, den = PDEN * 1000000000;
    if (num < 0 || num > ((__int128)1 << 53) || den > ((__int128)1 << 53)) return fail(lineno, 0);
    double t = (double)(int64_t)num / (double)(int64_t)den;
    int64_t tns;
    if (!float_ns(t, &tns)) return fail(lineno, 0);
    instant(t, tns);
    return 0;
}}
static long long on_row(long long lineno, double t, const char **cells, const char **cend) {{
    int64_t now;
    if (!time_ns_cell(cells[0], cend[0], t, &now)) return fail(lineno, 0);
    if (!has_t0) {{ has_t0 = 1; t0 = now + {phase}; K = 0; }}
    __int128 span = ((__int128)now - t0) * PDEN;
    __int128 k_end = span > 0 ? (span + PNUM - 1) / PNUM : 0;
    if (k_end - K > MAX_TICKS) return fail(lineno, 0);
    for (; K < k_end; K++) if (tick(lineno, K) < 0) return -2;
    {parse}
    {feed}
    last_ns = now;
    return 0;
}}
static long long on_end(long long lineno) {{
    if (!has_t0) return 0;
    __int128 k_end = floordiv128(((__int128)last_ns - t0) * PDEN, PNUM) + 1;
    if (k_end < 0) k_end = 0;
    if (k_end - K > MAX_TICKS) return fail(lineno, 0);
    for (; K < k_end; K++) if (tick(lineno, K) < 0) return -2;
    return 0;
}}
"""

# windows.TimeWindow: N buckets of NUM/DEN ns; bucket ceil((t - t0 - 1 ns) / width)
TIME_WINDOW = r"""
static {T} W{j}_v[{N}]; static int64_t W{j}_c[{N}]; static unsigned char W{j}_h[{N}];
static int W{j}_has0; static int64_t W{j}_t0, W{j}_cur;
static __int128 W{j}_limit = -((__int128)1 << 100);
static {OT} W{j}_out; static int W{j}_null;
static void W{j}_advance(int64_t t) {{
    if ((__int128)t <= W{j}_limit) return;
    if (!W{j}_has0) {{ W{j}_has0 = 1; W{j}_t0 = t; }}
    __int128 d = ((__int128)t - W{j}_t0 - 1) * {DEN};
    __int128 k = -floordiv128(-d, {NUM});
    if (k > W{j}_cur) {{
        if (k - W{j}_cur >= {N}) memset(W{j}_h, 0, sizeof W{j}_h);
        else for (int64_t q = W{j}_cur + 1; q <= (int64_t)k; q++) W{j}_h[q % {N}] = 0;
        W{j}_cur = (int64_t)k;
    }}
    W{j}_limit = (__int128)W{j}_t0 + 1 + floordiv128((__int128)W{j}_cur * {NUM}, {DEN});
}}
static inline void W{j}_put({T} x) {{ int64_t i = W{j}_cur % {N}; {PUT} }}
static void W{j}_combine(void) {{
    {INIT}
    for (int64_t q = W{j}_cur - {N} + 1; q <= W{j}_cur - {SKIP}; q++) {{
        int64_t i = pymod(q, {N});
        if (!W{j}_h[i]) continue;
        {BODY}
    }}
    {FINAL}
}}
static void W{j}_add(int64_t t, {T} x, int xn) {{
    W{j}_advance(t); if (!xn) W{j}_put(x); W{j}_combine(); }}
static void W{j}_value(int64_t t) {{ W{j}_advance(t); W{j}_combine(); }}
static void W{j}_feed(int64_t t, {T} x) {{ W{j}_advance(t); W{j}_put(x); }}
static void W{j}_reset(void) {{
    memset(W{j}_h, 0, sizeof W{j}_h); W{j}_has0 = 0; W{j}_cur = 0;
    W{j}_limit = -((__int128)1 << 100); }}
"""

# windows.ValuesWindow: the last N non-null values, a ring combined in storage order
VALUES_WINDOW = r"""
static {T} W{j}_v[{N}]; static int64_t W{j}_c[{N}]; static int64_t W{j}_len, W{j}_i;
static {OT} W{j}_out; static int W{j}_null;
static inline void W{j}_put({T} x) {{
    if (W{j}_len < {N}) {{ W{j}_v[W{j}_len] = x; W{j}_c[W{j}_len] = 1; W{j}_len++; }}
    else {{ W{j}_v[W{j}_i] = x; W{j}_i = (W{j}_i + 1) % {N}; }}
}}
static void W{j}_combine(void) {{
    {INIT}
    for (int64_t i = 0; i < W{j}_len; i++) {{
        {BODY}
    }}
    {FINAL}
}}
static void W{j}_add(int64_t t, {T} x, int xn) {{ (void)t; if (!xn) W{j}_put(x); W{j}_combine(); }}
static void W{j}_value(int64_t t) {{ (void)t; W{j}_combine(); }}
static void W{j}_feed(int64_t t, {T} x) {{ (void)t; W{j}_put(x); }}
static void W{j}_reset(void) {{ W{j}_len = 0; W{j}_i = 0; }}
"""

# per aggregation: the bucket update (time windows) and the combination (init, per bucket
# in order oldest to newest, final), the operations of windows.py in the same order
PUTS = {
    "count": "if (!W{j}_h[i]) {{ W{j}_h[i] = 1; W{j}_c[i] = 0; }} W{j}_c[i]++;",
    "sum": "if (!W{j}_h[i]) {{ W{j}_h[i] = 1; W{j}_v[i] = x; W{j}_c[i] = 1; }} "
           "else {{ W{j}_v[i] = W{j}_v[i] + x; W{j}_c[i]++; }}",
    "min": "if (!W{j}_h[i] || x < W{j}_v[i]) {{ W{j}_h[i] = 1; W{j}_v[i] = x; }}",
    "max": "if (!W{j}_h[i] || x > W{j}_v[i]) {{ W{j}_h[i] = 1; W{j}_v[i] = x; }}",
    "last": "W{j}_h[i] = 1; W{j}_v[i] = x;",
    "all": "if (!W{j}_h[i]) {{ W{j}_h[i] = 1; W{j}_v[i] = x; }} else W{j}_v[i] = W{j}_v[i] && x;",
    "any": "if (!W{j}_h[i]) {{ W{j}_h[i] = 1; W{j}_v[i] = x; }} else W{j}_v[i] = W{j}_v[i] || x;",
}
PUTS["avg"] = PUTS["sum"]
COMBINES = {
    "count": ("int64_t acc = 0;", "acc += W{j}_c[i];", "W{j}_out = acc; W{j}_null = 0;"),
    "sum": ("double acc = 0.0;", "acc = acc + W{j}_v[i];", "W{j}_out = acc; W{j}_null = 0;"),
    "avg": ("double acc = 0.0; int64_t c = 0;", "acc = acc + W{j}_v[i]; c += W{j}_c[i];",
            "W{j}_null = c == 0; W{j}_out = c ? acc / (double)c : 0.0;"),
    "min": ("int has = 0; {T} acc = 0;",
            "if (!has || W{j}_v[i] < acc) {{ acc = W{j}_v[i]; has = 1; }}",
            "W{j}_null = !has; W{j}_out = acc;"),
    "max": ("int has = 0; {T} acc = 0;",
            "if (!has || W{j}_v[i] > acc) {{ acc = W{j}_v[i]; has = 1; }}",
            "W{j}_null = !has; W{j}_out = acc;"),
    "last": ("int has = 0; {T} acc = 0;", "acc = W{j}_v[i]; has = 1;",
             "W{j}_null = !has; W{j}_out = acc;"),
    "all": ("int acc = 1;", "acc = acc && W{j}_v[i];", "W{j}_out = acc; W{j}_null = 0;"),
    "any": ("int acc = 0;", "acc = acc || W{j}_v[i];", "W{j}_out = acc; W{j}_null = 0;"),
}


def generate(plan: Plan) -> tuple[str, list[str]]:
    g = CGen(plan)
    src, cols = g.generate()
    return src, cols
