"""A lockstep bag of the batched streams alone holds what a bag of every loop topic does.

In lockstep the recorder can leave out ``encoder`` and ``motor_voltage`` (one reader
fewer to wake per sample in each loop process, BENCHMARKS.md): each plant_truth row
repeats its sample's encoder reading, and controller_state carries the command. Two
recorders watch the same live graph (plant and controller nodes in lockstep, real DDS),
one of every loop topic and one of controller_state and plant_truth only; the bag tool
must read the same episodes, sample by sample, from both bags.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import rosutil
from rclpy.parameter import Parameter

from adrc_controller.controller_node import ControllerNode
from pso_tuner import scenario
from pso_tuner.live import EpisodeClient
from pso_tuner.tuner_node import controller_values
from theodolite_bag.episodes import episode_metrics, episodes
from theodolite_bag.recorder import Recorder
from theodolite_bag.streams import load
from theodolite_plant.plant_node import PlantNode

N = 400  # samples per episode
FULL = ("encoder", "motor_voltage", "controller_state", "plant_truth")
LEAN = ("controller_state", "plant_truth")
SIM_TIME = Parameter("use_sim_time", value=True)
BIN = Path(sys.executable).parent


def _record(tmp_path: Path) -> tuple[Path, Path]:
    """Two plant episodes of N samples, recorded by both recorders at once."""
    full_bag, lean_bag = tmp_path / "full", tmp_path / "lean"
    with rosutil.ros_context() as ctx:
        plant = PlantNode(
            context=ctx,
            parameter_overrides=[
                SIM_TIME,
                Parameter("clock_mode", value="lockstep"),
                Parameter("episode_samples", value=N),
            ],
        )
        controller = ControllerNode(context=ctx, parameter_overrides=[SIM_TIME])
        probe = rosutil.Probe("lean_probe", ctx, parameter_overrides=[SIM_TIME])
        client = EpisodeClient(probe, timeout=60.0)
        full = Recorder(probe, full_bag, list(FULL))
        lean = Recorder(probe, lean_bag, list(LEAN))
        # readers of each topic once both recorders have subscribed (the client reads
        # encoder and controller_state, the plant motor_voltage, the controller encoder)
        readers = {"encoder": 3, "motor_voltage": 2, "controller_state": 3, "plant_truth": 2}
        nodes = (plant, controller, probe)
        with rosutil.Spinner(rosutil.executor(ctx, *nodes), destroy_nodes=False):
            assert rosutil.wait_for(
                lambda: all(probe.count_subscribers(t) >= k for t, k in readers.items()), 30
            ), {t: probe.count_subscribers(t) for t in readers}
            sc = scenario.load("S4")  # its 0.4 deg step, conventional ADRC
            ok, why = client.set_gains(controller_values(sc.candidates[0].controller, sc.reference))
            assert ok, why
            for i in range(2):
                # marked as the tuner marks its episodes: the lean bag's rows, logged as
                # their batch goes out, may come after the end marker
                for rec in (full, lean):
                    rec.start_episode(candidate=f"c{i}", gains={})
                ep = client.run(N, timeout=60.0)
                assert len(ep.y) == N
                for rec in (full, lean):
                    rec.end_episode(candidate=f"c{i}", plant_episode=ep.episode, samples=N)
        # the plant holds after its N-th sample, its last rows sent before the client
        # had the episode; with nothing spinning, closing drains all DDS delivered
        full.close()
        lean.close()
        for node in nodes:
            node.destroy_node()
    return full_bag, lean_bag


def _by_plant_episode(rec) -> dict:
    eps = episodes(rec)
    assert [ep.name for ep in eps] == ["c0", "c1"]  # from the markers
    return {ep.plant_episode: ep for ep in eps}


def test_a_lean_lockstep_bag_reads_as_the_full_one(tmp_path):
    full_bag, lean_bag = _record(tmp_path)
    full_rec, lean_rec = load(full_bag), load(lean_bag)
    # the recorder writes the encoder from the rows (theodolite_bag.derived)
    assert "/encoder" in {t.name for t in lean_rec.topics}
    assert lean_rec.derived == {"encoder": "/plant_truth"} and full_rec.derived == {}

    # the encoder read from the rows is the encoder as published, sample by sample
    enc = full_rec.streams["encoder"]
    _, first = np.unique(enc.cols["stamp_ns"], return_index=True)  # lockstep resends
    derived = lean_rec.streams["encoder"]
    shared = np.isin(enc.cols["stamp_ns"][first], derived.cols["stamp_ns"])
    assert shared.sum() >= 2 * N
    rows = np.searchsorted(derived.cols["stamp_ns"], enc.cols["stamp_ns"][first][shared])
    for col in ("stamp_ns", "episode", "position", "velocity", "effort"):
        np.testing.assert_array_equal(
            derived.cols[col][rows], enc.cols[col][first][shared], err_msg=col
        )

    full, lean = _by_plant_episode(full_rec), _by_plant_episode(lean_rec)
    assert set(full) == set(lean) and len(full) == 2
    for k, ep in full.items():
        assert ep.n == lean[k].n == N, (k, ep.n, lean[k].n)
        assert lean[k].notes == ep.notes == []
        assert lean[k].data.keys() == ep.data.keys()
        for key, value in ep.data.items():
            np.testing.assert_array_equal(lean[k].data[key], value, err_msg=f"{k}: {key}")
        assert episode_metrics(lean[k]) == episode_metrics(ep)
        assert np.degrees(ep.data["y"][-1]) > 0.2  # the axis moved: not a trivial loop

    # a recorder of its own may log the end marker before the episode's last batch of
    # rows: those rows still belong to the episode (episodes.ROWS_LATE_NS)
    for m in lean_rec.markers:
        if m["label"] == "episode_end":
            mine = derived.cols["episode"] == m["plant_episode"]
            m["log_ns"] = int(derived.log[mine].max()) - 1
    assert [ep.n for ep in episodes(lean_rec)] == [N, N]

    info = subprocess.run(
        [str(BIN / "theodolite-bag"), "info", "--json", str(lean_bag)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert info.returncode == 0, info.stderr
    out = json.loads(info.stdout)
    assert out["derived"] == {"encoder": "/plant_truth"}
    assert [e["samples"] for e in out["episodes"]] == [N, N]
