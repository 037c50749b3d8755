"""Side inputs cannot take the loop down, and a second source on a loop topic is
reported: plant and controller as processes on the wall clock, a flood or a second
publisher from another process or from this one.

A flood is bounded in count and time (FLOOD_SECONDS, FLOOD_LIMIT messages; stopped by
Ctrl-C once its window is measured), from a Python publisher at full speed (tens of
thousands of messages a second on this machine, a core of its own). The loop's health
during it is compared with the same loop just before it, on the same clock, under a
decoy flood: the same publisher flooding a topic of the same type that only a sink
process reads. The machine then runs as many busy processes in both windows, so what
differs is only who receives the flood: on a busy machine (both cores hogged) one more
process at full speed alone halves the plant's share of a core, which says nothing
about the plant.
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import pytest
import rosutil
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from theodolite_common import qos
from theodolite_common.processes import wait_until

BIN = Path(sys.executable).parent
FLOOD_SECONDS = 4.0
# bounded in count too, but not before the window is over: 400 000 were sent in
# under 2.5 s on a 2-core AMD EPYC machine (the process had exited when checked)
FLOOD_LIMIT = 2_000_000
WINDOW = 2.0  # s: the stretch of the loop measured before and during the flood
START = 60.0  # s: nodes up and the loop running, on a loaded machine

FLOOD = """
import sys, time
import rclpy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64
from theodolite_common import qos
topic, seconds, limit = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
wait = float(sys.argv[4])
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # Ctrl-C ends the flood
node = rclpy.create_node("flood")
pub = node.create_publisher(Float64, topic, qos.LATCHED if topic == "reference" else qos.LOOP)
end = time.monotonic() + wait
while pub.get_subscription_count() == 0 and time.monotonic() < end:
    time.sleep(0.01)
msg, n = Float64(data=0.25), 0
print("flooding", flush=True)
t0 = time.monotonic()
try:
    while n < limit and time.monotonic() < t0 + seconds:
        pub.publish(msg)
        n += 1
except KeyboardInterrupt:
    pass
print(f"sent {n} messages in {time.monotonic() - t0:.1f} s", flush=True)
"""

SINK = """
import sys, time
import rclpy
from std_msgs.msg import Float64
from theodolite_common import qos
rclpy.init()
node = rclpy.create_node("sink")
# read like the loop's nodes read side inputs: into DDS's history, taken by no one
node.create_subscription(Float64, sys.argv[1], lambda m: None, qos.LOOP)
print("sinking", flush=True)
time.sleep(float(sys.argv[2]))
"""
DECOY = "flood_decoy"

pytestmark = [pytest.mark.realtime, pytest.mark.timeout(240)]


def _flood(processes, topic: str, wait: float):
    """Flood ``topic`` from a process of its own, once it has a reader (waiting up to
    ``wait`` s for one)."""
    proc = processes.start(
        [sys.executable, "-c", FLOOD, topic, str(FLOOD_SECONDS), str(FLOOD_LIMIT), str(wait)]
    )
    assert wait_until(lambda: "flooding" in proc.output(), START), proc.output()
    return proc, time.monotonic(), time.time()


def _between(log: rosutil.MessageLog, t0: float, t1: float) -> list:
    return [m for t, m in zip(list(log.times), list(log.messages), strict=False) if t0 <= t < t1]


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def _stamped_between(log: rosutil.MessageLog, t0: float, t1: float) -> list:
    """The messages stamped (system time) in [t0, t1), once the probe has read past t1:
    what the sender produced in that time, however late a loaded machine let this
    process read it (a window of receive times counts this process's lag too)."""
    assert wait_until(lambda: log.last is not None and _stamp(log.last) >= t1 * 1e9, 30.0)
    return [m for m in list(log.messages) if t0 * 1e9 <= _stamp(m) < t1 * 1e9]


def _flood_the_loop(
    processes, node, watched: tuple, topic: str, wait: float, read: bool, stamped=False
):
    """What a probe got on ``watched`` (type, topic) in WINDOW s of a decoy flood and in
    WINDOW s of a flood on ``topic`` (each from 0.5 s in; by receive time, or with
    ``stamped`` by the messages' stamps), once the loop runs (``node``'s output if it
    does not); and the second flood's process, finished. ``read``: does a node read
    ``topic`` (then a sink reads the decoy, so that both floods cost the machine
    alike)."""
    with rosutil.ros_context() as ctx:
        probe = rosutil.Probe("probe", ctx)
        log = probe.log(*watched, qos.LOOP)
        with rosutil.Spinner(rosutil.executor(ctx, probe)):
            assert wait_until(lambda: len(log) > 2000, START), node.output()
            return _before_and_during_a_flood(processes, log, topic, wait, read, stamped)


def _before_and_during_a_flood(
    processes, log: rosutil.MessageLog, topic: str, wait: float, read: bool, stamped: bool
):
    sink = None
    if read:  # the flooded topic has a reader: so has the decoy
        sink = processes.start([sys.executable, "-c", SINK, DECOY, str(4 * START)])
        assert wait_until(lambda: "sinking" in sink.output(), START), sink.output()
    windows = []
    for name, reader_wait in ((DECOY, START if read else 0.0), (topic, wait)):
        flood, t_flood, wall = _flood(processes, name, reader_wait)
        time.sleep(0.5 + WINDOW)
        if stamped:
            windows.append(_stamped_between(log, wall + 0.5, wall + 0.5 + WINDOW))
        else:
            windows.append(_between(log, t_flood + 0.5, t_flood + 0.5 + WINDOW))
        # a flood process that has ended is done, not dead: only the others must live
        del processes.procs[flood.name]
        try:
            processes.check_alive()
        finally:
            # the window is over: the rest of the flood would only burn CPU
            flood.stop(signal.SIGINT, FLOOD_SECONDS + 30.0)
    if sink is not None:
        sink.stop()
    return *windows, flood


def test_a_reference_flood_leaves_the_controller_answering_samples(processes):
    """The controller in ramp mode does not use ``reference`` and does not subscribe
    it: a flood on it is only another process's load. Subscribed, and each message an
    executor wake, it would starve the encoder callbacks until most commands were
    feedback-outage zeros."""
    processes.start([str(BIN / "theodolite-plant")])
    controller = processes.start(
        [str(BIN / "theodolite-controller"), "--ros-args", "-p", "reference_mode:=ramp"]
        + ["-p", "reference_rate:=0.05", "-p", "reference_target:=3.0"]
    )
    before, during, flood = _flood_the_loop(
        processes, controller, (Float64, "motor_voltage"), "reference", wait=1.0, read=False
    )
    zeros_before = sum(m.data == 0.0 for m in before) / max(len(before), 1)
    zeros = sum(m.data == 0.0 for m in during) / max(len(during), 1)
    print(
        f"reference flood ({flood.output().strip().splitlines()[-1]}): commands "
        f"{len(before)} (decoy flood) -> {len(during)} in {WINDOW:g} s, 0 V outage share "
        f"{zeros_before:.1%} -> {zeros:.1%}"
    )
    assert len(during) >= 0.5 * len(before), "the controller answered far fewer samples"
    assert zeros <= zeros_before + 0.2, "the flood turned commands into feedback outages"


def test_a_command_flood_leaves_the_plant_sampling(processes):
    """A flood on ``motor_voltage``: the plant applies the newest command at each tick
    and keeps its sample rate (working through a queue of commands would halve it)."""
    plant = processes.start([str(BIN / "theodolite-plant")])
    before, during, flood = _flood_the_loop(
        processes,
        plant,
        (JointState, "encoder"),
        "motor_voltage",
        wait=30.0,
        read=True,
        stamped=True,
    )
    # samples the plant produced in each window: its stamps are their due times, and it
    # catches up a late tick, so what is missing it skipped (a stall of > 50 samples)
    n_before, n_during = len({_stamp(m) for m in before}), len({_stamp(m) for m in during})
    print(
        f"command flood ({flood.output().strip().splitlines()[-1]}): plant samples under "
        "a decoy flood -> under this one: "
        f"{n_before} -> {n_during} in {WINDOW:g} s"
    )
    assert n_during >= 0.8 * n_before, "the flood slowed the plant's sampling"


def test_a_second_source_on_a_loop_topic_is_reported(processes):
    """A second publisher on ``motor_voltage`` and a second plant on ``encoder``: both
    nodes say how many publishers they see, and say so again when it is over."""
    plant = processes.start([str(BIN / "theodolite-plant")])
    controller = processes.start([str(BIN / "theodolite-controller")])

    def logged(proc, text: str) -> bool:
        return text in proc.output(None)

    with rosutil.ros_context() as ctx:
        probe = rosutil.Probe("probe", ctx)
        commands = probe.log(Float64, "motor_voltage", qos.LOOP)
        with rosutil.Spinner(rosutil.executor(ctx, probe)):
            assert wait_until(lambda: len(commands) > 500, START), controller.output()
            rogue = probe.create_publisher(Float64, "motor_voltage", qos.LOOP)
            rogue.publish(Float64(data=0.0))
            assert wait_until(lambda: logged(plant, "2 publishers on /motor_voltage"), 30.0), (
                plant.output()
            )
            assert wait_until(lambda: logged(controller, "2 publishers on /motor_voltage"), 30.0), (
                controller.output()
            )
            probe.destroy_publisher(rogue)
            assert wait_until(
                lambda: logged(plant, "/motor_voltage has 1 publisher(s) again"), 30.0
            ), plant.output()

            second = processes.start([str(BIN / "theodolite-plant")], name="second-plant")
            assert wait_until(lambda: logged(controller, "2 publishers on /encoder"), START), (
                controller.output() + second.output()
            )
            assert wait_until(lambda: logged(plant, "2 publishers on /encoder"), 30.0), (
                plant.output()
            )
