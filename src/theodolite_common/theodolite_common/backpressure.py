"""Lockstep's writers wait for a reader that falls behind instead of losing samples.

A reliable KEEP_LAST writer drops its oldest sample once ``depth`` are unacknowledged,
whether every reader has it or not: a recorder or an episode client starved of CPU
for a third of a second (two busy loops on a 2-core machine) fell more than the
loop's 1000 samples behind a lockstep loop at 3x real time and lost ~1150 of an
identification's 9750 samples in clumps. On the wall clock that is the right
trade (the loop must not wait for its watchers); in lockstep time waits for the
loop anyway, so it may as well wait for the slowest reliable reader.

In lockstep the loop's writers are KEEP_ALL (:data:`theodolite_common.qos.LOCKSTEP`).
Fast DDS then keeps up to ``max_samples`` (5000 by default) unacknowledged samples
and blocks a write for up to ``max_blocking_time`` (100 ms) when they are all
taken, after which rclpy's publish raises. :class:`WaitingPublisher` publishes
again until the write goes through, says so (once a second at most) while it waits,
and gives up loudly after :data:`GIVE_UP` seconds; once the node is stopping
(``node_main.stopped``) it drops the write instead, so a stop never waits on a
reader. A reader that stops answering holds a writer until Fast DDS drops its
participant (measured with a frozen one: after ~20 s, its lease); a viewer (best
effort, ``qos.VIEWER``) never holds one.
"""

from __future__ import annotations

import time

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from .node_main import stopped
from .watch import Throttle

GIVE_UP = 60.0  # s wall: past a silent reader's lease, a write still refused is a fault


class WaitingPublisher:
    """``publish`` of ``publisher`` (a KEEP_ALL reliable one) that waits for its
    slowest reader rather than fail; ``waits`` counts the writes that had to wait,
    ``dropped`` those given up because the node was stopping."""

    __slots__ = ("_pub", "_node", "_log", "waits", "dropped")

    def __init__(self, node, publisher):
        self._node = node
        self._pub = publisher
        self._log = Throttle()
        self.waits = 0
        self.dropped = 0

    @property
    def topic_name(self) -> str:
        return self._pub.topic_name

    def publish(self, msg) -> None:
        try:
            self._pub.publish(msg)
        except _rclpy.RCLError as error:
            self._wait_and_publish(msg, error)

    def _wait_and_publish(self, msg, error) -> None:
        self.waits += 1
        start = time.monotonic()
        while True:
            if not self._node.context.ok():
                raise error
            if stopped():
                self.dropped += 1
                return
            waited = time.monotonic() - start
            if waited > GIVE_UP:
                raise RuntimeError(
                    f"{self.topic_name}: a reliable reader has taken nothing for "
                    f"{waited:.0f} s; lockstep cannot go on without losing its samples"
                ) from error
            if self._log():
                self._node.get_logger().warning(
                    f"lockstep waits for a reader of {self.topic_name} that fell a full "
                    f"history behind ({waited:.1f} s so far; {self.waits} waits in all)"
                )
            try:
                self._pub.publish(msg)
                return
            except _rclpy.RCLError as again:
                error = again
