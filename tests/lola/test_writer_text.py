"""`argus replay`'s writer lays a chunk's lines out column by column (`cli._Writer._text`) and
writes record columns field by field (`cli._record_texts`): each record's text is
`json.dumps` of its JSON form (nulls, nan and the infinities, exponents, ints beyond 64 bits,
strings with quotes and non-ASCII, nested records), and every line reads back as the instant
the Monitor API gives for the same row (full output and --only-fired, a spec without outputs)."""

from __future__ import annotations

import io
import json
import random
from pathlib import Path

import pytest

from services.lola import cli, compile_spec
from services.lola.runtime import make_json

SPEC = """data In = In {a :: Double, k :: Int}
data Out = Out {x, y :: Double, n :: Int, ok :: Bool, s :: String, inner :: In}
input Double x
input Int k
input Bool b
input String s
output Out o = Out {x = x[0], y = x[0] * 1e-3, n = k[0], ok = b[0], s = s[0],
    inner = In {a = x[0] * 1e17, k = k[0]}}
output In p = In {a = o[-1|o[0]].x, k = o[-2|o[0]].n}
output Double z = x[0]
trigger t when b[0] with {v_z = z[0]}
"""
DOUBLES = ["-0.0", "0.0", "1e-07", "2.5e-05", "0.00012", "1e+16", "-3e17", "nan", "inf", "-inf",
           "5e-324", "0.1", "-2.5", "123.456"]
STRINGS = ["plain", "q\u00e9", "100%", "a\\\\b", "tab\\tx", "emoji \U0001f681", ""]


def random_trace(tmp_path: Path, rng: random.Random, i: int) -> Path:
    lines = ["time,x,k,b,s"]
    for r in range(rng.randint(1, 25)):
        x = rng.choice(DOUBLES + [repr(rng.uniform(-50, 50))] * 4)
        k = rng.choice([rng.randint(-3, 3), rng.randint(-(2 ** 63), 2 ** 63 - 1)])
        lines.append(f"{r / 4:.2f},{x},{k},{rng.choice(['true', 'false'])},"
                     f"{rng.choice(STRINGS)}")
    trace = tmp_path / f"t{i}.csv"
    trace.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return trace


def test_record_texts_are_json_dumps_of_each_record(tmp_path):
    spec = compile_spec(SPEC, "rec.lola")
    plan = spec.plan
    rng = random.Random(1225)
    rows = []
    for i in range(30):
        out = io.StringIO()
        cli.replay(spec, random_trace(tmp_path, rng, i), out)
        rows += [json.loads(ln) for ln in out.getvalue().splitlines()]
    # the records themselves, as the monitor holds them, against json.dumps of each
    m = spec.instantiate()
    got_rows = m.run_columns([0.0, 0.25, 0.5], {"x": [1.5, float("nan"), 1e-7],
                                                "k": [1, 2 ** 62, -3], "b": [True, False, True],
                                                "s": ["a", "\"q\"", "\u00e9"]})
    for name, i, _j in m._out_slots:
        ty = plan.streams[name].ty
        if not ty.is_record:
            continue
        col = [r[i + 2] for r in got_rows] + [None]
        want = [json.dumps(make_json(ty, plan.records)(v)) for v in col]
        assert cli._record_texts(col, ty, plan.records) == want
    assert len(rows) > 100 and all(set(r["streams"]) == {"o", "p", "z"} for r in rows)


@pytest.mark.parametrize("only_fired", [False, True])
def test_replay_lines_are_the_monitors_instants(tmp_path, only_fired):
    spec = compile_spec(SPEC, "rec.lola")
    rng = random.Random(18 + only_fired)
    lines = 0
    for i in range(25):
        trace = random_trace(tmp_path, rng, i)
        out = io.StringIO()
        cli.replay(spec, trace, out, only_fired=only_fired)
        got = out.getvalue().splitlines()
        m = spec.instantiate()
        want = []
        for row in trace.read_text(encoding="utf-8").splitlines()[1:]:
            t, x, k, b, s = row.split(",")
            ups = {"x": float(x), "k": int(k), "b": b == "true"}
            if s:  # an empty cell is no value
                ups["s"] = s
            want += m.step(float(t), ups)
        want += m.finish()
        want = [json.dumps(cli.instant_json(w)) for w in want
                if not only_fired or w.triggers]
        assert len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            assert json.loads(g) == json.loads(w), (g, w)
            # records are written exactly as json.dumps writes them
            assert json.dumps(json.loads(w)["streams"]["o"]) in g
        lines += len(got)
    assert lines > 100


def test_a_spec_without_outputs_writes_empty_streams(tmp_path):
    spec = compile_spec("input Double x\ntrigger hi when x[0] > 1.0\n", "bare.lola")
    trace = tmp_path / "t.csv"
    trace.write_text("time,x\n0.0,0.5\n0.5,2.0\n1.0,3.5\n", encoding="utf-8")
    out = io.StringIO()
    cli.replay(spec, trace, out)
    assert out.getvalue() == (
        '{"seq": 0, "time": 0.0, "streams": {}}\n'
        '{"seq": 1, "time": 0.5, "streams": {}, "triggers": [{"name": "hi", "with": null}]}\n'
        '{"seq": 2, "time": 1.0, "streams": {}, "triggers": [{"name": "hi", "with": null}]}\n')
