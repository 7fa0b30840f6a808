"""Real monitor workers and a real telemetry source on a private loopback mesh, for tests
and benchmarks: workers are `argus monitor` processes, specs go through `argus spec load`."""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh

from services.common import codec, keys, sequence
from services.common.config import open_session, settings_from_env
from services.monitor import client

from ..support import Proc, argus_cmd, run, wait_until

VEHICLE = "v1"


def position(t: float, i: int) -> dict[str, Any]:
    return {"time": t, "lat": 40.4 + i * 1e-7, "lon": -3.7, "alt": 600.0 + i % 50, "rel_alt": float(i % 50),
            "north": i * 0.1, "east": 0.0, "down": -float(i % 50)}


def attitude(t: float, i: int) -> dict[str, Any]:
    return {"time": t, "roll": 0.2 * ((i % 20) - 10) / 10, "pitch": 0.01, "yaw": 1.0}


class Fleet:
    """Workers, spec files and one observer session of a test's mesh."""

    def __init__(self, env: dict[str, str], root: Path) -> None:
        # a 2.5 s link lease: on a host loaded far beyond its cores, processes stall for a
        # second and more, and a 1 s lease turns each stall into a dropped link (lost samples,
        # a fenced worker); failover after kill -9 does not wait for the lease (the link closes)
        self.env = {**env, "ARGUS_ZENOH_LEASE_MS": env.get("ARGUS_ZENOH_LEASE_MS", "2500")}
        env = self.env
        self.root = root
        self.workers: dict[str, Proc] = {}
        self.session = open_session(settings_from_env(env))
        self.samples: collections.deque = collections.deque()
        self._lock = threading.Lock()
        self._sub = self.session.declare_subscriber(f"argus/{VEHICLE}/**", self._on_sample)
        self._stop = threading.Event()
        self._feeds: list[threading.Thread] = []
        self.sent = 0

    # ---- observing -----------------------------------------------------------------------
    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if "/telemetry/" in key or sample.kind == zenoh.SampleKind.DELETE:
            return
        self.samples.append((key, sample.payload.to_bytes(), str(sample.encoding), time.monotonic()))

    def received(self, kind: str = "monitor", spec: str | None = None) -> list[dict[str, Any]]:
        """Decoded samples on argus/v1/<kind>/<spec or any>, in arrival order."""
        out = []
        for key, data, enc, _ in list(self.samples):
            parts = keys.parse(key)
            if parts["kind"] != kind or (spec is not None and parts["name"] != spec):
                continue
            out.append(codec.decode(data, enc)[1])
        return out

    def wait(self, pred: Callable[[], bool], timeout: float = 20.0, what: str = "condition") -> None:
        wait_until(pred, timeout, what, self.diagnostics)

    def diagnostics(self) -> str:
        counts = collections.Counter(k for k, *_ in list(self.samples))  # the zenoh thread appends
        head = f"sent {self.sent} telemetry samples; received {dict(counts)}"
        return "\n".join([head, *(f"== worker {wid}\n{p.diagnostics()}" for wid, p in self.workers.items())])

    # ---- workers ---------------------------------------------------------------------------
    def start_worker(self, wid: str, placement: str = "ground", *extra: str) -> Proc:
        proc = Proc(
            argus_cmd("monitor", "--id", wid, "--placement", placement, "--state", str(self.root / f"state-{wid}"), *extra),
            self.env,
        )
        self.workers[wid] = proc
        assert proc.wait_for(lambda out: any("ready" in line for line in out), timeout=30), proc.diagnostics()
        return proc

    def statuses(self) -> dict[str, dict[str, Any]]:
        return client.workers_status(self.session, timeout=1.0)

    def running(self) -> dict[str, list[str]]:
        """spec name -> ids of the workers that report it running."""
        out: dict[str, list[str]] = {}
        for wid, st in self.statuses().items():
            for name, info in (st.get("info") or {}).get("specs", {}).items():
                if info.get("state") == "running":
                    out.setdefault(name, []).append(wid)
        return out

    # ---- specs -----------------------------------------------------------------------------
    def spec_file(self, name: str, source: str) -> Path:
        path = self.root / f"{name}.lola"
        path.write_text(source)
        return path

    def argus(self, *args: str, timeout: float = 60.0):
        return run(argus_cmd(*args), self.env, timeout=timeout)

    def load(self, *paths: Path, placement: str = "any") -> None:
        out = self.argus("spec", "load", *map(str, paths), "--vehicle", VEHICLE, "--placement", placement)
        assert out.returncode == 0, out.stdout + out.stderr + self.diagnostics()

    # ---- telemetry -------------------------------------------------------------------------
    def start_telemetry(self, hz: float = 200.0, topic: str = "position") -> None:
        """Publish `position` (or `attitude`) at `hz` with source time = sample index / hz."""
        pub = self.session.declare_publisher(
            keys.telemetry(VEHICLE, topic), congestion_control=zenoh.CongestionControl.BLOCK
        )
        make = position if topic == "position" else attitude
        seq = sequence.Sequencer()  # per-key sequence numbers: the workers count what they lose
        key = keys.telemetry(VEHICLE, topic)

        def loop() -> None:
            period = 1.0 / hz
            t0 = time.monotonic()
            n = 0
            while not self._stop.is_set():
                data, enc = codec.encode(topic, make(n * period, n))
                pub.put(data, encoding=enc, attachment=seq.attachment(key))
                n += 1
                if topic == "position":
                    self.sent = n
                delay = t0 + n * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            pub.undeclare()

        th = threading.Thread(target=loop, daemon=True)
        th.start()
        self._feeds.append(th)

    def stop_telemetry(self) -> None:
        self._stop.set()
        for th in self._feeds:
            th.join(timeout=5)
        self._feeds.clear()
        self._stop = threading.Event()

    def close(self) -> None:
        self.stop_telemetry()
        for proc in self.workers.values():
            proc.stop()
        self._sub.undeclare()
        self.session.close()


def consecutive(outputs: list[dict[str, Any]]) -> bool:
    """Every (version) run of seq numbers goes 0/first, +1, +1 ... with no gap or repeat."""
    last: dict[int, int] = {}
    for o in outputs:
        v, s = o["version"], o["seq"]
        if v in last and s != last[v] + 1:
            return False
        last[v] = s
    return True


def gaps(outputs: list[dict[str, Any]], hz: float, sent: int) -> str:
    """What is wrong with the outputs of an event-clock spec fed by `start_telemetry(hz)`
    ('' when nothing): one per sample from the first one delivered to the last one sent, in
    order (source time encodes the sample index)."""
    idx = [round(o["time"] * hz) for o in outputs]
    if not idx:
        return "no outputs"
    if idx == list(range(idx[0], sent)):
        return ""
    missing = sorted(set(range(idx[0], sent)) - set(idx))
    dups = len(idx) - len(set(idx))
    where = "the outputs are consecutive: inputs lost" if consecutive(outputs) else "outputs lost"
    return f"first {idx[0]}, {len(idx)} outputs for {sent} sent: missing {missing[:10]}, {dups} duplicated; {where}"
