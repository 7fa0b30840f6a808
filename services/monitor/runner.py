"""One running spec: feed arrivals to its Monitor, publish what each instant produces.

A runner lives on its vehicle's dispatcher thread (see dispatch.py): `arrive` is called with
the decoded payload of one sample on one of its keys, turns it into one step of the monitor
(one arrival = one instant on the event clock; ticks on a periodic clock), and publishes
the instants the step returned through declared publishers. `finish` flushes instants that
waited for future values (unload, replace). With a recorder, every arrival is also written
as one JSONL trace line, so `argus replay` can reproduce the run.
"""

from __future__ import annotations

import json
import logging
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import msgpack

from services.common import codec, keys
from services.lola import LolaRuntimeError
from services.lola.runtime import NULL

from . import outputs
from .binding import Route, key_and_column, routes
from .freshness import Freshness
from .handover import Marks, checkpoint_message, source_time
from .sourceclock import SourceClock, non_finite

log = logging.getLogger("argus.monitor")


class Fabric(Protocol):
    """What a runner needs from its worker (Zenoh lives behind it)."""

    id: str

    def publisher(self, key: str) -> Any: ...
    def release(self, publisher: Any) -> None: ...
    def actuate(self, runner: SpecRunner, seq: int, time: float, verb: str, value: Any, snapshot: dict) -> None: ...
    def count(self, name: str, n: int = 1) -> None: ...


FLIGHT_EPOCH = "flightEpoch"  # the event a spec publishes when its vehicle's clock restarted

# the most ticks one arrival may produce on a periodic clock (e.g. 500 s at 20 Hz)
MAX_TICKS = 10_000

_ENC = {name: codec.schema(name).encoding for name in ("monitor_output", "event", "verdict", "checkpoint")}


def _pack(schema: str, payload: dict[str, Any], check: bool) -> bytes:
    if check:
        codec.validate(schema, payload)
    return msgpack.packb(payload, use_bin_type=True)


def record_line(time: float, updates: dict[str, Any]) -> str:
    """One arrival as the JSONL trace line `argus replay` reads back as the same step: only
    the columns it updated (None = no update is left out, as replay reads an absent column),
    the runtime's NULL as JSON null (replay reads a present null as NULL), every other value
    exactly as received (json keeps NaN as NaN)."""
    row: dict[str, Any] = {"time": time}
    for column, value in updates.items():
        if value is NULL:
            row[column] = None
        elif value is not None:
            row[column] = value
    return json.dumps(row, separators=(",", ":"))


class Recorder:
    """Writes a spec's arrivals as JSONL trace lines: `{"time": t, COLUMN: value, ...}`
    (`record_line`: only the updated columns, a present null as null).

    Each line reaches the file (one `write`) before its arrival is stepped, so the record
    holds every instant the worker published even if the worker is killed: a buffered record
    lost the last second of a run whose worker `argus up` had to kill at the stop, and its
    replay then missed instants the worker had published (session 5's CI)."""

    def __init__(self, path: Path, writer: str = "") -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path, self._fh = self._open_free(path, writer)
        self.lines = 0

    @staticmethod
    def _open_free(path: Path, writer: str) -> tuple[Path, Any]:
        """Open `path`, or a sibling named after the writer when a record is already there (a
        worker that took the spec over, or this worker restarted, shares the directory): a
        record is never overwritten, so a run's inputs are never silently lost. Exclusive
        creation decides, so two writers racing for one name never share a file."""
        n = 0
        while True:
            tag = f"{writer}-{n}" if writer else str(n)
            found = path if n == 0 else path.with_name(f"{path.stem}.{tag}{path.suffix}")
            try:
                return found, found.open("x", buffering=1)  # line buffered: a write per arrival
            except FileExistsError:
                n += 1

    def write(self, time: float, updates: dict[str, Any]) -> None:
        self._fh.write(record_line(time, updates) + "\n")
        self.lines += 1

    def close(self, keep_empty: bool = True) -> None:
        """Close the record; a spec that moved on before its first arrival leaves none (its
        next owner's record is the whole run)."""
        self._fh.close()
        if not keep_empty and self.lines == 0:
            self.path.unlink(missing_ok=True)


@dataclass
class SpecStats:
    arrivals: int = 0
    instants: int = 0
    input_errors: int = 0
    events: int = 0
    actuations: int = 0
    suppressed: int = 0
    logs: int = 0
    clock_held: int = 0
    flight_epochs: int = 0
    last_error: str = ""
    started: float = field(default_factory=_time.time)


def input_label(binding: Any) -> str:
    """An input's binding as the user wrote it: status.armed, position, event go."""
    path = tuple(getattr(binding, "path", ()) or ())
    if binding.kind == "telemetry":
        return ".".join((binding.target, *path))
    if binding.kind == "key":
        return binding.target
    return f"{binding.kind} {'.'.join((binding.target, *path)) if path != ('*',) else binding.target}"


# plan parts put only when they change (proto/plan.md): silence is normal, never "stale"
SPORADIC_PLAN_PARTS = frozenset({"controller", "trajectory"})


def sporadic(inp: Any) -> bool:
    """An input whose key is quiet by design between two updates: events, and the plan's
    controller and trajectory (put on a new path or a re-synthesis). It is listed while
    nothing arrived yet, never called stale (freshness.py)."""
    b = inp.binding
    return bool(inp.event) or (b.kind == "plan" and b.target in SPORADIC_PLAN_PARTS)


class SpecRunner:
    """A compiled spec bound to a vehicle's keys, with its Monitor state."""

    def __init__(
        self,
        entry: dict[str, Any],
        compiled: Any,
        fabric: Fabric,
        *,
        check_outputs: bool = False,
        record_dir: Path | None = None,
        on_failure: Callable[[SpecRunner, str], None] | None = None,
        checkpoints: bool = True,
        stale_after: float = 2.0,
        checkpoint_interval: float = 0.1,
    ) -> None:
        self.entry = entry
        self.name: str = entry["name"]
        self.version: int = int(entry["version"])
        self.vehicle: str = entry["vehicle"]
        self.compiled = compiled
        self.monitor = compiled.instantiate()
        self.fabric = fabric
        self.check = check_outputs
        self.shadow = bool(entry.get("shadow"))  # actuations become verdicts, never commands
        self.clock_hz: float | None = compiled.clock_hz
        self.routes: list[Route] = routes(list(compiled.inputs), self.vehicle)
        self.by_key: dict[str, Route] = {r.key: r for r in self.routes}
        self.freshness = Freshness(_time.monotonic(), stale_after)
        for inp in compiled.inputs:
            key, _ = key_and_column(inp.binding, self.vehicle)
            self.freshness.track(key, input_label(inp.binding), sporadic(inp))
        self.fresh_text = "ok"
        self.stats = SpecStats()
        self.clock = SourceClock()
        self.state = "running"
        self.last_time: float | None = None
        self.on_failure = on_failure
        self.released = False
        self._out = fabric.publisher(keys.monitor(self.vehicle, self.name))
        self._verdict = fabric.publisher(keys.verdict(self.vehicle, self.name))
        self._events: dict[str, Any] = {}
        self.recorder = (Recorder(record_dir / f"{self.name}.v{self.version}.jsonl", str(getattr(fabric, "id", "")))
                         if record_dir else None)
        # handover (handover.py): takeover number, input marks, seq offset, checkpoints
        self.epoch = 0
        self.marks = Marks()
        self.seq_base = 0  # added to the monitor's seq when its state could not be restored
        self.next_seq = 0
        self.can_checkpoint = callable(getattr(self.monitor, "checkpoint", None))
        self._cp = fabric.publisher(keys.checkpoint(self.name)) if checkpoints else None
        self.checkpoint_errors = 0
        # a full checkpoint costs 0.1-0.8 ms (the runtime walks every kept value): one per
        # `checkpoint_interval` s of wall time (0: after every step); the successor's standby
        # copy covers the steps in between (handover.py)
        self.checkpoint_interval = checkpoint_interval
        self._cp_due = 0.0
        self._cp_last = _time.monotonic()
        self._cp_instants = 0
        self.rate = 0.0  # instants per second, measured between checkpoints
        self.checkpoints = 0
        # a takeover replays what the previous owner already published: step it, publish nothing
        self.suppress_upto = -1
        # ... or, when its copy did not reach back to the checkpoint (the seqs no longer line
        # up with the inputs), every instant at or before the last published source time
        self.suppress_until: float | None = None
        self.seq_floor = -1  # with suppress_until: the first instant published is numbered above it
        self.floor_skipped = 0
        self.suppressed = 0
        # after a crash: the next instants' outputs may have reached others (not this worker)
        # before the owner died; they are withheld (a reported seq gap, never a seq twice),
        # their triggers and actuations are raised all the same (an alarm twice beats none)
        self.withhold_left = 0
        self.withhold_replay = False  # the successor saw none of the owner's outputs: withhold all replayed
        self.withheld = 0
        self.replace_report: dict[str, Any] | None = None  # what a hot replace kept
        # the worker's freeze fence (fence.py), set by the dispatcher that routes this runner:
        # checked before every put, since a process stopped in the middle of a step (SIGSTOP,
        # a VM pause) carries on with that step when it runs again, maybe after its successor
        # took over. While it is down, puts are held here in order: `flush_held` sends them
        # (nobody took over), `drop_held` forgets them (this worker lost the spec)
        self.gate: Callable[[], bool] | None = None
        self._held: list[tuple[Any, bytes, str]] = []
        self.held_dropped = 0
        # moved away without a final checkpoint: what still waits in the worker's outbox
        # (outbox.py) is dropped at `release`, not sent next to the successor's outputs
        self._discard_queued = False
        self.released_publishers: list[Any] = []

    # ---- handover ---------------------------------------------------------------------------
    def resume(self, cp: dict[str, Any]) -> dict[str, Any]:
        """Continue from a checkpoint of the previous owner (before any arrival). Returns what
        was restored: {'restored': [...], 'restarted': [...], 'seq': next seq}."""
        self.marks = Marks.of(cp.get("marks"), cp.get("input_seqs"))
        t = cp.get("time")
        if isinstance(t, int | float) and not isinstance(t, bool):
            self.last_time = float(t)
        seq = int(cp.get("seq") or 0)
        state = cp.get("state")
        restored: list[str] = []
        restarted: list[str] = list(self.compiled.streams)
        note = ""
        restore = getattr(self.monitor, "restore", None)
        if state is not None and callable(restore):
            try:
                report = restore(state)
                rep = report.as_dict() if hasattr(report, "as_dict") else dict(report)
                restored = list(rep.get("restored", []))
                restarted = list(rep.get("restarted", []))
                self.seq_base = seq - int(rep.get("instants", seq))
            except Exception as err:  # a checkpoint this runtime cannot take: start over
                self.monitor = self.compiled.instantiate()
                self.seq_base = seq
                note = f"state not restored ({type(err).__name__}: {err})"
        else:
            self.seq_base = seq
            note = "no state in the checkpoint" if state is None else "this runtime cannot restore state"
        self.next_seq = seq
        return {"restored": restored, "restarted": restarted, "seq": seq, "note": note}

    def skip_to(self, seq: int) -> None:
        """Number the next instant `seq` (a takeover that cannot know what the previous
        owner published after its checkpoint skips ahead rather than repeat a seq)."""
        if seq > self.next_seq:
            self.seq_base += seq - self.next_seq
            self.next_seq = seq

    def take_state(self, old: SpecRunner) -> dict[str, Any] | None:
        """Hot replace: start from the old version's state where stream definitions did not
        change (dispatcher thread, between two instants). None when nothing could be kept."""
        if not old.can_checkpoint or not callable(getattr(self.monitor, "restore", None)):
            return None
        try:
            cp = old.monitor.checkpoint()
            report = self.monitor.restore(cp)
        except Exception as err:
            self.monitor = self.compiled.instantiate()
            return {"restored": [], "restarted": list(self.compiled.streams), "note": f"{type(err).__name__}: {err}"}
        self.epoch = old.epoch
        self.marks = old.marks
        self.last_time = old.last_time
        rep = report.as_dict() if hasattr(report, "as_dict") else dict(report)
        self.seq_base = old.next_seq - int(rep.get("instants", old.next_seq))
        self.next_seq = old.next_seq
        return rep

    def _checkpoint(self, final: bool = False, force: bool = False) -> None:
        if self._cp is None:
            return
        now = _time.monotonic()
        if not (final or force) and now < self._cp_due:
            return
        self._cp_due = now + self.checkpoint_interval
        if now > self._cp_last:
            self.rate = self._cp_instants / (now - self._cp_last)
        self._cp_last, self._cp_instants = now, 0
        self.checkpoints += 1
        state = None
        if self.can_checkpoint:
            try:
                state = self.monitor.checkpoint()
            except Exception as err:
                self.checkpoint_errors += 1
                self.stats.last_error = f"checkpoint: {type(err).__name__}: {err}"
        msg = checkpoint_message(
            self.name, self.version, self.entry.get("hash", ""), self.fabric.id, self.epoch,
            self.next_seq, self.last_time, self.marks, state, final=final,
        )
        msg["rate"] = round(self.rate, 3)
        msg["interval"] = self.checkpoint_interval
        try:
            self._send(self._cp, msgpack.packb(msg, use_bin_type=True), _ENC["checkpoint"])
        except Exception as err:  # a state msgpack cannot carry: the spec runs on, reported
            self.checkpoint_errors += 1
            self.stats.last_error = f"checkpoint: {type(err).__name__}: {err}"

    # ---- dispatcher thread ------------------------------------------------------------------
    def arrive(self, key: str, payload: Any, seq: Any = None) -> None:
        """One arrival on `key`; `seq` is its publisher's (id, number) when it carried one
        (sequence.py), kept in the marks so a successor can count what it misses."""
        if self.state != "running":
            return
        route = self.by_key.get(key)
        if route is None:
            return
        self.freshness.arrived(key, _time.monotonic())
        raw = payload.get("time") if isinstance(payload, dict) else None
        j = self.clock.judge(key, payload, raw, self.last_time)  # sourceclock.py: the rule
        if j.action == "bad":
            self._input_error(f"non-finite source time {raw!r} on {key}; sample skipped")
        elif j.action == "hold":
            self.stats.clock_held += 1
        elif j.action == "glitch":  # the held samples were a clock hiccup: dropped, counted
            for k, _, t in j.held:
                gap = t - (self.last_time or 0.0)
                way = f"jumps ahead by {gap:.3g} s" if gap > 0 else f"jumps back by {-gap:.3g} s"
                self._input_error(f"source time {way} on {k} (off the spec's clock, not followed); sample dropped")
            self._step(key, route, payload, seq)
        elif j.action in ("epoch", "resume"):
            if j.action == "epoch":
                self._new_flight_epoch(key, j.held[0][2])
            for k, p, _ in j.held:
                r = self.by_key.get(k)
                if r is not None and self.state == "running":
                    self._step(k, r, p)
        else:
            self._step(key, route, payload, seq)

    def _input_error(self, message: str) -> None:
        self.stats.input_errors += 1
        self.stats.last_error = message
        self.fabric.count("input_errors")

    def new_flight_epoch(self, why: str) -> None:
        """The bridge said the vehicle rebooted (its `flightEpoch` event): reset explicitly."""
        if self.state == "running" and self.last_time is not None:
            self._new_flight_epoch("", self.last_time, why)

    def _new_flight_epoch(self, key: str, new_time: float, why: str = "") -> None:
        """Source time went back for good (a reboot): flush the old flight, start from a
        fresh state (seq continues), and say so with a verdict and a `flightEpoch` event."""
        old_time = self.last_time
        try:
            instants = self.monitor.finish()
            if instants:
                self.next_seq = instants[-1].seq + self.seq_base + 1
            self._emit(instants)
        except Exception as err:
            self.stats.last_error = f"finish before the new epoch: {type(err).__name__}: {err}"
        self.monitor = self.compiled.instantiate()
        self.seq_base = self.next_seq
        self.last_time = None
        self.marks = Marks()
        self.stats.flight_epochs += 1
        self.fabric.count("flight_epochs")
        cause = why or (f"source time went back from {old_time:.3f} s to {new_time:.3f} s on {key} "
                        "(vehicle reboot?)")
        message = f"new flight epoch: {cause}; the spec's state was reset"
        log.warning("spec %s: %s", self.name, message)
        value = {"old_time": old_time, "new_time": new_time, "key": key}
        pub = self._events.get(FLIGHT_EPOCH)
        if pub is None:
            pub = self._events[FLIGHT_EPOCH] = self.fabric.publisher(keys.event(self.vehicle, FLIGHT_EPOCH))
        self._send(pub, _pack("event", outputs.event(self.name, new_time, FLIGHT_EPOCH, value,
                                                      self.version, self.epoch), True), _ENC["event"])
        self._put_verdict(outputs.verdict(self.name, self.version, self.next_seq, new_time, "log", FLIGHT_EPOCH,
                                          {}, message))

    def _step(self, key: str, route: Route, payload: Any, seq: Any = None) -> None:
        t = source_time(payload)
        self.marks.consume(key, t, seq)
        if t is None:
            t = self.last_time if self.last_time is not None else _time.time()
        if self.last_time is not None and t < self.last_time:
            t = self.last_time  # arrivals from several topics can interleave: never go back
        if self.clock_hz and self.last_time is not None and (t - self.last_time) * self.clock_hz > MAX_TICKS:
            # a clock from another domain (wall time vs boot time) would make the spec tick
            # for hours in one step: refuse the sample, keep the clock
            self.stats.input_errors += 1
            self.stats.last_error = (
                f"source time jumps ahead by {t - self.last_time:.3g} s on {key} "
                f"(more than {MAX_TICKS} ticks at {self.clock_hz:g} Hz); sample skipped"
            )
            self.fabric.count("input_errors")
            return
        updates = {column: extract(payload) for column, extract in route.columns}
        bad = [c for c, v in updates.items() if non_finite(v)]
        if bad:  # NaN/inf would give false alarms ("outside the zone"): an input error
            self._input_error(f"non-finite value of {', '.join(bad)} on {key}; sample skipped")
            return
        self.last_time = float(t)
        self.stats.arrivals += 1
        if self.recorder:
            self.recorder.write(self.last_time, updates)
        try:
            instants = self.monitor.step(self.last_time, updates)
        except LolaRuntimeError as err:  # the monitor's state is gone: stop this spec only
            self._fail(f"runtime error: {err}")
            return
        except Exception as err:  # an input the spec cannot take: count, skip, go on
            self.stats.input_errors += 1
            self.stats.last_error = f"{type(err).__name__}: {err}"
            self.fabric.count("input_errors")
            self._checkpoint()
            return
        if instants:
            self.next_seq = instants[-1].seq + self.seq_base + 1
            self._cp_instants += len(instants)
        self._checkpoint()  # before the outputs: a checkpoint never runs ahead of what was published
        self._emit(instants)

    def fail(self, message: str) -> None:
        """Stop this spec from outside its step (the dispatcher's watchdog)."""
        if self.state == "running":
            self._fail(message)

    def _fail(self, message: str) -> None:
        self.state = "failed"
        self.stats.last_error = message
        log.error("spec %s failed: %s", self.name, message)
        if self.on_failure:
            self.on_failure(self, message)

    def finish(self) -> None:
        """Flush instants waiting on the future (with defaults) and stop."""
        if self.state == "running":
            try:
                self._emit(self.monitor.finish())
            except Exception as err:
                self.stats.last_error = f"finish: {type(err).__name__}: {err}"
            self.state = "stopped"
        if self.recorder:
            self.recorder.close()
            self.recorder = None

    def _emit(self, instants: list[Any]) -> None:
        for inst in instants:
            try:
                self._publish(inst)
            except Exception as err:  # a spec's output we cannot publish stops only this spec
                log.exception("spec %s failed while publishing", self.name)
                self._fail(f"publish: {type(err).__name__}: {err}")
                return

    def _publish(self, inst: Any) -> None:
        seq, t = inst.seq + self.seq_base, inst.time
        if seq <= self.suppress_upto or (self.suppress_until is not None and t <= self.suppress_until):
            self.suppressed += 1  # the previous owner published this instant already
            return
        if self.withhold_replay or self.withhold_left > 0:
            self.withhold_left -= 0 if self.withhold_replay else 1
            self.withheld += 1
        else:
            if seq <= self.seq_floor:  # never a seq the previous owner used
                shift = self.seq_floor + 1 - seq
                self.seq_base += shift
                self.next_seq += shift
                self.floor_skipped += shift
                seq += shift
            msg = outputs.monitor_output(self.name, self.version, seq, t, inst.outputs, self.fabric.id, self.epoch)
            self._send(self._out, _pack("monitor_output", msg, self.check), _ENC["monitor_output"])
            self.stats.instants += 1
            self.fabric.count("instants")
            self.fabric.count("published")
        triggers = inst.triggers
        actuations = inst.actuations
        if not (triggers or actuations or inst.log):
            return
        snapshot = inst.snapshot()
        for name, value in triggers:
            pub = self._events.get(name)
            if pub is None:
                pub = self._events[name] = self.fabric.publisher(keys.event(self.vehicle, name))
            self._send(pub, _pack("event", outputs.event(self.name, t, name, value, self.version, self.epoch), True), _ENC["event"])
            self._put_verdict(outputs.verdict(
                self.name, self.version, seq, t, "trigger", name, snapshot, f"{name} fired", value=value,
            ))
            self.stats.events += 1
            self.fabric.count("events")
            self.fabric.count("published")
        for verb, value in actuations:
            if self._held or (self.gate is not None and not self.gate()):
                self._held.append((None, (seq, t, verb, value, snapshot), ""))  # a command waits too
                continue
            self.fabric.actuate(self, seq, t, verb, value, snapshot)
        if inst.log:
            self._put_verdict(outputs.verdict(self.name, self.version, seq, t, "log", "log", snapshot, "log"))
            self.stats.logs += 1
            self.fabric.count("logs")

    def _put_verdict(self, payload: dict[str, Any]) -> None:
        if self.epoch and "epoch" not in payload:
            payload["epoch"] = self.epoch  # the owner's claim, as in its outputs and events
        self._send(self._verdict, _pack("verdict", payload, True), _ENC["verdict"])
        self.fabric.count("verdicts")
        self.fabric.count("published")

    def _send(self, pub: Any, data: bytes, encoding: str) -> None:
        if self._held or (self.gate is not None and not self.gate()):
            self._held.append((pub, data, encoding))  # after a freeze: not before the worker knows
            return
        pub.put(data, encoding=encoding)

    def flush_held(self) -> int:
        """The worker judged its pause harmless: send what was held, in order."""
        held, self._held = self._held, []
        for pub, data, encoding in held:
            if pub is None:
                self.fabric.actuate(self, *data)
            else:
                pub.put(data, encoding=encoding)
        return len(held)

    def drop_held(self) -> int:
        """This worker may have lost the spec while it was stopped: what it held never goes out."""
        n, self._held = len(self._held), []
        self.held_dropped += n
        return n

    # ---- any thread -------------------------------------------------------------------------
    def put_verdict(self, payload: dict[str, Any]) -> None:
        """Publish a verdict from outside the dispatcher (actuation replies)."""
        if not self.released:
            self._put_verdict(payload)

    def abandon(self, final: bool = False) -> None:
        """Stop without flushing (a move: the next owner continues from the checkpoint, so
        instants waiting on the future must not be emitted here with defaults)."""
        if final and self.state == "running":
            self._checkpoint(final=True)
        self.state = "moved"
        self._discard_queued = not final
        self.drop_held()
        if self.recorder:
            self.recorder.close(keep_empty=False)
            self.recorder = None

    def release(self) -> None:
        """Undeclare this runner's publishers (after `finish` or `abandon`)."""
        self.released = True
        self.released_publishers = [self._out, self._verdict, *self._events.values(), *([self._cp] if self._cp else [])]
        for pub in self.released_publishers:
            discard = getattr(pub, "discard", None) if self._discard_queued else None
            if discard is not None:
                discard()  # counted by the outbox (`outbox_discarded`)
            else:
                self.fabric.release(pub)
        self._events.clear()

    def describe(self) -> dict[str, Any]:
        s = self.stats
        return {
            "version": self.version,
            "vehicle": self.vehicle,
            "hash": self.entry.get("hash", "")[:12],
            "state": self.state,
            "freshness": self.fresh_text,
            "shadow": self.shadow,
            "keys": [r.key for r in self.routes],
            "arrivals": s.arrivals,
            "instants": s.instants,
            "input_errors": s.input_errors,
            "events": s.events,
            "actuations": s.actuations,
            "suppressed": s.suppressed,
            "logs": s.logs,
            "clock_held": s.clock_held,
            "flight_epochs": s.flight_epochs,
            "last_error": s.last_error,
            "epoch": self.epoch,
            "next_seq": self.next_seq,
            "checkpoints": self.checkpoints,
            "checkpoint_errors": self.checkpoint_errors,
            **({"replace": self.replace_report} if self.replace_report else {}),
        }
