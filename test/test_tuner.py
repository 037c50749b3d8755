"""The tuner on the live graph: plant, controller and tuner in one executor, lockstep.

An online PSO with a tiny budget (every evaluation a live episode) tunes S4's ESO
gains and records everything; the bag is then read back by two independent readers
(rosbags: the bag directory and the bare .mcap; mcap-ros2-support's decoder) and must
hold what the graph published.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import rosutil
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from adrc_controller.controller_node import ControllerNode
from pso_tuner import scenario
from theodolite_common import diagnostics, metrics

pytestmark = pytest.mark.slow  # live tunings, a minute on the 2-core machine: not --quick


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    bag = tmp_path_factory.mktemp("tune") / "online"
    with rosutil.ros_context() as ctx:
        tuner = rosutil.tune_online(ctx, bag, particles=3, seed=3)
    assert "error" not in tuner.result, tuner.result
    return bag, tuner.result


def test_summary_and_params_file(tuned):
    bag, result = tuned
    summary = json.loads((bag / "summary.json").read_text())
    assert summary == json.loads(json.dumps(result))
    # 2 iterations x 3 particles live, plus before and after
    assert len(summary["pso_history"]) == 2
    assert np.all(np.diff(summary["pso_history"]) <= 0)  # the best only improves
    params = yaml.safe_load((bag / "tuned.yaml").read_text())
    settings = params["controller"]["ros__parameters"]
    # the whole "after" controller, not only the tuned gains: S4 tunes the NTSM law,
    # which a file of beta1..3 alone would start as the default NLSEF law
    candidate = scenario.load(summary["scenario"]).candidate(summary["candidate"]).controller
    after = candidate.replace(**summary["tuned"])
    assert settings["law"] == candidate.law == "ntsm"
    assert {k: settings[k] for k in summary["tuned"]} == summary["tuned"]
    assert not {"reference_mode", "reference_target", "reference_rate"} & set(settings)
    assert (bag / "before_after.png").stat().st_size > 10_000
    # and it is a real parameter file: a controller started with it is that controller
    with rosutil.ros_context() as ctx:
        node = ControllerNode(
            context=ctx, cli_args=["--ros-args", "--params-file", str(bag / "tuned.yaml")]
        )
        try:
            assert {k: node.get_parameter(k).value for k in settings} == settings
            assert node.config == after.replace(reference_mode="topic")
        finally:
            node.destroy_node()


def _mcap(bag):
    files = sorted(bag.glob("*.mcap"))
    assert len(files) == 1
    return files[0]


def test_bag_read_by_rosbags(tuned):
    from rosbags.highlevel import AnyReader

    bag, _ = tuned
    for path in (bag, _mcap(bag)):
        with AnyReader([path]) as reader:
            topics = {c.topic: c.msgtype for c in reader.connections}
            assert topics["/encoder"] == "sensor_msgs/msg/JointState"
            assert topics["/controller_state"] == "std_msgs/msg/Float64MultiArray"
            markers = [
                json.loads(reader.deserialize(raw, c.msgtype).data)
                for c, _, raw in reader.messages()
                if c.topic == "/tuner/episode"
            ]
    starts = [m for m in markers if m["label"] == "episode_start"]
    assert [m["candidate"] for m in starts] == ["before"] + [f"online {i}" for i in range(6)] + [
        "after"
    ]


def test_bag_values_match_the_episode(tuned):
    """The bag holds the samples the tuner scored: each live episode has exactly its
    500 samples (the lockstep plant holds between episodes), and the ITAE recomputed
    from the bag's encoder angles and controller references equals the tuner's own
    score in the episode-end marker, to the last bit."""
    bag, _ = tuned
    encoder, state, ends = {}, {}, []
    with open(_mcap(bag), "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(
            topics=["/encoder", "/controller_state", "/tuner/episode"]
        ):
            if channel.topic == "/encoder":
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                # a republished sample counts once
                encoder.setdefault(int(msg.header.frame_id), {})[stamp * 1e-9] = msg.position[0]
            elif channel.topic == "/controller_state":
                fields, table = diagnostics.rows(msg)
                for values in table.tolist():
                    row = dict(zip(fields, values, strict=True))
                    state[row["stamp"]] = row
            elif json.loads(msg.data)["label"] == "episode_end":
                ends.append(json.loads(msg.data))
    assert len(ends) == 8
    for end in ends:
        samples = encoder[end["plant_episode"]]
        assert len(samples) == 500
        stamps = sorted(samples)
        t = np.array(stamps) - stamps[0]
        y = np.array([samples[s] for s in stamps])
        ref = np.array([state[s]["ref"] for s in stamps])
        assert np.array_equal(y, [state[s]["y"] for s in stamps])
        assert metrics.itae(t, ref, y, h=1e-3) == end["itae"]  # at the nominal T, as scored


def test_offline_robust_tuning_on_the_graph_is_the_batch_robust_optimum(tmp_path):
    """A scenario with a [spread] makes the offline tuner score candidates over its
    plant variations; with the optimiser the ``method`` parameter names. What it
    confirms live and keeps is the best the batch robust tuning finds."""
    from pso_tuner import pso, robust

    settings = {"mode": "offline", "scenario": "S4_robust", "method": "de", "confirm": 1}
    with rosutil.ros_context() as ctx:
        tuner = rosutil.tune_online(ctx, tmp_path / "robust", particles=5, seed=5, **settings)
    assert "error" not in tuner.result, tuner.result
    sc = scenario.load("S4_robust")
    n = 500  # 0.5 s episodes
    offline = robust.robust_tune(
        sc.spread.variations(sc.plant),
        sc.candidate(sc.pso_tune).controller,
        sc.reference.series(n, sc.sample_time),
        (sc.pso or pso.PSOSettings()).replace(iterations=2, particles=5, seed=5, method="de"),
        scoring=sc.robust,
        initial_angle=sc.reference.initial,
        progress=False,
    )
    assert tuner.result["tuned"] == offline.best_values()
    assert tuner.result["pso_history"] == pytest.approx(list(offline.history), rel=0, abs=0)
