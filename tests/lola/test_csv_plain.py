"""The CSV reader's numpy-free fast path (`traces._plain_columns`: orjson, then split + float/
int) reads every chunk exactly as numpy's loadtxt path did, or leaves the chunk to it: the same
columns (values, int vs float, the sign of -0.0, bools), the same switch to the csv module at
a cell numpy refuses, on seeded random traces full of spellings the two parsers could read
differently. And orjson's numbers are float()'s on decimals halfway between two doubles."""

from __future__ import annotations

import math
import random
import struct
from decimal import Decimal, localcontext
from pathlib import Path

import orjson

from services.lola import traces

FLOATS = ["0.5", "5.", ".5", "+5", "-0", "-0.0", "0.0", "5", "007", "1e5", "1E+05", "-2.5e-3",
          "1e999", "-1e999", "4.9e-324", "1e-400", "nan", "inf", " 1.5", "1.5 ", "1_0", "1.2.3",
          "", "0x10", "[1]", '"1"', "true", "2.2250738585072011e-308", "123456789012345678.0"]
INTS = ["0", "-0", "+7", "007", "-12", "9223372036854775807", "-9223372036854775808",
        "9223372036854775808", "99999999999999999999", "1.0", "1e3", " 3", "", "x"]
BOOLS = ["true", "false", "True", "1", "", " true"]


def read(path: Path) -> str:
    """Every chunk's header and columns, typed (repr tells 5 from 5.0 and -0.0 from 0.0)."""
    return repr([(h, cols) for h, cols in traces.read_csv_columns(path, chunk=7)])


def test_plain_reader_reads_what_numpys_read(tmp_path, monkeypatch):
    rng = random.Random(20261225)
    paths = []
    for t in range(120):
        lines = ["time,x,k,b"]
        for r in range(rng.randint(1, 40)):
            odd = rng.random() < 0.015  # a rare odd cell, so most chunks take the fast path
            x = rng.choice(FLOATS) if odd else repr(rng.uniform(-1e3, 1e3))
            k = rng.choice(INTS) if rng.random() < 0.015 else str(rng.randint(-9, 9))
            b = rng.choice(BOOLS) if rng.random() < 0.015 else rng.choice(["true", "false"])
            lines.append(f"{r / 4:.2f},{x},{k},{b}")
        if rng.random() < 0.1:
            lines.insert(rng.randint(1, len(lines)), "")  # a blank line (numpy skips it)
        end = rng.choice(["\n", "", "\n\n"])
        path = tmp_path / f"t{t}.csv"
        path.write_text("\n".join(lines) + end, encoding="utf-8")
        paths.append(path)
    plain = {p: read(p) for p in paths}
    calls = []
    real = traces._plain_columns
    # numpy alone (the reader before the fast path), noting what the fast path would return
    monkeypatch.setattr(traces, "_plain_columns", lambda *a: calls.append(real(*a)))
    for p in paths:
        assert plain[p] == read(p), p.read_text()
    assert sum(c is not None for c in calls) > 150  # the fast path read most chunks
    assert sum(c is None for c in calls) > 20       # and left the odd ones to numpy


def test_orjson_numbers_are_floats_on_halfway_decimals():
    rng = random.Random(18)
    cases = []
    with localcontext() as ctx:
        ctx.prec = 800
        while len(cases) < 6000:
            x = struct.unpack("<d", struct.pack("<Q", rng.getrandbits(63)))[0]
            y = math.nextafter(x, math.inf)
            if not (math.isfinite(x) and math.isfinite(y)) or x == 0:
                continue
            mid = (Decimal(x) + Decimal(y)) / 2  # exactly halfway: round half to even
            cases += [format(mid, "e"), format(mid, ".16e"), format(mid, ".17e"), repr(x)]
    got = orjson.loads("[" + ",".join(cases) + "]")
    for text, value in zip(cases, got, strict=True):
        want = float(text)
        assert type(value) is float and value == want, text
        assert math.copysign(1.0, value) == math.copysign(1.0, want), text
