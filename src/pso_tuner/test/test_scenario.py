"""Scenario files: degrees in, SI out; packaged and user files; variants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pso_tuner import scenario
from pso_tuner.scenario import ScenarioError


def test_the_four_paper_scenarios_ship_with_the_package():
    assert {"S1", "S2", "S3", "S4"} <= set(scenario.available())


def test_s1_is_model_md_s1_in_si():
    sc = scenario.load("s1")  # names are case-insensitive
    assert sc.reference.mode == "ramp"
    assert sc.reference.target == pytest.approx(math.radians(1.5))
    assert sc.reference.rate == pytest.approx(math.radians(0.3))
    assert sc.duration == 40.0 and sc.model_units == "paper"
    assert [c.controller.omega_o for c in sc.candidates] == [5.0, 10.0, 20.0]
    assert all(
        c.controller.eso == "linear" and c.controller.kp_kd == (25.0, 10.0) for c in sc.candidates
    )
    assert sc.plant.encoder_noise == pytest.approx(math.radians(2.7778e-4))


def test_s2_s3_sweeps_and_s4_candidates_and_pso():
    s2, s3, s4 = (scenario.load(n) for n in ("S2", "S3", "S4"))
    assert [c.controller.kp_kd for c in s2.candidates][-1] == (400.0, 40.0)  # wc = 20
    assert [c.controller.r for c in s3.candidates] == [0.2, 1.0, 5.0, 10.0, 20.0]
    conv, prop = s4.candidate("conventional"), s4.candidate("proposed")
    assert conv.controller.beta == (40.0, 1000.0, 8000.0) and conv.controller.law == "nlsef"
    assert prop.controller.beta == (31.2358, 141.5187, 6579.2368)
    assert prop.controller.law == "ntsm" and prop.controller.ntsm_lg == 0.78
    assert s4.pso.iterations == 250 and s4.pso.particles == 30 and s4.pso.inertia == 0.6
    assert s4.pso.upper == (200.0, 5000.0, 20000.0) and s4.pso_duration == 5.0
    assert s4.reference.target == pytest.approx(math.radians(0.4))


def test_reference_series_is_the_controller_profile_at_k_T():
    sc = scenario.load("S1")
    v = sc.reference.series(6000, 0.001)
    assert v[0] == 0.0
    assert v[1000] == pytest.approx(math.radians(0.3))
    assert v[5000] == pytest.approx(math.radians(1.5))
    assert v[5001] == v[-1] == sc.reference.target  # held


def test_variants_switch_units_friction_and_limit_for_plant_and_controllers():
    sc = scenario.load("S2")
    v = sc.variant(model_units="si", friction="slide", voltage_limit=math.inf)
    assert v.plant.model_units == "si" and v.plant.friction == "slide"
    assert all(c.controller.model_units == "si" for c in v.candidates)
    assert all(math.isinf(c.controller.voltage_limit) for c in v.candidates)
    assert v.plant.U0 > 1e6  # the driver does not limit either
    assert sc.plant.model_units == "paper"  # the original is untouched
    grid = sc.variant_grid()
    assert (
        len(grid) == 8 and {"model_units": "si", "friction": "stick", "voltage_limit": 9.0} in grid
    )


def test_a_users_own_file_loads_by_path(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text("""
id = "M1"
duration = 2.0
model_units = "paper"
[reference]
mode = "step"
target_deg = 10.0
initial_deg = 5.0
[plant]
friction = "slide"
load_torque = 0.3
[controller]
law = "ntsm"
[[candidates]]
key = "a"
beta1 = 50.0
[[candidates]]
key = "b"
beta1 = 60.0
""")
    sc = scenario.load(f)
    assert sc.id == "M1" and [c.key for c in sc.candidates] == ["a", "b"]
    assert sc.reference.initial == pytest.approx(math.radians(5.0))
    assert sc.plant.load_torque == 0.3
    tr = sc.simulate(duration=0.05)
    assert tr.y.shape == (2, 50)
    assert tr.theta[0, 0] == pytest.approx(math.radians(5.0))
    assert np.all(tr.v == pytest.approx(math.radians(10.0)))


@pytest.mark.parametrize(
    "text, words",
    [
        ('id = "X"\nduration = 1.0\n[reference]\nmode = "step"\ntarget_dg = 1.0', "target_dg"),
        ('id = "X"\nduration = 1.0\n[reference]\nmode = "spiral"', "spiral"),
        ('id = "X"\n[reference]\nmode = "step"', "duration"),
        ('id = "X"\nduration = 1.0\n[reference]\nmode = "step"\n[plant]\nJ = -1.0', "J"),
        ('id = "X"\nduration = 1.0\nvoltage = 3\n[reference]\nmode = "step"', "voltage"),
    ],
)
def test_bad_files_say_what_is_wrong(tmp_path, text, words):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError, match=words):
        scenario.load(f)


def test_unknown_names_list_the_packaged_ones():
    with pytest.raises(ScenarioError, match="S1"):
        scenario.load("S99")
