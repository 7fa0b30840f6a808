"""Sliding-window aggregation state of a running monitor (constant memory, bounded cost).

A real-time window `AGG(e over W)` keeps N buckets of width W/N (N stated by `argus check`):
a value stamped t falls in bucket ceil((t - t0) / width) — so bucket k covers
(t0 + (k-1)·width, t0 + k·width] — and the window at time t combines the N buckets ending
with t's, i.e. the values in (t - W, t] rounded to bucket boundaries (it never includes a
value older than W; it may miss up to one bucket width of the oldest). On a periodic spec whose
period divides W the buckets are the periods and the window is exact (RTLola's semantics).
With a range `over [A, B]` the newest A/width buckets are left out: values in (t - B, t - A].
A discrete window `AGG(e over N values)` keeps the last N non-null values.
Times are integer nanoseconds (`time_ns`); a value stamped within 1 ns after a boundary counts
in the bucket that ends there, so float tick times that are 1 ns off the exact grid still
land where the exact tick would.

Null operand values are skipped. Empty window: count 0, sum 0, integral 0.0, all true, any
false; avg/min/max/last null. `integral` is the trapezoid rule over the segments that end in
the window (a segment from the previous value to the current one counts in the bucket of its
end).
"""

from __future__ import annotations

import math
from fractions import Fraction
from functools import partial
from operator import is_not, itemgetter
from typing import Any

AGGREGATES = ("count", "sum", "avg", "min", "max", "integral", "last", "all", "any")
ALIASES = {"historically": "all", "once": "any"}


_NOT_NONE = partial(is_not, None)
_FIRST, _SECOND = itemgetter(0), itemgetter(1)
_last_ns = [None, 0]  # the last (t, ns) of fast_ns: a tick's windows all read the same time


def fast_ns(t: float) -> int:
    """Seconds -> integer ns through the shortest decimal (see runtime.time_ns), fast path."""
    last = _last_ns
    if t is last[0]:
        return last[1]
    ns = _fast_ns(t)
    last[0], last[1] = t, ns
    return ns


def _fast_ns(t: float) -> int:
    r = repr(t)
    if "e" not in r and "n" not in r:
        neg = r[0] == "-"
        whole, _, frac = r.lstrip("-").partition(".")
        if len(frac) <= 9:
            ns = int(whole) * 1_000_000_000 + int(frac.ljust(9, "0"))
            return -ns if neg else ns
    from .runtime import time_ns
    return time_ns(t)


class TimeWindow:
    """N buckets over a duration; `add(t, v)` records v at time t and returns the window's
    value at t; `value(t)` reads it without adding (windows fed at arrivals, read at ticks)."""

    __slots__ = (
        "agg",
        "buckets",
        "cur",
        "den",
        "last_t",
        "last_v",
        "limit",
        "n",
        "num",
        "put",
        "skip",
        "t0",
        "zero",
    )

    def __init__(self, agg: str, width_ns: Fraction, n: int, skip: int, is_int: bool):
        self.agg, self.n, self.skip = agg, n, skip
        self.num, self.den = width_ns.numerator, width_ns.denominator
        self.zero = 0 if is_int else 0.0
        self.buckets: list[Any] = [None] * n  # per bucket: the partial aggregate or None
        self.cur = 0  # id of the newest bucket
        self.t0: int | None = None
        self.last_t: int | None = None  # integral: the previous value and its time
        self.last_v: Any = None
        self.limit = -(1 << 80)  # the latest time (ns) that still falls in bucket `cur`
        self.put = getattr(self, "_put_" + agg)

    def _advance(self, t: int) -> None:
        if t <= self.limit:  # the common case: still the newest bucket
            return
        if self.t0 is None:
            self.t0 = t
        d = (t - self.t0 - 1) * self.den  # ceil((d - 1 ns) / width), width = num/den
        k = -((-d) // self.num)
        if k > self.cur:
            b, n = self.buckets, self.n
            if k - self.cur >= n:
                self.buckets = [None] * n
            else:
                for j in range(self.cur + 1, k + 1):
                    b[j % n] = None
            self.cur = k
        # t is in bucket <= cur iff (t - t0 - 1)·den <= cur·num
        self.limit = self.t0 + 1 + (self.cur * self.num) // self.den

    # one put per aggregation (no dispatch per value)
    def _put_count(self, t: int, v: Any) -> None:
        i = self.cur % self.n
        self.buckets[i] = (self.buckets[i] or 0) + 1

    def _put_sum(self, t: int, v: Any) -> None:
        i = self.cur % self.n
        old = self.buckets[i]
        self.buckets[i] = (v, 1) if old is None else (old[0] + v, old[1] + 1)

    _put_avg = _put_sum

    def _put_min(self, t: int, v: Any) -> None:
        i = self.cur % self.n
        old = self.buckets[i]
        if old is None or v < old:
            self.buckets[i] = v

    def _put_max(self, t: int, v: Any) -> None:
        i = self.cur % self.n
        old = self.buckets[i]
        if old is None or v > old:
            self.buckets[i] = v

    def _put_last(self, t: int, v: Any) -> None:
        self.buckets[self.cur % self.n] = v

    def _put_all(self, t: int, v: Any) -> None:
        i = self.cur % self.n
        old = self.buckets[i]
        self.buckets[i] = v if old is None else (old and v)

    def _put_any(self, t: int, v: Any) -> None:
        i = self.cur % self.n
        old = self.buckets[i]
        self.buckets[i] = v if old is None else (old or v)

    def _put_integral(self, t: int, v: Any) -> None:
        if self.last_t is not None and t > self.last_t:
            i = self.cur % self.n
            old = self.buckets[i]
            area = (self.last_v + v) / 2 * ((t - self.last_t) / 1e9)
            self.buckets[i] = area if old is None else old + area
        self.last_t, self.last_v = t, v

    def add(self, t: float, v: Any) -> Any:
        ns = fast_ns(t)
        self._advance(ns)
        if v is not None:
            self.put(ns, v)
        return self._combine()

    def value(self, t: float) -> Any:
        ns = fast_ns(t)
        if ns > self.limit:  # _advance's own first test, without the call
            self._advance(ns)
        return self._combine()

    def feed_ns(self, ns: int, v: Any) -> None:
        """Record an arrival at ns (windows over an input of a periodic spec see every
        arrival, not only the tick samples)."""
        if v is not None:
            if ns > self.limit:
                self._advance(ns)
            self.put(ns, v)

    def _combine(self) -> Any:
        n, b, agg = self.n, self.buckets, self.agg
        # buckets cur-n+1 .. cur-skip, oldest first: one or two slices of the ring
        lo, size = (self.cur + 1) % n, n - self.skip
        ring = b[lo:lo + size] if lo + size <= n else b[lo:] + b[:lo + size - n]
        parts = list(filter(_NOT_NONE, ring))
        if agg == "count":
            return sum(parts)
        if agg == "sum":
            return sum(map(_FIRST, parts), self.zero)
        if agg == "avg":
            c = sum(map(_SECOND, parts))
            return sum(map(_FIRST, parts)) / c if c else None
        if agg == "min":
            return min(parts) if parts else None
        if agg == "max":
            return max(parts) if parts else None
        if agg == "last":
            return parts[-1] if parts else None
        if agg == "all":
            return all(parts)
        if agg == "any":
            return any(parts)
        return sum(parts, 0.0)  # integral

    # checkpoint
    def state(self) -> dict[str, Any]:
        return {"buckets": [list(p) if isinstance(p, tuple) else p for p in self.buckets],
                "cur": self.cur, "t0": self.t0, "last_t": self.last_t, "last_v": self.last_v}

    def load(self, s: dict[str, Any]) -> None:
        b = s["buckets"]
        if not isinstance(b, list) or len(b) != self.n:
            raise ValueError("bucket count differs")
        self.buckets = [tuple(p) if isinstance(p, list) else p for p in b]
        self.cur, self.t0, self.last_t, self.last_v = s["cur"], s["t0"], s["last_t"], s["last_v"]
        self.limit = -(1 << 80) if self.t0 is None else (
            self.t0 + 1 + (self.cur * self.num) // self.den)


class ValuesWindow:
    """The last N non-null values (a ring); `add(t, v)` returns the aggregate over them."""

    __slots__ = ("agg", "i", "last_t", "n", "ring", "zero")

    def __init__(self, agg: str, n: int, is_int: bool):
        self.agg, self.n = agg, n
        self.zero = 0 if is_int else 0.0
        self.ring: list[Any] = []
        self.i = 0
        self.last_t: list[float] = []  # integral: times of the kept values

    def add(self, t: float, v: Any) -> Any:
        if v is not None:
            if len(self.ring) < self.n:
                self.ring.append(v)
                self.last_t.append(t)
            else:
                self.ring[self.i] = v
                self.last_t[self.i] = t
                self.i = (self.i + 1) % self.n
        return self._combine()

    def value(self, t: float) -> Any:
        return self._combine()

    def feed_ns(self, ns: int, v: Any) -> None:
        self.add(ns / 1e9, v)

    def _ordered(self) -> tuple[list, list]:
        return self.ring[self.i:] + self.ring[:self.i], self.last_t[self.i:] + self.last_t[:self.i]

    def _combine(self) -> Any:
        vals, agg = self.ring, self.agg
        if agg == "count":
            return len(vals)
        if agg == "sum":
            return sum(vals, self.zero)
        if agg == "avg":
            return sum(vals) / len(vals) if vals else None
        if agg == "min":
            return min(vals) if vals else None
        if agg == "max":
            return max(vals) if vals else None
        if agg == "all":
            return all(vals)
        if agg == "any":
            return any(vals)
        ordered, times = self._ordered()
        if agg == "last":
            return ordered[-1] if ordered else None
        return sum(((a + b) / 2 * (tb - ta) for a, b, ta, tb in
                    zip(ordered, ordered[1:], times, times[1:], strict=False)), 0.0)

    def state(self) -> dict[str, Any]:
        # the ring as it lies (not reordered), so sums add up in the same order after a restore
        return {"values": list(self.ring), "times": list(self.last_t), "next": self.i}

    def load(self, s: dict[str, Any]) -> None:
        vals, times, i = s["values"], s["times"], s["next"]
        if (not isinstance(vals, list) or len(vals) > self.n or not isinstance(times, list)
                or len(times) != len(vals) or not isinstance(i, int)
                or not 0 <= i < max(1, len(vals))):
            raise ValueError("window values do not fit")
        self.ring, self.last_t, self.i = list(vals), list(times), i


DEFAULT_BUCKETS = 64
MAX_BUCKETS = 4096


def layout(kind: str, size_ns: Fraction, lo_ns: Fraction, count: int, buckets: int | None,
           period_ns: Fraction | None) -> tuple[int, Fraction, int] | str:
    """(bucket count, bucket width in ns, newest buckets left out) of a window, or an error
    text. Values windows: (count, 0, 0). A periodic spec whose period divides the duration gets
    one bucket per period (exact); otherwise DEFAULT_BUCKETS, more when a range needs them."""
    if kind == "values":
        return count, Fraction(0), 0
    if buckets is not None:
        width = size_ns / buckets
        if (lo_ns / width).denominator != 1:
            return (f"{buckets} buckets of {float(width) / 1e9:g} s do not end at the range's "
                    f"lower bound {float(lo_ns) / 1e9:g} s")
        return buckets, width, int(lo_ns / width)
    if period_ns is not None:
        n, skip = size_ns / period_ns, lo_ns / period_ns
        if n.denominator == 1 and skip.denominator == 1 and n <= MAX_BUCKETS:
            return int(n), period_ns, int(skip)
    if not lo_ns:
        return DEFAULT_BUCKETS, size_ns / DEFAULT_BUCKETS, 0
    g = Fraction(math.gcd(size_ns.numerator * lo_ns.denominator,
                          lo_ns.numerator * size_ns.denominator),
                 size_ns.denominator * lo_ns.denominator)
    q = int(size_ns / g)
    if q > MAX_BUCKETS:
        return ("the range's bounds have no common step giving at most "
                f"{MAX_BUCKETS} buckets; round them")
    n = q * max(1, -(-DEFAULT_BUCKETS // q))
    if n > MAX_BUCKETS:
        n = q
    width = size_ns / n
    return n, width, int(lo_ns / width)


def bucket_bytes(agg: str, value_bytes: int) -> int:
    """Memory of one bucket (the aggregate it keeps)."""
    return {"count": 8, "sum": value_bytes + 8, "avg": value_bytes + 8, "integral": 8,
            "all": 1, "any": 1}.get(agg, value_bytes)
