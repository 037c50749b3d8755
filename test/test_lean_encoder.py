"""A lockstep recording of the batched streams alone holds an ``/encoder`` topic.

The recorder leaves ``encoder`` out of a lean lockstep recording (one reader fewer to
wake per sample in the loop) and writes the encoder messages itself from the
plant_truth rows (theodolite_bag.derived). The bag must then read as a realtime bag
does for every tool: a JointState topic ``/encoder`` that any rosbag2 reader decodes,
that ``theodolite-bag export --topic /encoder`` exports, and that the bag tool reads to
the same samples as the rows say.
"""

from __future__ import annotations

import csv

import numpy as np
import rosutil
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from adrc_controller.controller_node import ControllerNode
from theodolite_bag import bag_tool
from theodolite_bag.reader import Bag
from theodolite_bag.recorder import Recorder
from theodolite_bag.streams import encoder_from_truth, load
from theodolite_plant.plant_node import JOINT, PlantNode

N = 300  # samples of the plant's episode
STREAMS = ("controller_state", "plant_truth")
SIM_TIME = Parameter("use_sim_time", value=True)


def _record_lean(bag):
    """One lockstep episode of N samples, recorded as plant_truth and controller_state."""
    with rosutil.ros_context() as ctx:
        probe = rosutil.Probe("lean_encoder_probe", ctx, parameter_overrides=[SIM_TIME])
        controller = ControllerNode(context=ctx, parameter_overrides=[SIM_TIME])
        plant = PlantNode(
            context=ctx,
            parameter_overrides=[
                SIM_TIME,
                Parameter("clock_mode", value="lockstep"),
                Parameter("episode_samples", value=N),
            ],
        )
        recorder = Recorder(probe, bag, list(STREAMS))
        nodes = (plant, controller, probe)
        with rosutil.Spinner(rosutil.executor(ctx, *nodes), destroy_nodes=False):
            # the recorder reads both streams before the episode it is to hold starts
            assert rosutil.wait_for(
                lambda: all(probe.count_subscribers(t) >= 1 for t in STREAMS), 30.0
            )
            assert probe.call(Trigger, "/plant/reset").success  # episode 1, all recorded
            assert rosutil.wait_for(lambda: plant.episode == 1 and plant._held, 60.0), plant.samples
        recorder.close()
        summary = recorder.summary()
        for node in nodes:
            node.destroy_node()
    return summary


def test_a_lean_lockstep_bag_has_the_encoder_topic_every_tool_reads(tmp_path, capsys):
    bag = tmp_path / "lean"
    summary = _record_lean(bag)
    with Bag(bag) as b:
        topics = {t.name: t for t in b.topics}
        assert topics["/encoder"].type == "sensor_msgs/msg/JointState", topics
        raw = [(log, data) for topic, _type, log, data in b.raw() if topic == "/encoder"]
    assert summary["/encoder"]["count"] == len(raw) == topics["/encoder"].count > 0

    # the rows, as the bag tool reads them; the written messages say the same
    rec = load(bag)
    assert rec.derived == {"encoder": "/plant_truth"}
    from_rows = encoder_from_truth(rec.streams["plant_truth"])
    written = rec.streams["encoder"]
    assert written.topic == "/encoder"
    for col in ("stamp_ns", "episode", "position", "velocity", "effort"):
        np.testing.assert_array_equal(written.cols[col], from_rows.cols[col], err_msg=col)
    np.testing.assert_array_equal(written.log, from_rows.log)
    assert len(np.unique(written.cols["stamp_ns"])) == len(written.log)  # no resends
    # rclpy decodes them as the plant's own JointState
    msg = deserialize_message(bytes(raw[-1][1]), JointState)
    assert list(msg.name) == [JOINT] and msg.header.frame_id == "1"
    assert msg.position[0] == written.cols["position"][-1]

    # export --topic /encoder, as of a realtime bag
    out = tmp_path / "enc.csv"
    assert bag_tool.main(["export", str(bag), "--topic", "/encoder", "-o", str(out)]) == 0
    capsys.readouterr()
    with open(out) as f:
        table = list(csv.DictReader(f))
    assert len(table) == len(raw)
    assert float(table[-1]["velocity[0]"]) == written.cols["velocity"][-1]

    ep1 = written.cols["episode"] == 1
    assert ep1.sum() == N  # the whole episode, each sample once
    assert bag_tool.main(["info", str(bag)]) == 0
    text = capsys.readouterr().out
    assert "/encoder: written by the recorder from the rows of /plant_truth" in text, text
