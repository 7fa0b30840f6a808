"""Real fabric for the benchmarks: `argus monitor` processes on a private mesh (peer mode) or
behind a real zenohd router (client mode), specs put into the registry, telemetry paced by
source time, outputs timed with one monotonic clock in this process."""

from __future__ import annotations

import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from services.common import codec, keys
from services.common.config import open_session, settings_from_env
from services.monitor import client
from tests.support import free_port, mesh_env, zenohd_path, zenohd_router

VEHICLE = "v1"

COUNTER = """\
-- one instant per position sample: altitude, a running count, a bound check
input Double alt from telemetry position.rel_alt
output Double height = alt[0]
output Int count = count[-1|0] + 1
output Bool ok = alt[0] < 120.0
"""


def position(t: float, i: int) -> dict[str, Any]:
    return {"time": t, "lat": 40.4, "lon": -3.7, "alt": 600.0, "rel_alt": float(i % 100),
            "north": 0.0, "east": 0.0, "down": 0.0}


@contextlib.contextmanager
def network(mode: str) -> Iterator[dict[str, str]]:
    """Environment of a fresh fabric: 'peer' (loopback mesh) or 'router' (zenohd, clients)."""
    if mode == "peer":
        yield mesh_env(free_port())
        return
    if zenohd_path() is None:
        raise SystemExit("zenohd not found (PATH or ~/.cargo/bin)")
    with zenohd_router() as endpoint:
        yield mesh_env(free_port(), ARGUS_ZENOH_MODE="client", ARGUS_ZENOH_CONNECT=endpoint)


class Fabric:
    """One monitor worker process and this process's session on the same network."""

    def __init__(self, env: dict[str, str], *worker_args: str, workers: int = 1, prefix: str = "bench") -> None:
        self.env = env
        self.tmp = tempfile.TemporaryDirectory(prefix="argus-bench-")
        self.workers: dict[str, subprocess.Popen] = {}
        for k in range(1, workers + 1):
            wid = f"{prefix}-w{k}"
            proc = subprocess.Popen(
                [sys.executable, "-m", "services.cli", "monitor", "--id", wid,
                 "--state", str(Path(self.tmp.name) / f"state-{wid}"), *worker_args],
                env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
            )
            assert proc.stdout is not None
            line = proc.stdout.readline()
            if "ready" not in line:
                raise RuntimeError(f"worker {wid} did not start: {line!r}")
            self.workers[wid] = proc
        self.first = f"{prefix}-w1"
        self.worker = self.workers[self.first]
        self.session = open_session(settings_from_env(env))
        self._received: dict[str, list[tuple[float, float, int, str | None]]] = {}
        self._raw: list[tuple[float, bytes]] = []  # (arrival, payload), decoded when read
        self._lock = threading.Lock()
        self._sub = self.session.declare_subscriber(keys.monitor_all(VEHICLE), self._on_output)
        self._pub = self.session.declare_publisher(
            keys.telemetry(VEHICLE, "position"), congestion_control=zenoh.CongestionControl.BLOCK, express=True
        )
        self._wait(lambda: client.holders(self.session, timeout=0.5), "the worker")

    def _on_output(self, sample: zenoh.Sample) -> None:
        # zenoh thread: the arrival time and the bytes, nothing more (as raw.py's echo does).
        # Decoding here made this process the slowest party at 10 x 1 kHz: the worker's
        # publishers BLOCK on a slow subscriber, so the bench throttled what it measured.
        self._raw.append((time.perf_counter(), sample.payload.to_bytes()))

    @property
    def received(self) -> dict[str, list[tuple[float, float, int, str | None]]]:
        """spec -> [(arrival, source time, seq, worker id)], decoding what arrived since the
        last read."""
        with self._lock:
            raw = self._raw
            n = len(raw)
            for now, data in raw[:n]:
                msg = codec.unpack(data)
                self._received.setdefault(msg["spec"], []).append(
                    (now, msg["time"], msg["seq"], msg.get("worker")))
            del raw[:n]
        return self._received

    @staticmethod
    def _wait(pred: Any, what: str, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > deadline:
                raise RuntimeError(f"timed out waiting for {what}")
            time.sleep(0.02)

    def cpu(self, wid: str | None = None) -> float:
        """CPU seconds (user + system) the worker process has used so far: steadier than
        wall-clock latency on a loaded host."""
        return process_cpu(self.workers[wid or self.first].pid)

    def status(self, wid: str | None = None) -> dict[str, Any]:
        return client.workers_status(self.session, timeout=1.0).get(wid or self.first, {})

    def owner(self, spec: str) -> str | None:
        for wid, st in client.workers_status(self.session, timeout=1.0).items():
            if st.get("info", {}).get("specs", {}).get(spec, {}).get("state") == "running":
                return wid
        return None

    def load(self, names: list[str], source: str = COUNTER, wait: bool = True) -> float:
        """Put specs into the registry; returns the perf_counter time of the first put."""
        t0 = time.perf_counter()
        for name in names:
            entry, _ = client.make_entry(name, source, f"{name}.lola", VEHICLE, "any", None)
            if wait:
                client.put_until_held(self.session, entry)
            else:
                client.put(self.session, entry)
        if wait:
            def running() -> bool:
                specs = self.status().get("info", {}).get("specs", {})
                return all(specs.get(n, {}).get("state") == "running" for n in names)

            def running_anywhere() -> bool:
                return all(self.owner(n) for n in names)

            self._wait(running if len(self.workers) == 1 else running_anywhere, f"{len(names)} specs running")
            time.sleep(0.3)  # let the worker's subscriptions reach this session
        return t0

    def send(self, i: int, t: float) -> float:
        data, enc = codec.encode("position", position(t, i), check=False)
        now = time.perf_counter()
        self._pub.put(data, encoding=enc)
        return now

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._sub.undeclare()
            self._pub.undeclare()
        self.session.close()
        for proc in self.workers.values():
            if proc.poll() is None:
                proc.terminate()
        for proc in self.workers.values():
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self.tmp.cleanup()


def process_cpu(pid: int) -> float:
    """user + system CPU seconds of a live process (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def load() -> str:
    """The host's 1-minute load average, for every printed figure."""
    return f"load {os.getloadavg()[0]:.1f}"


def pace(hz: float, n: int, fabric: Fabric, t_base: float = 0.0) -> list[float]:
    """Send n samples at hz (source time = t_base + i/hz); returns the send times."""
    period = 1.0 / hz
    sent = []
    start = time.perf_counter()
    for i in range(n):
        # sleep, never spin: a spinning thread holds the GIL the receive callback needs
        delay = start + i * period - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        sent.append(fabric.send(i, t_base + i * period))
    return sent


@dataclass
class Summary:
    n: int
    p50: float
    p99: float
    max: float

    def __str__(self) -> str:
        return f"n={self.n} p50={self.p50 * 1e3:.3f} ms p99={self.p99 * 1e3:.3f} ms max={self.max * 1e3:.3f} ms"


def summarize(latencies: list[float]) -> Summary:
    xs = sorted(latencies)
    q = statistics.quantiles(xs, n=100, method="inclusive")
    return Summary(len(xs), q[49], q[98], xs[-1])
