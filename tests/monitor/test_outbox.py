"""The worker's outbox (services/monitor/outbox.py): bounded per-publisher queues in front of
BLOCK publishers, one sender thread. A subscriber that never reads must cost counted sheds,
never a caller (the dispatcher) that waits; what is not shed arrives, in order."""

from __future__ import annotations

import dataclasses
import struct
import threading
import time
from typing import Any

import zenoh

from services.common.config import settings_from_env, zenoh_config
from services.monitor.outbox import Outbox
from tests.support import wait_until

BLOB = 16 * 1024  # a sample's size in the hostile test: ~500 of them fill the link (~8 MB)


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
        assert not box.wait_closed([ended], 0.2)  # fenced: its last outputs have not left
        up[0] = True
        assert box.wait_closed([ended, moved], 30.0)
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
    got: list[int] = []  # the index of each sample received, in order

    def never_reads(sample: zenoh.Sample) -> None:
        got.append(struct.unpack_from("<I", sample.payload.to_bytes())[0])
        reading.wait()  # zenoh's thread for this link is stuck here until the end

    sub = reader.declare_subscriber("argus/test/slow", never_reads)
    box = Outbox(lambda key: writer.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK),
                 depth=4)
    try:
        slow, fast = box.publisher("argus/test/slow"), box.publisher("argus/test/fast")
        shed_at: set[int] = set()  # indices of the slow key's samples the outbox shed
        made = [0]

        def put(size: int) -> None:
            """One indexed sample on the slow key; note whether the outbox shed it."""
            before = slow.shed
            slow.put(struct.pack("<I", made[0]) + bytes(size))
            if slow.shed != before:
                shed_at.add(made[0])
            made[0] += 1

        def returned(timeout: float) -> bool:
            """Whether every put made so far returned within `timeout` s."""
            deadline = time.monotonic() + timeout
            while slow.sent + slow.shed < made[0]:
                if time.monotonic() > deadline:
                    return False
                time.sleep(0.001)
            return True

        # until the subscriber has its first sample (the ones before its subscription
        # reached the writer went nowhere): from then on it reads nothing
        while not got:
            assert made[0] < 600, "the subscriber never received a sample"
            put(0)
            returned(10.0)
            time.sleep(0.05)
        # fill the socket buffers and Zenoh's queue until one put does not return
        while True:
            assert made[0] < 5000, "5000 samples went into a link nobody reads and no put waited"
            put(BLOB)
            if not returned(2.0):
                break
        print(f"the put of sample {made[0] - 1} ({BLOB} B each after the probes) waits")
        sent_before = box.info()["sent"]
        done = threading.Event()

        def caller() -> None:  # the dispatcher's part: these must all return
            for i in range(20):
                put(BLOB)
                fast.put(b"%d" % i)
            done.set()

        th = threading.Thread(target=caller, daemon=True)
        th.start()
        assert done.wait(60.0), "the caller waited on the stuck link"
        info = box.info()
        assert info["sent"] == sent_before, "the premise: the sender was waiting on the stuck link"
        shed = info["shed_by_key"]
        assert shed["argus/test/slow"] >= 20 - 4 and shed["argus/test/fast"] >= 20 - 4, info
        assert info["shed"] == sum(shed.values()) and len(shed_at) == slow.shed
        # nothing is unaccounted for: each put was sent, is waiting, or was shed
        assert slow.sent + slow.queued + slow.shed == made[0]
        assert fast.sent + fast.queued + fast.shed == 20
        reading.set()
        assert box.flush(120.0)
        assert slow.queued == 0 and fast.queued == 0
        assert fast.sent == 20 - shed["argus/test/fast"]
        # every sample from the first one received on arrives, in order, but those shed
        expected = [i for i in range(got[0], made[0]) if i not in shed_at]
        wait_until(lambda: len(got) >= len(expected), 120.0,
                   f"the {len(expected)} samples not shed to arrive ({len(got)} so far)")
        assert got == expected
    finally:
        reading.set()
        box.close()
        sub.undeclare()
        writer.close()
        reader.close()
