"""A monitor worker: registry holder, membership watcher, owner of some specs, their runner.

Keys (declared together, PX4-module style):
  subscribes  argus/@specs/*                   registry puts (load/replace) and deletes (unload)
              argus/@workers/*/* (liveliness)   who else is alive, with which placement
              argus/@owners/*/*/* (liveliness)  who runs which spec since which takeover
              argus/@checkpoints/*             the owners' latest state of every spec
              whatever the owned specs bind     telemetry, events, other monitors, any key
              (and, in standby, the inputs of the specs this worker would take over)
  answers     argus/@specs/*                   every entry it holds (tombstones included)
              argus/@status/monitor/<id>       counters, owned specs, states, compile errors
              argus/@drain/<id>                hand every spec over, take no new one
  declares    argus/@workers/<placement>/<id>  liveliness token (withdrawn while draining)
              argus/@owners/<spec>/<id>/<epoch> one liveliness token per spec it runs
  publishes   argus/<v>/monitor/<spec>, argus/<v>/verdict/<spec>, argus/<v>/event/<name>,
              argus/@checkpoints/<spec>
  queries     argus/<v>/command/<verb>         actuations (rate-limited), reply -> verdict

One control thread applies registry, membership and claim changes and decides ownership
(ownership.py: sticky claims, rendezvous only for unclaimed specs); compiling happens there,
never on the hot path. Each vehicle's specs run on that vehicle's dispatcher thread
(dispatch.py); state moves with the spec (handover.py); a frozen worker is fenced (fence.py).
"""

from __future__ import annotations

import contextlib
import os
import queue
import threading
import time
from pathlib import Path
from typing import Any

import msgpack
import zenoh

from services.common import budget, codec, heap, keys, signing
from services.common.clock import wall
from services.common.config import settings_from_env
from services.common.service import Service, gather

from . import outputs, registry
from .binding import BindingError
from .dispatch import VehicleGroup
from .fence import FreezeFence
from .handover import STANDBY_DEPTH, StandbyBuffer, describe_gap
from .membership import Confirmer, bounded_epoch, confirmed_members, probe
from .outbox import DEFAULT_DEPTH, Outbox
from .ownership import Claim, decide
from .placement import WorkerRef, eligible
from .runner import SpecRunner

DEFAULT_STATE_DIR = "~/.local/state/argus"
RESYNC_S = 10.0  # seconds between two membership checks by liveliness get
# seconds between two registry anti-entropy rounds (ask every holder, merge, push back):
# a holder that missed a put (its subscriber was not yet known to the putting session)
# learns the entry within this time even if no new holder ever appears
REGISTRY_RESYNC_S = float(os.environ.get("ARGUS_REGISTRY_RESYNC_S", "2.0"))
# sources up to this many characters compile on their own lane (worker._compiled)
SMALL_SOURCE = 16 * 1024
# a new (or unfrozen) worker claims nothing for this long, so that it has seen the claims of
# the running owners before it could take a spec from them: a join never moves a spec
JOIN_GRACE_S = float(os.environ.get("ARGUS_JOIN_GRACE_S", "1.5"))
# a draining worker waits this long after leaving the membership, so that its successors
# subscribe to the inputs (standby) before it stops
DRAIN_WAIT_S = 1.0
# a worker token is only warned about (and counted in `unconfirmed_workers`) once it has
# stayed unconfirmed this long: a worker that is starting answers its first status query a
# probe or two after its token appears, and a warning every start is noise an operator
# learns to ignore; a phantom stays unconfirmed and is warned about after this grace
UNCONFIRMED_GRACE_S = float(os.environ.get("ARGUS_UNCONFIRMED_GRACE_S", "10.0"))


def default_state_dir() -> Path:
    """`$ARGUS_STATE_DIR/<fabric>/monitor` (or under ~/.local/state/argus): one registry per
    fabric (config.fabric_name), so a leftover spec of one fabric never reloads in another."""
    from services.common.config import fabric_name

    base = os.environ.get("ARGUS_STATE_DIR")
    root = Path(base) if base else Path(DEFAULT_STATE_DIR).expanduser()
    return root / fabric_name() / "monitor"


class CompilePending(Exception):
    """The spec is being compiled on the compiler thread."""


def compile_entry(entry: dict[str, Any]) -> Any:
    """Compile a registry entry's source (raises the compiler's LolaError on a bad spec)."""
    from services.lola import compile_spec

    filename = entry.get("filename") or f"{entry['name']}.lola"
    return compile_spec(entry["source"], filename, name=entry["name"])


class MonitorWorker(Service):
    kind = "monitor"

    def __init__(
        self,
        worker_id: str | None = None,
        *,
        placement: str = "ground",
        state_dir: Path | None = None,
        record_dir: Path | None = None,
        actuate_interval: float = 1.0,
        command_timeout: float = 5.0,
        check_outputs: bool = False,
        holder_only: bool = False,
        join_grace: float | None = None,
        trusted: signing.TrustStore | None = None,
        stale_after: float = 2.0,
        checkpoint_interval: float = 0.1,
        **kw: Any,
    ) -> None:
        super().__init__(worker_id, **kw)
        # spec provenance: with trusted keys, only entries an operator signed are held and run
        self.trust = trusted if trusted is not None else signing.trust_store()
        self.budget = budget.Budget.from_env()  # specs above it are refused (services/common/budget.py)
        lease_s = (kw.get("settings") or settings_from_env()).lease_ms / 1000.0
        self.placement = keys.chunk(placement, "placement")
        self.me = WorkerRef(self.placement, self.id)
        self.record_dir = record_dir
        self.check_outputs = check_outputs
        self.holder_only = holder_only
        self.command_timeout = command_timeout
        self.store = registry.RegistryStore(state_dir, accept=self._accept)
        for msg in self.store.load_errors:
            self.error(f"state: {msg}")
        self.members: set[WorkerRef] = set()
        # worker id -> placement of the members that answered as workers (membership.py):
        # a token alone is not counted, so phantom tokens cannot take specs away
        self.confirmed: dict[str, str] = {self.id: self.placement}
        self._unconfirmed: set[str] = set()
        self._unconfirmed_since: dict[str, float] = {}  # pending token -> first seen (monotonic)
        self._unconfirmed_warned: set[str] = set()
        self._confirmer: Confirmer | None = None
        self.runners: dict[str, SpecRunner] = {}
        self.failed: dict[str, dict[str, Any]] = {}
        self.groups: dict[str, VehicleGroup] = {}
        self.limiter = outputs.ActuationLimiter(actuate_interval)
        self._limiter_lock = threading.Lock()
        self._control: queue.SimpleQueue = queue.SimpleQueue()
        self._actuations: queue.Queue = queue.Queue(maxsize=64)
        self._syncing = threading.Event()
        self._sync_again = threading.Event()
        # sticky ownership (ownership.py) and handover (handover.py)
        self.claims: dict[str, dict[str, int]] = {}  # spec -> {worker id: epoch}, live tokens
        self.last_claimant: dict[str, str] = {}  # spec -> the worker that claimed it last
        self.alive_holders: set[str] = set()  # ids with a live status token (monitor services)
        self._awaiting_final: dict[str, float] = {}  # spec -> since when we wait for a final checkpoint
        self._claim_tokens: dict[str, Any] = {}
        self.known_epoch: dict[str, int] = {}
        self._checkpoints: dict[str, bytes] = {}  # spec -> latest raw checkpoint (any owner)
        self.draining = False
        self.join_grace = JOIN_GRACE_S if join_grace is None else join_grace
        self._claim_after = time.monotonic() + self.join_grace
        self.handovers: list[dict[str, Any]] = []
        self.stale_after = stale_after
        self.checkpoint_interval = checkpoint_interval
        self._fresh_checked = 0.0
        self.fence = FreezeFence(0.6 * lease_s, lambda gap: self._control.put(("frozen", gap)))
        # the runners' publishers, behind bounded queues and one sender thread (outbox.py):
        # a subscriber that stops reading costs shed outputs, counted, not a stalled dispatcher
        self.outbox = Outbox(self._declare_publisher, gate=self.fence.ok, count=self.counters.add,
                             depth=int(os.environ.get("ARGUS_OUTBOX_DEPTH", DEFAULT_DEPTH)))
        self.counters.add("shed", 0)  # listed by `argus status` from the start
        self._pause: dict[str, Any] | None = None  # a fence trip being judged
        self._vanished_at: dict[str, float] = {}  # worker id -> when its token went
        self._lease_s = lease_s
        self._pause_settle = lease_s + 0.5

        # registry holder: listen first, then ask the others, then answer; ask again whenever
        # another holder appears (a fresh session may not see the others at first, and two
        # parts of a split fabric merge their registries when they meet again)
        self._reg_sub = self.session.declare_subscriber(keys.spec_registry("*"), self._on_registry)
        self._sync_registry()
        self.serve(keys.spec_registry("*"), self._answer_registry)
        self._holders_sub = self.session.liveliness().declare_subscriber(
            keys.status(self.kind), self._on_holder, history=True
        )

        # membership: announce, then watch (subscriber + initial get); claims and checkpoints
        self._worker_token = None
        self._live_sub = None
        self._owners_sub = None
        self._cp_sub = None
        if not holder_only:
            self._cp_sub = self.session.declare_subscriber(keys.checkpoint("*"), self._on_checkpoint)
            self._owners_sub = self.session.liveliness().declare_subscriber(keys.owner(), self._on_owner, history=True)
            for reply in self.session.liveliness().get(keys.owner(), timeout=2.0):
                if reply.ok is not None:
                    self._claim(zenoh.SampleKind.PUT, str(reply.ok.key_expr))
            self._worker_token = self.session.liveliness().declare_token(keys.worker(self.placement, self.id))
            self._live_sub = self.session.liveliness().declare_subscriber(keys.worker(), self._on_member)
            for reply in self.session.liveliness().get(keys.worker(), timeout=2.0):
                if reply.ok is not None:
                    self._member(zenoh.SampleKind.PUT, str(reply.ok.key_expr))
            self.serve(keys.drain(self.id), self._answer_drain)
            self.confirmed.update(probe(self.session))
            self.confirmed[self.id] = self.placement
            self._confirmer = Confirmer(self.session, lambda found: self._control.put(("confirmed", found)), self.stopping)
            self._claim_after = time.monotonic() + self.join_grace
        if not holder_only:
            self.members.add(self.me)

        # two compile lanes: a big source (error recovery over thousands of declarations can
        # take seconds) never keeps a small spec loaded after it from starting
        self._compiler: queue.SimpleQueue = queue.SimpleQueue()
        self._compiler_small: queue.SimpleQueue = queue.SimpleQueue()
        self._compiler_thread = threading.Thread(target=self._compile_loop, args=(self._compiler,),
                                                 name="monitor:compile", daemon=True)
        self._compiler_small_thread = threading.Thread(target=self._compile_loop, args=(self._compiler_small,),
                                                       name="monitor:compile-small", daemon=True)
        self._compiler_thread.start()
        self._compiler_small_thread.start()
        self._control_thread = threading.Thread(target=self._control_loop, name="monitor:control", daemon=True)
        self._actuator_thread = threading.Thread(target=self._actuator_loop, name="monitor:actuate", daemon=True)
        self._control_thread.start()
        self._actuator_thread.start()
        # fail-stop (services/common/failstop.py): if one of these ends while the worker runs,
        # the process exits, its tokens go and the others take its specs over
        self.critical_threads += [self._control_thread, self._actuator_thread, self.fence._thread, self.outbox.thread,
                                  self._compiler_thread, self._compiler_small_thread]
        if self._confirmer is not None:
            self.critical_threads.append(self._confirmer._thread)
        self._control.put(("reconcile",))

    # ---- zenoh callbacks: only enqueue ------------------------------------------------------
    def _on_registry(self, sample: zenoh.Sample) -> None:
        att = sample.attachment.to_bytes() if sample.attachment is not None else None
        self._control.put(("registry", sample.kind, str(sample.key_expr), sample.payload.to_bytes(), str(sample.encoding), att))

    def _on_member(self, sample: zenoh.Sample) -> None:
        self._control.put(("member", sample.kind, str(sample.key_expr)))

    def _on_owner(self, sample: zenoh.Sample) -> None:
        self._control.put(("owner", sample.kind, str(sample.key_expr)))

    def _on_checkpoint(self, sample: zenoh.Sample) -> None:
        # latest value per spec: a slot, not a queue (decoded only at a takeover)
        name = str(sample.key_expr).rpartition("/")[2]
        if sample.kind == zenoh.SampleKind.DELETE:
            self._checkpoints.pop(name, None)
        else:
            self._checkpoints[name] = sample.payload.to_bytes()

    def _on_holder(self, sample: zenoh.Sample) -> None:
        self._control.put(("holder", sample.kind, str(sample.key_expr)))
        if sample.kind == zenoh.SampleKind.PUT and not str(sample.key_expr).endswith("/" + self.id):
            self._control.put(("sync",))

    # ---- registry holder --------------------------------------------------------------------
    def _ask_holders(self) -> list[dict[str, Any]]:
        """Every entry the other holders answer with (may wait for a slow one: never call it
        on the control thread)."""
        try:
            answers = gather(
                self.session, keys.spec_registry("*"), "spec_entry", timeout=2.0,
                on_bad=lambda key, err: self.error(f"bad registry answer on {key}: {err}"),
            )
        except zenoh.ZError as err:
            self.error(f"registry query failed: {err}")
            return []
        return [entry for _, entry in answers]

    def _sync_registry(self) -> None:
        self._merge_registry(self._ask_holders())

    def _sync_in_background(self) -> None:
        """Ask the holders on a short-lived thread; the answers come back as a control item,
        so a frozen holder never holds up ownership changes."""
        self._sync_again.set()
        if self._syncing.is_set():
            return  # the running sync asks once more when it is done
        self._syncing.set()

        def ask() -> None:
            try:
                while self._sync_again.is_set() and not self.stopping.is_set():
                    self._sync_again.clear()
                    self._control.put(("answers", self._ask_holders()))
            finally:
                self._syncing.clear()
                if self._sync_again.is_set() and not self.stopping.is_set():
                    self._control.put(("sync",))  # asked for in the last instant

        threading.Thread(target=ask, name="monitor:sync", daemon=True).start()

    def _merge_registry(self, answers: list[dict[str, Any]]) -> None:
        """Merge what the other holders know; tell them what only this holder knows."""
        # check each answer before consolidating: a forged entry with a huge version must not
        # hide the genuine current one that another holder answered
        theirs = registry.consolidate(e for e in answers if self._acceptable(e))
        for entry in theirs.values():
            self._apply(entry)
        for name, mine in self.store.all().items():
            if registry.newer(mine, theirs.get(name)) and answers:
                data, encoding = codec.encode("spec_entry", mine)
                self.session.put(keys.spec_registry(name), data, encoding=encoding)

    def _accept(self, entry: dict[str, Any]) -> None:
        """The store's check on every entry it would take (raises SignatureError)."""
        if self.trust.required:
            self.trust.verify(entry)

    def _acceptable(self, entry: dict[str, Any]) -> bool:
        try:
            codec.validate("spec_entry", entry)
            keys.chunk(entry["name"], "spec")
            self._accept(entry)
            return True
        except (codec.CodecError, keys.KeyError_, ValueError) as err:
            self._refuse(f"registry answer for {str(entry.get('name'))[:40]!r}", err)
            return False

    def _refuse(self, what: str, err: Any) -> None:
        self.counters.add("registry_refused")
        self.error(f"registry: refused {what}: {err}")

    def _apply(self, entry: dict[str, Any]) -> bool:
        try:
            return self.store.apply(entry)
        except (codec.CodecError, keys.KeyError_, ValueError) as err:  # SignatureError, RefusedEntry
            name = entry.get("name") if isinstance(entry, dict) else None
            self._refuse(f"entry {str(name)[:40]!r} v{entry.get('version') if isinstance(entry, dict) else '?'}", err)
            return False

    def _registry_sample(self, kind: Any, key: str, data: bytes, encoding: str, att: bytes | None) -> None:
        try:
            name = keys.parse(key)["name"]
        except keys.KeyError_ as err:
            self.error(f"registry: {err}")
            return
        if kind == zenoh.SampleKind.DELETE:
            if self.trust.required:
                # a delete carries no signature: on a signed fabric an unload is a signed tombstone put
                self._refuse(f"unsigned unload of {name}", "put a tombstone signed by an operator instead")
                return
            version = None
            if att:
                with contextlib.suppress(Exception):
                    version = int(msgpack.unpackb(att).get("version"))
            cur = self.store.get(name)
            if cur is None or cur.get("deleted"):
                return
            if version is not None and version < int(cur["version"]):
                return  # unload of a version that was already replaced
            if version is not None and version != int(cur["version"]):
                # a tombstone above the current version would bury every later load
                self._refuse(f"unload of {name} v{version}", f"the current version is {cur['version']}")
                return
            self._apply(registry.tombstone(cur, wall()))
            return
        try:
            _, entry = codec.decode(data, encoding, expect="spec_entry")
        except codec.CodecError as err:
            self._refuse(f"malformed put on {key}", err)
            return
        if entry.get("name") != name:
            self._refuse(f"put on {key}", f"it names spec {entry.get('name')!r}")
            return
        problem = registry.successor_problem(entry, self.store.get(name))
        if problem:
            # this holder may have missed versions (or someone pushes a poisoned one): do not
            # believe the put, ask the other holders, whose answers are checked the same way
            self.counters.add("registry_jumps")
            self.log.info("registry: put of %s not taken (%s); asking the other holders", name, problem)
            self._control.put(("sync",))
            return
        self._apply(entry)

    def _answer_registry(self, query: zenoh.Query) -> None:
        asked = zenoh.KeyExpr(str(query.key_expr))
        for name, entry in sorted(self.store.all().items()):
            key = keys.spec_registry(name)
            if asked.intersects(zenoh.KeyExpr(key)):
                data, encoding = codec.encode("spec_entry", entry)
                query.reply(key, data, encoding=encoding)

    # ---- claims -----------------------------------------------------------------------------
    def _claim(self, kind: Any, key: str) -> None:
        try:
            parts = keys.parse(key)
        except keys.KeyError_:
            return
        if parts.get("kind") != "owner":
            return
        name, wid, epoch = parts["name"], parts["id"], bounded_epoch(parts["epoch"])
        if epoch is None:
            self.counters.add("bad_claims")
            return
        held = self.claims.setdefault(name, {})
        if kind == zenoh.SampleKind.DELETE:
            if held.get(wid) == epoch:
                del held[wid]
        else:
            held[wid] = epoch
            self.known_epoch[name] = max(self.known_epoch.get(name, 0), epoch)
            self.last_claimant[name] = wid

    def _handing_over(self, name: str, now: float) -> bool:
        """True while the spec's previous owner is alive (its status token is there: it
        drains, or hands over on shutdown) and its final checkpoint has not arrived yet: a
        takeover from an older checkpoint would replay instants it already published. Gives
        up waiting after DRAIN_WAIT_S x 3 (then the standby's view of its outputs decides)."""
        prev = self.last_claimant.get(name)
        if prev is None or prev == self.id or prev not in self.alive_holders:
            self._awaiting_final.pop(name, None)
            return False
        cp = self._latest_checkpoint(name)
        if cp is not None and cp.get("final") and cp.get("worker") == prev:
            self._awaiting_final.pop(name, None)
            return False
        since = self._awaiting_final.setdefault(name, now)
        if now - since > 3 * DRAIN_WAIT_S:
            self.error(f"spec {name}: no final checkpoint from {prev} in {3 * DRAIN_WAIT_S:.0f} s; taking over anyway")
            self._awaiting_final.pop(name, None)
            return False
        return True

    def _declare_claim(self, name: str, epoch: int) -> None:
        self._release_claim(name)
        self._claim_tokens[name] = self.session.liveliness().declare_token(keys.owner(name, self.id, epoch))
        self.known_epoch[name] = max(self.known_epoch.get(name, 0), epoch)

    def _release_claim(self, name: str) -> None:
        tok = self._claim_tokens.pop(name, None)
        if tok is not None:
            with contextlib.suppress(Exception):
                tok.undeclare()

    def _latest_checkpoint(self, name: str) -> dict[str, Any] | None:
        raw = self._checkpoints.get(name)
        if raw is None:
            return None
        try:
            cp = codec.validate("checkpoint", codec.unpack(raw))
        except codec.CodecError as err:
            self.error(f"checkpoint of {name} unreadable: {err}")
            return None
        return cp if cp.get("spec") == name else None

    def _may_claim(self) -> bool:
        return not self.draining and not self.fence.tripped and time.monotonic() >= self._claim_after

    # ---- membership -------------------------------------------------------------------------
    def _member(self, kind: Any, key: str) -> None:
        try:
            parts = keys.parse(key)
        except keys.KeyError_:
            return
        ref = WorkerRef(parts["placement"], parts["id"])
        if kind == zenoh.SampleKind.DELETE:
            if ref != self.me:
                self.members.discard(ref)
                if not any(m.id == ref.id for m in self.members) and ref.id not in self._claimants():
                    # a new process with that id confirms anew (a draining worker keeps its
                    # confirmation while its claims live: they still decide who runs what)
                    self.confirmed.pop(ref.id, None)
                self._vanished_at[ref.id] = time.monotonic()
                if self._pause is not None:
                    self._pause["vanished"].add(ref.id)
        else:
            self.members.add(ref)

    def _confirmed(self, found: dict[str, str]) -> None:
        """Probe answers: confirmation sticks until the worker's token goes (one slow status
        answer must not make a live owner look absent)."""
        live = {m.id for m in self.members}
        for wid, placement in found.items():
            if wid in live or wid in self._claimants():
                self.confirmed[wid] = placement
        self.confirmed[self.id] = self.placement

    def _claimants(self) -> set[str]:
        return {w for held in self.claims.values() for w in held}

    def _check_confirmation(self) -> None:
        """Track tokens nobody has confirmed yet and keep probing fast while there are some;
        warn about (and count) those still unconfirmed after UNCONFIRMED_GRACE_S, once each."""
        pending = ({m.id for m in self.members} | self._claimants()) - set(self.confirmed)
        now = time.monotonic()
        since = {w: self._unconfirmed_since.get(w, now) for w in pending}
        overdue = {w for w, t in since.items() if now - t >= UNCONFIRMED_GRACE_S}
        new = overdue - self._unconfirmed_warned
        if new:
            self.counters.add("unconfirmed_workers", len(new))
            self.log.warning("unconfirmed worker tokens (no status answer as a worker for %g s): %s",
                             UNCONFIRMED_GRACE_S, ", ".join(sorted(new)[:5]) + (" ..." if len(new) > 5 else ""))
        self._unconfirmed_warned = (self._unconfirmed_warned | new) & pending
        self._unconfirmed_since = since
        self._unconfirmed = pending
        if self._confirmer is not None:
            self._confirmer.poke(bool(pending))

    # ---- control thread ---------------------------------------------------------------------
    def _resync_members(self) -> None:
        """Membership from a liveliness get: heals a missed event, and a DELETE of an old
        token that arrives after the same id came back."""
        found = {self.me}
        for reply in self.session.liveliness().get(keys.worker(), timeout=1.0):
            if reply.ok is not None:
                with contextlib.suppress(keys.KeyError_):
                    parts = keys.parse(str(reply.ok.key_expr))
                    found.add(WorkerRef(parts["placement"], parts["id"]))
        self.members = found
        keep = {m.id for m in found} | self._claimants()
        for wid in [w for w in self.confirmed if w not in keep and w != self.id]:
            del self.confirmed[wid]
        self._last_resync = time.monotonic()

    def _control_loop(self) -> None:
        self._last_resync = self._last_registry_sync = time.monotonic()
        self._heap = heap.Trimmer()
        while not self.stopping.is_set():
            try:
                item = self._control.get(timeout=0.5)
            except queue.Empty:
                item = ("idle",)
            now = time.monotonic()
            if self._pause is not None and now - self._pause["since"] > self._pause_settle:
                self._judge_pause()
                self._control.put(("resync",))
            if now - self._fresh_checked > 0.5:
                self._fresh_checked = now
                self._check_freshness(now)
                self._heap.maybe(now)  # freed memory back to the kernel (services/common/heap.py)
            if now - self._last_registry_sync > REGISTRY_RESYNC_S:
                self._last_registry_sync = now
                self._sync_in_background()
            if not self.holder_only and now - self._last_resync > RESYNC_S:
                self._control.put(("resync",))
            if item[0] == "idle" and self._unconfirmed and not self.holder_only:
                self._check_confirmation()  # a token may have passed its grace meanwhile
            if item[0] == "idle":
                if not self._awaiting_final:
                    continue
                item = ("reconcile",)  # a final checkpoint may have arrived (it is a slot, not an item)
            batch = [item]
            with contextlib.suppress(queue.Empty):
                while True:
                    batch.append(self._control.get_nowait())
            try:
                resync = sync = False
                for it in batch:
                    if it[0] == "registry":
                        self.counters.add("registry_updates")
                        self._registry_sample(*it[1:])
                    elif it[0] == "member":
                        self._member(*it[1:])
                        resync = resync or it[1] == zenoh.SampleKind.DELETE
                    elif it[0] == "resync":
                        resync = True
                    elif it[0] == "sync":
                        sync = True
                    elif it[0] == "answers":
                        self._merge_registry(it[1])
                    elif it[0] == "owner":
                        self._claim(*it[1:])
                    elif it[0] == "holder":
                        with contextlib.suppress(keys.KeyError_):
                            hid = keys.parse(it[2])["id"]
                            if it[1] == zenoh.SampleKind.DELETE:
                                self.alive_holders.discard(hid)
                            else:
                                self.alive_holders.add(hid)
                    elif it[0] == "confirmed":
                        self._confirmed(it[1])
                    elif it[0] == "frozen":
                        self._paused(it[1])
                    elif it[0] == "drain":
                        self._drain()
                        it[1].set()
                    elif it[0] == "stop":
                        return
                if sync:
                    self._sync_in_background()
                if resync and not self.holder_only:
                    self._resync_members()
                if not self.holder_only:
                    self._check_confirmation()
                if not self.holder_only and not self.stopping.is_set():
                    self.reconcile()
            except Exception as err:
                self.log.exception("control step failed")
                self.error(f"control step failed: {type(err).__name__}: {err}")

    def _members(self) -> set[WorkerRef]:
        """Workers that may take new specs: the live ones, this one unless it drains."""
        m = confirmed_members(set(self.members) | {self.me}, self.confirmed, self.me)
        if self.draining:
            m.discard(self.me)
        return m

    def reconcile(self) -> None:
        live = self.store.live()
        for name in [n for n in self.runners if n not in live]:
            self._stop(name)  # unloaded: flush and stop
        for name in [n for n in self.failed if n not in live]:
            del self.failed[name]
        for name in [n for n in self._checkpoints if n not in live]:
            self._checkpoints.pop(name, None)
        members = self._members()
        may_claim = self._may_claim()
        standby: set[str] = set()
        for name, entry in sorted(live.items()):
            cur = self.runners.get(name)
            claims = [Claim(e, w) for w, e in self.claims.get(name, {}).items()
                      if w != self.id and w in self.confirmed]
            known = self.known_epoch.get(name, 0)
            d = decide(name, entry["placement"], self.me, members, claims,
                       running_epoch=cur.epoch if cur is not None else None,
                       known_epoch=known, may_claim=may_claim)
            if d.action == "stop":
                self.log.info("spec %s: claim of %s wins; stopping here", name, d.holder)
                self._abandon(name)
                self.failed.pop(name, None)
                continue
            if d.action == "standby":
                standby.add(name)
                continue
            if d.action != "run":
                if name in self.failed and not eligible(entry["placement"], self.me):
                    del self.failed[name]
                continue
            if cur is not None and cur.version == entry["version"] and cur.entry["hash"] == entry["hash"]:
                continue
            bad = self.failed.get(name)
            if bad is not None and bad["version"] == entry["version"] and bad["hash"] == entry["hash"]:
                continue
            if cur is None and self._handing_over(name, time.monotonic()):
                standby.add(name)  # keep the standby copy until the final checkpoint is here
                continue
            self._start(entry, cur, d.epoch)
        self._standbys(standby, live)

    def _standbys(self, want: set[str], live: dict[str, dict[str, Any]]) -> None:
        """Keep a standby buffer for exactly the specs this worker would take over."""
        for g in self.groups.values():
            for name in [n for n in g.standbys if n not in want or n in self.runners]:
                g.drop_standby(name)
        for name in sorted(want):
            entry = live[name]
            g = self.groups.get(entry["vehicle"])
            if g is not None and name in g.standbys:
                continue
            try:
                keys.chunk(entry["vehicle"], "vehicle")
                from .binding import routes
                compiled = self._compiled(entry)
                rs = routes(list(compiled.inputs), entry["vehicle"])
            except Exception:
                continue  # it fails here too: nothing to keep (the owner reports it)
            self._group(entry["vehicle"]).add_standby(StandbyBuffer(
                name, tuple(r.key for r in rs), depth=STANDBY_DEPTH, output_key=keys.monitor(entry["vehicle"], name),
                checkpoint_key=keys.checkpoint(name)))

    def _compiled(self, entry: dict[str, Any]) -> Any:
        """The compiled spec, or CompilePending while the compiler thread works on it: a
        compile (a 256 KiB spec, error recovery over thousands of declarations) never runs
        on the control thread, so ownership changes and failover go on meanwhile. A compile
        error is cached and raised like the result."""
        cache = self.__dict__.setdefault("_compile_cache", {})
        key = (entry["name"], entry["hash"])
        if key in cache:
            got = cache[key]
            if isinstance(got, BaseException):
                raise got
            return got
        pending = self.__dict__.setdefault("_compiling", set())
        if key not in pending:
            pending.add(key)
            if len(cache) > 256:
                cache.clear()

            def job() -> None:
                try:
                    cache[key] = compile_entry(entry)
                except Exception as err:  # LolaError and anything else: raised where it is used
                    cache[key] = err
                finally:
                    pending.discard(key)
                    self._control.put(("compiled", key[0]))

            lane = self._compiler_small if len(entry.get("source") or "") <= SMALL_SOURCE else self._compiler
            lane.put(job)
        raise CompilePending(entry["name"])

    def _compile_loop(self, lane: queue.SimpleQueue) -> None:
        while True:
            job = lane.get()
            if job is None:
                return
            job()

    def _group(self, vehicle: str) -> VehicleGroup:
        g = self.groups.get(vehicle)
        if g is None:
            g = self.groups[vehicle] = VehicleGroup(
                self.session, vehicle, count=self.counters.add, error=self.error, fence=self.fence.ok,
            )
            self.critical_threads += [g._thread, g.watchdog.thread]
        return g

    def _start(self, entry: dict[str, Any], cur: SpecRunner | None, epoch: int = 1) -> None:
        name = entry["name"]
        try:
            keys.chunk(entry["vehicle"], "vehicle")
            compiled = self._compiled(entry)
            budget.enforce(compiled, name, self.budget)  # before instantiating: no 8 GB ring buffer
            runner = SpecRunner(
                entry, compiled, self, check_outputs=self.check_outputs,
                record_dir=self.record_dir, on_failure=self._runner_failed, stale_after=self.stale_after,
                checkpoint_interval=self.checkpoint_interval,
            )
        except CompilePending:
            return  # the compiler thread says when it is done (a "compiled" control item)
        except Exception as err:  # LolaError, a binding we cannot serve, a bad vehicle
            text = str(err) if not isinstance(err, BindingError | keys.KeyError_) else f"binding: {err}"
            self.failed[name] = {
                "version": entry["version"], "hash": entry["hash"], "state": "compile_error", "error": text,
            }
            self.counters.add("compile_errors")
            self.error(f"spec {name} v{entry['version']} not run: {text.splitlines()[0] if text else type(err).__name__}")
            self._error_verdict(entry, text)
            return
        self.failed.pop(name, None)
        if cur is not None and cur.vehicle == runner.vehicle:
            runner.epoch = cur.epoch
            self._group(runner.vehicle).replace_keeping_state(cur, runner, lambda rep: self._replaced(runner, cur, rep))
            self.counters.add("replaced")
        else:
            if cur is not None:
                self._stop(name)
            runner.epoch = epoch
            self._declare_claim(name, epoch)  # before the first output: the others defer to it
            cp = self._latest_checkpoint(name)
            self._group(runner.vehicle).take_over(
                runner, cp, lambda facts: self._taken_over(runner, cp, facts, cp is not None or epoch > 1),
            )
        self.runners[name] = runner
        self.counters.add("started")
        self.log.info("running spec %s v%s for %s", name, runner.version, runner.vehicle)

    def _stop(self, name: str) -> None:
        runner = self.runners.get(name)
        if runner is None:
            return
        # stopped between two instants, after the samples queued ahead of the unload: the status
        # lists it (running) until then, so "not running" means no more outputs are computed
        self._group(runner.vehicle).remove(runner)
        # ... and after its last outputs left the outbox (bounded: a stuck link may hold them)
        self.outbox.wait_closed(runner.released_publishers, timeout=3.0)
        self.runners.pop(name, None)
        self._release_claim(name)
        with self._limiter_lock:
            self.limiter.forget(name)
        self.counters.add("stopped")
        self.log.info("stopped spec %s v%s", name, runner.version)

    def _abandon(self, name: str, final: bool = False) -> None:
        """Stop running `name` here without flushing: it continues elsewhere."""
        runner = self.runners.pop(name, None)
        if runner is not None:
            self._group(runner.vehicle).abandon(runner, final=final)
            with self._limiter_lock:
                self.limiter.forget(name)
            self.counters.add("handed_over")
            self.log.info("handed spec %s v%s over", name, runner.version)
        if not final:
            self._release_claim(name)

    def _verdict_time(self, runner: SpecRunner) -> float:
        """The time of a verdict the worker says of a spec: the spec's source time; before its
        first input, the newest source time of its vehicle's other specs here (so a `waiting`
        verdict sits on the flight's clock, not at 1.8e9 among verdicts at t=4); wall time
        only when no spec of the vehicle has seen one."""
        if runner.last_time is not None:
            return runner.last_time
        seen = [r.last_time for r in list(self.runners.values())
                if r.vehicle == runner.vehicle and r.last_time is not None]
        return max(seen) if seen else wall()

    # ---- freshness --------------------------------------------------------------------------
    def _check_freshness(self, now: float) -> None:
        """Publish a `freshness` verdict when a spec goes blind (waiting, stale) or recovers."""
        for runner in list(self.runners.values()):
            if runner.state != "running":
                continue
            fr = runner.freshness
            state, text = fr.assess(now)
            runner.fresh_text = text
            if state == fr.reported or (fr.reported == "starting" and state == "ok"):
                fr.reported = state if state == "ok" else fr.reported
                continue
            if state == "waiting" and now - fr.started < fr.stale_after:
                continue  # give a new spec its first samples before calling it blind
            previous, fr.reported = fr.reported, state
            name = "recovered" if state == "ok" else state
            self.counters.add(f"freshness_{name}")
            message = text if state != "ok" else f"inputs flowing again (was {previous})"
            t = self._verdict_time(runner)
            with contextlib.suppress(Exception):
                runner.put_verdict(outputs.verdict(
                    runner.name, runner.version, runner.next_seq, t, "freshness", name, {}, message,
                    worker=self.id,
                ))

    # ---- handover ---------------------------------------------------------------------------
    def _taken_over(self, runner: SpecRunner, cp: dict[str, Any] | None, facts: dict[str, Any], moved: bool) -> None:
        """Dispatcher thread: report a takeover (a `handover` verdict) when the spec ran
        somewhere before; a first start says nothing."""
        if not moved and cp is None:
            return
        text, lost = describe_gap(facts["replayed"], facts["covered"], facts["evicted"], facts["short"], facts["standby"],
                                  facts.get("counted"))
        if facts.get("short") and facts.get("counted"):
            self.counters.add("takeover_lost_inputs", facts["counted"])
        if facts.get("suppressed"):
            text += f"; {facts['suppressed']} replayed instants were already published by the previous owner (not again)"
        if facts.get("withheld"):
            text += (f"; {facts['withheld']} outputs withheld (the previous owner may have sent them to others "
                     "before it died: seq skips them; their triggers were raised again)")
        if facts.get("skipped_seq"):
            text += f"; seq skips {facts['skipped_seq']} numbers (what the previous owner may have used after its checkpoint)"
            if facts["standby"] and lost == 0 and not facts.get("by_time"):
                lost = facts["skipped_seq"]  # published by the previous owner, missing from this state
        if cp is None:
            head = "resumed with no checkpoint: every stream restarted from its initial state"
        else:
            head = (f"resumed from the checkpoint of {cp.get('worker')} (epoch {cp.get('epoch')}, "
                    f"v{cp.get('version')}) at seq {cp.get('seq')}")
            if facts.get("note"):
                head += f"; {facts['note']}"
            if facts.get("restarted"):
                head += f"; restarted from initial state: {', '.join(facts['restarted'])}"
        record = {
            "spec": runner.name, "epoch": runner.epoch, "from": cp.get("worker") if cp else None,
            "seq": cp.get("seq") if cp else None, "lost": lost, "replayed": facts["replayed"],
            "restarted": facts.get("restarted", list(runner.compiled.streams) if cp is None else []),
            "standby": facts["standby"], "suppressed": facts.get("suppressed", 0),
            "withheld": facts.get("withheld", 0),
            "skipped_seq": facts.get("skipped_seq", 0),
        }
        self.handovers.append(record)
        del self.handovers[:-20]
        self.counters.add("takeovers")
        if lost is None or lost:
            self.counters.add("takeover_gaps")
        t = self._verdict_time(runner)
        with contextlib.suppress(Exception):
            runner.put_verdict(outputs.verdict(
                runner.name, runner.version, runner.next_seq, t, "handover", "resumed" if cp else "restarted",
                {}, f"{head}; {text}", worker=self.id, lost=lost, replayed=facts["replayed"],
                previous=cp.get("worker") if cp else None, restarted=record["restarted"],
                withheld=facts.get("withheld", 0),
            ))

    def _replaced(self, new: SpecRunner, old: SpecRunner, report: dict[str, Any] | None) -> None:
        """Dispatcher thread: a hot replace kept the state of the unchanged streams."""
        if report is None:
            return
        new.stats.last_error = ""
        self.log.info("spec %s v%s -> v%s: kept %s, restarted %s", new.name, old.version, new.version,
                      report.get("restored"), report.get("restarted"))
        new.replace_report = report

    def _paused(self, gap: float) -> None:
        """The fence tripped: this process did not run for `gap` s. Publish nothing (the
        dispatchers keep the samples) until it is clear whether the others gave up on this
        worker: wait a lease and a half, then judge (`_judge_pause`)."""
        if self._pause is None:
            self.log.warning("process paused for %.2f s: holding every spec until the fabric is checked", gap)
            self.counters.add("pauses")
            now = time.monotonic()
            # peers whose tokens went while we were stopped or since we woke (the zenoh
            # threads may have run before the fence noticed)
            recent = {w for w, t in self._vanished_at.items() if t >= now - gap - 1.0}
            self._pause = {"since": now, "gap": gap, "vanished": recent,
                           "peers": len(self.members - {self.me}) + len(recent)}

    def _judge_pause(self) -> None:
        """If a peer dropped this worker (its link closed: its tokens vanished here) or took
        one of its specs (a claim that outranks ours), this worker may have been replaced:
        drop everything and rejoin. Otherwise nobody noticed: step the kept samples, go on."""
        pause, self._pause = self._pause, None
        assert pause is not None
        lost = sorted(
            n for n, r in self.runners.items()
            if decide(n, r.entry["placement"], self.me, self._members(),
                      [Claim(e, w) for w, e in self.claims.get(n, {}).items() if w != self.id],
                      running_epoch=r.epoch).action == "stop"
        )
        # a peer whose token went during the pause and is back now is alive: it dropped our
        # link, so it saw us die and may have taken over; one still gone has died itself
        alive = {m.id for m in self.members} - {self.id}
        if set(pause["vanished"]) - alive and time.monotonic() - pause["since"] < self._pause_settle + 3.0:
            self._pause = pause  # not back yet: dead, or still reconnecting to us? ask again soon
            return
        dropped = sorted(set(pause["vanished"]) & alive)
        # with live peers around, a pause longer than what they wait for us may have made
        # them take over even if their claims have not reached us yet: when in doubt, step back
        doubt = bool(alive) and pause["gap"] > 0.75 * self._lease_s
        if dropped or lost or doubt:
            why = (f"peers {', '.join(dropped)} dropped the link" if dropped
                   else f"specs {', '.join(lost)} were taken over" if lost
                   else "longer than the peers' lease")
            for g in self.groups.values():
                g.drop_held()
            self._unfreeze(pause["gap"], why)
            return
        replayed = sum(g.resume(self.fence.reset) for g in self.groups.values())
        if not self.groups:
            self.fence.reset()
        self.log.info("pause of %.2f s: nobody took over; resumed, %d held samples stepped", pause["gap"], replayed)
        if pause["gap"] > 0.75 * self._lease_s:
            # longer than a peer waits for us: the publishers may have dropped their links
            # to this process, and what they sent meanwhile is gone. Say so.
            for runner in list(self.runners.values()):
                t = self._verdict_time(runner)
                with contextlib.suppress(Exception):
                    runner.put_verdict(outputs.verdict(
                        runner.name, runner.version, runner.next_seq, t, "gap", "paused", {},
                        f"worker {self.id} was paused for {pause['gap']:.1f} s, longer than the link lease: "
                        "inputs sent meanwhile may be lost (count unknown); no other worker took over",
                        worker=self.id, lost=None,
                    ))

    def _unfreeze(self, gap: float, why: str = "") -> None:
        """This process did not run for `gap` s (more than the fence allows) and another
        worker may own its specs now. Drop them all unpublished and rejoin like a new worker."""
        self.error(f"process was frozen for {gap:.1f} s{' (' + why + ')' if why else ''}: "
                   f"dropping {len(self.runners)} specs and rejoining")
        self.counters.add("freezes")
        for name in list(self.runners):
            self._abandon(name)
        for name in list(self._claim_tokens):
            self._release_claim(name)
        for g in self.groups.values():
            for name in list(g.standbys):
                g.drop_standby(name)
        self._claim_after = time.monotonic() + max(self.join_grace, 2.0)
        self.fence.reset()

    def _answer_drain(self, query: zenoh.Query) -> None:
        done = threading.Event()
        self._control.put(("drain", done))
        done.wait(DRAIN_WAIT_S + 10.0)
        payload, encoding = codec.encode("service_status", self.status())
        query.reply(keys.drain(self.id), payload, encoding=encoding)

    def _drain(self) -> None:
        """Hand every spec over: leave the membership (no new spec comes here; the successors
        start their standby copies), wait for them, then stop each spec after a final
        checkpoint and withdraw its claim (control thread; blocks it for about a second)."""
        if self.draining and not self.runners:
            return
        self.draining = True
        if self._worker_token is not None:
            with contextlib.suppress(Exception):
                self._worker_token.undeclare()
            self._worker_token = None
        others = [m for m in self.members if m != self.me]
        if self.runners and others:
            time.sleep(DRAIN_WAIT_S)
        for name in list(self.runners):
            self._abandon(name, final=True)
        if self._claim_tokens:
            self.outbox.flush(2.0)  # the final checkpoints leave this process first (outbox.py)
            time.sleep(0.2)  # the final checkpoints travel ahead of the claim withdrawals
        for name in list(self._claim_tokens):
            self._release_claim(name)

    def _runner_failed(self, runner: SpecRunner, message: str) -> None:
        """Dispatcher thread: report a spec that stopped working (the others go on)."""
        self.error(f"spec {runner.name} v{runner.version} failed: {message.splitlines()[0]}")
        t = self._verdict_time(runner)
        with contextlib.suppress(Exception):
            runner.put_verdict(outputs.verdict(
                runner.name, runner.version, runner.stats.instants, t, "error", "runtime", {}, message,
            ))

    def _error_verdict(self, entry: dict[str, Any], text: str) -> None:
        with contextlib.suppress(Exception):
            payload = outputs.verdict(
                entry["name"], int(entry["version"]), 0, wall(), "error", "compile", {}, text,
            )
            data, encoding = codec.encode("verdict", payload)
            self.session.put(keys.verdict(entry["vehicle"], entry["name"]), data, encoding=encoding)

    # ---- Fabric (used by runners) -----------------------------------------------------------
    def publisher(self, key: str) -> Any:
        return self.outbox.publisher(key)

    def _declare_publisher(self, key: str) -> Any:
        return self.session.declare_publisher(key, express=False, congestion_control=zenoh.CongestionControl.BLOCK)

    def release(self, publisher: Any) -> None:
        """After what it has queued is sent (outbox.py)."""
        with contextlib.suppress(Exception):
            publisher.undeclare()

    def count(self, name: str, n: int = 1) -> None:
        self.counters.add(name, n)

    def actuate(self, runner: SpecRunner, seq: int, time_: float, verb: str, value: Any, snapshot: dict) -> None:
        if verb not in outputs.COMMAND_VERBS:  # the compiler refuses these; a stale entry may not
            self.counters.add("actuation_errors")
            with self._limiter_lock:  # one error verdict per verb and interval, not one per instant
                allowed = self.limiter.allow(runner.name, "error:" + verb, time_)
                self.limiter.done(runner.name, "error:" + verb)
            if allowed:
                runner.put_verdict(outputs.verdict(
                    runner.name, runner.version, seq, time_, "error", verb, snapshot,
                    f"actuate {verb}: not a command verb ({', '.join(outputs.COMMAND_VERBS)})",
                ))
            return
        with self._limiter_lock:
            allowed = self.limiter.allow(runner.name, verb, time_)
            if allowed and runner.shadow:
                self.limiter.done(runner.name, verb)
        if not allowed:
            runner.stats.suppressed += 1
            self.counters.add("actuations_suppressed")
            return
        if runner.shadow:  # shadow mode: say what would be sent, send nothing
            args = outputs.command_args(verb, value)
            runner.stats.actuations += 1
            self.counters.add("shadow_actuations")
            runner.put_verdict(outputs.verdict(
                runner.name, runner.version, seq, time_, "actuate", verb, snapshot,
                f"shadow: {verb} {args} not sent", command=args, shadow=True,
            ))
            return
        try:
            self._actuations.put_nowait((runner, seq, time_, verb, value, snapshot))
        except queue.Full:
            with self._limiter_lock:
                self.limiter.done(runner.name, verb)
            self.counters.add("dropped")

    def _actuator_loop(self) -> None:
        while True:
            item = self._actuations.get()
            if item is None:
                return
            runner, seq, time_, verb, value, snapshot = item
            try:
                self._send_command(runner, seq, time_, verb, value, snapshot)
            except Exception as err:
                self.error(f"actuation {runner.name}/{verb} failed: {type(err).__name__}: {err}")
            finally:
                with self._limiter_lock:
                    self.limiter.done(runner.name, verb)

    def _send_command(self, runner: SpecRunner, seq: int, time_: float, verb: str, value: Any, snapshot: dict) -> None:
        cmd = {
            "verb": verb,
            "args": outputs.command_args(verb, value),
            "timeout": self.command_timeout,
            "source": f"monitor/{self.id}/{runner.name}",
        }
        data, encoding = codec.encode("command", cmd)
        reply: Any = None
        message = "no reply (is a bridge serving this vehicle?)"
        for r in self.session.get(
            keys.command(runner.vehicle, verb), payload=data, encoding=encoding, timeout=self.command_timeout + 1.0
        ):
            if r.ok is not None:
                try:
                    _, reply = codec.decode(r.ok.payload.to_bytes(), str(r.ok.encoding), expect="command_reply")
                    message = f"{verb}: {reply['result']}" + (f" ({reply['reason']})" if reply.get("reason") else "")
                except codec.CodecError as err:
                    message = f"{verb}: unreadable reply: {err}"
            elif r.err is not None:
                message = f"{verb}: error reply: {r.err.payload.to_string()}"
            break
        runner.stats.actuations += 1
        self.counters.add("actuations")
        runner.put_verdict(outputs.verdict(
            runner.name, runner.version, seq, time_, "actuate", verb, snapshot, message,
            command=cmd["args"], reply=reply,
        ))

    # ---- status -----------------------------------------------------------------------------
    def info(self) -> dict[str, Any]:
        specs = {name: r.describe() for name, r in sorted(self.runners.items())}
        for name, bad in sorted(self.failed.items()):
            specs.setdefault(name, {}).update(
                {"failed_version": bad["version"], "error": bad["error"]}
                if name in self.runners
                else {"version": bad["version"], "state": bad["state"], "error": bad["error"]}
            )
        standby = {n: b.describe() for g in self.groups.values() for n, b in sorted(g.standbys.items())}
        return {
            "placement": self.placement,
            "role": "holder" if self.holder_only else "worker",
            "draining": self.draining,
            "signatures": (f"required ({len(self.trust.keys)} trusted keys)" if self.trust.required
                           else "not required (open fabric: unsigned specs run)"),
            "workers": sorted(f"{m.placement}/{m.id}" for m in self.members),
            "unconfirmed": sorted(self._unconfirmed)[:20],
            "claims": {n: dict(sorted(c.items())) for n, c in sorted(self.claims.items()) if c},
            "standby": standby,
            "handovers": list(self.handovers),
            "freshness": {n: r.fresh_text for n, r in sorted(self.runners.items()) if r.fresh_text != "ok"},
            "fence_trips": self.fence.trips,
            "specs": specs,
            "registry": {n: e["version"] for n, e in sorted(self.store.live().items())},
            "state_dir": str(self.store.dir) if self.store.dir else None,
            "queued": sum(g.pending() for g in self.groups.values()),
            "dispatch_ms": {v: g.latency() for v, g in sorted(self.groups.items())},
            "outbox": self.outbox.info(),
        }

    # ---- lifecycle --------------------------------------------------------------------------
    def close(self) -> None:
        if self._closed:
            return
        # hand the specs over with their state (drain), then leave
        if not self.holder_only and self.runners and self._control_thread.is_alive():
            done = threading.Event()
            self._control.put(("drain", done))
            done.wait(DRAIN_WAIT_S + 5.0)
        self.fence.close()
        for decl in (self._worker_token, self._live_sub, self._holders_sub, self._reg_sub,
                     self._owners_sub, self._cp_sub, *self._claim_tokens.values()):
            if decl is not None:
                with contextlib.suppress(Exception):
                    decl.undeclare()
        self._control.put(("stop",))
        self._control_thread.join(timeout=5)
        for name in list(self.runners):
            with contextlib.suppress(Exception):
                self._stop(name)
        for g in self.groups.values():
            g.close()
        self._actuations.put(None)
        self._compiler.put(None)
        self._compiler_small.put(None)
        self._actuator_thread.join(timeout=2)
        self.outbox.close(2.0)  # the last outputs and final checkpoints, then the publishers
        time.sleep(0)  # let the last puts leave before the session closes
        super().close()
