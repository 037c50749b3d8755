"""Plant identification on closed-loop data from the batch simulator (the graph's own
numbers: lockstep equals it bit for bit), with plants drawn at random around Table 1."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pso_tuner import identify, scenario, sim
from pso_tuner.identify import Recording, experiment_reference, fit, random_plant

REQUIRED = ("J", "kv", "fc", "fs", "ripple_amplitude")
SAMPLE = Path(__file__).resolve().parents[3] / "bags" / "sample"


def _draw(rng, base):
    return base.replace(**random_plant(rng, base))


def _record(plant, scale=0.5, exact=False) -> Recording:
    """The experiment run closed loop on ``plant``, read as the plant node publishes
    it: encoder angle and velocity quantised (or the exact state, ``exact``)."""
    sc = scenario.load("S4")
    tr = sim.run_traces(sim.make_batch(plant, sc.candidate("conventional").controller,
                                       experiment_reference(scale=scale)))  # fmt: skip
    if exact:
        return Recording(tr.t, tr.theta[0], tr.omega[0], tr.u[0])
    q = plant.encoder_resolution / plant.sample_time
    return Recording(tr.t, tr.y[0], np.floor(tr.omega[0] / q + 0.5) * q, tr.u[0])


def test_the_torque_balance_is_the_plant_model():
    # with the exact state only the velocity's local fit is left to err (well below
    # 1 %): any term of the balance written differently from theodolite_plant.model
    # costs several percent
    plant = scenario.load("S4").plant.replace(load_torque=0.05, ripple_phase=0.4)
    got = fit(_record(plant, exact=True), plant, bootstrap=5).values
    for key in ("J", "kv", "fc", "ripple_amplitude", "load_torque"):
        assert got[key] == pytest.approx(getattr(plant, key), rel=1e-2), key
    assert got["ripple_phase"] == pytest.approx(plant.ripple_phase, abs=0.01)
    assert got["fs"] == pytest.approx(plant.fs, rel=1e-2)


def test_random_plants_are_identified_within_five_percent():
    base = scenario.load("S4").plant
    rng = np.random.default_rng(7)
    errors = []
    for _ in range(3):
        plant = _draw(rng, base)
        got = fit(_record(plant), base, bootstrap=20).values  # motor constants known
        errors.append([abs(got[k] / getattr(plant, k) - 1) for k in REQUIRED])
    errors = np.array(errors)
    assert errors.max() < 0.05, dict(zip(REQUIRED, errors.max(axis=0), strict=True))
    assert np.median(errors) < 0.03


def test_the_estimates_do_not_depend_on_the_guesses_in_the_base_plant():
    # only the motor constants and units of ``base`` enter; its friction, Stribeck
    # speed or inertia are guesses a real axis's user may get wrong by far
    plant = _draw(np.random.default_rng(11), scenario.load("S4").plant)
    rec = _record(plant, scale=0.3)
    wrong = plant.replace(
        J=3 * plant.J, fs=4 * plant.fs, fc=2 * plant.fc, omega_s=0.1 * plant.omega_s
    )
    a, b = fit(rec, plant, bootstrap=2).values, fit(rec, wrong, bootstrap=2).values
    assert a == b
    assert abs(a["fs"] / plant.fs - 1) < 0.05


def test_a_recording_that_does_not_move_is_refused():
    plant = scenario.load("S4").plant
    t = np.arange(2000) * 1e-3
    still = Recording(t, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t))
    with pytest.raises(ValueError, match="does not move the axis"):
        fit(still, plant)


def test_experiment_has_steps_of_both_signs_slow_ramps_and_a_fast_run():
    ref = np.degrees(experiment_reference())
    rate = np.diff(ref) / 1e-3
    assert ref.max() >= 2.0 and ref.min() <= -2.0
    assert np.isclose(rate, 0.2).sum() > 5000  # 5 s or more at 0.2 deg/s
    assert np.isclose(rate, 5.0).sum() >= 3999  # the constant-speed run
    assert identify.FITTED[0] == "J"


@pytest.mark.skipif(not (SAMPLE / "metadata.yaml").exists(), reason="no bags/sample")
def test_a_recording_that_does_not_excite_the_parameters_gives_no_plant(tmp_path):
    # bags/sample holds 0.5 s tuning steps, no identification experiment: its fit has a
    # negative friction, and the command must say so instead of writing that plant
    import subprocess
    import sys

    out = tmp_path / "plant.yaml"
    res = subprocess.run(
        [sys.executable, "-m", "pso_tuner.identify_tool", "fit", str(SAMPLE)]
        + ["--params-out", str(out), "--plot", str(tmp_path / "fit.png")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 1, res.stderr
    assert "does not excite" in res.stderr or "does not move the axis enough" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "Traceback" not in res.stderr and not out.exists()
