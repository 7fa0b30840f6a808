"""`argus monitor` (a worker) and `argus spec load|unload|ls` (the registry, from outside)."""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
from pathlib import Path
from typing import Any

from .placement import PLACEMENTS, SPEC_PLACEMENTS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("monitor", help="run a monitor worker (holds the registry, runs the specs it owns)")
    p.add_argument("--placement", choices=PLACEMENTS, default="ground", help="which specs it may run")
    p.add_argument("--id", default=None, help="worker id (default: host-pid-random)")
    p.add_argument(
        "--state", type=Path, default=None,
        help="state directory where the registry is persisted (default $ARGUS_STATE_DIR/monitor "
        "or ~/.local/state/argus/monitor)",
    )
    p.add_argument("--record", type=Path, default=None, help="write each spec's arrivals as JSONL traces in DIR")
    p.add_argument("--actuate-interval", type=float, default=1.0, help="min seconds (source time) between two commands of one verb per spec")
    p.add_argument("--command-timeout", type=float, default=5.0, help="seconds to wait for the bridge's reply")
    p.add_argument("--check-outputs", action="store_true", help="validate every published monitor_output against its schema")
    p.add_argument("--registry-only", action="store_true", help="hold and persist the registry, run no spec")
    p.add_argument("--trusted-keys", type=Path, default=None,
                   help="run only specs signed by one of these ed25519 public keys (a *.pub file or a directory; "
                   "default $ARGUS_TRUSTED_KEYS; none: an open fabric, unsigned specs run)")
    p.add_argument("--checkpoint-interval", type=float, default=0.1,
                   help="seconds between two state checkpoints of a spec (0: after every step)")
    p.add_argument("--stale-after", type=float, default=2.0,
                   help="seconds without a sample before an input is reported stale (at least 4x its usual interval)")
    p.set_defaults(func=cmd_monitor)

    spec = sub.add_parser("spec", help="load, unload and list the specs of the registry")
    ss = spec.add_subparsers(dest="spec_command", metavar="ACTION", required=True)
    p = ss.add_parser("load", help="compile locally, then put on argus/@specs/<name> (exit 1 on errors)")
    p.add_argument("files", nargs="+", metavar="FILE")
    p.add_argument("--vehicle", default=os.environ.get("ARGUS_VEHICLE", "v1"))
    p.add_argument("--placement", choices=SPEC_PLACEMENTS, default="any")
    p.add_argument("--name", default=None, help="spec name (default: file stem; one file only)")
    p.add_argument("--wait", type=float, default=10.0, help="seconds to wait for a registry holder")
    p.add_argument("--shadow", action="store_true",
                   help="shadow mode: actuations are published as verdicts, no command is ever sent")
    p.add_argument("--running", type=float, default=0.0, metavar="S",
                   help="then wait up to S seconds until every loaded spec runs on a worker (exit 1 if not)")
    p.add_argument("--strict", action="store_true",
                   help="refuse specs with warnings (inputs that read nothing on the fabric)")
    p.set_defaults(func=cmd_load)
    p = ss.add_parser("unload", help="remove specs from the registry (their workers stop them)")
    p.add_argument("names", nargs="+", metavar="NAME")
    p.add_argument("--wait", type=float, default=10.0)
    p.set_defaults(func=cmd_unload)
    p = ss.add_parser("drain", help="move every spec off WORKER with its state (it takes no new specs until restarted)")
    p.add_argument("workers", nargs="+", metavar="WORKER")
    p.add_argument("--timeout", type=float, default=15.0)
    p.set_defaults(func=cmd_drain)
    p = ss.add_parser("ls", help="every spec with its owner worker and state")
    p.add_argument("--json", action="store_true", help="one JSON object per spec")
    p.add_argument("--timeout", type=float, default=2.0)
    p.set_defaults(func=cmd_ls)


def cmd_monitor(args: argparse.Namespace) -> int:
    from services.common import heap, signing

    heap.limit_arenas()  # before any thread allocates: fewer arenas to fragment (heap.py)
    from services.common.log import setup

    from . import memtrace
    from .worker import MonitorWorker, default_state_dir

    log = setup("monitor")
    tracer = memtrace.from_env()  # ARGUS_MEMTRACE=SECONDS: where the RSS goes (memtrace.py)
    worker = MonitorWorker(
        args.id,
        placement=args.placement,
        state_dir=args.state or default_state_dir(),
        record_dir=args.record,
        actuate_interval=args.actuate_interval,
        command_timeout=args.command_timeout,
        check_outputs=args.check_outputs,
        holder_only=args.registry_only,
        trusted=signing.trust_store(args.trusted_keys),
        stale_after=args.stale_after,
        checkpoint_interval=args.checkpoint_interval,
    )
    gc.freeze()  # objects made at start-up stay out of the collector's full passes
    # The zenoh callback thread and the dispatcher hand each sample over through the GIL; at
    # CPython's default 5 ms switch interval a waiting thread can sit out a whole interval.
    sys.setswitchinterval(float(os.environ.get("ARGUS_SWITCH_INTERVAL", "0.0005")))
    role = "registry holder" if args.registry_only else f"monitor worker ({args.placement})"
    log.info("%s %s ready; registry in %s", role, worker.id, worker.store.dir)
    kept = worker.store.restored
    if kept:  # never silently: a leftover actuating spec would command the next vehicle
        print(f"monitor {worker.id}: restored {len(kept)} specs from {worker.store.dir}: "
              + ", ".join(f"{n} v{v}" for n, v in kept), flush=True)
    if worker.trust.required:
        log.info("spec signatures required: %d trusted keys from %s", len(worker.trust.keys), worker.trust.source)
    else:
        log.warning("open fabric: no trusted keys (--trusted-keys / ARGUS_TRUSTED_KEYS), unsigned specs run")
    print(f"monitor {worker.id} ready", flush=True)
    if tracer is not None:
        log.info("memtrace: a report every %g s (tracemalloc %s)", tracer.every, "on" if tracer.frames else "off")
    worker.run_forever()
    return 0


def _signing_key() -> Any:
    """The operator's spec-signing key ($ARGUS_SIGNING_KEY), or None on an open fabric."""
    from services.common import signing

    return signing.signing_key()


def _wait_holder(session: Any, wait: float) -> bool:
    import time

    from .client import holders

    deadline = time.monotonic() + wait
    while True:
        if holders(session, timeout=1.0):
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.2)


def cmd_load(args: argparse.Namespace) -> int:
    from services.common import budget, keys
    from services.common.config import open_session
    from services.lola import LolaError, compile_spec

    from . import client, registry

    if args.name and len(args.files) > 1:
        print("argus spec load: --name needs exactly one FILE", file=sys.stderr)
        return 2
    compiled: list[tuple[str, str, str]] = []
    bad = False
    for f in args.files:
        path = Path(f)
        try:
            source = path.read_text()
        except OSError as err:
            print(f"{f}: error: cannot read: {err.strerror}", file=sys.stderr)
            bad = True
            continue
        try:
            spec = compile_spec(source, str(path), name=args.name)
            keys.chunk(spec.name, "spec name")
            budget.enforce(spec, spec.name)
        except budget.OverBudget as err:
            print(f"{f}: error: {err}", file=sys.stderr)
            bad = True
            continue
        except LolaError as err:
            print(str(err), file=sys.stderr)
            bad = True
            continue
        except keys.KeyError_ as err:
            print(f"{f}: error: {err}", file=sys.stderr)
            bad = True
            continue
        from services.lola.analysis.bindings import fabric_warnings

        warnings = fabric_warnings(spec.inputs, spec.plan.records)
        for w in warnings:
            print(f"{f}: {'error' if args.strict else 'warning'}: {w}", file=sys.stderr)
        if warnings and args.strict:
            bad = True
            continue
        compiled.append((spec.name, source, path.name))
    if bad:
        print("argus spec load: nothing loaded (fix the errors above)", file=sys.stderr)
        return 1
    try:
        keys.chunk(args.vehicle, "vehicle")
        signer = _signing_key()
    except (keys.KeyError_, ValueError, OSError) as err:
        print(f"argus spec load: {err}", file=sys.stderr)
        return 2
    with open_session() as session:
        if not _wait_holder(session, args.wait):
            print("argus spec load: no registry holder answered (start `argus monitor` first)", file=sys.stderr)
            return 1
        rc = 0
        for name, source, filename in compiled:
            current, _ = client.fetch(session, name)
            entry, changed = client.make_entry(
                name, source, filename, args.vehicle, args.placement, current.get(name), key=signer,
                shadow=args.shadow,
            )
            got = client.put_until_held(session, entry, timeout=args.wait)
            if got is None or got.get("hash") != entry["hash"] or got.get("deleted"):
                print(f"argus spec load: {name}: the registry did not take v{entry['version']}", file=sys.stderr)
                rc = 1
                continue
            if client.held_by_all(session, name, lambda e, want=entry: registry.rank(e) >= registry.rank(want)) is None:
                print(f"argus spec load: warning: {name} v{entry['version']} is not yet held by every registry "
                      "holder; they learn it from each other within seconds (anti-entropy)", file=sys.stderr)
            what = "loaded" if changed else "unchanged"
            signed = f", signed by {entry['signer']}" if entry.get("signer") else ", unsigned"
            mode = ", shadow: actuations are not sent" if args.shadow else ""
            print(f"{what} {name} v{entry['version']} (vehicle {args.vehicle}, placement {args.placement}{signed}{mode})",
                  flush=True)
        if args.running > 0 and rc == 0:
            rc = _wait_running(session, [name for name, _, _ in compiled], args.running)
    return rc


def _wait_running(session: Any, names: list[str], timeout: float) -> int:
    """Until every spec of `names` is running on some worker (a scenario arms its monitors
    before the vehicle starts); 1 with the ones that are not, on timeout."""
    import time

    from . import client

    deadline = time.monotonic() + timeout
    while True:
        running = {
            name
            for st in client.workers_status(session, timeout=1.0).values()
            for name, info in ((st.get("info") or {}).get("specs") or {}).items()
            if info.get("state") == "running"
        }
        missing = [n for n in names if n not in running]
        if not missing:
            print(f"running: {', '.join(names)}", flush=True)
            return 0
        if time.monotonic() > deadline:
            print(f"argus spec load: not running after {timeout:g} s: {', '.join(missing)}", file=sys.stderr)
            return 1
        time.sleep(0.2)


def cmd_unload(args: argparse.Namespace) -> int:
    from services.common.config import open_session

    from . import client

    try:
        signer = _signing_key()
    except (ValueError, OSError) as err:
        print(f"argus spec unload: {err}", file=sys.stderr)
        return 2
    rc = 0
    with open_session() as session:
        if not _wait_holder(session, args.wait):
            print("argus spec unload: no registry holder answered", file=sys.stderr)
            return 1
        for name in args.names:
            current, _ = client.fetch(session, name)
            entry = current.get(name)
            if entry is None or entry.get("deleted"):
                print(f"argus spec unload: no spec named {name!r} is loaded", file=sys.stderr)
                rc = 1
                continue
            if signer is not None:  # a signed tombstone: workers with trusted keys refuse bare deletes
                got = client.put_until_held(session, client.unload_entry(entry, signer), timeout=args.wait)
            else:
                got = client.delete_until_held(session, name, entry["version"], timeout=args.wait)
            if got is None or not got.get("deleted"):
                print(f"argus spec unload: {name}: the registry did not take the unload", file=sys.stderr)
                rc = 1
                continue
            print(f"unloaded {name} v{entry['version']}", flush=True)
    return rc


def cmd_drain(args: argparse.Namespace) -> int:
    from services.common import keys
    from services.common.config import open_session, settle
    from services.common.service import gather

    rc = 0
    with open_session() as session:
        settle(session)
        for wid in args.workers:
            try:
                key = keys.drain(wid)
            except keys.KeyError_ as err:
                print(f"argus spec drain: {err}", file=sys.stderr)
                rc = 2
                continue
            answers = gather(session, key, "service_status", timeout=args.timeout)
            if not answers:
                print(f"argus spec drain: no monitor worker {wid!r} answered", file=sys.stderr)
                rc = 1
                continue
            info = answers[0][1].get("info", {})
            left = sorted(info.get("specs", {}))
            if left:
                print(f"argus spec drain: {wid} still runs {', '.join(left)}", file=sys.stderr)
                rc = 1
            else:
                print(f"drained {wid}: it runs no spec and takes no new one", flush=True)
    return rc


def spec_rows(entries: dict[str, dict[str, Any]], statuses: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per live spec: who runs it (by the workers' own status) and in which state."""
    from .placement import WorkerRef, owner

    workers = [
        WorkerRef(st.get("info", {}).get("placement", "ground"), wid)
        for wid, st in statuses.items()
        if st.get("info", {}).get("role", "worker") == "worker"
    ]
    rows = []
    for name, e in sorted(entries.items()):
        if e.get("deleted"):
            continue
        row: dict[str, Any] = {
            "name": name, "version": e["version"], "vehicle": e["vehicle"], "placement": e["placement"],
            "owner": None, "state": "unowned", "instants": None, "error": "",
        }
        runs = [
            (info.get("version") != e["version"], wid, info)
            for wid, st in statuses.items()
            if (info := (st.get("info") or {}).get("specs", {}).get(name))
        ]
        if runs:
            _, wid, info = min(runs, key=lambda r: (r[0], r[1]))
            row.update(owner=wid, state=info.get("state", "?"), instants=info.get("instants"),
                       error=info.get("error") or info.get("last_error") or "",
                       freshness=info.get("freshness", ""))
            fresh = info.get("freshness") or "ok"
            if row["state"] == "running" and fresh != "ok":
                row["state"] = fresh.split(":")[0].split(" (")[0]  # "stale", "waiting for inputs"
            if info.get("failed_version") == e["version"]:  # the new version failed there
                row["state"] = f"compile_error (v{info.get('version')} {info.get('state', '?')})"
        if row["owner"] is None:
            expected = owner(name, e["placement"], workers)
            if expected is not None:
                row.update(owner=expected.id, state="starting")
        rows.append(row)
    return rows


def cmd_ls(args: argparse.Namespace) -> int:
    from services.common.cli import to_jsonable
    from services.common.config import open_session

    from . import client

    with open_session() as session:
        _wait_holder(session, args.timeout)  # a fresh session needs a moment to see the peers
        entries, answers = client.fetch(session, timeout=args.timeout)
        statuses = client.workers_status(session, timeout=args.timeout)
    if not statuses and not answers:
        print("argus spec ls: no registry holder answered (no monitor worker running?)", file=sys.stderr)
        return 1
    rows = spec_rows(entries, statuses)
    if args.json:
        for row in rows:
            print(json.dumps(to_jsonable(row)))
        return 0
    print(f"{'NAME':<24} {'VER':>3} {'VEHICLE':<8} {'PLACEMENT':<9} {'OWNER':<28} {'STATE':<14} INSTANTS")
    for r in rows:
        inst = "" if r["instants"] is None else str(r["instants"])
        print(f"{r['name']:<24} {r['version']:>3} {r['vehicle']:<8} {r['placement']:<9} {r['owner'] or '-':<28} {r['state']:<14} {inst}")
        if r.get("freshness") and r["freshness"] != "ok":
            print(f"    {r['freshness']}")
        if r["error"]:
            print(f"    {r['error'].splitlines()[0]}")
    return 0
