"""A subscription that no executor wakes for: its node takes from it when it wants.

A 1 kHz stream handled by a callback costs one executor wake per message, and in
rclpy a wake is tens of microseconds of Python: for the plant's commands (read once
per sample anyway, at its tick) and for a recorder of several 1 kHz topics, the wakes
are most of the CPU the node spends (BENCHMARKS.md). An :class:`Intake` is an rcl
subscription of ``node`` (its name, namespace and remappings, seen in the graph like
any subscription) that is not registered with the node's executor: messages queue in
the DDS reader, up to the QoS depth, and :meth:`take` hands over what is queued, with
rclpy's message info (``source_timestamp``, ``received_timestamp``, sequence numbers).

It is built from rclpy's own implementation object (``_rclpy.Subscription``, what
``Node.create_subscription`` builds before registering it with the executor); checked
with rclpy 7.1 (Jazzy).
"""

from __future__ import annotations

from collections.abc import Iterator

from rclpy.exceptions import InvalidHandle
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type


class Intake:
    """Subscription to ``topic`` (resolved like ``node``'s own) that only :meth:`take` reads."""

    def __init__(self, node, msg_type, topic: str, qos: QoSProfile, *, raw: bool = False):
        check_is_valid_msg_type(msg_type)  # also loads the type support
        self.msg_type = msg_type
        self.raw = raw
        with node.handle:
            self.handle = _rclpy.Subscription(node.handle, msg_type, topic, qos.get_c_qos_profile())
        self.topic = self.handle.get_topic_name()

    def take(self, limit: int) -> Iterator[tuple[object, dict]]:
        """Yield ``(message, info)`` for what is queued, oldest first, at most ``limit``;
        a raw intake yields the CDR ``bytes``. Ends early when the queue is empty or
        the intake was destroyed."""
        return _take(self.handle, self.msg_type, self.raw, limit)

    def get_publisher_count(self) -> int:
        with self.handle:
            return self.handle.get_publisher_count()

    def destroy(self) -> None:
        """Release the subscription (before its node is destroyed); idempotent."""
        self.handle.destroy_when_not_in_use()


def take_pending(subscription, limit: int) -> Iterator[tuple[object, dict]]:
    """What is queued on an ordinary rclpy ``subscription`` beyond the message its
    callback got, as :meth:`Intake.take` yields it: for a callback that wants the
    newest sample, not a backlog worked off one per executor wake. Call it from the
    subscription's own callback (or its mutually exclusive group), as the executor's
    take is; rclpy's executors, EventsExecutor included, skip the wakes of messages
    taken this way."""
    return _take(subscription.handle, subscription.msg_type, subscription.raw, limit)


def _take(handle, msg_type, raw: bool, limit: int) -> Iterator[tuple[object, dict]]:
    try:
        with handle:
            for _ in range(limit):
                taken = handle.take_message(msg_type, raw)
                if taken is None:
                    return
                yield taken
    except InvalidHandle:
        return  # destroyed meanwhile: nothing more to take
