"""Saying so when a loop's input goes wrong, without letting the saying cost the loop.

:class:`Throttle` counts bad events and lets a log line through at most once a
second: rclpy's own throttle inspects the call stack first (~0.1 ms a call), which a
flood of bad messages would turn into a stalled loop. :class:`SourceWatch` counts,
once a second on the wall clock, the publishers of each loop topic a node reads (or
the other publishers of one it writes) and warns while there are more than one: two
controllers fighting over ``motor_voltage``, or two plants on ``encoder``, each look
like a working loop from inside a node.
"""

from __future__ import annotations

import time
from collections.abc import Callable

LOG_PERIOD = 1.0  # s wall: at most one line this often per kind of bad input
WATCH_PERIOD = 1.0  # s wall: how often the publishers of the loop topics are counted


class Throttle:
    """``throttle()`` counts one event; True when a log line about it may go out."""

    __slots__ = ("count", "_next")

    def __init__(self):
        self.count = 0
        self._next = 0.0

    def __call__(self) -> bool:
        self.count += 1
        now = time.monotonic()
        if now < self._next:
            return False
        self._next = now + LOG_PERIOD
        return True


class SourceWatch:
    """Warns while a loop topic has more than one source.

    ``sources`` maps a topic to a function that counts its sources (for a topic the
    node reads: its subscription's publisher count; for one it writes: the graph's
    publisher count, its own included). A warning when a count rises above one and
    again every ``repeat`` s while it stays there; an info line when it is back to one.
    """

    def __init__(self, node, sources: dict[str, Callable[[], int]], repeat: float = 10.0):
        from rclpy.clock import Clock, ClockType

        self._node = node
        self._sources = sources
        self._repeat = repeat
        self.counts = dict.fromkeys(sources, 0)  # the last counts (tests, status)
        self._warned: dict[str, float] = {}
        # wall time: a lockstep node's clock stops with the plant
        self._timer = node.create_timer(
            WATCH_PERIOD, self.check, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def check(self) -> None:
        now = time.monotonic()
        log = self._node.get_logger()
        for topic, count in self._sources.items():
            n = count()
            self.counts[topic] = n
            if n > 1:
                if now >= self._warned.get(topic, -self._repeat) + self._repeat:
                    self._warned[topic] = now
                    log.warning(
                        f"{n} publishers on {topic}, expected 1: samples or commands "
                        "from more than one source are being mixed (another node of the "
                        "same name or topic?)"
                    )
            elif self._warned.pop(topic, None) is not None:
                log.info(f"{topic} has {n} publisher(s) again")
