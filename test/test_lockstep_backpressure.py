"""In lockstep a reader that stalls makes the loop wait: it loses no sample.

A reliable KEEP_LAST writer drops its oldest sample once ``depth`` (1000) are
unacknowledged; under two busy loops a recorder and an episode client fell that far
behind a lockstep loop and lost samples in clumps (an identification lost ~1150 of
9750). Here a reader in a process of its own is frozen (SIGSTOP) while a lockstep
plant and controller run on: the plant must wait for it once its history is full,
and once thawed the reader must have every sample, none missing.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from contextlib import contextmanager

import procutil
import rosutil
from rclpy.parameter import Parameter

from adrc_controller.controller_node import ControllerNode
from theodolite_common import node_main
from theodolite_plant.plant_node import PlantNode

SIM_TIME = Parameter("use_sim_time", value=True)

# counts the encoder samples it gets, by stamp; prints them when told to stop
READER = r"""
import signal, sys
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node("frozen_reader")
stamps = []
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50000,
                 reliability=ReliabilityPolicy.RELIABLE)
def on(msg):
    stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
    if len(stamps) == 1:
        print("first", flush=True)
node.create_subscription(JointState, "encoder", on, qos)
stop = []
signal.signal(signal.SIGINT, lambda *_: stop.append(1))
while not stop:
    rclpy.spin_once(node, timeout_sec=0.1)
while True:  # what is still queued
    n = len(stamps)
    rclpy.spin_once(node, timeout_sec=0.5)
    if len(stamps) == n:
        break
# a lockstep plant resends a sample nobody answered in time: the same stamp again
unique = sorted(set(stamps))
step = max(b - a for a, b in zip(unique, unique[1:]))
print("received", len(unique), "first", unique[0], "last", unique[-1], "step", step, flush=True)
"""


# The frozen reader's participant lease: Fast DDS drops a participant that stops
# announcing itself after its lease (~20 s by default), and a writer then stops waiting
# for it. Under load (two busy loops, two test workers) the lockstep loop ran at ~300
# samples a second and had not filled its 5000-sample history when the lease ran out:
# the plant never waited. With a lease of 10 min the freeze is judged by the history
# alone, at any speed.
LONG_LEASE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="frozen_reader" is_default_profile="true">
    <rtps><builtin><discovery_config>
      <leaseDuration><sec>600</sec></leaseDuration>
    </discovery_config></builtin></rtps>
  </participant>
</profiles>
"""


def _group_signal(proc, sig):
    os.killpg(proc.pid, sig)


@contextmanager
def frozen_reader(processes, tmp_path):
    """A lockstep plant and controller spun here; a reader of ``encoder`` in a process
    of its own, frozen once it has a sample and thawed on the way out. Yields the
    plant (waiting for the reader once its encoder history is full) and the reader."""
    with rosutil.ros_context() as ctx:
        plant = PlantNode(
            context=ctx, parameter_overrides=[SIM_TIME, Parameter("clock_mode", value="lockstep")]
        )
        controller = ControllerNode(context=ctx, parameter_overrides=[SIM_TIME])
        profile = tmp_path / "long_lease.xml"
        profile.write_text(LONG_LEASE)
        env = dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(profile))
        env.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
        reader = processes.start([sys.executable, "-c", READER], env=env)
        with rosutil.Spinner(rosutil.executor(ctx, plant, controller)):
            assert procutil.wait_until(lambda: "first" in procutil.output(reader), 60.0), (
                procutil.output(reader)
            )
            _group_signal(reader, signal.SIGSTOP)
            try:
                # the encoder history fills (5000 samples) and the plant waits for it
                encoder = plant._enc_out
                assert rosutil.wait_for(lambda: encoder.waits > 0, 90.0), plant.samples
                yield plant, reader
            finally:
                _group_signal(reader, signal.SIGCONT)


def test_a_frozen_reader_makes_lockstep_wait_and_then_has_every_sample(processes, tmp_path):
    with frozen_reader(processes, tmp_path) as (plant, reader):
        held = plant.samples
        time.sleep(1.0)
        assert plant.samples - held <= 1  # still waiting, not losing
        _group_signal(reader, signal.SIGCONT)
        # thawed: the loop goes on, the reader gets the backlog
        assert rosutil.wait_for(lambda: plant.samples > held + 2000, 60.0)
    assert procutil.stop(reader) == 0
    out = procutil.output(reader)
    fields = next(x for x in out.splitlines() if x.startswith("received")).split()
    received, first, last, step = (int(v) for v in fields[1::2])
    period = 1_000_000  # ns
    # every sample from the reader's first to its last, across the freeze
    assert step == period, out
    assert received == (last - first) // period + 1, out
    assert received > 5000 + 2000, out


def test_a_stopping_node_drops_what_a_frozen_reader_holds_up_instead_of_waiting(
    processes, tmp_path
):
    with frozen_reader(processes, tmp_path) as (plant, _reader):
        encoder = plant._enc_out
        node_main.STOP.set()  # what Ctrl-C on a node started by node_main.run sets
        try:
            assert rosutil.wait_for(lambda: encoder.dropped > 0, 10.0)
        finally:
            node_main.STOP.clear()
