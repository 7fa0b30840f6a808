"""One recorded flight for the logger tests: a `make up`-style fabric (recorder, a monitor
worker with the fabric specs and a periodic spec, the simulator, the bridge, the demo
patrol through the geofence's no-fly zone) with a MAVLink tap that writes the vehicle's
stream as a .tlog and a DataFlash .bin. The recorder is killed with SIGKILL mid-run, after
the intrusion; the run goes on, so the logs and the observer hold more than the recording.

Start order: recorder, worker, specs, the bridge (its vehicle link held at the tap), then the
vehicle once the bridge's Zenoh session is linked with the worker's, the recorder's and the
observer's — so the worker and the recorder see every telemetry sample from the first, and a
replay's instants are the online instants. (Releasing the vehicle at once used to race the
mesh: under load the first samples the bridge published reached the worker, the recorder or
neither, and every later seq was shifted: the "unexplained" replay differences of session 2.)
"""

from __future__ import annotations

import collections
import functools
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from services.common import codec, keys
from services.common.config import open_session, settings_from_env
from services.monitor import client

from ..support import REPO, Proc, argus_cmd, free_port, mesh_env, run, wait_until
from .mavtap import MavTap

VEHICLE = "v1"
PERIODIC = """\
-- 5 Hz view of the flight: a periodic clock and a future offset, replayed like the rest
@ 5 Hz
input Double alt from telemetry position.rel_alt
input Double roll from telemetry attitude.roll
output Double alt_now = alt[0]
output Double alt_next = alt[+1|-1.0]
output Double roll_now = roll[0]
output Int ticks = ticks[-1|0] + 1
"""
FABRIC_SPECS = sorted((REPO / "specs" / "fabric").glob("*.lola"))


@dataclass
class Flight:
    root: Path
    specs: dict[str, Path]
    recording: Path  # the file the killed recorder left
    recovered: Path
    tlog: Path
    dataflash: Path
    ulog: Path
    online: dict[str, list[dict[str, Any]]]  # spec -> monitor outputs seen by the observer
    events: list[dict[str, Any]]
    verdicts: list[dict[str, Any]]
    notes: list[str] = field(default_factory=list)
    tap_errors: list[str] = field(default_factory=list)
    env: dict[str, str] = field(default_factory=dict)
    statuses: dict[str, dict[str, Any]] = field(default_factory=dict)  # the services' last status answers

    def argus(self, *args: str, timeout: float = 120.0):
        return run(argus_cmd(*args), self.env, timeout=timeout)


class Observer:
    """Every non-telemetry sample of the vehicle, decoded, in arrival order."""

    def __init__(self, env: dict[str, str]) -> None:
        self.session = open_session(settings_from_env(env))
        self.samples: collections.deque = collections.deque()
        self.sub = self.session.declare_subscriber(f"argus/{VEHICLE}/**", self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if "/telemetry/" not in key and sample.kind == zenoh.SampleKind.PUT:
            self.samples.append((key, sample.payload.to_bytes(), str(sample.encoding)))

    def of(self, kind: str, name: str | None = None) -> list[dict[str, Any]]:
        out = []
        for key, data, enc in list(self.samples):
            parts = keys.parse(key)
            if parts["kind"] == kind and (name is None or parts["name"] == name):
                out.append(codec.decode(data, enc)[1])
        return out

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


_wait = functools.partial(wait_until, every=0.1)  # tests/support.py


def _linked(session: zenoh.Session, bridge_id: str) -> tuple[bool, str]:
    """Whether the bridge's session is linked with the recorder's, the worker's and ours."""
    from services.common.service import gather

    st = {(s.get("service"), s.get("id")): s for _, s in gather(session, keys.status(), "service_status", timeout=2.0)}
    bridge = st.get(("bridge", bridge_id))
    if bridge is None or "zenoh" not in bridge:
        return False, f"no bridge status yet ({sorted(st)})"
    zid = bridge["zenoh"]["zid"]
    others = [s for (kind, _), s in st.items() if kind in ("recorder", "monitor")]
    missing = [f"{s['service']}/{s['id']}" for s in others if zid not in s.get("zenoh", {}).get("peers", [])]
    if len(others) < 2 or missing:
        return False, f"bridge {zid} not yet linked with {missing or 'the recorder and the worker'}"
    if zid not in {str(z) for z in session.info.peers_zid()}:
        return False, "bridge not yet linked with the observer"
    return True, ""


def fly(root: Path) -> Flight:
    env = mesh_env(ARGUS_LOG="warning")
    specs = {p.stem: p for p in FABRIC_SPECS}
    periodic = root / "periodic_view.lola"
    periodic.write_text(PERIODIC)
    specs["periodic_view"] = periodic
    procs: dict[str, Proc] = {}
    tap: MavTap | None = None
    obs = Observer(env)

    def diag() -> str:
        return "\n".join(f"== {n}\n{p.diagnostics()}" for n, p in procs.items())

    try:
        procs["recorder"] = rec = Proc(argus_cmd("record", "--out", str(root / "rec"), "--flush", "0.5"), env)
        assert rec.wait_for(lambda out: any(ln.startswith("recording ") for ln in out), 30), rec.diagnostics()
        recording = Path(next(ln for ln in rec.out if ln.startswith("recording ")).rsplit(" to ", 1)[1])
        procs["worker"] = w = Proc(argus_cmd("monitor", "--id", "w1", "--placement", "ground",
                                             "--state", str(root / "state")), env)
        assert w.wait_for(lambda out: any("ready" in ln for ln in out), 30), w.diagnostics()
        load = run(argus_cmd("spec", "load", *map(str, specs.values()), "--vehicle", VEHICLE,
                             "--placement", "any"), env, timeout=60)
        assert load.returncode == 0, load.stdout + load.stderr

        def running() -> set[str]:
            st = client.workers_status(obs.session, timeout=1.0)
            return {n for s in st.values() for n, i in (s.get("info") or {}).get("specs", {}).items()
                    if i.get("state") == "running"}

        _wait(lambda: set(specs) <= running(), 60, "every spec running", diag)
        sim_port = free_port()
        procs["sim"] = sim = Proc(argus_cmd("sim", "--model", "plane", "--speedup", "5",
                                            "--listen", f"tcp:127.0.0.1:{sim_port}"), env)
        assert sim.wait_for(lambda out: any("listening" in ln for ln in out), 30), sim.diagnostics()
        tap = MavTap(sim_port, root / "flight.tlog", root / "flight.bin", root / "flight.ulg", hold=True)
        procs["bridge"] = Proc(argus_cmd("bridge", "--vehicle", VEHICLE, "--mavlink", f"tcp:127.0.0.1:{tap.port}"), env)
        why = [""]

        def linked() -> bool:
            ok, why[0] = _linked(obs.session, VEHICLE)
            return ok

        _wait(linked, 120, "the bridge linked with the fabric", lambda: why[0] + "\n" + diag())
        tap.release()
        procs["patrol"] = Proc(argus_cmd("patrol", VEHICLE, "--state", str(root / "enactor"), "--fresh"), env)
        _wait(lambda: obs.of("event", "noFlyIntrusion"), 240, "the no-fly intrusion", diag)
        time.sleep(2.0)  # a few flushes after the intrusion
        rec.popen.send_signal(signal.SIGKILL)
        rec.popen.wait(timeout=10)
        time.sleep(3.0)  # the flight goes on without the recorder
        from services.common.service import gather

        statuses = {f"{st.get('service')}/{st.get('id')}": st
                    for _, st in gather(obs.session, keys.status(), "service_status", timeout=2.0)}
        for name in ("patrol", "bridge"):
            procs[name].stop(signal.SIGINT, timeout=15)
        time.sleep(1.0)  # the worker's last outputs reach the observer
        tap.close()
        tap_errors, tap = tap.errors, None
        procs["sim"].stop(signal.SIGINT)
        recovered = root / "recovered.mcap"
        out = run(argus_cmd("record", "--recover", str(recording), "--output", str(recovered)), env)
        assert out.returncode == 0, out.stdout + out.stderr
        online = {name: obs.of("monitor", name) for name in specs}
        return Flight(root, specs, recording, recovered, root / "flight.tlog", root / "flight.bin", root / "flight.ulg", online,
                      obs.of("event"), obs.of("verdict"), notes=[out.stdout.strip()], tap_errors=tap_errors, env=env,
                      statuses=statuses)
    finally:
        if tap is not None:
            tap.close()
        for p in procs.values():
            if p.popen.poll() is None:
                p.stop(signal.SIGINT, timeout=15)
        obs.close()


