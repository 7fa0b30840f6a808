"""The worker's publishers behind bounded queues: one slow subscriber cannot stall monitoring.

Zenoh's BLOCK congestion control makes a `put` wait while the transmit queue of a link it
goes to is full; a subscriber that stops reading (a frozen process, a stuck dashboard) fills
that queue, and the dispatcher that put on it stopped stepping every spec of the vehicle —
its inbox overflowed and inputs were dropped (issues 13 and 18). Here the dispatcher only
appends to a queue; one sender thread does the puts (BLOCK: Zenoh itself loses nothing
silently), in the order they were made across every publisher, so a checkpoint never
overtakes the outputs before it. Each publisher may have at most `depth` samples waiting:
one more is shed and counted per key (`shed` in the worker's counters and `outbox` in its
status), never silently. While the sender waits on a congested link the specs keep stepping,
and what they produce beyond the bound is shed, counted.

The worker's freeze fence (fence.py) gates the sender too: a process stopped between an
enqueue and its put must not speak for a spec it may have lost, so while the fence is down
nothing is sent; a publisher whose spec moved away is `discard`ed (its queue dropped and
counted), one that ended normally is flushed and then undeclared.
"""

from __future__ import annotations

import collections
import contextlib
import threading
import time
from collections.abc import Callable
from typing import Any

DEFAULT_DEPTH = 1024


class Outlet:
    """One key's publisher as the runners see it (`put`, `undeclare`, `discard`)."""

    __slots__ = ("gone", "key", "outbox", "pub", "queued", "sent", "shed")

    def __init__(self, key: str, pub: Any, outbox: Outbox) -> None:
        self.key, self.pub, self.outbox = key, pub, outbox
        self.queued = 0  # waiting in the outbox, or being put
        self.shed = 0  # refused because `depth` were waiting
        self.sent = 0
        self.gone = False  # discarded or undeclared: nothing more is queued or sent

    def put(self, data: bytes, encoding: str | None = None) -> None:
        self.outbox.enqueue(self, data, encoding)

    def undeclare(self) -> None:
        """Send what is queued, then undeclare the Zenoh publisher (on the sender thread)."""
        self.outbox.close_outlet(self)

    def discard(self) -> int:
        """Forget what is queued (counted) and undeclare: the spec continues elsewhere."""
        return self.outbox.discard(self)


class Outbox:
    """Bounded per-publisher queues in front of Zenoh publishers, one sender thread."""

    def __init__(
        self,
        declare: Callable[[str], Any],
        *,
        depth: int = DEFAULT_DEPTH,
        gate: Callable[[], bool] | None = None,
        count: Callable[[str, int], None] | None = None,
        name: str = "monitor:outbox",
    ) -> None:
        self.declare = declare
        self.depth = max(1, depth)
        self.gate = gate
        self._count = count or (lambda name, n: None)
        self._cond = threading.Condition(threading.Lock())
        self._fifo: collections.deque[tuple[Outlet, bytes | None, str | None]] = collections.deque()
        self._outlets: dict[int, Outlet] = {}
        self._busy = False  # the sender holds entries taken from the fifo
        self._stopping = False
        self.sent = 0
        self.shed = 0
        self.discarded = 0
        self.shed_by_key: dict[str, int] = {}
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.thread.start()

    # ---- any thread ---------------------------------------------------------------------
    def publisher(self, key: str) -> Outlet:
        outlet = Outlet(key, self.declare(key), self)
        with self._cond:
            self._outlets[id(outlet)] = outlet
        return outlet

    def enqueue(self, outlet: Outlet, data: bytes, encoding: str | None) -> None:
        with self._cond:
            if outlet.gone or self._stopping:
                shed = True
            elif outlet.queued >= self.depth:
                shed = True
            else:
                shed = False
                outlet.queued += 1
                self._fifo.append((outlet, data, encoding))
                if len(self._fifo) == 1:
                    self._cond.notify()
            if shed:
                outlet.shed += 1
                self.shed += 1
                self.shed_by_key[outlet.key] = self.shed_by_key.get(outlet.key, 0) + 1
        if shed:
            self._count("shed", 1)

    def close_outlet(self, outlet: Outlet) -> None:
        with self._cond:
            if outlet.gone:
                return
            outlet.gone = True
            self._fifo.append((outlet, None, None))
            if len(self._fifo) == 1:
                self._cond.notify()

    def discard(self, outlet: Outlet) -> int:
        with self._cond:
            n = outlet.queued
            outlet.queued = 0
            self.discarded += n
            outlet.gone = True
            self._fifo.append((outlet, None, None))  # the sender skips its entries, then undeclares
            if len(self._fifo) == 1:
                self._cond.notify()
        if n:
            self._count("outbox_discarded", n)
        return n

    def flush(self, timeout: float = 5.0) -> bool:
        """Wait until everything queued before this call was sent (or discarded)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._fifo or self._busy:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(min(left, 0.05))
        return True

    def wait_closed(self, outlets: list[Any], timeout: float = 5.0) -> bool:
        """Wait until these outlets' queues are sent (or discarded) and they are undeclared:
        a spec reported stopped publishes nothing more."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while any(id(o) in self._outlets for o in outlets):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(min(left, 0.05))
        return True

    def pending(self) -> int:
        with self._cond:
            return len(self._fifo)

    def info(self) -> dict[str, Any]:
        """For the worker's status: what waits, what went out, what was shed (per key)."""
        with self._cond:
            return {"depth": self.depth, "queued": len(self._fifo), "sent": self.sent,
                    "shed": self.shed, "discarded": self.discarded,
                    "shed_by_key": dict(sorted(self.shed_by_key.items()))}

    def close(self, timeout: float = 2.0) -> None:
        """Send what is queued (up to `timeout`), undeclare every publisher, stop."""
        self.flush(timeout)
        with self._cond:
            self._stopping = True
            self._cond.notify()
        self.thread.join(timeout=timeout)
        for outlet in list(self._outlets.values()):
            with contextlib.suppress(Exception):
                outlet.pub.undeclare()
        self._outlets.clear()

    # ---- the sender thread --------------------------------------------------------------
    def _run(self) -> None:
        cond, fifo = self._cond, self._fifo
        while True:
            with cond:
                self._busy = False
                cond.notify_all()  # flush() waiters
                while not fifo and not self._stopping:
                    cond.wait()
                if not fifo:
                    return
                batch = list(fifo)
                fifo.clear()
                self._busy = True
            for outlet, data, encoding in batch:
                self._send(outlet, data, encoding)

    def _send(self, outlet: Outlet, data: bytes | None, encoding: str | None) -> None:
        """One entry: a put (data), or the undeclaring of `outlet` (None)."""
        if data is None:
            with contextlib.suppress(Exception):
                outlet.pub.undeclare()
            with self._cond:
                self._outlets.pop(id(outlet), None)
                self._cond.notify_all()  # wait_closed() waiters
            return
        gate = self.gate
        while gate is not None and not gate():
            # fenced (fence.py): hold until the worker resumes, or discards this outlet
            if outlet.queued == 0:
                return
            if self._stopping:  # closing while fenced: never sent, counted
                with self._cond:
                    outlet.queued -= 1
                    self.discarded += 1
                return
            time.sleep(0.01)
        if outlet.queued == 0:  # discarded meanwhile
            return
        try:
            outlet.pub.put(data, encoding=encoding)
        except Exception:  # a session closing under us: counted as shed, never raised here
            with self._cond:
                if outlet.queued > 0:
                    outlet.queued -= 1
                outlet.shed += 1
                self.shed += 1
                self.shed_by_key[outlet.key] = self.shed_by_key.get(outlet.key, 0) + 1
            self._count("shed", 1)
            return
        with self._cond:  # counted as waiting until its put returned (the depth includes it)
            if outlet.queued > 0:
                outlet.queued -= 1
            outlet.sent += 1
            self.sent += 1
