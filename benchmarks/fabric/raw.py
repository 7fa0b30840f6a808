"""The raw Zenoh hop the fabric is measured against: the same two processes and the same
network as `latency` (this process puts a position sample; another process answers with a
put this process receives), but the other process is a bare zenoh echo — no decoding, no
monitor, no encoding: it puts the payload back from the subscriber callback.

    python -m benchmarks.fabric.raw echo          # the echo process (started by raw_latency)
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import zenoh

from services.common import codec, keys
from services.common.config import open_session, settings_from_env

from .harness import VEHICLE, load, network, pace, position, summarize

ECHO_VEHICLE = f"{VEHICLE}-echo"


def echo_main() -> None:
    """Subscribe to the benchmark's position key, put each payload back on the echo key."""
    import os

    session = open_session(settings_from_env(dict(os.environ)))
    pub = session.declare_publisher(keys.telemetry(ECHO_VEHICLE, "position"),
                                    congestion_control=zenoh.CongestionControl.BLOCK,
                                    express=True)

    def on_sample(sample: zenoh.Sample) -> None:
        pub.put(sample.payload.to_bytes(), encoding=sample.encoding)

    sub = session.declare_subscriber(keys.telemetry(VEHICLE, "position"), on_sample)
    print("ready", flush=True)
    sys.stdin.read()  # until the benchmark closes our stdin
    sub.undeclare()
    session.close()


class RawHop:
    """This process's end: the position publisher and the echo's subscriber (pace() API)."""

    def __init__(self, env: dict[str, str]) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "benchmarks.fabric.raw", "echo"],
                                     env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True)
        assert self.proc.stdout is not None
        if "ready" not in self.proc.stdout.readline():
            raise RuntimeError("the echo process did not start")
        self.session = open_session(settings_from_env(env))
        self.received: list[tuple[float, float]] = []
        self._lock = threading.Lock()
        self._sub = self.session.declare_subscriber(keys.telemetry(ECHO_VEHICLE, "position"),
                                                    self._on_echo)
        self._pub = self.session.declare_publisher(
            keys.telemetry(VEHICLE, "position"),
            congestion_control=zenoh.CongestionControl.BLOCK, express=True)

    def _on_echo(self, sample: zenoh.Sample) -> None:
        now = time.perf_counter()
        self.received.append((now, sample.payload.to_bytes()))

    def send(self, i: int, t: float) -> float:
        data, enc = codec.encode("position", position(t, i), check=False)
        now = time.perf_counter()
        self._pub.put(data, encoding=enc)
        return now

    def warm_up(self, timeout: float = 30.0) -> None:
        """Until an echo comes back (routes and the echo's subscription are in place)."""
        deadline = time.monotonic() + timeout
        while not self.received:
            if time.monotonic() > deadline:
                raise RuntimeError("no echo within 30 s")
            self.send(0, -1.0)
            time.sleep(0.1)
        time.sleep(0.3)
        self.received.clear()

    def close(self) -> None:
        self._sub.undeclare()
        self._pub.undeclare()
        self.session.close()
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def raw_latency(mode: str, seconds: float, hz: float = 1000.0):
    """put -> echo received at `hz` for `seconds` on a fresh network: the Summary, printed."""
    with network(mode) as env:
        hop = RawHop(env)
        try:
            hop.warm_up()
            n = int(seconds * hz)
            warm = min(500, n // 5)
            sent = pace(hz, n, hop)
            deadline = time.monotonic() + 10
            while len(hop.received) < n and time.monotonic() < deadline:
                time.sleep(0.05)
            lat = []
            for recv, data in hop.received:
                i = round(codec.unpack(data)["time"] * hz)
                if warm <= i < n:
                    lat.append(recv - sent[i])
            s = summarize(lat)
            print(f"raw hop  {mode:<6} put -> echo @ {hz:.0f} Hz: {s}  (echoes "
                  f"{len(hop.received)}/{n}; {load()})", flush=True)
            return s
        finally:
            hop.close()


if __name__ == "__main__":
    if sys.argv[1:] == ["echo"]:
        echo_main()
    else:
        raise SystemExit(__doc__)
