"""Soak: W monitor workers x N specs x H Hz telemetry for M minutes (issue 13). Not a test:
it prints what it measured and a verdict against the targets:

  inputs lost and counted = 0 with the recommended configuration (below),
  inputs lost and *not* counted = 0 always,
  worker RSS growth < 5 MB from the end of the warm-up to the end.

The feeder is this process: a sequenced publisher (services/common/sequence.py) at H Hz of
source time, so every gap a worker sees is counted in `lost_inputs`. "Uncounted" is, per
spec, the inputs it should have stepped (from its first one to the last one sent) minus those
it stepped and those its worker counted lost or dropped.

Recommended configuration (what --congestion block runs): publishers of telemetry with
CongestionControl.BLOCK (ARGUS_PUBLISH_CONGESTION=block for the bridge; zenoh's default DROP
discards samples when a transmit queue is full), reliable transport (zenoh's default), the
worker's default inbox (8192 samples per vehicle).

  python -m benchmarks.soak.run [--minutes 10] [--hz 200] [--workers 3] [--specs 20]
                                [--congestion block|drop] [--mode peer|router]
"""

from __future__ import annotations

import argparse
import collections
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import psutil
import zenoh

from services.common import codec, keys, sequence
from services.common.config import open_session, settings_from_env
from services.monitor import client

from ..fabric.harness import COUNTER, VEHICLE, network, position


def start_workers(env: dict[str, str], n: int, root: Path, log_dir: Path | None = None) -> dict[str, subprocess.Popen]:
    procs = {}
    for k in range(1, n + 1):
        wid = f"soak-w{k}"
        err: Any = subprocess.DEVNULL
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
            err = open(log_dir / f"{wid}.log", "w")  # the child holds it
        proc = subprocess.Popen(
            [sys.executable, "-m", "services.cli", "monitor", "--id", wid, "--state", str(root / wid)],
            env=env, stdout=subprocess.PIPE, stderr=err, text=True,
        )
        assert proc.stdout is not None
        if "ready" not in proc.stdout.readline():
            raise SystemExit(f"worker {wid} did not start")
        procs[wid] = proc
    return procs


def rss_mb(procs: dict[str, subprocess.Popen]) -> dict[str, float]:
    return {wid: psutil.Process(p.pid).memory_info().rss / 2**20 for wid, p in procs.items()}


def cpu_s(procs: dict[str, subprocess.Popen]) -> dict[str, float]:
    """User + system CPU seconds of each worker so far (what a change costs, on a shared host)."""
    out = {}
    for wid, p in procs.items():
        t = psutil.Process(p.pid).cpu_times()
        out[wid] = t.user + t.system
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--hz", type=float, default=200.0)
    ap.add_argument("--workers", type=int, default=3)
    ap.add_argument("--specs", type=int, default=20)
    ap.add_argument("--congestion", choices=["block", "drop"], default="block")
    ap.add_argument("--mode", choices=["peer", "router"], default="peer")
    ap.add_argument("--warmup", type=float, default=60.0, help="seconds before the first RSS reading")
    ap.add_argument("--log-dir", type=Path, help="write each worker's log to DIR/<id>.log")
    ap.add_argument("--memtrace", type=float, default=0.0,
                    help="every N s each worker logs its heap figures and top allocation growth "
                         "(ARGUS_MEMTRACE, services/monitor/memtrace.py; needs --log-dir)")
    ap.add_argument("--zenoh-shm", action="store_true",
                    help="turn zenoh's shared memory on (ARGUS_ZENOH_SHM=1; off by default, services/common/config.py)")
    ap.add_argument("--memtrace-frames", type=int, default=1,
                    help="tracemalloc depth; 0 = heap figures only (no tracemalloc, no slowdown)")
    args = ap.parse_args()

    with network(args.mode) as env, tempfile.TemporaryDirectory(prefix="argus-soak-") as tmp:
        if args.zenoh_shm:
            env = {**env, "ARGUS_ZENOH_SHM": "1"}
        if args.memtrace > 0:
            env = {**env, "ARGUS_MEMTRACE": str(args.memtrace), "ARGUS_MEMTRACE_FRAMES": str(args.memtrace_frames)}
        procs = start_workers(env, args.workers, Path(tmp), args.log_dir)
        session = open_session(settings_from_env(env))
        outputs: dict[str, int] = collections.Counter()
        first: dict[str, int] = {}
        seq_gaps: dict[str, int] = collections.Counter()
        last_seq: dict[str, int] = {}
        lock = threading.Lock()

        def on_output(sample: zenoh.Sample) -> None:
            _, out = codec.decode(sample.payload.to_bytes(), str(sample.encoding))
            name = out["spec"]
            with lock:
                outputs[name] += 1
                first.setdefault(name, round(out["time"] * args.hz))
                s = out["seq"]
                if name in last_seq and s != last_seq[name] + 1:
                    seq_gaps[name] += 1
                last_seq[name] = s

        sub = session.declare_subscriber(keys.monitor_all(VEHICLE), on_output)
        names = [f"soak{i:02d}" for i in range(args.specs)]
        for name in names:
            entry, _ = client.make_entry(name, COUNTER, f"{name}.lola", VEHICLE, "any", None)
            if client.put_until_held(session, entry, timeout=20) is None:
                raise SystemExit(f"{name}: no holder took it")
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            running = {n for st in client.workers_status(session).values()
                       for n, i in (st.get("info") or {}).get("specs", {}).items() if i.get("state") == "running"}
            if running >= set(names):
                break
            time.sleep(0.5)
        cc = zenoh.CongestionControl.BLOCK if args.congestion == "block" else zenoh.CongestionControl.DROP
        key = keys.telemetry(VEHICLE, "position")
        pub = session.declare_publisher(key, congestion_control=cc)
        seq = sequence.Sequencer()
        total = int(args.minutes * 60 * args.hz)
        print(f"soak: {args.workers} workers x {args.specs} specs x {args.hz:g} Hz x {args.minutes:g} min "
              f"({total} samples), {args.mode}, congestion {args.congestion}, zenoh shm {'on' if args.zenoh_shm else 'off'}", flush=True)
        rss_start: dict[str, float] = {}
        period = 1.0 / args.hz
        t0 = time.monotonic()
        late = 0
        for i in range(total):
            data, enc = codec.encode("position", position(i * period, i), check=False)
            pub.put(data, encoding=enc, attachment=seq.attachment(key))
            if not rss_start and time.monotonic() - t0 > args.warmup:
                rss_start = rss_mb(procs)
            delay = t0 + (i + 1) * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.1:
                late += 1
            if i and i % int(60 * args.hz) == 0:
                with lock:
                    done = min(outputs.get(n, 0) for n in names)
                rss = " ".join(f"{v:.1f}" for v in rss_mb(procs).values())
                print(f"  {i / args.hz / 60:.0f} min: sent {i}, slowest spec {done} outputs, worker RSS {rss} MB",
                      flush=True)
        sent = total
        # let the workers drain what they queued (a loaded host makes them lag behind)
        deadline = time.monotonic() + 180
        previous = None
        while time.monotonic() < deadline:
            statuses = client.workers_status(session, timeout=2.0)
            arrivals = sorted((n, i.get("arrivals")) for st in statuses.values()
                              for n, i in (st.get("info") or {}).get("specs", {}).items())
            if all((st.get("info") or {}).get("queued", 1) == 0 for st in statuses.values()) and arrivals == previous:
                break
            previous = arrivals
            time.sleep(2.0)
        time.sleep(1.0)
        rss_end = rss_mb(procs)
        cpu_end = cpu_s(procs)
        statuses = client.workers_status(session, timeout=3.0)
        print(f"sent {sent} samples in {time.monotonic() - t0:.0f} s ({late} sent >100 ms late)")
        lost_counted = dropped = reordered = uncounted = 0
        for wid, st in sorted(statuses.items()):
            c = st["counters"]
            lost_counted += c.get("lost_inputs", 0)
            dropped += c.get("dropped", 0)
            reordered += c.get("reordered_inputs", 0)
            specs: dict[str, Any] = (st.get("info") or {}).get("specs", {})
            for name, info in specs.items():
                expected = sent - first.get(name, 0)
                miss = expected - info.get("arrivals", 0) - c.get("lost_inputs", 0) - c.get("dropped", 0)
                uncounted += max(0, miss)
            growth = rss_end.get(wid, 0) - rss_start.get(wid, rss_end.get(wid, 0))
            for e in st.get("last_errors") or []:
                print(f"    {wid} error: {e[:200]}")
            print(f"  {wid}: {len(specs)} specs, lost_inputs={c.get('lost_inputs', 0)} dropped={c.get('dropped', 0)} "
                  f"reordered={c.get('reordered_inputs', 0)} input_errors={c.get('input_errors', 0)} "
                  f"errors={c['errors']} shed={c.get('shed', 0)} rss {rss_start.get(wid, 0):.1f} -> {rss_end.get(wid, 0):.1f} MB "
                  f"({growth:+.2f} MB), cpu {cpu_end.get(wid, 0):.1f} s")
        # a worker that does not answer, or a spec no worker reports, stepped nothing we can
        # see: all of its inputs count as lost uncounted (a run whose router wedged after 20 s
        # once printed no worker line at all and PASS)
        silent = sorted(set(procs) - set(statuses))
        reported = {n for st in statuses.values() for n in (st.get("info") or {}).get("specs", {})}
        unreported = [n for n in names if n not in reported]
        uncounted += sum(sent - first.get(n, 0) for n in unreported)
        if silent or unreported:
            print(f"  no status from workers {silent}; specs no worker reports: {unreported}")
        with lock:
            out_missing = sum(max(0, sent - first.get(n, 0) - outputs[n]) for n in names)
            gaps = sum(seq_gaps.values())
        max_growth = max((rss_end[w] - rss_start.get(w, rss_end[w]) for w in rss_end), default=0.0)
        print(f"inputs lost (counted) = {lost_counted + dropped} (lost in transit {lost_counted}, dropped at a full inbox {dropped})")
        print(f"inputs lost (uncounted) = {uncounted}")
        print(f"outputs not received here = {out_missing}, output seq gaps = {gaps}, reordered = {reordered}")
        print(f"max worker RSS growth = {max_growth:+.2f} MB; host load average {os.getloadavg()[0]:.1f} at the end")
        ok = not silent and uncounted == 0 and max_growth < 5.0 and (args.congestion != "block" or lost_counted + dropped == 0)
        print(f"verdict: {'PASS' if ok else 'FAIL'} (targets: counted loss 0 with block, uncounted 0, RSS growth < 5 MB)")
        sub.undeclare()
        session.close()
        for p in procs.values():
            p.terminate()
        for p in procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


if __name__ == "__main__":
    main()
