"""The plant's sampling thread: on its schedule, never early, never silently dead."""

import threading
import time

from theodolite_common.sampler import Sampler

P = 1_000_000  # ns


def run_until(calls, enough, tick, on_error=None, timeout=20.0):
    """Run a sampler, which calls ``tick(sampler)``, until ``calls`` (a list the tick
    appends to) has ``enough`` entries: a count, not a duration, so that a busy
    machine only makes it slower."""
    errors = []
    s = Sampler(P, lambda: tick(s), on_error or errors.append)
    s.start()
    deadline = time.monotonic() + timeout
    while len(calls) < enough and time.monotonic() < deadline:
        time.sleep(0.01)
    s.stop()
    assert len(calls) >= enough, f"{len(calls)} calls in {timeout} s"
    return s, errors


def test_each_call_starts_at_or_after_a_due_time_one_period_each():
    starts = []
    s, errors = run_until(starts, 200, lambda s: starts.append(s.tick_start))
    assert not errors and not s.running
    assert s.first_due % P == 0 and starts[0] >= s.first_due
    slots = [(t - s.first_due) // P for t in starts]
    # whatever the machine's load made late: never two calls in one period
    assert all(b > a for a, b in zip(slots, slots[1:], strict=False))


def test_a_call_that_overran_is_followed_by_one_call_not_a_backlog():
    starts = []

    # the sampler's own start of each call: a time read in the tick can be preempted
    # into the next period, which says nothing about the schedule
    def tick(s):
        starts.append(s.tick_start)
        if len(starts) == 3:
            time.sleep(0.05)  # 50 periods

    s, _ = run_until(starts, 10, tick)
    slots = [(t - s.first_due) // P for t in starts]
    assert slots[3] - slots[2] >= 50  # the missed periods were not called one by one
    assert all(b > a for a, b in zip(slots, slots[1:], strict=False))


def test_the_tick_runs_under_the_lock_that_the_node_shares():
    held = []
    s = Sampler(P, lambda: held.append(s.lock.locked()), lambda e: None)
    s.start()
    deadline = time.monotonic() + 20.0
    while not held and time.monotonic() < deadline:
        time.sleep(0.01)
    with s.lock:  # what the plant's reset does: no tick meanwhile
        n = len(held)
        time.sleep(0.02)
        assert len(held) == n
    s.stop()
    assert held and all(held)


def test_an_exception_in_the_tick_is_reported_and_ends_the_thread():
    reported = threading.Event()
    seen = []

    def tick():
        raise ValueError("model blew up")

    def on_error(exc):
        seen.append(exc)
        reported.set()

    s = Sampler(P, tick, on_error)
    s.start()
    assert reported.wait(10.0)
    s.stop()
    assert not s.running
    assert len(seen) == 1 and isinstance(seen[0], ValueError)


def test_stop_before_start_and_twice_is_harmless():
    s = Sampler(P, lambda: None, lambda e: None)
    s.stop()
    s.stop()
    assert not s.running
