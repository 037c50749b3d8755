"""Identification end to end on the graph: a plant with parameters drawn at random
(seeded, within +-50 % of Table 1) and the controller as processes in lockstep,
``theodolite-identify run`` has the controller play the experiment (a shortened
profile; exactly repeatable: no message crosses processes in time with the samples)
and records it, ``theodolite-identify fit`` fits the bag, and the plant node starts from the
parameter file it writes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import procutil
import pytest
import rosutil
import yaml

from adrc_controller.reference import identification_profile
from pso_tuner.identify import random_plant
from pso_tuner.identify_tool import recording_from_bag
from theodolite_plant.config import PlantConfig

BIN = Path(sys.executable).parent
REQUIRED = ("J", "kv", "fc", "fs", "ripple_amplitude")


def _drawn(seed: int) -> dict:
    return random_plant(np.random.default_rng(seed), PlantConfig())


def _params(values: dict) -> list[str]:
    return [x for k, v in values.items() for x in ("-p", f"{k}:={v!r}")]


@pytest.mark.timeout(400)
def test_identify_a_random_plant_live_and_start_a_plant_from_the_fit(processes, tmp_path):
    truth = _drawn(seed=11)
    lockstep = ["-p", "clock_mode:=lockstep", "-p", "use_sim_time:=true"]
    processes.start([str(BIN / "theodolite-plant"), "--ros-args", *lockstep, *_params(truth)])
    processes.start([str(BIN / "theodolite-controller"), "--ros-args", "-p", "use_sim_time:=true"])
    bag = tmp_path / "ident"
    run = subprocess.run(
        [str(BIN / "theodolite-identify"), "run", "-o", str(bag), "--scale", "0.3"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    with rosutil.ros_context() as ctx:
        probe = rosutil.Probe("identify_probe", ctx)
        with rosutil.Spinner(rosutil.executor(ctx, probe)):
            mode = probe.get_parameters("controller", ["reference_mode"], timeout=30.0)
    assert mode == {"reference_mode": "topic"}  # the experiment put it back
    # every sample got the profile's own value: nothing raced
    _, _, episode = recording_from_bag(bag)
    profile = identification_profile(scale=0.3)
    assert np.array_equal(episode.data["ref"], profile[: len(episode.data["ref"])])
    assert len(episode.data["ref"]) == len(profile)
    for proc in processes:
        procutil.stop(proc)  # the drawn plant goes; the fitted one comes below
    out = tmp_path / "plant.yaml"
    res = subprocess.run(
        [str(BIN / "theodolite-identify"), "fit", str(bag), "--compare", "--node", "fitted"]
        + ["--params-out", str(out), "--plot", str(tmp_path / "fit.png")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    assert "recorded plant" in res.stdout  # the bag carried the plant's parameters
    fitted = yaml.safe_load(out.read_text())["fitted"]["ros__parameters"]
    errors = {k: fitted[k] / truth[k] - 1 for k in REQUIRED}
    assert max(abs(e) for e in errors.values()) < 0.05, errors
    assert (tmp_path / "fit.png").stat().st_size > 20_000

    # the parameter file is one the plant node takes (a new name: the graph may still
    # list the stopped /plant's services for a while, and a request to those is lost)
    plant2 = processes.start(
        [str(BIN / "theodolite-plant"), "--ros-args", "-r", "__node:=fitted"]
        + ["--params-file", str(out)]
    )
    with rosutil.ros_context() as ctx:
        probe = rosutil.Probe("identify_probe", ctx)
        with rosutil.Spinner(rosutil.executor(ctx, probe)):
            got = probe.get_parameters("fitted", ["J", "fs"], timeout=60.0)
    assert plant2.poll() is None
    assert got == {"J": fitted["J"], "fs": fitted["fs"]}
