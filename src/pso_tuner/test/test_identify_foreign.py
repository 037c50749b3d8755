"""Identification on recordings it did not design: other experiments, another
integrator (64 RK4 sub-steps), encoder noise, jittered times, saturated commands, bags
written by rosbags with only the encoder and a voltage topic."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from pso_tuner.identify import Recording, fit, random_plant
from pso_tuner.identify_corpus import Case, simulate, write_bag
from theodolite_plant.config import PlantConfig

FIVE = ("J", "kv", "fc", "fs", "ripple_amplitude")


def _case(name, design, units, seed, **kw) -> Case:
    base = PlantConfig(model_units=units)
    truth = random_plant(np.random.default_rng(seed), base)
    return Case(name, design, base.replace(**truth), seed=seed, truth=truth, **kw)


def _recording(case: Case) -> Recording:
    run = simulate(case)
    u = run.u_applied if case.voltage_topic == "applied_voltage" else run.u_cmd
    return Recording(run.t, run.theta, run.omega, u)


def test_a_foreign_bag_with_only_encoder_and_voltage_is_fitted(tmp_path):
    case = _case("velocity", "velocity", "si", 1, duration=30.0, noise_counts=2.0, jitter=True)
    write_bag(simulate(case), case, tmp_path / "bag")
    out = tmp_path / "plant.yaml"
    res = subprocess.run(
        [sys.executable, "-m", "pso_tuner.identify_tool", "fit", str(tmp_path / "bag")]
        + ["--model-units", "si", "--params-out", str(out), "--plot", str(tmp_path / "f.png")]
        + ["--bootstrap", "20"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    assert "1 sigma" in res.stdout and "not identifiable" not in res.stdout, res.stdout
    got = yaml.safe_load(out.read_text())["plant"]["ros__parameters"]
    for key in FIVE:
        assert got[key] == pytest.approx(case.truth[key], rel=0.05), key
    assert (tmp_path / "f.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "design, units, noise, topic",
    [("adrc", "paper", 1.0, "motor_voltage"), ("openloop", "si", 2.0, "applied_voltage"),
     ("velocity", "si", 1.0, "motor_voltage")],
)  # fmt: skip
def test_other_designs_are_identified_and_their_sigma_covers_the_truth(design, units, noise, topic):
    case = _case(design, design, units, 11, duration=25.0, noise_counts=noise, voltage_topic=topic)
    f = fit(_recording(case), PlantConfig(model_units=units), bootstrap=30)
    assert not f.unidentified, f.unidentified
    for key in FIVE:
        err = f.values[key] - case.truth[key]
        assert abs(err) <= 0.05 * case.truth[key], (key, err / case.truth[key])
        # 4 sigma: fails where the +- is several times too small, not by chance
        assert abs(err) <= 4 * f.sigma[key] + 1e-3 * case.truth[key], (key, err, f.sigma[key])


def test_without_slow_sliding_the_stribeck_speed_is_reported_not_identifiable():
    h = 1e-3
    t = np.arange(int(20 / h)) * h
    fast = 0.8 * (2 / math.pi) * np.arcsin(np.sin(2 * math.pi * t / 2.5))  # +-0.8 rad triangle
    case = _case("fast", "pd", "si", 5, duration=20.0, reference=fast)
    f = fit(_recording(case), PlantConfig(model_units="si"), bootstrap=10)
    assert "omega_s" in f.unidentified and "slow ramps" in f.unidentified["omega_s"]
    assert "ripple_amplitude" not in f.unidentified
    for key in ("J", "kv", "fc", "ripple_amplitude"):
        assert f.values[key] == pytest.approx(case.truth[key], rel=0.05), key
    assert math.isnan(f.sigma["omega_s"])


def test_the_stribeck_speed_of_a_noisy_slow_velocity_loop():
    # paper units, 2 counts of noise, jitter, the command only: windows of one length
    # (40 samples) left the Stribeck speed 11.8 % low here and the local line's speed
    # in exp(-(w/ws)^2) biased it further; the longer windows and the corrected score
    # of the speed's noise (pso_tuner.torque_balance) bring it within 2 %
    case = _case("v", "velocity", "paper", 23, duration=20.0, noise_counts=2.0, jitter=True,
                 voltage_topic="motor_voltage")  # fmt: skip
    f = fit(_recording(case), PlantConfig(model_units="paper"), bootstrap=20)
    assert not f.unidentified, f.unidentified
    assert f.values["omega_s"] == pytest.approx(case.truth["omega_s"], rel=0.05)
    for key in FIVE:
        assert f.values[key] == pytest.approx(case.truth[key], rel=0.01), key


def test_sliding_only_near_the_stribeck_speed_does_not_identify_it():
    # a velocity loop on +-1.2 ws plateaus: slow sliding aplenty, but never at speeds
    # where the friction has fallen to fc, so a Stribeck curve as wide as every speed
    # slid at fits as well as the true one; the noisy encoder is never still, so no
    # breakaway shows it either (with 1 count of noise the angle stays constant for 5
    # samples now and then, and shooting such "stops" put ws at 1.4 % of the truth)
    h = 1e-3
    t = np.arange(int(15 / h)) * h
    ws = _case("near", "velocity", "si", 9).truth["omega_s"]
    wref = 1.2 * ws * np.sign(np.sin(2 * math.pi * t / 3.0))
    case = _case("near", "velocity", "si", 9, duration=15.0, reference=wref, noise_counts=1.0)
    f = fit(_recording(case), PlantConfig(model_units="si"), bootstrap=5)
    assert "omega_s" in f.unidentified, (f.values["omega_s"], ws)
    assert "above three times" in f.unidentified["omega_s"]
    assert math.isnan(f.sigma["omega_s"])
    for key in ("J", "fc"):
        assert f.values[key] == pytest.approx(case.truth[key], rel=0.01), key


def test_without_motion_over_a_ripple_period_the_ripple_is_reported_not_identifiable():
    h = 1e-3
    t = np.arange(int(15 / h)) * h
    # a velocity loop on two sines, the angle within a third of a ripple period
    # (2 pi / 79 rad): speeds of both signs up to 0.4 rad/s, never far
    a = 0.015 * 2 * math.pi
    wref = a * (1.3 * np.cos(2 * math.pi * 1.3 * t) + 3.1 * np.cos(2 * math.pi * 3.1 * t))
    case = _case("small", "velocity", "si", 6, duration=15.0, reference=wref)
    base = PlantConfig(model_units="si")
    f = fit(_recording(case), base, bootstrap=30)
    assert "ripple_amplitude" in f.unidentified
    assert "constant-speed run" in f.unidentified["ripple_amplitude"]
    assert f.values["ripple_amplitude"] == base.ripple_amplitude  # the given one, said so
    f.config(base)  # the others make a valid plant, each estimated or said not to be
    for key in ("J", "kv", "fc", "fs"):
        if key not in f.unidentified:
            err = abs(f.values[key] - case.truth[key])
            assert err <= 4 * f.sigma[key], (key, f.values[key], case.truth[key], f.sigma[key])


def test_the_fit_needs_no_encoder_velocity():
    # a recorder's velocity may be anything: the fit reads the angle only
    case = _case("pd", "pd", "si", 8, duration=15.0)
    rec = _recording(case)
    junk = Recording(rec.t, rec.theta, np.full_like(rec.theta, 7.0), rec.u)
    a = fit(rec, PlantConfig(model_units="si"), bootstrap=3).values
    b = fit(junk, PlantConfig(model_units="si"), bootstrap=3).values
    assert a == b
