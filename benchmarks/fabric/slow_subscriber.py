"""What one slow subscriber does to a publisher that serves others too (issue 18, the fabric).

The monitor worker publishes every spec's outputs from one dispatcher thread through
publishers declared `express=True, congestion_control=BLOCK` (`services/monitor/worker.py`):
when one subscriber cannot keep up, a put towards it waits, and so does every put after it,
for every spec. This measures that mechanism with raw Zenoh and real processes, without the
worker: this process puts samples alternately on a FAST key and a SLOW key at `--hz` from one
thread, each stamped with its due time; a fast subscriber process stamps what it receives
on the FAST key; a slow subscriber
process sleeps `--slow-ms` in its callback for each SLOW sample (a consumer that cannot keep
up). Three rounds: no slow subscriber, slow subscriber with the SLOW publisher on BLOCK, and
on DROP. Printed per round: FAST samples received and their latency (due time → callback,
one host clock), the rate the putting thread achieved, SLOW samples received (the slow
subscriber stops sleeping at the end and takes what is still queued: under BLOCK nothing is
lost, under DROP what the publisher shed is missing). A fourth round puts both keys through
the worker's outbox (services/monitor/outbox.py: bounded per-publisher queues, one sender
thread, BLOCK): the putting thread never waits, and what exceeds the bound is shed, counted
per key (printed).

    python -m benchmarks.fabric.slow_subscriber [--seconds 5] [--hz 1000] [--slow-ms 20]
                                                [--bytes 256]

A benchmark, not a test: no assert on speed.
"""

from __future__ import annotations

import argparse
import os
import struct
import subprocess
import sys
import threading
import time
from typing import Any

import zenoh

from services.common import keys
from services.common.config import open_session, settings_from_env

from .harness import VEHICLE, network, summarize

FAST = keys.telemetry(f"{VEHICLE}-fast", "position")
SLOW = keys.telemetry(f"{VEHICLE}-slow", "position")


def subscriber_main(which: str, slow_ms: float) -> None:
    """Subscribe to FAST (stamp each arrival) or SLOW (sleep in the callback); when stdin
    closes, stop sleeping, take what is still queued until 1 s passes without a sample, and
    print the stamps (one line per sample received)."""
    session = open_session(settings_from_env(dict(os.environ)))
    got: list[tuple[int, int]] = []
    draining = threading.Event()

    def on_fast(sample: zenoh.Sample) -> None:
        got.append((struct.unpack("<q", sample.payload.to_bytes()[:8])[0], time.time_ns()))

    def on_slow(sample: zenoh.Sample) -> None:
        got.append((0, 0))
        if not draining.is_set():
            time.sleep(slow_ms / 1000)

    sub = session.declare_subscriber(FAST if which == "fast" else SLOW,
                                     on_fast if which == "fast" else on_slow)
    print("ready", flush=True)
    sys.stdin.read()
    draining.set()
    seen = -1
    while seen != len(got):
        seen = len(got)
        time.sleep(1.0)
    sub.undeclare()
    for sent, arrived in got:
        print(f"{sent} {arrived}")
    session.close()


def start(which: str, env: dict[str, str], slow_ms: float) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks.fabric.slow_subscriber", "--sub",
                             which, "--slow-ms", str(slow_ms)], env=env, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    if proc.stdout.readline().strip() != "ready":
        raise SystemExit(f"{which} subscriber did not start")
    return proc


def finish(proc: subprocess.Popen) -> list[tuple[int, int]]:
    out, _ = proc.communicate(timeout=600)
    return [(int(a), int(b)) for a, b in (ln.split() for ln in out.splitlines() if ln)]


def one_round(env: dict[str, str], label: str, slow: str | None, seconds: float, hz: float,
              slow_ms: float, size: int) -> None:
    session = open_session(settings_from_env(dict(env)))
    outbox = None
    if slow == "outbox":
        from services.monitor.outbox import Outbox

        outbox = Outbox(lambda key: session.declare_publisher(
            key, congestion_control=zenoh.CongestionControl.BLOCK))
        fast_pub: Any = outbox.publisher(FAST)
        slow_pub: Any = outbox.publisher(SLOW)
    else:
        fast_pub = session.declare_publisher(FAST, express=True,
                                             congestion_control=zenoh.CongestionControl.BLOCK)
        cc = zenoh.CongestionControl.DROP if slow == "drop" else zenoh.CongestionControl.BLOCK
        slow_pub = session.declare_publisher(SLOW, express=True, congestion_control=cc)
    fast = start("fast", env, slow_ms)
    slower = start("slow", env, slow_ms) if slow else None
    time.sleep(1.0)  # discovery (peers on loopback)
    n = int(seconds * hz)
    stalls = 0
    t0, epoch0 = time.perf_counter(), time.time_ns()
    for i in range(n):
        due = t0 + i / hz
        while (now := time.perf_counter()) < due:
            time.sleep(min(due - now, 0.0005))
        # stamped with its due time, as a sensor sample is: a stalled put shows as latency
        stamp = struct.pack("<q", epoch0 + int(i * 1e9 / hz)) + bytes(size - 8)
        fast_pub.put(stamp)
        before = time.perf_counter()
        slow_pub.put(stamp)
        if time.perf_counter() - before > 0.002:
            stalls += 1
    elapsed = time.perf_counter() - t0
    shed = ""
    if outbox is not None:
        info = outbox.info()
        shed = (f"; outbox shed {info['shed']} (SLOW {info['shed_by_key'].get(SLOW, 0)}, "
                f"FAST {info['shed_by_key'].get(FAST, 0)})")
    time.sleep(2.0)  # let what is in flight arrive
    got = finish(fast)
    slow_got = len(finish(slower)) if slower else 0
    if outbox is not None:  # what the sender had handed to Zenoh when the slow one stopped
        shed += f"; SLOW put by the sender {slow_pub.sent}, still queued {slow_pub.queued}"
    lat = [(b - a) / 1e6 for a, b in got]
    line = (f"{label:<34} FAST {len(got):>6}/{n} received"
            + (f", latency ms p50 {summarize(lat).p50:.2f} p99 {summarize(lat).p99:.2f} "
               f"max {max(lat):.1f}" if len(lat) > 2 else "")
            + f"; puts at {n / elapsed:,.0f}/s (target {hz:,.0f}), SLOW puts > 2 ms: {stalls}"
            + (f"; SLOW received {slow_got}/{n}" if slow else "") + shed)
    print(line, flush=True)
    if outbox is not None:
        outbox.close()
    else:
        slow_pub.undeclare()
        fast_pub.undeclare()
    session.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--hz", type=float, default=1000.0, help="samples per second on each key")
    ap.add_argument("--slow-ms", type=float, default=20.0, help="the slow callback's sleep")
    ap.add_argument("--bytes", type=int, default=256, help="payload size (>= 8): the "
                    "socket buffers between the processes hold a few MB before a put waits")
    ap.add_argument("--sub", choices=["fast", "slow"], help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.sub:
        subscriber_main(a.sub, a.slow_ms)
        return 0
    print(f"load average {os.getloadavg()[0]:.1f}; {a.seconds:g} s at {a.hz:g} Hz per key, "
          f"{a.bytes} B payloads, slow callback {a.slow_ms:g} ms (it takes "
          f"{1000 / a.slow_ms:.0f} samples/s)")
    for label, slow in (("no slow subscriber", None), ("slow subscriber, SLOW on BLOCK", "block"),
                        ("slow subscriber, SLOW on DROP", "drop"),
                        ("slow subscriber, both via outbox", "outbox")):
        with network("peer") as env:
            one_round(env, label, slow, a.seconds, a.hz, a.slow_ms, max(8, a.bytes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
