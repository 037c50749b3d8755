"""The live view as the Foxglove app sees it: plant, controller and ``theodolite-live``
as processes, a client of the Foxglove WebSocket protocol (theodolite_foxglove.probe,
written from the protocol's specification, not the SDK that serves it), and the
messages decoded with an independent ROS 2 CDR decoder (rosbags) against what a probe
node received from the plant and the controller directly.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import procutil
import pytest
import rosutil
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from sensor_msgs.msg import JointState

from theodolite_common import qos
from theodolite_foxglove.probe import ProbeClient

BIN = Path(sys.executable).parent
TS = get_typestore(Stores.ROS2_JAZZY)
CAP_HZ = 100.0  # well below the loop's 1 kHz, so that the cap shows
WATCH_S = 3.0


def stamp_of(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _port(proc) -> int:
    found = []

    def listening():
        found[:] = re.findall(r"ws://127\.0\.0\.1:(\d+)", procutil.output(proc))
        return bool(found) or proc.poll() is not None

    assert procutil.wait_until(listening, 60.0, 0.2) and found, procutil.output(proc)
    return int(found[0])


def _listen_addresses(port: int) -> set[str]:
    """Local addresses with a listening TCP socket on ``port`` (from /proc/net/tcp*)."""
    out = set()
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(name) as f:
            for line in f.readlines()[1:]:
                local, state = line.split()[1], line.split()[3]
                addr, p = local.split(":")
                if state == "0A" and int(p, 16) == port:  # 0A: LISTEN
                    out.add(addr)
    return out


@pytest.mark.realtime
@pytest.mark.timeout(240)
def test_live_view_serves_the_loop_as_foxglove_sees_it(processes):
    processes.start([str(BIN / "theodolite-plant")])
    processes.start([str(BIN / "theodolite-controller")])
    live = processes.start(
        [str(BIN / "theodolite-live"), "--ros-args", "-p", "port:=0", "-p", f"max_rate:={CAP_HZ}"]
    )
    port = _port(live)
    assert _listen_addresses(port) == {"0100007F"}, "listens on 127.0.0.1 only"
    with rosutil.ros_context() as ctx:
        probe = rosutil.Probe("live_probe", ctx)
        sent = probe.log(JointState, "encoder", qos.LOOP)
        rows = probe.rows("controller_state", qos.DIAGNOSTIC)
        with (
            rosutil.Spinner(rosutil.executor(ctx, probe)),
            ProbeClient(f"ws://127.0.0.1:{port}") as app,
        ):
            assert app.pump_until(
                lambda: {"/encoder", "/controller_state"} <= app.channels.keys(), 60.0
            ), app.channels.keys()
            enc = app.channels["/encoder"]
            assert (enc["encoding"], enc["schemaEncoding"]) == ("cdr", "ros2msg")
            assert enc["schemaName"] == "sensor_msgs/msg/JointState"
            assert "float64[] position" in enc["schema"]
            app.subscribe("/encoder", "/controller_state")
            assert app.pump_until(lambda: len(app.messages) > 10 and len(sent) > 100, 30.0)
            app.messages.clear()
            app.counts.clear()
            app.pump(WATCH_S)
            got = list(app.messages)
            counts = dict(app.counts)

            # parameters: the controller's own, set through its validation
            beta1 = "/controller.beta1"
            before = probe.get_parameters("controller", ["beta1"])["beta1"]
            assert app.get_parameters([beta1]) == {beta1: before}
            assert app.set_parameters({beta1: 55}) == {beta1: 55.0}  # JSON 55: a double
            assert probe.get_parameters("controller", ["beta1"]) == {"beta1": 55.0}
            assert app.set_parameters({beta1: -1.0}) == {beta1: 55.0}
            assert app.pump_until(
                lambda: any("beta1" in s["message"] for s in app.statuses), 10.0
            ), "a refused set is reported with the controller's reason"

            # a service call: the controller's reset
            assert app.pump_until(lambda: "/controller/reset" in app.services, 30.0)
            reply = app.call_service("/controller/reset", b"\x00\x01\x00\x00\x00")
            response = app.services["/controller/reset"]["response"]  # decode as advertised
            store = get_typestore(Stores.EMPTY)
            name = response["schemaName"].replace("/srv/", "/msg/")  # rosbags names msgs only
            store.register(get_types_from_msg(response["schema"], name))
            assert store.deserialize_cdr(reply, name).success

    # what the app got is what the plant and the controller published
    published = {stamp_of(m): m.position[0] for m in list(sent.messages)}
    encoder = [
        TS.deserialize_cdr(r.payload, "sensor_msgs/msg/JointState")
        for r in got
        if r.topic == "/encoder"
    ]
    assert len(encoder) > 0.3 * CAP_HZ * WATCH_S, "a loaded machine still forwards most"
    # the probe, a Python node in this busy process, may miss samples; every sample
    # both received is the same, and every forwarded stamp is on the plant's 1 ms grid
    both = [m for m in encoder if stamp_of(m) in published]
    assert len(both) >= 20, (len(both), len(encoder), len(published))
    for m in both:
        assert published[stamp_of(m)] == m.position[0], "decoded sample equals the one sent"
    grid = min(published)
    assert all((stamp_of(m) - grid) % 1_000_000 == 0 for m in encoder)
    stamps = [stamp_of(m) for m in encoder]
    assert np.all(np.diff(stamps) > 0), "newest wins: stamps only move forward"
    # the cap: at most one message per tick of the rate timer, per topic
    assert counts["/encoder"] <= CAP_HZ * WATCH_S * 1.15, counts
    state_rows = {
        round(r.data[r.fields.index("stamp")] * 1e6): r.data[r.fields.index("y")]
        for r in list(rows.messages)
    }
    matched = 0
    for r in got:
        if r.topic != "/controller_state":
            continue
        msg = TS.deserialize_cdr(r.payload, "std_msgs/msg/Float64MultiArray")
        fields = msg.layout.dim[-1].label.split(",")
        for row in np.asarray(msg.data).reshape(-1, len(fields)):
            y = state_rows.get(round(row[fields.index("stamp")] * 1e6))
            if y is not None:
                matched += 1
                assert y == row[fields.index("y")], "a forwarded row equals the one sent"
    assert matched >= 10, matched
    assert counts["/controller_state"] > 0

    # Ctrl-C: a clean stop
    assert procutil.stop(live) == 0, procutil.output(live)
    assert "Traceback" not in procutil.output(live)
