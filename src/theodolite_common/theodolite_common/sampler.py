"""A thread that calls a function at each due time of a fixed-period schedule.

Why not an rclpy timer: on EventsExecutor a timer's call reaches Python through two
thread wakes (rclpy's timers thread, then the executor's), and on this project's
2 vCPU machines it ran 127-173 us after its due time at the median, 240-280 us at
p99, while a thread of its own sleeping to the due time woke 35-48 us late
(BENCHMARKS.md, "The realtime tail"; ``benchmarks/plant_tick.py`` measures both). For
a 1 kHz plant that delay is in every sample's age and in every command's chance to
arrive in time.

The schedule is on the system clock (``time.time_ns``), which is what a ROS node
clock reads when ``use_sim_time`` is off: a node on simulated time keeps its timer.
Under SCHED_FIFO (theodolite_common.scheduling) the thread inherits the policy of the
thread that starts it, and the kernel gives it no timer slack.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable


class Sampler:
    """Calls ``tick()`` at each multiple of ``period_ns`` after the first due time,
    under ``lock`` (which the node's other callbacks that touch the same state take
    too). Each call starts at or after its due time, and in a period of its own: after
    a late call the next one is due at the first multiple after that call's start, as
    ``tick`` produces every sample due by then itself. An exception in ``tick`` ends
    the thread after ``on_error(exc)``: a sampler never dies silently."""

    def __init__(
        self,
        period_ns: int,
        tick: Callable[[], None],
        on_error: Callable[[BaseException], None],
        name: str = "sampler",
    ):
        self.period_ns = period_ns
        self.lock = threading.Lock()
        self._tick = tick
        self._on_error = on_error
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.first_due: int | None = None  # system time, ns
        self.tick_start: int | None = None  # system time the call under way started, ns

    def start(self) -> None:
        now = time.time_ns()
        self.first_due = now - now % self.period_ns + self.period_ns
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop and wait for a tick under way; idempotent, also before start."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _run(self) -> None:
        due = self.first_due
        try:
            while not self._stop.is_set():
                start = time.time_ns()
                # a loop, not one wait: the wait runs on the monotonic clock and the
                # schedule on the system clock, which a clock step can put behind it
                while start < due:
                    if self._stop.wait((due - start) * 1e-9):
                        return
                    start = time.time_ns()
                with self.lock:
                    if self._stop.is_set():
                        return
                    self.tick_start = start
                    self._tick()
                # the first due time after this tick's start: tick() produced every
                # sample due by then, so a late or overrunning tick is followed by one
                # call, not by a queue of the ones it missed
                due = start - (start - due) % self.period_ns + self.period_ns
        except BaseException as exc:  # noqa: BLE001 - reported, not swallowed
            self._on_error(exc)
