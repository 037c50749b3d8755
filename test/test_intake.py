"""Intake: a subscription no executor wakes for, read when the node wants, with DDS's
message info, remapped like the node's own; and take_pending on an ordinary one."""

from __future__ import annotations

import rosutil
from rclpy.experimental import EventsExecutor
from std_msgs.msg import Float64

from theodolite_common import qos
from theodolite_common.intake import Intake, take_pending


def test_an_intake_queues_what_arrives_and_no_executor_takes_it():
    with rosutil.ros_context(["--ros-args", "-r", "cmd:=/remapped/cmd"]) as ctx:
        node = rosutil.Probe("intake_node", ctx)
        pub = node.create_publisher(Float64, "/remapped/cmd", qos.LOOP)
        intake = Intake(node, Float64, "cmd", qos.LOOP)
        assert intake.topic == "/remapped/cmd"
        assert len(node.get_subscriptions_info_by_topic("/remapped/cmd")) == 1
        ex = EventsExecutor(context=ctx)
        ex.add_node(node)
        assert rosutil.wait_for(lambda: intake.get_publisher_count() == 1, 10.0)
        for i in range(5):
            pub.publish(Float64(data=float(i)))
        got = []

        def spin_and_take():
            ex.spin_once(timeout_sec=0.01)  # the executor runs, but it is not the one taking
            got.extend(intake.take(2))
            return len(got) >= 5

        assert rosutil.wait_for(spin_and_take, 10.0)
        assert [m.data for m, _ in got] == [0.0, 1.0, 2.0, 3.0, 4.0]  # in order, none lost
        info = got[0][1]
        assert (
            info["source_timestamp"] > 0 and info["received_timestamp"] >= info["source_timestamp"]
        )
        assert list(intake.take(10)) == []
        intake.destroy()
        intake.destroy()  # idempotent
        assert list(intake.take(10)) == []  # a destroyed intake yields nothing
        ex.shutdown()
        node.destroy_node()


def test_take_pending_in_a_callback_takes_the_backlog_and_the_executor_skips_it():
    with rosutil.ros_context() as ctx:
        node = rosutil.Probe("pending_node", ctx)
        pub = node.create_publisher(Float64, "backlog", qos.LOOP)
        calls, seen = [], []

        def on_msg(msg):
            calls.append(msg.data)
            seen.append(msg.data)
            seen.extend(m.data for m, _ in take_pending(sub, 100))

        sub = node.create_subscription(Float64, "backlog", on_msg, qos.LOOP)
        assert rosutil.wait_for(lambda: pub.get_subscription_count() == 1, 10.0)
        for i in range(6):
            pub.publish(Float64(data=float(i)))
        ex = EventsExecutor(context=ctx)
        ex.add_node(node)

        def spin():
            ex.spin_once(timeout_sec=0.05)
            return len(seen) >= 6

        assert rosutil.wait_for(spin, 10.0)
        for _ in range(10):
            ex.spin_once(timeout_sec=0.01)  # the wakes of the taken messages come and go
        # each once, in order: a wake of a message taken in a callback runs nothing
        assert seen == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
        assert calls[0] == 0.0
        ex.shutdown()
        node.destroy_node()
