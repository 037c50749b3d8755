"""theodolite_common.dds: the nodes' Fast DDS profile is one Fast DDS reads, sets the
heartbeat and NACK suppression the loop needs, applies to every node started by
node_main.run, and never overrides a user's own profile or another rmw."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from theodolite_common.dds import PROFILE, PROFILE_VARS, use_loop_profile

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}

# a child that creates a node with a reliable publisher, as the loop nodes do, and
# reports which profile it ran with
NODE = r"""
import os, rclpy
from std_msgs.msg import Float64
from theodolite_common import qos
rclpy.init()
node = rclpy.create_node("dds_profile_probe")
node.create_publisher(Float64, "dds_profile_probe", qos.LOOP).publish(Float64(data=1.0))
print("profile", os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"), flush=True)
node.destroy_node()
rclpy.shutdown()
"""

# a child started as every node is, by node_main.run
NODE_MAIN = r"""
import os, sys
from rclpy.node import Node
from theodolite_common import node_main

class Probe(Node):
    def __init__(self):
        super().__init__("dds_profile_probe")
        print("profile", os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"), flush=True)
        node_main.STOP.set()

sys.exit(node_main.run(Probe, [sys.argv[0]]))
"""


def _child(code: str, env: dict) -> subprocess.CompletedProcess:
    # subprocess.run kills its child on the timeout
    return subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )


def _env(**overrides) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in PROFILE_VARS}
    env.pop("RMW_IMPLEMENTATION", None)
    env.update(overrides)
    return env


def _writer_time(name: str) -> float:
    writer = ET.parse(PROFILE).getroot().find("f:data_writer", NS)
    assert writer is not None and writer.get("is_default_profile") == "true"
    duration = writer.find(f"f:times/f:{name}", NS)
    sec, nanosec = (int(duration.find(f"f:{k}", NS).text) for k in ("sec", "nanosec"))
    return sec + nanosec * 1e-9


def test_the_profile_sets_a_50_ms_heartbeat_for_every_writer():
    assert _writer_time("heartbeatPeriod") == pytest.approx(0.05)


def test_the_profile_holds_nack_suppression_on_for_10_ms_less_than_a_heartbeat():
    # Fast DDS's default of 0 re-arms the suppression timer at every sample for every
    # reader: an event-thread wake and a scan under the writer's lock per sample.
    # Below the heartbeat period, a NACK it ignores is asked again at the next one.
    suppression = _writer_time("nackSupressionDuration")
    assert suppression == pytest.approx(0.01)
    assert suppression < _writer_time("heartbeatPeriod")


def test_fast_dds_reads_the_profile_without_an_error():
    run = _child(NODE, _env(FASTRTPS_DEFAULT_PROFILES_FILE=str(PROFILE)))
    assert run.returncode == 0, run.stderr
    assert f"profile {PROFILE}" in run.stdout
    # Fast DDS logs its XML errors on stdout
    assert "XMLPARSER" not in run.stdout + run.stderr, run.stdout


def test_fast_dds_says_so_when_a_profile_is_broken(tmp_path):
    """The control of the test above: an error in the file would show."""
    broken = tmp_path / "broken.xml"
    broken.write_text(PROFILE.read_text().replace("data_writer", "data_writerr"))
    run = _child(NODE, _env(FASTRTPS_DEFAULT_PROFILES_FILE=str(broken)))
    assert "XMLPARSER" in run.stdout + run.stderr


def test_a_node_started_by_node_main_runs_with_the_profile():
    run = _child(NODE_MAIN, _env())
    assert run.returncode == 0, run.stderr
    assert f"profile {PROFILE}" in run.stdout


def test_a_users_own_profile_is_kept(tmp_path):
    own = tmp_path / "mine.xml"
    own.write_text(PROFILE.read_text())
    run = _child(NODE_MAIN, _env(FASTRTPS_DEFAULT_PROFILES_FILE=str(own)))
    assert run.returncode == 0, run.stderr
    assert f"profile {own}" in run.stdout
    env = {"FASTDDS_DEFAULT_PROFILES_FILE": str(own)}  # the Fast DDS 3 name
    assert use_loop_profile(env) is None and env == {"FASTDDS_DEFAULT_PROFILES_FILE": str(own)}


@pytest.mark.parametrize("rmw", ["", "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp"])
def test_fast_dds_rmws_get_the_profile(rmw):
    env = {"RMW_IMPLEMENTATION": rmw} if rmw else {}
    assert use_loop_profile(env) == "FASTRTPS_DEFAULT_PROFILES_FILE"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(PROFILE) and PROFILE.is_file()


def test_another_rmw_is_left_alone():
    env = {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}
    assert use_loop_profile(env) is None and env == {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}
