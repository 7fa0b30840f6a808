"""The worker's outbox (services/monitor/outbox.py): bounded per-publisher queues in front of
BLOCK publishers, one sender thread. A subscriber that never reads must cost counted sheds,
never a caller (the dispatcher) that waits; what is not shed arrives, in order."""

from __future__ import annotations

import dataclasses
import threading
import time
from typing import Any

import zenoh

from services.common.config import settings_from_env, zenoh_config
from services.monitor.outbox import Outbox
from tests.support import wait_until


class Recorded:
    """A publisher that records what it is given (the pure tests: no Zenoh)."""

    def __init__(self, key: str, log: list[tuple[str, Any]]) -> None:
        self.key, self.log = key, log

    def put(self, data: bytes, encoding: str | None = None) -> None:
        self.log.append((self.key, data))

    def undeclare(self) -> None:
        self.log.append((self.key, "undeclared"))


def recording_outbox(depth: int = 4, gate: Any = None) -> tuple[Outbox, list[tuple[str, Any]], dict[str, int]]:
    log: list[tuple[str, Any]] = []
    counts: dict[str, int] = {}

    def count(name: str, n: int) -> None:
        counts[name] = counts.get(name, 0) + n

    return Outbox(lambda key: Recorded(key, log), depth=depth, gate=gate, count=count), log, counts


def test_puts_leave_in_the_order_they_were_made_across_publishers() -> None:
    box, log, _ = recording_outbox(depth=100)
    try:
        out, cp = box.publisher("out"), box.publisher("cp")
        for i in range(20):
            (cp if i % 3 == 0 else out).put(str(i).encode())
        assert box.flush(30.0)
        assert [int(d) for _, d in log] == list(range(20))
        assert box.info()["sent"] == 20 and box.info()["shed"] == 0
    finally:
        box.close()


def test_while_the_fence_is_down_nothing_is_sent_then_everything_in_order() -> None:
    up = [False]
    box, log, _ = recording_outbox(depth=100, gate=lambda: up[0])
    try:
        out = box.publisher("out")
        for i in range(5):
            out.put(str(i).encode())
        assert not box.flush(0.3)  # held: the process may have lost its specs while stopped
        assert log == []
        up[0] = True
        assert box.flush(30.0)
        assert [d for _, d in log] == [b"0", b"1", b"2", b"3", b"4"]
    finally:
        box.close()


def test_a_moved_spec_s_queue_is_discarded_and_counted_an_ended_one_is_flushed() -> None:
    up = [False]
    box, log, counts = recording_outbox(depth=100, gate=lambda: up[0])
    try:
        moved, ended = box.publisher("moved"), box.publisher("ended")
        for i in range(3):
            moved.put(b"m%d" % i)
            ended.put(b"e%d" % i)
        assert moved.discard() == 3  # moved away: never sent next to the successor's outputs
        ended.undeclare()  # ended here: its last outputs still go out, then the publisher
        moved.put(b"late")  # a put after the end is refused, counted
        up[0] = True
        assert box.flush(30.0)
        assert log == [("ended", b"e0"), ("ended", b"e1"), ("ended", b"e2"), ("moved", "undeclared"),
                       ("ended", "undeclared")]
        info = box.info()
        assert info["discarded"] == 3 and counts["outbox_discarded"] == 3
        assert info["shed_by_key"] == {"moved": 1} and counts["shed"] == 1
    finally:
        box.close()


def test_a_subscriber_that_never_reads_costs_counted_sheds_not_a_waiting_caller(mesh) -> None:
    """The hostile case through real Zenoh: the subscriber's callback blocks (its session
    reads nothing more from the link), the sender's BLOCK put waits on the full link, and
    the caller's puts keep returning: up to `depth` wait per key, the rest is shed and
    counted per key. Once the subscriber reads again, every put that was not shed arrives."""
    # a long lease and block timeout: Zenoh must neither drop the stuck link nor give up
    # the blocked put during the test (either would lose samples silently, not shed them)
    settings = dataclasses.replace(settings_from_env(mesh), lease_ms=120_000)
    conf = zenoh_config(settings)
    conf.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close", "120000000")
    reader = zenoh.open(zenoh_config(settings))
    writer = zenoh.open(conf)
    reading = threading.Event()
    got: list[int] = []

    def never_reads(sample: zenoh.Sample) -> None:
        got.append(len(sample.payload.to_bytes()))
        reading.wait()  # zenoh's thread for this link is stuck here until the end

    sub = reader.declare_subscriber("argus/test/slow", never_reads)
    box = Outbox(lambda key: writer.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK),
                 depth=4)
    try:
        slow, fast = box.publisher("argus/test/slow"), box.publisher("argus/test/fast")
        slow_puts = 0

        def put_and_wait_sent(data: bytes, timeout: float) -> bool:
            """Put one sample; whether its put returned within `timeout` s."""
            nonlocal slow_puts
            before = slow.sent
            slow.put(data)
            slow_puts += 1
            deadline = time.monotonic() + timeout
            while slow.sent == before:
                if time.monotonic() > deadline:
                    return False
                time.sleep(0.001)
            return True

        # until the subscriber has its first sample: from then on it reads nothing
        for _ in range(600):
            put_and_wait_sent(b"probe", 10.0)
            if got:
                break
            time.sleep(0.05)
        assert got, "the subscriber never received a sample"
        # fill the socket buffers and Zenoh's queue until one put does not return
        blob = bytes(1 << 20)
        for _ in range(500):
            if not put_and_wait_sent(blob, 2.0):
                break
        else:
            raise AssertionError("500 MB went into a link nobody reads and no put waited")
        print(f"the put of sample {slow_puts} (1 MiB each after the probes) waits")
        sent_before = box.info()["sent"]
        made = 0
        done = threading.Event()

        def caller() -> None:  # the dispatcher's part: these must all return
            nonlocal made
            nonlocal slow_puts
            for i in range(20):
                slow.put(blob)
                fast.put(b"%d" % i)
                made += 2
                slow_puts += 1
            done.set()

        th = threading.Thread(target=caller, daemon=True)
        th.start()
        assert done.wait(60.0), f"the caller waited on the stuck link ({made} puts returned)"
        info = box.info()
        assert info["sent"] == sent_before, "the premise: the sender was waiting on the stuck link"
        shed = info["shed_by_key"]
        assert shed["argus/test/slow"] >= 20 - 4 and shed["argus/test/fast"] >= 20 - 4, info
        assert info["shed"] == sum(shed.values())
        # nothing is unaccounted for: each put was sent, is waiting, or was shed
        assert slow.sent + slow.queued + slow.shed == slow_puts
        assert fast.sent + fast.queued + fast.shed == 20
        reading.set()
        assert box.flush(120.0)
        assert slow.queued == 0 and fast.queued == 0
        assert fast.sent == 20 - shed["argus/test/fast"]
        wait_until(lambda: len(got) == slow.sent, 120.0, "every put that was not shed to arrive")
    finally:
        reading.set()
        box.close()
        sub.undeclare()
        writer.close()
        reader.close()
