"""Taking what is already queued on a subscription, without an executor round each.

rclpy's executors take one message per subscription per wake, and a wake costs tens
to hundreds of microseconds of Python. A 1 kHz stream whose reader fell behind once
(a stall of the process, a burst) is then worked off at the rate of the wakes, which
on a busy 2-core machine is barely above the rate the stream arrives at: the backlog
stays, and every message taken is as old as the backlog (seen: plant commands 50 ms
old for minutes of a soak, its watchdog tripping ~900 times a second). Taking a few
queued messages more at each point where the node needs the newest one clears the
backlog within a few callbacks.
"""

from __future__ import annotations

from collections.abc import Iterator

from rclpy.exceptions import InvalidHandle


def take_pending(subscription, limit: int) -> Iterator[tuple[object, dict]]:
    """Yield ``(message, info)`` for the messages queued on ``subscription``, oldest
    first, at most ``limit`` of them; stop early when the queue is empty.

    ``info`` is rclpy's message-info dict (``source_timestamp``,
    ``received_timestamp``, ``publication_sequence_number``, ...); a raw subscription
    yields the CDR ``bytes``. Call it from a callback of the subscription's own node
    (single-threaded, or in the subscription's mutually exclusive callback group), as
    the executor's own take does; a subscription destroyed meanwhile ends the
    iteration.
    """
    try:
        handle = subscription.handle
        with handle:
            for _ in range(limit):
                taken = handle.take_message(subscription.msg_type, subscription.raw)
                if taken is None:
                    return
                yield taken
    except InvalidHandle:
        return  # destroyed meanwhile: nothing more to take
