"""``theodolite-commission`` end to end, as a user runs it: a recording of a known
plant made by another tool (pso_tuner.identify_corpus: a PD loop, rosbags, encoder and
voltage only), a small budget, the live confirmation through real plant and
controller processes in lockstep; and a live run that differs from the simulation
failing the live step."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import procutil
import pytest
import yaml

from pso_tuner import commission as cm
from pso_tuner import commission_tool, scenario
from pso_tuner.identify import Fit
from pso_tuner.identify_corpus import corpus, simulate, write_bag
from pso_tuner.tuner_node import tuned_settings, tuned_yaml
from theodolite_plant.config import PlantConfig

BIN = Path(sys.executable).parent
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.mark.timeout(900)
def test_commissioning_end_to_end_with_live_confirmation(tmp_path, processes):
    case = corpus(1, 2026, duration=10.0)[0]
    bag, out = tmp_path / "axis", tmp_path / "out"
    write_bag(simulate(case), case, bag)
    cmd = [BIN / "theodolite-commission", bag, "-o", out, "--model-units", "si"]
    cmd += ["--budget", "90", "--bootstrap", "20", "--check-samples", "16", "--quiet"]
    proc = processes.start(cmd, log=tmp_path / "commission.log")
    assert procutil.wait_until(lambda: proc.poll() is not None, 800, period=0.5)
    text = proc.output(None)
    assert proc.returncode == 0, text
    for n, name in enumerate(cm.STEPS, 1):
        assert f"[{n}/6] {name}:" in text and f"{name} done in" in text
    s = json.loads((out / "commission.json").read_text())
    # live in lockstep computes what the simulator computes
    assert s["live"]["samples"] == 5000
    assert s["live"]["relative_difference"] <= 1e-6
    assert s["live"]["itae_simulated"] == s["check"]["after"]["itae_fitted"]
    assert s["check"]["after"]["itae_fitted"] < s["check"]["before"]["itae_fitted"]
    # the fit is of the recording's true plant
    assert s["identify"]["values"]["J"] == pytest.approx(case.truth["J"], rel=0.05)
    # the files: the plant and the controller take them as they are
    plant = yaml.safe_load((out / "plant.yaml").read_text())["plant"]["ros__parameters"]
    assert plant["model_units"] == "si" and plant["friction"] == "stick"
    assert plant["J"] == s["identify"]["values"]["J"]
    ctl = yaml.safe_load((out / "tuned.yaml").read_text())["controller"]["ros__parameters"]
    assert ctl["law"] == "ntsm"
    assert {k: ctl[k] for k in s["tune"]["tuned"]} == s["tune"]["tuned"]
    page = (out / "COMMISSION.md").read_text()
    for fig in s["figures"].values():
        assert f"]({fig})" in page
        assert (out / fig).read_bytes()[:8] == PNG
    assert (tmp_path / "out-logs" / "plant.log").exists()
    assert not (tmp_path / ".out.partial").exists()


def _files(tmp_path: Path, p: cm.Problem, tuned, plant: PlantConfig) -> Path:
    """plant.yaml of ``plant`` and tuned.yaml of ``tuned``, as the command writes them."""
    stage = tmp_path / "stage"
    stage.mkdir()
    values = {k: float(getattr(plant, k)) for k in cm.DRAWN}
    values.update(model_units=plant.model_units, friction=plant.friction, U0=float(plant.U0))
    doc = {"plant": {"ros__parameters": values}}
    (stage / "plant.yaml").write_text(yaml.safe_dump(doc))
    (stage / "tuned.yaml").write_text(tuned_yaml("controller", tuned_settings(tuned)))
    return stage


@pytest.mark.timeout(600)
def test_a_live_run_that_differs_from_the_simulation_fails_the_live_step(tmp_path, capsys):
    fitted = PlantConfig(model_units="si")
    values = {k: float(getattr(fitted, k)) for k in cm.DRAWN}
    sigma = {k: 0.01 * abs(v) + 1e-6 for k, v in values.items()}
    fit = Fit(values, sigma, 0.0, 100, 1000)
    sc = scenario.load("S4")
    p = cm.problem(sc, fit, cm.fitted_plant(fit, fitted, sc), cm.Options())
    simulated = cm.check(p, p.base)["after"]["itae_fitted"]
    # the axis the processes run is not the plant that was fitted: 30 % more inertia
    stage = _files(tmp_path, p, p.base, p.plant.replace(J=1.3 * p.plant.J))
    args = argparse.Namespace(out=tmp_path / "out", live_tolerance=1e-6)
    with pytest.raises(cm.CommissionError) as err:
        commission_tool.live_step(args, p, p.base, stage, simulated)
    assert err.value.step == "live"
    assert "differs from the simulated" in str(err.value)
    assert str(err.value).startswith("live: live ITAE ")
    assert (tmp_path / "out-logs" / "controller.log").exists()
