"""The plant's programming interface: one plant against a batch of them, the node's
allocation-free path against the batch API, the two unit systems, configuration
checks, and a stored golden trajectory. Regenerate the golden file after an intended
model change with

    .venv/bin/python src/theodolite_plant/test/test_plant_api.py --regenerate
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from theodolite_common.schema import ParameterError
from theodolite_plant.config import SCHEMA, PlantConfig
from theodolite_plant.model import TRUTH_FIELDS, Plant

GOLDEN = Path(__file__).parent / "data" / "golden_trajectories.npz"
T = 0.001
FRICTIONS = ("stick", "slide")


# --- batch ---------------------------------------------------------------------------


@pytest.mark.parametrize("friction", FRICTIONS)
def test_batch_of_n_equals_n_batches_of_one(friction):
    cfg = PlantConfig(friction=friction, encoder_noise=1e-6, noise_seed=3)
    cfg = cfg.replace(load_sine_amplitude=0.5, load_sine_frequency=3.0)
    n, steps = 6, 1500
    rng = np.random.default_rng(11)
    volts = rng.uniform(-12, 12, (steps, n)).round(0)  # whole volts: some stick, some slip
    volts[rng.random((steps, n)) < 0.02] = math.nan
    batch = Plant(cfg, n=n, angle=0.2)
    singles = [Plant(cfg, angle=0.2) for _ in range(n)]
    for k in range(steps):
        applied = batch.step(volts[k])
        for i, p in enumerate(singles):
            assert p.step(volts[k, i])[0] == applied[i]
        theta, omega = batch.measure()
        for i, p in enumerate(singles):
            th1, om1 = p.measure()
            assert th1[0] == theta[i] and om1[0] == omega[i]
            np.testing.assert_array_equal(p.x[0], batch.x[i])
    truth = batch.truth()
    for i, p in enumerate(singles):
        for name in TRUTH_FIELDS:
            assert p.truth()[name][0] == truth[name][i]


def test_single_plant_path_matches_the_batch_api():
    """The node's allocation-free path (step_one, ...) gives the batch API's numbers."""
    cfg = PlantConfig(encoder_noise=2e-6, noise_seed=5)
    a, b = Plant(cfg, angle=0.1), Plant(cfg, angle=0.1)
    out = np.empty(len(TRUTH_FIELDS))
    for k in range(800):
        u = 8.0 * math.sin(k * 0.01)
        assert a.step_one(u) == b.step(u)[0]
        assert a.measure_one() == tuple(v[0] for v in b.measure())
        a.truth_into(out)
        np.testing.assert_array_equal(out, [b.truth()[f][0] for f in TRUTH_FIELDS])
    with pytest.raises(ValueError):
        Plant(cfg, n=2).step_one(1.0)


# --- units ---------------------------------------------------------------------------


def test_si_is_the_same_equations_in_radians():
    """Ripple off, the model-unit states are the same numbers: deg in paper, rad in si."""
    t = np.arange(3000) * T
    volts = 9.0 * np.sign(np.sin(2 * np.pi * 1.5 * t) + 1e-9)  # reversals and sticking
    paper = Plant(PlantConfig(model_units="paper", ripple_amplitude=0.0))
    si = Plant(PlantConfig(model_units="si", ripple_amplitude=0.0))
    for u in volts:
        paper.step(u)
        si.step(u)
        np.testing.assert_array_equal(paper.x, si.x)
    # so the SI interfaces differ by the degree: the si plant is 57x livelier
    th_p, th_s = paper.truth()["theta"][0], si.truth()["theta"][0]
    assert th_s == pytest.approx(th_p * 180 / math.pi, rel=1e-14)
    assert paper.truth()["T_friction"][0] == si.truth()["T_friction"][0]


def test_reconfigure_to_other_units_keeps_the_physical_state():
    plant = Plant(PlantConfig(), angle=0.3)
    for _ in range(300):
        plant.step(9.0)
    before = plant.truth()
    plant.reconfigure(plant.config.replace(model_units="si"))
    after = plant.truth()
    assert after["theta"][0] == pytest.approx(before["theta"][0], rel=1e-15)
    assert after["omega"][0] == pytest.approx(before["omega"][0], rel=1e-15)


# --- configuration -----------------------------------------------------------------


def test_dataclass_defaults_are_the_schema_defaults():
    defaults = {f.name: f.default for f in dataclasses.fields(PlantConfig)}
    defaults.pop("sample_time")
    assert defaults == SCHEMA.defaults()


@pytest.mark.parametrize(
    "change",
    [{"J": 0.0}, {"J": -0.2}, {"ra": -1.0}, {"ra": math.nan}, {"kT": math.inf},
     {"fs": 1.0}, {"friction": "viscous"}, {"model_units": "grad"}, {"substeps": 0},
     {"substeps": 2.5}, {"encoder_cpr": -1}, {"omega_s": 0.0}, {"U0": 0.0}],
)  # fmt: skip
def test_invalid_parameters_are_refused_with_a_reason(change):
    with pytest.raises(ParameterError) as err:
        PlantConfig().replace(**change)
    assert next(iter(change)) in str(err.value)


# --- golden regression ---------------------------------------------------------------


def golden_trajectories() -> dict[str, np.ndarray]:
    """Three 2 s runs (stick with noise and loads, slide, si), every 4th sample."""
    rng = np.random.default_rng(2024)
    volts = np.repeat(rng.uniform(-11, 11, 20), 100)  # 100 ms steps, some beyond U0
    volts[:300] = 9.0
    configs = {
        "stick": PlantConfig(
            encoder_noise=1e-6,
            noise_seed=9,
            load_step_time=1.2,
            load_step_torque=0.4,
            load_sine_amplitude=0.3,
            load_sine_frequency=2.5,
        ),
        "slide": PlantConfig(friction="slide"),
        "si": PlantConfig(model_units="si", encoder_cpr=2**16),
    }
    out = {"volts": volts}
    for name, cfg in configs.items():
        plant = Plant(cfg, angle=0.05)
        rows = []
        for u in volts:
            applied = plant.step(u)[0]
            theta, omega = plant.measure()
            truth = plant.truth()
            rows.append([applied, theta[0], omega[0], *(truth[f][0] for f in TRUTH_FIELDS)])
        out[name] = np.array(rows)[::4]
    return out


def test_golden_trajectory_regression():
    stored = np.load(GOLDEN)
    fresh = golden_trajectories()
    assert set(stored.files) == set(fresh)
    for name, value in fresh.items():
        if name == "volts":
            np.testing.assert_array_equal(stored[name], value)
            continue
        res = 2 * math.pi / (2**16 if name == "si" else 2**23)
        # applied, true state and torques tight; encoder readings within one count
        np.testing.assert_allclose(value[:, 0], stored[name][:, 0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(value[:, 3:], stored[name][:, 3:], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(value[:, 1], stored[name][:, 1], rtol=0, atol=1.01 * res)
        np.testing.assert_allclose(value[:, 2], stored[name][:, 2], rtol=0, atol=1.01 * res / T)


if __name__ == "__main__":
    if "--regenerate" in sys.argv:
        GOLDEN.parent.mkdir(exist_ok=True)
        np.savez_compressed(GOLDEN, **golden_trajectories())
        print(f"wrote {GOLDEN}")
    else:
        print(__doc__)
