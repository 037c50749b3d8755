"""In lockstep the ROS graph computes exactly what the offline simulator computes.

Two 2 s episodes of S4 (conventional ADRC and NTSM-ADRC with the paper's gains), run
(a) with plant and controller nodes in one executor and (b) with each node in its
own process started by its console script, as a user would in two terminals. The
angle the encoder published and the voltage the controller published must equal the
batch simulator's, sample by sample, to 1e-9 (rad, V): same functions, same order of
operations, same floating point.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import procutil
import pytest
import rosutil
from rclpy.parameter import Parameter

from adrc_controller.controller_node import ControllerNode
from pso_tuner import scenario
from pso_tuner.live import EpisodeClient
from pso_tuner.tuner_node import controller_values
from theodolite_plant.plant_node import PlantNode

DURATION = 2.0
CANDIDATES = ("conventional", "proposed")
BIN = Path(sys.executable).parent
SIM_TIME = Parameter("use_sim_time", value=True)


@pytest.fixture(scope="module")
def s4():
    sc = scenario.load("S4")
    traces = sc.simulate(duration=DURATION, candidates=[sc.candidate(k) for k in CANDIDATES])
    return sc, {k: traces.candidate(i) for i, k in enumerate(CANDIDATES)}


def _episodes(ctx, sc, nodes=()) -> dict:
    """Run each candidate as one live episode; return the episodes by key."""
    client_node = rosutil.Probe("equivalence_client", ctx, parameter_overrides=[SIM_TIME])
    client = EpisodeClient(client_node, timeout=60.0)
    out = {}
    with rosutil.Spinner(rosutil.executor(ctx, *nodes, client_node)):
        n = sc.n_samples(DURATION)
        # the plant holds at each episode's end from the next reset on, as the tuner runs
        # it: one that ran on filled the client's deep queues with samples of the episode
        # just collected, and on a loaded machine the client spent the next episode's
        # timeout reading them (seen: 463 of 2000 samples in 100 s, the plant 20000 on)
        client.wait_ready()
        ok, reason = client.set_values("plant", {"episode_samples": n})
        assert ok, reason
        for key in CANDIDATES:
            ok, reason = client.set_gains(
                controller_values(sc.candidate(key).controller, sc.reference)
            )
            assert ok, reason
            out[key] = client.run(n, timeout=100.0)
    return out


def _check(sc, sim, episodes):
    for key in CANDIDATES:
        ep, ref = episodes[key], sim[key]
        n = len(ref["y"])
        assert len(ep.y) == n
        np.testing.assert_allclose(ep.t, ref["t"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ep.y, ref["y"], rtol=0, atol=1e-9, err_msg=f"{key}: angle")
        np.testing.assert_allclose(
            ep.state["u"], ref["u"], rtol=0, atol=1e-9, err_msg=f"{key}: voltage"
        )
        # not a trivial loop: the axis moved most of the way to the 0.4 deg step
        assert np.degrees(ep.y[-1]) > 0.3


def test_one_executor(s4):
    sc, sim = s4
    with rosutil.ros_context() as ctx:
        plant = PlantNode(
            context=ctx, parameter_overrides=[SIM_TIME, Parameter("clock_mode", value="lockstep")]
        )
        controller = ControllerNode(context=ctx, parameter_overrides=[SIM_TIME])
        episodes = _episodes(ctx, sc, (plant, controller))
    _check(sc, sim, episodes)


@pytest.mark.timeout(300)
def test_separate_processes(s4, processes):
    sc, sim = s4
    processes.start(
        [
            str(BIN / "theodolite-plant"),
            "--ros-args",
            "-p",
            "use_sim_time:=true",
            "-p",
            "clock_mode:=lockstep",
        ]
    )
    processes.start([str(BIN / "theodolite-controller"), "--ros-args", "-p", "use_sim_time:=true"])
    with rosutil.ros_context() as ctx:
        episodes = _episodes(ctx, sc)
    _check(sc, sim, episodes)
    for proc in processes:
        assert proc.poll() is None, procutil.output(proc)
    assert all(procutil.stop(p) == 0 for p in processes)


def test_the_paper_readings_variants_run_on_the_nodes_as_in_the_simulator():
    # two paper-readings variants at once (theodolite_report.paper_plant): R4 "driver"
    # (with_limit), the controller unlimited, its observer taking its own output for
    # the applied voltage, the plant's driver at +-U0; and R3 (with_eso_substeps), the
    # ESO in many Euler steps per sample, which a node sets as a parameter
    from theodolite_report.paper_plant import with_eso_substeps, with_limit

    sc = with_eso_substeps(with_limit(scenario.load("S4"), "S4", "driver"), 40)
    assert sc.candidate("conventional").controller.voltage_limit == float("inf")
    assert all(c.controller.eso_substeps == 40 for c in sc.candidates)
    # a ROS double parameter's range stops short of inf: the node's "no limit" is 1e9 V
    cands = [
        dataclasses.replace(c, controller=c.controller.replace(voltage_limit=scenario.NO_LIMIT_U0))
        for c in sc.candidates
    ]
    sc = sc.replace(candidates=tuple(cands))
    traces = sc.simulate(duration=DURATION, candidates=[sc.candidate(k) for k in CANDIDATES])
    sim = {k: traces.candidate(i) for i, k in enumerate(CANDIDATES)}
    # the substeps change the loop (so the node's equality says it took the parameter)
    one = with_eso_substeps(sc, 1)
    one = one.simulate(duration=DURATION, candidates=[one.candidate("proposed")])
    assert np.max(np.abs(one.candidate(0)["y"] - sim["proposed"]["y"])) > 1e-7
    # the controller publishes its unlimited command; the simulator's u is the applied
    assert max(np.max(np.abs(sim[k]["u_cmd"])) for k in CANDIDATES) > 2 * sc.plant.U0
    assert max(np.max(np.abs(sim[k]["u"])) for k in CANDIDATES) <= sc.plant.U0
    with rosutil.ros_context() as ctx:
        plant = PlantNode(
            context=ctx,
            parameter_overrides=[
                SIM_TIME, Parameter("clock_mode", value="lockstep"),
                Parameter("U0", value=sc.plant.U0),
            ],
        )  # fmt: skip
        controller = ControllerNode(context=ctx, parameter_overrides=[SIM_TIME])
        episodes = _episodes(ctx, sc, (plant, controller))
    _check(sc, {k: dict(v, u=v["u_cmd"]) for k, v in sim.items()}, episodes)
