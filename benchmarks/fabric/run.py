"""Fabric benchmarks of the monitor workers (issue 5). Not tests: they print what they measured.

  latency     telemetry put -> monitor output received, one spec at 1 kHz, p50/p99/max,
              in peer mode and through a real zenohd router (targets: p99 <= 1 ms via router)
  raw         the same beside the raw Zenoh hop (a bare echo process, benchmarks/fabric/raw.py)
              in the same run: Argus/raw ratios of p50 and p99 (target <= 2x, issue 18)
  throughput  instants per second one worker sustains with 1, 10 and 50 specs (burst), then
              sustained
  sustained   10 specs at 1 kHz and 50 specs at 200 Hz on one worker: outputs lost, drain lag,
              latency (targets, issue 18: p99 <= 5 ms at 10 x 1 kHz, nothing lost)
  load        time from the registry put of a new spec to its first output, with 200 Hz
              telemetry flowing (target < 100 ms)
  failover    kill -9 (or SIGSTOP) the worker running a spec: time until another worker's
              outputs arrive (target <= 2 s with ARGUS_ZENOH_LEASE_MS=1000)

  python -m benchmarks.fabric.run [latency|raw|throughput|sustained|load|failover|all]
                                  [--seconds S] [--trials N]
"""

from __future__ import annotations

import argparse
import itertools
import threading
import time

from services.common.config import settings_from_env
from services.monitor import client

from .harness import Fabric, load, network, pace, summarize

HZ = 1000.0


def stalls(sent: list[float], period: float = 1.0 / HZ) -> int:
    """Samples this process sent more than 2 ms late (the host did not run it): the latency
    tail of such a sample is the host's, not the fabric's."""
    t0 = sent[0]
    return sum(1 for i, t in enumerate(sent) if t - (t0 + i * period) > 0.002)


def host_jitter(seconds: float = 3.0) -> None:
    """Baseline: how late a bare 1 ms sleep wakes up on this host. Latency tails at or above
    these figures are the host's scheduling, not the fabric's."""
    late = []
    for _ in range(int(seconds * 1000)):
        t = time.perf_counter()
        time.sleep(0.001)
        late.append(time.perf_counter() - t - 0.001)
    s = summarize(late)
    print(f"host     sleep(1 ms) wakes late by p50 {s.p50 * 1e3:.3f} ms p99 {s.p99 * 1e3:.3f} ms "
          f"max {s.max * 1e3:.3f} ms ({sum(x > 0.005 for x in late)} wakes > 5 ms late)", flush=True)


def latency(mode: str, seconds: float, specs: int = 1):
    with network(mode) as env:
        fab = Fabric(env)
        try:
            names = [f"lat{i}" for i in range(specs)]
            fab.load(names)
            n = int(seconds * HZ)
            warm = min(500, n // 5)
            cpu0 = fab.cpu()
            sent = pace(HZ, n, fab)
            deadline = time.monotonic() + 10
            while min(len(fab.received.get(s, [])) for s in names) < n and time.monotonic() < deadline:
                time.sleep(0.05)
            lat = []
            for s in names:
                for recv, t, *_ in fab.received.get(s, []):
                    i = round(t * HZ)
                    if warm <= i < n:
                        lat.append(recv - sent[i])
            got = min(len(fab.received.get(s, [])) for s in names)
            cpu = fab.cpu() - cpu0
            full = fab.status()
            st = full["counters"]
            inside = (full["info"].get("dispatch_ms") or {}).get("v1") or {}
            print(f"latency  {mode:<6} {specs:>2} spec(s) @ {HZ:.0f} Hz: {summarize(lat)}  "
                  f"(outputs {got}/{n} per spec, worker dropped {st['dropped']}; inside the worker, "
                  f"last {inside.get('n')}: p50 {inside.get('p50', 0):.3f} ms p99 {inside.get('p99', 0):.3f} ms "
                  f"max {inside.get('max', 0):.3f} ms; sender stalls > 2 ms: {stalls(sent)}; worker CPU "
                  f"{cpu * 1e6 / n:.0f} us/sample; shed {st.get('shed', 0)}; {load()})", flush=True)
            return summarize(lat)
        finally:
            fab.close()


def versus_raw(seconds: float) -> None:
    """Argus put -> output beside the raw Zenoh hop (benchmarks/fabric/raw.py), same run,
    alternating raw / Argus per network; ratios against the target (<= 2x)."""
    from .raw import raw_latency

    for mode in ("router", "peer"):
        raw = raw_latency(mode, seconds)
        argus = latency(mode, seconds)
        r50, r99 = argus.p50 / raw.p50, argus.p99 / raw.p99
        print(f"ratio    {mode:<6} argus/raw p50 {r50:.2f}x  p99 {r99:.2f}x  (target <= 2x: "
              f"{'MET' if max(r50, r99) <= 2 else 'NOT MET'})", flush=True)


def throughput(counts: list[int], burst: int) -> None:
    with network("peer") as env:
        for k in counts:
            fab = Fabric(env)
            try:
                names = [f"thr{i}" for i in range(k)]
                fab.load(names)
                base = fab.status()["counters"].get("instants", 0)
                target = base + burst * k
                t0 = time.perf_counter()
                for i in range(burst):
                    fab.send(i, i / HZ)
                sent_s = time.perf_counter() - t0
                while True:
                    st = fab.status()["counters"]
                    if st.get("instants", 0) >= target or time.perf_counter() - t0 > 120:
                        break
                    time.sleep(0.01)
                el = time.perf_counter() - t0
                done = st.get("instants", 0) - base
                print(f"throughput {k:>2} spec(s): {done / el:,.0f} instants/s "
                      f"({done} instants from {burst} samples in {el:.2f} s; sent in {sent_s:.2f} s; "
                      f"dropped {st['dropped']})", flush=True)
            finally:
                fab.close()


def sustained(specs: int, seconds: float, hz: float = HZ) -> None:
    """`specs` specs at `hz` for `seconds`: does one worker keep up (no loss, bounded lag)?
    Targets (issue 18): 10 specs at 1 kHz with p99 <= 5 ms and nothing lost; 50 at 200 Hz."""
    with network("peer") as env:
        fab = Fabric(env)
        try:
            names = [f"sus{i}" for i in range(specs)]
            fab.load(names)
            n = int(seconds * hz)
            done0 = fab.status()["counters"].get("instants", 0)
            cpu0 = fab.cpu()
            sent = pace(hz, n, fab)
            end = time.perf_counter()
            while sum(len(fab.received.get(s, [])) for s in names) < n * specs and time.perf_counter() - end < 10:
                time.sleep(0.02)
            lag = time.perf_counter() - end
            cpu = fab.cpu() - cpu0
            got = sum(len(fab.received.get(s, [])) for s in names)
            lat = [recv - sent[round(t * hz)] for s in names for recv, t, *_ in fab.received.get(s, [])]
            full = fab.status()
            st = full["counters"]
            done = max(1, st.get("instants", 0) - done0)  # stepped by the worker (CPU is per these)
            inside = (full["info"].get("dispatch_ms") or {}).get("v1") or {}
            print(f"sustained {specs} specs @ {hz:.0f} Hz for {seconds:.0f} s: outputs {got}/{n * specs}, "
                  f"drained {lag * 1e3:.0f} ms after the last sample, latency {summarize(lat)}, "
                  f"dropped {st['dropped']}; inside the worker (all {specs} specs of a sample): "
                  f"p50 {inside.get('p50', 0):.3f} ms p99 {inside.get('p99', 0):.3f} ms max {inside.get('max', 0):.3f} ms; "
                  f"sender stalls > 2 ms: {stalls(sent, 1.0 / hz)}; worker CPU {cpu:.2f} s = "
                  f"{cpu * 1e6 / done:.0f} us per spec-instant stepped ({done}); "
                  f"shed {st.get('shed', 0)}; {load()}", flush=True)
        finally:
            fab.close()


def feed_until(fab: Fabric, stop: threading.Event, hz: float = 200.0) -> None:
    """Telemetry at `hz` (source time i/hz) until `stop` is set."""
    i = 0
    start = time.perf_counter()
    while not stop.is_set():
        fab.send(i, i / hz)
        i += 1
        time.sleep(max(0.0, start + i / hz - time.perf_counter()))


def first_output(trials: int) -> None:
    """Registry put of a new spec -> its first output, with 200 Hz telemetry flowing."""

    with network("peer") as env:
        fab = Fabric(env)
        stop = threading.Event()

        th = threading.Thread(target=feed_until, args=(fab, stop), daemon=True)
        try:
            fab.load(["steady"])
            th.start()
            time.sleep(0.5)
            delays = []
            for k in range(trials):
                name = f"new{k}"
                t0 = fab.load([name], wait=False)
                while not fab.received.get(name) and time.perf_counter() - t0 < 5:
                    time.sleep(0.0005)
                if fab.received.get(name):
                    delays.append(fab.received[name][0][0] - t0)
                time.sleep(0.2)
            stop.set()
            th.join()
            ds = sorted(delays)
            print(f"load -> first output ({len(ds)}/{trials} trials, 200 Hz telemetry): "
                  f"min {ds[0] * 1e3:.1f} ms, median {ds[len(ds) // 2] * 1e3:.1f} ms, max {ds[-1] * 1e3:.1f} ms",
                  flush=True)
        finally:
            stop.set()
            fab.close()


def failover(trials: int, how: str) -> None:
    """Kill (SIGKILL: the link closes) or freeze (SIGSTOP: only the lease can tell) the worker
    running a spec under 200 Hz telemetry; time until its outputs come from another worker.
    The outputs carry the id of the worker that computed them and a seq that continues across
    the move: a trial also fails on a duplicated or reordered seq, or when the spec never
    moves within 10 s."""
    import signal

    delays = []
    bad: list[str] = []
    lost_total = 0
    for k in range(trials):
        with network("peer") as env:
            fab = Fabric(env, workers=2, prefix=f"fo{k}")  # ids unique across trials
            stop = threading.Event()

            th = threading.Thread(target=feed_until, args=(fab, stop), daemon=True)
            try:
                name = f"fo{k}"
                fab.load([name])
                victim = fab.owner(name)
                assert victim is not None
                th.start()
                deadline = time.monotonic() + 10
                while len(fab.received.get(name, [])) < 20 and time.monotonic() < deadline:
                    time.sleep(0.01)
                time.sleep(0.3)
                t0 = time.perf_counter()
                fab.workers[victim].send_signal(signal.SIGKILL if how == "kill" else signal.SIGSTOP)
                moved = None
                while time.perf_counter() - t0 < 10 and moved is None:
                    for recv, _t, _seq, wid in list(fab.received.get(name, [])):
                        if wid is not None and wid != victim and recv > t0:
                            moved = recv - t0
                            break
                    time.sleep(0.002)
                if moved is None:
                    raise RuntimeError("the spec did not move within 10 s")
                time.sleep(0.3)
                seqs = [seq for _, _, seq, _ in fab.received[name]]
                if seqs != sorted(set(seqs)):
                    near = [(seq, wid) for _, _, seq, wid in fab.received[name]]
                    at = next(i for i, (a, b) in enumerate(itertools.pairwise(seqs)) if b <= a)
                    raise RuntimeError(f"duplicated or reordered seq after the move: {near[max(0, at - 4):at + 6]}")
                lost_total += sum(b - a - 1 for a, b in itertools.pairwise(seqs))
                delays.append(moved)
                if (k + 1) % 10 == 0:
                    print(f"  failover ({how}): {len(delays)}/{k + 1} moved so far", flush=True)
            except Exception as err:  # report the trial, go on with the others
                bad.append(f"{k}: {err}")
                print(f"failover trial {k}: {type(err).__name__}: {err}", flush=True)
                for wid, st in client.workers_status(fab.session, timeout=1.0).items():
                    info = st.get("info", {})
                    print(f"  {wid}: sees {info.get('workers')}, registry {info.get('registry')}, "
                          f"claims {info.get('claims')}, specs {info.get('specs')}, errors {st.get('last_errors')}",
                          flush=True)
            finally:
                stop.set()
                if th.is_alive():
                    th.join()
                for proc in fab.workers.values():  # a frozen worker must never wake up again
                    if proc.poll() is None:
                        proc.kill()
                        proc.wait()
                fab.close()
    ds = sorted(delays)
    spread = (f"min {ds[0] * 1e3:.0f} ms, median {ds[len(ds) // 2] * 1e3:.0f} ms, max {ds[-1] * 1e3:.0f} ms"
              if ds else "none moved")
    print(f"failover ({how}, lease {settings_from_env().lease_ms} ms): {len(ds)}/{trials} moved; {spread}; "
          f"seq gaps in all moved trials: {lost_total}; failed trials: {bad or 'none'}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", nargs="?", default="all", choices=["latency", "raw", "throughput", "sustained", "load",
                                                          "failover", "all"])
    ap.add_argument("--seconds", type=float, default=5.0, help="duration of each 1 kHz run")
    ap.add_argument("--burst", type=int, default=4000, help="samples per throughput burst")
    ap.add_argument("--trials", type=int, default=3, help="failover trials of each kind")
    args = ap.parse_args()
    if args.what in ("latency", "all"):
        host_jitter()
        latency("peer", args.seconds)
        latency("router", args.seconds)
    if args.what in ("raw", "all"):
        versus_raw(args.seconds)
    if args.what in ("throughput", "all"):
        throughput([1, 10, 50], args.burst)
    if args.what in ("throughput", "sustained", "all"):
        sustained(10, args.seconds)
        sustained(50, args.seconds, 200.0)
    if args.what in ("load", "all"):
        first_output(10)
    if args.what in ("failover", "all"):
        failover(args.trials, "kill")
        failover(args.trials, "freeze")


if __name__ == "__main__":
    main()
