"""The native replay tier (services/lola/native) writes exactly the bytes of the Python path:
on random traces (hypothesis) for every benchmark shape it covers and for every spec in specs/
it covers; what it does not cover is refused with the construct named, and `argus replay
--native` then runs the Python path and says so. Its cache is private."""

from __future__ import annotations

import functools
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.lola import compile_spec
from services.lola.cli import replay
from services.lola.native import NativeUnavailable, native_source, replay_native
from services.lola.native.cgen import column_of

ROOT = Path(__file__).resolve().parents[2]
SHAPES = [ROOT / "benchmarks" / "engine" / "bounds.lola",
          ROOT / "benchmarks" / "engine" / "windows.lola",
          *sorted((ROOT / "benchmarks" / "engine" / "shapes").glob("*.lola"))]
SPECS = sorted((ROOT / "specs").rglob("*.lola"))
MIXED = """-- Int (64-bit wrap-around), Bool and Double inputs together
input Int k
input Bool b
input Double x
output Int acc = acc[-1|0] + k[0] * 3 - k[-2|7]
output Bool both = b[0] && acc[0] > 0 || !b[-1|true]
output Double mix = x[0] * 2.0 + k[0] - x[-1|0.5] / 3.0
trigger t when both[0] with {v_acc = acc[0], v_mix = mix[0], v_b = b[0]}
trigger u when mix[0] > 1.0 "mix {mix[0]} acc {acc[0]} b {b[0]} x {x[0]:.3f}"
"""
# nulls (empty windows, Int / and % by zero, null defaults), Kleene logic, every window
# aggregation the tier covers, over time and over values, fed at arrivals and at instants
NULLS = """@ 4 Hz phase 125 ms
input Int k
input Bool b
input Double x
output Double hi = let v = max(x over 2 s) in if v == null then -1.0 else v
output Int q = k[-1|5] / k[0]
output Int r = k[0] % (k[-1|3] - 2)
output Bool kl = (b[0] && last(x over 3 values) > 0.0) || avg(x over 1 s) == null
output Double mid = avg(x over 4 values)
output Bool allpos = all(b over 2 s)
output Bool anyb = any(b over 3 values)
output Int nk = count(k over 1 s)
output Double lo = min(x over 1.5 s)
output Double s2 = sum(x over 0.5 s)
output Double late = last(x[0] * 2.0 over 1 s)
output Bool nn = q[0] == null || !(q[-1|null] != null) => r[0] > 0
trigger t when kl with {v_q = q[0], v_lo = lo[0]}
trigger u when mid[0] > 1.0 "q {q[0]} lo {lo[0]:.2f} nn {nn[0]}"
"""
# the math builtins the tier computes (libm's functions, as CPython's math module calls them)
BUILTINS = """input Int k
input Double x
input Double y
output Double a1 = abs(x[0]) + sqrt(x[0]) + min(x[0], y[0]) - max(y[0], x[-1|0.5])
output Int a2 = abs(k[0]) + min(k[0], 3) - max(k[-1|0], k[0])
output Double a3 = clamp(x[0], -1.0, y[0]) + sin(x[0]) * cos(y[0]) + tan(x[0] / 3.0)
output Double a4 = atan2(y[0], x[0]) + atan(x[0]) + exp(x[0]) + log(y[0]) + asin(x[0] / 4.0)
    + acos(y[0])
output Double a5 = deg2rad(x[0]) + rad2deg(y[0]) + to_double(k[0]) + sqrt(to_double(k[0]))
output Int a6 = floor(x[0] * 1e17) + ceil(y[0]) - round(x[0] * 2.5)
output Double a7 = if a6[0] == null then -1.0 else sqrt(x[0] * x[0] + y[0])
trigger big when a1[0] > 2.0 with {v_a4 = a4[0], v_a6 = a6[0]}
"""
_COMPILED: dict[Path, object] = {}


def spec_of(path: Path):
    if path not in _COMPILED:
        _COMPILED[path] = compile_spec(path.read_text(encoding="utf-8"), str(path))
    return _COMPILED[path]


# floats written the ways a CSV carries them: fixed, exponent, tiny, huge, negative zero
doubles = st.one_of(
    st.floats(-200, 200, allow_nan=False).map(lambda v: f"{v:.5f}"),
    st.floats(allow_nan=False, allow_infinity=False).map(repr).filter(
        lambda s: any(c in s for c in ".eE")),
    st.sampled_from(["-0.0", "0.0", "1e-07", "1.5e-06", "2.5e-05", "1e+16", "1e22",
                     "0.00001", "123456789012345678.0", "5e-324", "1.7976931348623157e308"]),
)


def cells_for(ty: str):
    if ty == "Double":
        return doubles
    if ty == "Int":
        return st.integers(-(2 ** 63), 2 ** 63 - 1).map(str)
    return st.sampled_from(["true", "false"])


@st.composite
def traces(draw, spec):
    names = [(column_of(i.binding), str(i.ty)) for i in spec.plan.input_infos]
    n = draw(st.integers(1, 40))
    steps = draw(st.lists(st.integers(0, 3), min_size=n, max_size=n))
    lines = ["time," + ",".join(c for c, _ in names)]
    t = 0
    for k in range(n):
        t += steps[k]
        row = [f"{t / 4:.2f}"] + [draw(cells_for(ty)) for _, ty in names]
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


def python_bytes(spec, trace: Path, only_fired: bool) -> str:
    out = io.StringIO()
    replay(spec, trace, out, only_fired=only_fired)
    return out.getvalue()


def native_bytes(spec, trace: Path, out: Path, only_fired: bool) -> str:
    replay_native(spec, trace, out, only_fired)
    return out.read_text(encoding="utf-8")


@pytest.mark.parametrize("path", SHAPES, ids=lambda p: p.stem)
def test_the_benchmark_shapes_are_covered_and_give_the_same_bytes(path, tmp_path):
    spec = spec_of(path)
    native_source(spec)  # covered: no NativeUnavailable
    from benchmarks.engine.trace import write_csv

    trace = write_csv(tmp_path / "t.csv", 3000, seed=3)
    for only_fired in (False, True):
        got = native_bytes(spec, trace, tmp_path / "n.jsonl", only_fired)
        assert got == python_bytes(spec, trace, only_fired)
        assert got.count("\n") > (0 if only_fired else 500)  # windows: 10 Hz ticks


def test_an_output_of_many_buffers_gives_the_same_bytes(tmp_path):
    """12,000 rows of the trigger shape (~4 MB: the writer's 1 MB buffer flushes several
    times, also between a stream's text and the `with` field that copies it)."""
    from benchmarks.engine.trace import write_csv

    spec = spec_of(ROOT / "benchmarks" / "engine" / "shapes" / "triggers.lola")
    trace = write_csv(tmp_path / "t.csv", 12_000, seed=5)
    got = native_bytes(spec, trace, tmp_path / "n.jsonl", False)
    assert len(got) > 3_000_000
    assert got == python_bytes(spec, trace, False)


def test_an_output_file_written_over_ends_where_the_new_output_ends(tmp_path):
    """The writer writes over an existing file from its start and cuts the old text after
    its own (no truncation first): a longer old file keeps none of its tail, its mode is
    kept, and a shorter one grows; the same bytes as the Python path each time."""
    from benchmarks.engine.trace import write_csv

    spec = spec_of(ROOT / "benchmarks" / "engine" / "shapes" / "triggers.lola")
    trace = write_csv(tmp_path / "t.csv", 400, seed=6)
    out = tmp_path / "n.jsonl"
    out.write_bytes(b"x" * 2_000_000)
    os.chmod(out, 0o640)
    assert native_bytes(spec, trace, out, True) == python_bytes(spec, trace, True)
    assert os.stat(out).st_mode & 0o777 == 0o640
    out.write_bytes(b"{}\n")
    assert native_bytes(spec, trace, out, False) == python_bytes(spec, trace, False)


def test_lines_across_the_readers_blocks_and_longer_than_a_block_are_read_whole(tmp_path):
    """The reader takes the file in 1 MB blocks: a 1.5 MB trace has lines across a block's
    end, its last line may lack a newline, and a line longer than a block (a 1.2 MB cell in
    a column no stream reads) grows the block; every row is read as the Python path reads
    the same trace without that column."""
    from benchmarks.engine.trace import write_csv

    spec = spec_of(ROOT / "benchmarks" / "engine" / "bounds.lola")
    trace = write_csv(tmp_path / "t.csv", 48_000, seed=7)
    text = trace.read_text(encoding="ascii")
    assert len(text) > 1_400_000
    want = python_bytes(spec, trace, True)
    assert want.count("\n") > 1000
    assert native_bytes(spec, trace, tmp_path / "n.jsonl", True) == want
    trace.write_text(text.rstrip("\n"), encoding="ascii")  # no newline after the last row
    assert native_bytes(spec, trace, tmp_path / "n.jsonl", True) == want
    lines = text.splitlines()
    padded = [lines[0] + ",pad"] + [ln + ("," + "p" * 1_200_000 if k == 700 else ",-")
                                     for k, ln in enumerate(lines[1:])]
    wide = tmp_path / "w.csv"
    wide.write_text("\n".join(padded) + "\n", encoding="ascii")
    assert native_bytes(spec, wide, tmp_path / "n.jsonl", True) == want


def test_random_traces_of_int_bool_and_double_inputs_give_the_same_bytes(tmp_path):
    """Ints over the whole 64-bit range (sums wrap), Bools, Doubles: 150 seeded traces."""
    import random

    path = tmp_path / "mixed.lola"
    path.write_text(MIXED)
    spec = spec_of(path)
    native_source(spec)
    rng = random.Random(18)
    for _ in range(150):
        lines = ["time,k,b,x"]
        for i in range(rng.randint(1, 12)):
            k = rng.choice([rng.randint(-(2 ** 63), 2 ** 63 - 1), rng.randint(-5, 5)])
            lines.append(f"{i / 4:.2f},{k},{rng.choice(['true', 'false'])},"
                         f"{rng.uniform(-5, 5):.5f}")
        trace = tmp_path / "m.csv"
        trace.write_text("\n".join(lines) + "\n")
        only_fired = rng.random() < 0.3
        assert native_bytes(spec, trace, tmp_path / "n.jsonl", only_fired) == \
            python_bytes(spec, trace, only_fired), "\n".join(lines)


@pytest.mark.parametrize("clock", ["periodic", "event"])
def test_random_traces_through_nulls_windows_and_a_periodic_clock_give_the_same_bytes(
        clock, tmp_path):
    """Ticks between, at and after arrivals (repeated times, gaps of several periods), empty
    windows, zero divisors: 80 seeded traces, full and --only-fired."""
    import random

    path = tmp_path / "nulls.lola"
    path.write_text(NULLS if clock == "periodic" else NULLS.split("\n", 1)[1])
    spec = spec_of(path)
    native_source(spec)
    rng = random.Random(clock)
    for _ in range(80):
        lines, t = ["time,k,b,x"], 0
        for _ in range(rng.randint(1, 40)):
            t += rng.choice([0, 1, 1, 2, 3, 7, 20])
            lines.append(f"{t / 8:.3f},{rng.randint(-3, 3)},{rng.choice(['true', 'false'])},"
                         f"{rng.uniform(-2, 3):.4f}")
        trace = tmp_path / "r.csv"
        trace.write_text("\n".join(lines) + "\n")
        only_fired = rng.random() < 0.3
        assert native_bytes(spec, trace, tmp_path / "n.jsonl", only_fired) == \
            python_bytes(spec, trace, only_fired), "\n".join(lines)


def test_random_traces_through_the_math_builtins_give_the_same_bytes(tmp_path):
    """Ints over the whole 64-bit range (abs/min/max wrap and compare as Python's), Doubles
    signed zero to 1e300 (floor/ceil/round null outside 64 bits, nan from sqrt/log/asin of
    what they do not take): 80 seeded traces."""
    import random

    path = tmp_path / "builtins.lola"
    path.write_text(BUILTINS)
    spec = spec_of(path)
    native_source(spec)
    rng = random.Random(3)
    for _ in range(80):
        lines = ["time,k,x,y"]
        for i in range(rng.randint(1, 30)):
            k = rng.choice([rng.randint(-(2 ** 63), 2 ** 63 - 1), rng.randint(-5, 5), -(2 ** 63)])
            x = rng.choice([f"{rng.uniform(-3, 3):.4f}", "0.0", "-0.0",
                            f"{rng.uniform(-1e3, 1e3):.6e}", "1e300", "-1e300"])
            lines.append(f"{i / 4:.2f},{k},{x},{rng.uniform(-2, 3):.5f}")
        trace = tmp_path / "b.csv"
        trace.write_text("\n".join(lines) + "\n")
        only_fired = rng.random() < 0.3
        assert native_bytes(spec, trace, tmp_path / "n.jsonl", only_fired) == \
            python_bytes(spec, trace, only_fired), "\n".join(lines)


@pytest.mark.parametrize("path", SHAPES, ids=lambda p: p.stem)
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_random_traces_give_the_same_bytes(path, tmp_path, data):
    spec = spec_of(path)
    trace = tmp_path / "r.csv"
    trace.write_text(data.draw(traces(spec)))
    only_fired = data.draw(st.booleans())
    assert native_bytes(spec, trace, tmp_path / "n.jsonl", only_fired) == \
        python_bytes(spec, trace, only_fired)


@pytest.mark.parametrize("path", SPECS, ids=lambda p: str(p.relative_to(ROOT / "specs")))
def test_every_spec_is_covered_with_the_same_bytes_or_refused_by_name(path, tmp_path):
    spec = spec_of(path)
    try:
        native_source(spec)
    except NativeUnavailable as err:
        assert str(err).startswith("not covered: ") and len(str(err)) > 20
        return
    import random

    rng = random.Random(path.name)
    names = [(column_of(i.binding), str(i.ty)) for i in spec.plan.input_infos]
    lines = ["time," + ",".join(c for c, _ in names)]
    for k in range(400):
        row = [f"{k / 10:.2f}"]
        for _, ty in names:
            row.append(f"{rng.uniform(-50, 150):.4f}" if ty == "Double" else
                       str(rng.randint(-5, 50)) if ty == "Int" else rng.choice(["true", "false"]))
        lines.append(",".join(row))
    trace = tmp_path / "s.csv"
    trace.write_text("\n".join(lines) + "\n")
    for only_fired in (False, True):
        assert native_bytes(spec, trace, tmp_path / "n.jsonl", only_fired) == \
            python_bytes(spec, trace, only_fired)


def test_uncovered_constructs_are_named():
    cases = {
        "input Double a\noutput Double b @ 2 Hz = if a == null then 0.0 else a\n":
            "per-stream clocks",
        "input event Double a\noutput Double b = a[0]\n": "event input a",
        "input Double a\noutput Double b = a[+1|0.0]\n": "future offsets",
        "input Double a\noutput Double b = hypot(a[0], 1.0)\n": "builtin hypot()",
        "input Double a\noutput Double b = sin(0.5) + a[0]\n": "of constants",
        "input Int a\noutput Int b = floor(a[0])\n": "floor() of an Int",
        "input Double a\noutput Double b = if a[0] > 0.0 then 1 else 2.5\n": "runtime type",
        "input Double a\noutput Double b = integral(a over 1 s)\n": "integral windows",
        "input Int a\noutput Int b = sum(a over 1 s)\n": "sum of int values",
    }
    for src, what in cases.items():
        with pytest.raises(NativeUnavailable) as err:
            native_source(compile_spec(src, "t.lola"))
        assert what in str(err.value), (src, str(err.value))


def argus(*args: str, env=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "services.cli", *args], capture_output=True,
                          text=True, cwd=ROOT, env=env, timeout=300)


def test_the_cli_falls_back_loudly_and_loses_nothing(tmp_path):
    spec = tmp_path / "p.lola"
    spec.write_text("@ 2 Hz\ninput event Double a\noutput Double b = a[0] * 2.0\n")
    trace = tmp_path / "t.csv"
    trace.write_text("time,a\n0.0,1.5\n0.5,2.5\n1.0,3.5\n")
    p = argus("replay", str(spec), str(trace), "--out", str(tmp_path / "o.jsonl"), "--native",
              "--quiet")
    assert p.returncode == 0, p.stderr
    assert "native tier: not covered: event input a" in p.stderr
    ref = io.StringIO()
    replay(compile_spec(spec.read_text(), str(spec)), trace, ref)
    assert (tmp_path / "o.jsonl").read_text() == ref.getvalue() != ""


def test_a_cell_the_tier_does_not_read_sends_the_run_to_the_python_path(tmp_path):
    spec = tmp_path / "s.lola"
    spec.write_text("input Double a\noutput Double b = b[-1|0.0] + a[0]\n")
    trace = tmp_path / "t.csv"
    trace.write_text("time,a\n0.0,1.5\n0.5,\n1.0,oops\n1.5,2.0\n")
    with pytest.raises(NativeUnavailable, match=r"t.csv:3: .*column a"):
        replay_native(compile_spec(spec.read_text(), "s.lola"), trace, tmp_path / "x.jsonl")
    p = argus("replay", str(spec), str(trace), "--out", str(tmp_path / "o.jsonl"), "--native",
              "--quiet")
    assert "running the Python path" in p.stderr and "skipped" in p.stderr
    ref = io.StringIO()
    replay(compile_spec(spec.read_text(), str(spec)), trace, ref)
    assert (tmp_path / "o.jsonl").read_text() == ref.getvalue()


def test_a_cache_folder_others_can_write_is_refused(tmp_path, monkeypatch):
    from services.lola.native import build

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    d = tmp_path / "argus" / "native"
    d.mkdir(parents=True)
    os.chmod(d, 0o777)
    spec = compile_spec("input Double a\noutput Double b = a[0] + 0.5\n", "t.lola")
    build._LOADED.clear()
    trace = tmp_path / "t.csv"
    trace.write_text("time,a\n0.0,1.0\n")
    with pytest.raises(NativeUnavailable, match="not a private folder"):
        replay_native(spec, trace, tmp_path / "o.jsonl")
    os.chmod(d, 0o700)
    assert replay_native(spec, trace, tmp_path / "o.jsonl")[0] == 1
    assert (tmp_path / "o.jsonl").read_text() == '{"seq": 0, "time": 0.0, "streams": {"b": 1.5}}\n'
    sos = list(d.glob("replay-*.so"))
    assert len(sos) == 1 and (os.stat(sos[0]).st_mode & 0o077) == 0


CACHED_RUN = """
import gc
import sys
from services.cli import main
rc = main()
heavy = sorted(m for m in ("services.lola.pipeline", "services.lola.runtime",
                           "services.lola.native.cgen", "zenoh", "services.lola.diagnostics",
                           "services.lola.plan", "orjson", "argparse", "json", "csv",
                           "services.lola.cli") if m in sys.modules)
print("FROZEN", gc.get_freeze_count() > 0)
print("PATHLIB", "pathlib" in sys.modules)
print("HEAVY", ",".join(heavy) or "-")
sys.exit(rc)
"""


def test_a_spec_compiled_before_replays_without_importing_the_compiler(tmp_path, monkeypatch):
    """The second `argus replay --native` of the same spec text finds its compiled replay in
    the private cache and never imports the spec compiler; a cache entry others could have
    written is not trusted (the run compiles as the first did). Same bytes every time. A
    cached run of the process's own command line freezes the collector before exit; one
    called with an argument list (here, in this process) leaves it as it was."""
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache")}
    spec = ROOT / "benchmarks" / "engine" / "windows.lola"
    from benchmarks.engine.trace import write_csv

    trace = write_csv(tmp_path / "t.csv", 600, seed=4)
    want = python_bytes(spec_of(spec), trace, False)

    def run(*flags: str) -> str:
        out = tmp_path / "o.jsonl"
        if out.exists():
            out.unlink()
        p = subprocess.run([sys.executable, *flags, "-c", CACHED_RUN, "replay", str(spec),
                            str(trace), "--out", str(out), "--native", "--quiet"],
                           capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
        assert p.returncode == 0, p.stderr
        assert out.read_text(encoding="utf-8") == want
        frozen = p.stdout.split("FROZEN ")[1].split()[0] == "True"
        heavy = p.stdout.split("HEAVY ")[1].strip()
        assert frozen == (heavy == "-"), p.stdout  # frozen exactly on the cached path
        if flags:  # without `site` (so without the editable install's finder, which imports
            # pathlib itself), from the checkout: the cached path imports no pathlib either
            assert p.stdout.split("PATHLIB ")[1].split()[0] == "False", p.stdout
        return heavy

    assert "services.lola.native.cgen" in run()  # the first run compiles
    assert run() == "-"  # the second finds it: no compiler, no zenoh
    assert run("-S") == "-"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    import gc

    from services.cli import main

    before = gc.get_freeze_count()
    out = tmp_path / "inproc.jsonl"
    assert main(["replay", str(spec), str(trace), "--out", str(out), "--native", "--quiet"]) == 0
    assert out.read_text(encoding="utf-8") == want
    assert gc.get_freeze_count() == before
    entries = list((tmp_path / "cache" / "argus" / "native").glob("spec-*.cols"))
    assert len(entries) == 1
    os.chmod(entries[0], 0o666)
    assert "services.lola.native.cgen" in run()  # not trusted: compiled again


NESTED = """input Double alt from telemetry position.rel_alt
input Double north from telemetry position.north
input Bool armed from telemetry status.armed
input Int n from telemetry gps.satellites
input Double speed
output Double up = alt[0] + north[-1|0.0] - speed[0]
trigger high when armed[0] && alt[0] > 1.0 with {v_n = n[0]}
"""


LOGS = """-- logs beside triggers: the snapshot of every input, output and define (records,
-- nulls, non-finite Doubles as null, Ints, Bools), a log with and without a trigger firing
data Pair = Pair {lo, hi :: Double}
input Double x
input Int k
input Bool b
define Pair span = Pair {lo = x[-1|x[0]], hi = x[0] * 1e300}
define Double ratio = if k[0] == 0 then null else x[0] / k[0]
output Double grow = span[0].hi * 1e10
output Int acc = acc[-1|0] + k[0]
output Bool up = x[0] > x[-1|0.0]
trigger rising when up[0] && b[0] with {v_acc = acc[0]}
log when b[0] && acc[0] % 3 == 0
log when ratio[0] != null && ratio[0] > 1.0
"""


@functools.cache
def _logs():
    return compile_spec(LOGS, "logs.lola")


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_logs_write_the_snapshot_the_python_path_writes(tmp_path, data):
    """`log when ...`: `"log": true` and the snapshot (inputs, outputs, defines in the Python
    path's order, as json.dumps writes them) after the triggers, on random traces, full and
    --only-fired (a log alone makes an instant fired)."""
    spec = _logs()
    trace = tmp_path / "r.csv"
    trace.write_text(data.draw(traces(spec)))
    only_fired = data.draw(st.booleans())
    got = native_bytes(spec, trace, tmp_path / "n.jsonl", only_fired)
    assert got == python_bytes(spec, trace, only_fired)


def test_a_log_instant_carries_its_snapshot(tmp_path):
    """One trace through LOGS, read back: a log instant carries the snapshot, others not."""
    import json

    spec = _logs()
    trace = tmp_path / "t.csv"
    trace.write_text("time,x,k,b\n0.0,1.5,3,true\n0.5,2.5,0,false\n1.0,9.0,2,false\n")
    text = native_bytes(spec, trace, tmp_path / "n.jsonl", False)
    assert text == python_bytes(spec, trace, False)
    lines = [json.loads(ln) for ln in text.splitlines()]
    assert [ln.get("log", False) for ln in lines] == [True, False, True]
    assert lines[0]["snapshot"] == {"x": 1.5, "k": 3, "b": True, "grow": None, "acc": 3,
                                    "up": True, "span": {"lo": 1.5, "hi": 1.5e300},
                                    "ratio": 0.5}
    assert "snapshot" not in lines[1] and lines[2]["snapshot"]["ratio"] == 4.5


@functools.cache
def _nested():
    return compile_spec(NESTED, "nested.lola")


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_inputs_bound_to_a_field_read_the_dotted_column(tmp_path, data):
    """`from telemetry position.rel_alt` reads the CSV column `position.rel_alt` (the Python
    path nests dotted headers into maps): random traces, columns in any order, a dotted
    column no input reads beside them; the same bytes and the same top-level columns."""
    spec = _nested()
    cols = {"position.rel_alt": "Double", "position.north": "Double", "status.armed": "Bool",
            "gps.satellites": "Int", "position.extra": "Double", "speed": "Double"}
    order = data.draw(st.permutations(sorted(cols)))
    n = data.draw(st.integers(1, 30))
    lines = ["time," + ",".join(order)]
    for k in range(n):
        lines.append(",".join([f"{k / 4:.2f}"] + [data.draw(cells_for(cols[c])) for c in order]))
    trace = tmp_path / "t.csv"
    trace.write_text("\n".join(lines) + "\n")
    for only_fired in (False, True):
        assert native_bytes(spec, trace, tmp_path / "n.jsonl", only_fired) == \
            python_bytes(spec, trace, only_fired)
    seen: dict = {}
    ref = io.StringIO()
    replay(spec, trace, ref, facts=seen)
    assert replay_native(spec, trace, tmp_path / "n.jsonl")[1] == seen["columns"] == \
        {"time", "position", "status", "gps", "speed"}


@pytest.mark.parametrize("header", [
    "time,position,position.rel_alt,status.armed,gps.satellites,position.north,speed",
    "time,position.rel_alt,position.rel_alt.x,position.north,status.armed,gps.satellites,speed",
    "time,time.x,position.rel_alt,position.north,status.armed,gps.satellites,speed",
    "time,position.rel_alt,position.north,status.armed,gps.satellites,speed,speed.x"])
def test_a_column_that_nests_otherwise_is_left_to_the_python_path(header, tmp_path):
    """Dotted headers that would make a read column a map, or a map's field something else,
    on the Python path (a plain `position` beside `position.*` is overridden there and is
    fine): refused by name, before a row is read."""
    spec = _nested()
    trace = tmp_path / "t.csv"
    cells = {"time": "0.0", "status.armed": "true", "gps.satellites": "3"}
    trace.write_text(header + "\n" + ",".join(cells.get(h, "1.5") for h in header.split(","))
                     + "\n")
    if header.startswith("time,position,"):
        assert native_bytes(spec, trace, tmp_path / "n.jsonl", False) == \
            python_bytes(spec, trace, False)
        return
    with pytest.raises(NativeUnavailable, match="beside dotted columns"):
        replay_native(spec, trace, tmp_path / "n.jsonl")


@pytest.mark.parametrize("header", ['time,a,"b"', '"time","a",b', "time,a,b\r", "time,a,b"])
def test_headers_are_read_as_the_csv_module_reads_them(header, tmp_path):
    """The header's names: split at commas when the line has no quote (what csv.reader gives,
    without importing csv), through csv.reader when it has; CRLF ends taken off."""
    spec = compile_spec("input Double a, b\noutput Double c = a[0] - b[0]\n", "h.lola")
    trace = tmp_path / "t.csv"
    trace.write_bytes(f"{header}\n0.0,1.5,0.25\r\n0.5,2.5,1.0\n".encode())
    assert native_bytes(spec, trace, tmp_path / "o.jsonl", False) == \
        python_bytes(spec, trace, False)


def test_the_cached_command_takes_only_the_plain_form(tmp_path, monkeypatch, capsys):
    """`cached_command` (how services.cli.main runs a replay compiled before without argparse)
    takes `replay SPEC TRACE --native --out F` with --only-fired, --quiet, --time-field C in
    any order: the compiling path's bytes, its progress line. Any other spelling, a spec not
    compiled yet or unreadable is left to argparse (None); so is a run the tier cannot take,
    and that one is not tried again in this process."""
    import re

    from services.lola import native

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    path = tmp_path / "s.lola"
    path.write_text("input Double a\noutput Double b = b[-1|0.0] + a[0]\n"
                    "trigger t when b[0] > 2.0 with {v_b = b[0]}\n")
    trace = tmp_path / "t.csv"
    trace.write_text("time,a\n0.0,1.5\n0.5,0.25\n1.0,1e-7\n")
    s, t, o = str(path), str(trace), str(tmp_path / "o.jsonl")
    assert native.cached_command([s, t, "--native", "--out", o], False) is None  # not yet
    spec = compile_spec(path.read_text(), s)
    replay_native(spec, trace, tmp_path / "first.jsonl")
    for argv, fired in (([s, t, "--native", "--out", o], False),
                        (["--quiet", "--out", o, s, "--native", t, "--only-fired"], True),
                        ([s, "--time-field", "time", t, "--out", o, "--native", "--quiet"],
                         False)):
        Path(o).unlink(missing_ok=True)
        assert native.cached_command(argv, False) == 0, argv
        assert Path(o).read_text() == python_bytes(spec, trace, fired), argv
    err = capsys.readouterr().err
    assert re.fullmatch(r"replayed 3 instants in \d+\.\d\d s \([\d,]+ instants/s\)\n", err)
    for argv in ([s, t, "--native", f"--out={o}"], [s, t, "--native", "--out", o, "--strict"],
                 [s, t, "--nat", "--out", o], [s, t, "--native", "--out", o, "--only"],
                 [s, t, "--native"], [s, t, t, "--native", "--out", o],
                 [s, t, "--native", "--out", "-o"], [s, t, "--native", "--out", o, "-h"],
                 [s, "-", "--native", "--out", o], [s, t, "--native", "--out"],
                 [str(tmp_path / "missing.lola"), t, "--native", "--out", o]):
        assert native.cached_command(argv, False) is None, argv
    bad = tmp_path / "bad.csv"
    bad.write_text("time,a\n0.0,1.5\n0.5,oops\n")
    assert native.cached_command([s, str(bad), "--native", "--out", o], False) is None
    bad.write_text(trace.read_text())  # readable now, but this process does not try again
    assert native.cached_command([s, str(bad), "--native", "--out", o], False) is None
    assert native.cached_command([s, str(bad), "--native", "--out", o, "--only-fired",
                                  "--quiet"], False) == 0  # another run: tried


@functools.cache
def _printer():
    """The compiled unit of the first shape, with the shortest-digits printer's entry typed."""
    import ctypes

    from services.lola.native.build import load

    lib, _so = load(native_source(spec_of(SHAPES[0]))[0])
    lib.argus_shortest.restype = ctypes.c_int
    lib.argus_shortest.argtypes = [ctypes.c_double, ctypes.c_char_p, ctypes.c_int]
    return lib


def _printer_misses(lib, xs) -> tuple[list, int]:
    """(x, style, printed, wanted) wherever the printer differs from repr (style 0) or orjson
    (style 1), and how many finite xs it left to CPython (argus_shortest 0)."""
    import ctypes
    import struct

    import orjson

    buf = ctypes.create_string_buffer(64)
    bad, left = [], 0
    for x in xs:
        if x != x or x in (float("inf"), float("-inf")):
            continue
        for style, want in ((0, repr(x)), (1, orjson.dumps(x).decode())):
            k = lib.argus_shortest(x, buf, style)
            if k == 0:
                left += 1
            elif buf.raw[:k].decode() != want:
                bad.append((struct.pack("<d", x).hex(), style, buf.raw[:k], want))
            k = lib.argus_repr(x, buf, style)  # as the writer calls it (CPython where left)
            if buf.raw[:k].decode() != want:
                bad.append((struct.pack("<d", x).hex(), style, buf.raw[:k], want, "writer"))
    return bad, left


def test_the_float_printer_writes_what_repr_and_orjson_write():
    """The unit's own shortest-digits printer against repr and orjson over the whole range of
    doubles, with no value left to CPython: random bit patterns, subnormals, every decade from
    1e-324 to 1e308, powers of ten and of two and their neighbours (the old 1e-11 and 1e16
    edges among them), short decimals and sums of them, integers beyond 2^53 (the exact
    quotient path), values halfway between two shortest candidates (the even one wins)."""
    import numpy as np

    lib = _printer()
    rng = np.random.default_rng(18)
    n = 25_000
    halfway = [(2 * int(m) + 1) / 4 for m in rng.integers(2 ** 49, 2 ** 51, 2000)] + \
        [(2 * int(m) + 1) / 2 for m in rng.integers(2 ** 50, 2 ** 52, 2000)]
    xs = np.concatenate([
        rng.integers(0, 2 ** 64, n, dtype=np.uint64).view(np.float64),
        rng.integers(1, 2 ** 52, n // 5, dtype=np.uint64).view(np.float64),  # subnormals
        10.0 ** rng.uniform(-324, 308.2, n) * rng.choice([-1.0, 1.0], n),
        10.0 ** rng.uniform(-5, 17, n) * rng.choice([-1.0, 1.0], n),
        np.round(rng.uniform(-200, 200, n), 5),
        np.round(rng.uniform(-200, 200, n), 4) * 9.81 + np.round(rng.uniform(0, 1, n), 3),
        rng.integers(-10 ** 15, 10 ** 15, n).astype(np.float64),
        rng.integers(-2 ** 63, 2 ** 63 - 1, n // 5).astype(np.float64),
        [float(int(m) * 5 ** k) for k in range(1, 24) for m in rng.integers(1, 2 ** 20, 40)],
        [s * 2.0 ** k * (1 + j * 2.0 ** -52) for k in range(-1074, 1024) for s in (1, -1)
         for j in (0, 1, -1) if not (k == -1074 and j == -1)],
        [np.nextafter(10.0 ** k, d) for k in range(-323, 309) for d in (0.0, np.inf)],
        [10.0 ** k for k in range(-323, 309)], halfway,
        [0.0, -0.0, 1e-4, 1e16, 1e-11, 1e-12, 0.1, 0.2, 0.3, 1 / 3, 9007199254740993.0,
         5e-324, 1.7976931348623157e308, 2.2250738585072014e-308, 2.225073858507201e-308],
    ]).tolist()
    bad, left = _printer_misses(lib, xs)
    assert not bad, bad[:5]
    assert left == 0


@settings(max_examples=400, deadline=None)
@given(x=st.floats(allow_nan=False, allow_infinity=False)
       | st.integers(0, 2 ** 64 - 1).map(lambda b: __import__("struct").unpack(
           "<d", b.to_bytes(8, "little"))[0]))
def test_the_float_printer_matches_repr_on_any_double(x):
    """hypothesis' doubles (its edges: subnormals, extremes, signed zeros) and raw bit
    patterns: the printer's text is repr's and orjson's, never left to CPython."""
    bad, left = _printer_misses(_printer(), [x])
    assert not bad and left == 0, (bad, left)


def test_the_printers_constants_are_exact():
    """fast_repr's magic constants and power table, checked against exact arithmetic: the
    decimal exponent k of every double's binary exponent q (and of 3/4 2^q, the gap below a
    power of two), and each 10^e to 126 bits (exact where it is an integer, else rounded up by
    less than one)."""
    from fractions import Fraction

    from services.lola.native.cgen import (
        G10_EMAX,
        G10_EMIN,
        LOG10_2,
        LOG10_3Q,
        pow10_entry,
    )

    def floor_log10(f: Fraction) -> int:
        k = len(str(f.numerator)) - len(str(f.denominator))
        while Fraction(10) ** k > f:
            k -= 1
        while Fraction(10) ** (k + 1) <= f:
            k += 1
        return k

    mul, shift = LOG10_2
    ks = set()
    for q in range(-1074, 972):
        k = (q * mul) >> shift
        assert k == floor_log10(Fraction(2) ** q), q
        k3 = (q * mul - LOG10_3Q) >> shift
        assert k3 == floor_log10(Fraction(3, 4) * Fraction(2) ** q), q
        ks |= {k, k3}
    assert {-k for k in ks} <= set(range(G10_EMIN, G10_EMAX + 1))
    for e in range(G10_EMIN, G10_EMAX + 1):
        g, lg, exact = pow10_entry(e)
        assert Fraction(2) ** lg <= Fraction(10) ** e < Fraction(2) ** (lg + 1)
        true = Fraction(10) ** e * Fraction(2) ** (125 - lg)
        assert (g == true) if exact else (g - 1 < true < g), e
        assert 2 ** 125 <= g < 2 ** 126


def test_the_fixed_point_printer_writes_what_format_writes():
    """Trigger messages' `{v:.Nf}`: the unit's exact integer rounding (|x| < 1e9, N <= 9) and
    snprintf elsewhere against Python's format(x, ".Nf"): random bit patterns, short decimals
    and their neighbours, exact binary ties (half to even), values that round to (minus) zero,
    the edges of the range."""
    import ctypes
    import struct

    import numpy as np

    from services.lola.native.build import load

    lib, _so = load(native_source(spec_of(SHAPES[0]))[0])
    rng = np.random.default_rng(1818)
    n = 10_000
    short = np.round(rng.uniform(-2000, 2000, n), 3)
    xs = np.concatenate([
        rng.integers(0, 2 ** 63, n, dtype=np.uint64).view(np.float64),
        10.0 ** rng.uniform(-12, 12, n) * rng.choice([-1.0, 1.0], n),
        short, np.nextafter(short, np.inf), np.nextafter(short, -np.inf),
        rng.integers(-2 ** 20, 2 ** 20, n) / 2.0 ** rng.integers(1, 12, n),  # binary ties
        [0.0, -0.0, 0.05, -0.05, 0.04, -0.04, 0.5, 1.5, 2.5, -2.5, 5e-324, -5e-324,
         999999999.9999999, 1e9, -1e9, np.nextafter(1e9, 0.0), 1e300, 123456789.125],
    ])
    buf = ctypes.create_string_buffer(400)
    bad = []
    for x in xs.tolist():
        if x != x or x in (float("inf"), float("-inf")):
            continue
        for prec in (0, 1, 2, 3, 6, 9, 12):
            k = lib.argus_fixed(x, prec, buf)
            want = format(x, f".{prec}f")
            if buf.raw[:k].decode() != want:
                bad.append((struct.pack("<d", x).hex(), prec, buf.raw[:k], want))
    assert not bad, bad[:5]


def test_times_spelled_every_way_give_the_same_bytes(tmp_path):
    """An event instant's time is written from its cell's own digits when they are repr's
    (a plain decimal of at most 15 significant digits, zeros trimmed), else by the printer:
    leading and trailing zeros, 15 to 17 significant digits, exponent forms, times below 1e-4,
    negative times and zeros: 60 seeded traces, each cell taken by the tier (no fallback)."""
    import random

    path = tmp_path / "t.lola"
    path.write_text("input Double x\noutput Double y = x[0] + 1.0\n")
    spec = spec_of(path)
    rng = random.Random(1818)

    def spell(v: float) -> str:
        plain = [f"{v:.{d}f}" for d in range(1, 13)] + [f"{v:.17f}"]
        s = rng.choice([repr(v), f"{v:e}", f"{v:.15e}", f"{v:.16g}", f"{v:.17g}", *plain])
        if rng.random() < 0.3 and "e" not in s and "." in s:
            s = s + "0" * rng.randint(1, 3)
        if rng.random() < 0.3 and s[0].isdigit():
            s = "0" * rng.randint(1, 2) + s
        return s if any(c in s for c in ".eE") else s + ".0"

    for _ in range(60):
        vals = (rng.choice([0.0, -0.0, 1e-4, 0.0001234, 9.9999e-5, rng.uniform(-3, 3),
                            10 ** rng.uniform(-7, 15), round(rng.uniform(0, 1e5), 2)])
                for _ in range(rng.randint(1, 15)))
        times = sorted((spell(v) for v in vals), key=float)  # rounding may reorder them
        lines = ["time,x"] + [f"{t},{rng.uniform(-5, 5):.5f}" for t in times]
        trace = tmp_path / "s.csv"
        trace.write_text("\n".join(lines) + "\n")
        assert native_bytes(spec, trace, tmp_path / "n.jsonl", False) == \
            python_bytes(spec, trace, False), "\n".join(lines)
