"""The realtime plant's two per-sample costs before its sample goes out, each beside
its baseline in the same invocation:

    .venv/bin/python benchmarks/plant_tick.py            # 10 s of each wake, 3000 takes
    .venv/bin/python benchmarks/plant_tick.py -d 30 --fifo 0

* wake: how late a 1 kHz call runs after its due time, for an rclpy timer on
  EventsExecutor (what the plant used, the baseline) and for
  ``theodolite_common.sampler.Sampler`` (what it uses on the system clock), both at
  SCHED_FIFO ``--fifo`` as the plant's default ``thread_priority`` (where permitted).
* take: a ``std_msgs/Float64`` command taken from an Intake as a message (baseline)
  and raw, read by ``joint_cdr.read_float64``, 0.2 ms after it was published.

One process, a ROS domain of its own, localhost discovery.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graphproc  # noqa: E402

from theodolite_common.isolation import claim_domain  # noqa: E402

T_NS = 1_000_000


def _fifo(priority: int) -> str:
    if priority <= 0:
        return "normal scheduling"
    from theodolite_common.scheduling import set_fifo

    refused = set_fifo(priority)
    return refused or f"SCHED_FIFO {priority}"


class Lateness:
    """How late each call runs after the due time it was for. Both schedules drop the
    periods a late call overran (an rcl timer and the Sampler alike): the next due time
    is the first one after the call."""

    def __init__(self):
        self.due: int | None = None
        self.late: list[int] = []

    def call(self, now: int) -> None:
        self.late.append(now - self.due)
        self.due = now - (now - self.due) % T_NS + T_NS

    def us(self) -> np.ndarray:
        return np.array(self.late) / 1e3


def wake_timer(node, seconds: float) -> np.ndarray:
    from rclpy.experimental import EventsExecutor

    calls = Lateness()
    timer = None

    def call():
        now = time.time_ns()
        if calls.due is None:  # the timer's phase: its next due time, one period back
            calls.due = now + timer.time_until_next_call() - T_NS
        calls.call(now)

    timer = node.create_timer(T_NS * 1e-9, call)
    ex = EventsExecutor(context=node.context)
    ex.add_node(node)
    n = int(seconds * 1000)
    while len(calls.late) < n:
        ex.spin_once(timeout_sec=0.1)
    timer.cancel()
    node.destroy_timer(timer)
    ex.shutdown()
    return calls.us()[1:]


def wake_sampler(seconds: float) -> np.ndarray:
    from theodolite_common.sampler import Sampler

    calls = Lateness()
    sampler = None

    def tick():
        if calls.due is None:
            calls.due = sampler.first_due
        calls.call(time.time_ns())

    sampler = Sampler(T_NS, tick, lambda exc: print(f"sampler failed: {exc}", file=sys.stderr))
    sampler.start()
    time.sleep(seconds)
    sampler.stop()
    return calls.us()


def takes(node, count: int) -> tuple[float, float]:
    from std_msgs.msg import Float64

    from theodolite_common import qos
    from theodolite_common.intake import Intake
    from theodolite_common.joint_cdr import read_float64

    pub = node.create_publisher(Float64, "plant_tick_command", qos.LOOP)
    as_msg = Intake(node, Float64, "plant_tick_command", qos.NEWEST)
    raw = Intake(node, Float64, "plant_tick_command", qos.NEWEST, raw=True)
    time.sleep(1.0)  # matched
    t_msg = t_raw = 0
    got = 0
    for i in range(count):
        pub.publish(Float64(data=float(i)))
        time.sleep(0.0002)
        a = time.perf_counter_ns()
        m = list(as_msg.take(1))
        b = time.perf_counter_ns()
        r = list(raw.take(1))
        u = read_float64(r[0][0]) if r else None
        c = time.perf_counter_ns()
        t_msg += b - a
        t_raw += c - b
        got += bool(m and r and m[0][0].data == u == float(i))
    as_msg.destroy()
    raw.destroy()
    if got < count * 0.9:
        raise RuntimeError(f"only {got} of {count} commands arrived in time to be taken")
    return t_msg / count / 1e3, t_raw / count / 1e3


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("-d", "--duration", type=float, default=10.0, help="s of each wake kind")
    p.add_argument("-n", "--takes", type=int, default=3000)
    p.add_argument("--fifo", type=int, default=50, help="SCHED_FIFO priority, 0 for none")
    args = p.parse_args(argv)
    claim_domain()  # this process's ROS domain, localhost discovery
    import rclpy

    print(f"machine: {graphproc.machine()}, load average before {graphproc.load()}")
    rclpy.init()
    try:
        node = rclpy.create_node("plant_tick_bench")
        print(f"scheduling: {_fifo(args.fifo)}")
        with graphproc.Steal() as steal:
            timer = wake_timer(node, args.duration)
            thread = wake_sampler(args.duration)
        print(graphproc.describe_steal("the wakes", steal.figures()))
        for name, late in (("EventsExecutor timer (baseline)", timer), ("Sampler thread", thread)):
            q = np.percentile(late, [50, 99])
            print(f"wake after due, {name}: p50 {q[0]:.0f} us, p99 {q[1]:.0f} us ({len(late)})")
        pt, ps = np.percentile(timer, [50, 99]), np.percentile(thread, [50, 99])
        print(f"  ratio Sampler / timer: p50 {ps[0] / pt[0]:.2f}, p99 {ps[1] / pt[1]:.2f}")
        t_msg, t_raw = takes(node, args.takes)
        print(
            f"command take: as a message {t_msg:.2f} us (baseline), raw + read_float64 "
            f"{t_raw:.2f} us, ratio {t_raw / t_msg:.2f}"
        )
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    graphproc.finish({}, None)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
