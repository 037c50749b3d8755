"""The controller's start-up wait is not an outage: a node started a moment after the
plant is first handed a sample from before it ran (66 ms old in a normal start); that is
logged as info until the first fresh sample, and only a loss after the loop ran is an
error (and an outage counted). The node's callbacks are called by the test (nothing
spins it); its log lines are read from /rosout as any tool reads them."""

from __future__ import annotations

import rosutil
from rcl_interfaces.msg import Log
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from adrc_controller.controller_node import ControllerNode

ROSOUT = QoSProfile(
    depth=1000,
    reliability=QoSReliabilityPolicy.RELIABLE,
    durability=QoSDurabilityPolicy.TRANSIENT_LOCAL,
)


def _sample(ns: int) -> bytes:
    msg = JointState(name=["vertical_axis"], position=[0.0], velocity=[0.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10**9)
    msg.header.frame_id = "0"
    return serialize_message(msg)


def _lines(log, text: str) -> list:
    return [m for m in list(log.messages) if m.name == "controller" and text in m.msg]


def test_a_start_up_wait_is_info_and_a_loss_after_the_loop_ran_is_an_error():
    with rosutil.ros_context() as ctx:
        controller = ControllerNode(context=ctx)
        probe = rosutil.Probe("rosout_probe", ctx)
        log = probe.log(Log, "/rosout", ROSOUT)
        with rosutil.Spinner(rosutil.executor(ctx, probe)):
            clock = controller.get_clock()
            try:
                # the first sample DDS hands over is 66 ms old: wait, 0 V, no outage
                controller._on_encoder(_sample(clock.now().nanoseconds - 66_000_000))
                assert controller.outages == 0
                assert rosutil.wait_for(lambda: _lines(log, "waiting for a fresh"), 10.0)
                (wait,) = _lines(log, "waiting for a fresh")
                assert wait.level == Log.INFO and "66." in wait.msg
                # fresh samples: the loop runs
                now = clock.now().nanoseconds
                controller._on_encoder(_sample(now))
                controller._on_encoder(_sample(now + 1_000_000))
                assert controller._answered == (now + 1_000_000, "0")
                assert rosutil.wait_for(lambda: _lines(log, "control starts"), 10.0)
                # now a stale sample is a loss: an error, outage 1
                controller._on_encoder(_sample(clock.now().nanoseconds - 50_000_000))
                assert controller.outages == 1
                assert rosutil.wait_for(lambda: _lines(log, "controller frozen"), 10.0)
                (error,) = _lines(log, "controller frozen")
                assert error.level == Log.ERROR and "(outage 1)" in error.msg
                assert not [m for m in _lines(log, "old") if m.level >= Log.ERROR][:-1]
            finally:
                controller.destroy_node()
