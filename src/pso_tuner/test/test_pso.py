"""PSO: the update law, bounds, seeding, pruning and observer screening."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from adrc_controller.config import ControllerConfig
from pso_tuner import pso, tuning
from theodolite_plant.config import PlantConfig

SMALL = pso.PSOSettings(iterations=6, particles=5, seed=11, method="pso")
REF = np.full(300, math.radians(0.4))  # 0.3 s episodes keep the tests quick
NTSM = ControllerConfig(law="ntsm")


def sphere(pos):
    """Minimum 0 at (50, 2000, 10000), inside the default bounds."""
    return np.sum(((pos - [50.0, 2000.0, 10000.0]) / [200.0, 5000.0, 20000.0]) ** 2, axis=1)


def test_the_defaults_are_the_papers():
    s = pso.PSOSettings()
    assert (s.iterations, s.particles, s.dimensions) == (250, 30, 3)
    assert (s.inertia, s.c1, s.c2) == (0.6, 1.5, 1.5)
    assert s.lower == (1.0, 1.0, 1.0) and s.upper == (200.0, 5000.0, 20000.0)


def test_finds_the_minimum_of_a_bowl_and_the_best_never_gets_worse():
    res = pso.minimize(sphere, pso.PSOSettings(iterations=60, particles=20, seed=1), progress=False)
    np.testing.assert_allclose(res.best, [50.0, 2000.0, 10000.0], rtol=0.05)
    assert np.all(np.diff(res.history) <= 0)
    assert res.history[-1] == res.best_fitness == pytest.approx(sphere(res.best[None])[0])


def test_positions_stay_in_bounds_and_steps_obey_the_velocity_clamp():
    s = pso.PSOSettings(iterations=30, particles=8, seed=2, velocity_fraction=0.1)
    # a minimum outside the box drives particles against the bounds
    res = pso.minimize(lambda p: -p.sum(axis=1), s, progress=False)
    lo, hi = np.array(s.lower), np.array(s.upper)
    assert np.all(res.positions >= lo) and np.all(res.positions <= hi)
    steps = np.abs(np.diff(res.positions, axis=0))
    assert np.all(steps <= 0.1 * (hi - lo) * (1 + 1e-12))
    np.testing.assert_allclose(res.best, hi)


def test_same_seed_same_run_other_seed_other_run():
    a = pso.minimize(sphere, SMALL, progress=False)
    b = pso.minimize(sphere, SMALL, progress=False)
    c = pso.minimize(sphere, SMALL.replace(seed=12), progress=False)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.history, b.history)
    assert not np.array_equal(a.positions, c.positions)


def test_one_update_is_the_papers_law_with_r1_r2_per_particle_and_dimension():
    # replay the generator: init, then iteration 1 from the recorded scores
    s = pso.PSOSettings(iterations=2, particles=4, seed=5)
    res = pso.minimize(sphere, s, progress=False)
    rng = np.random.default_rng(5)
    lo, hi = np.array(s.lower), np.array(s.upper)
    vmax = s.velocity_fraction * (hi - lo)
    x0 = lo + rng.random((4, 3)) * (hi - lo)
    v0 = rng.uniform(-vmax, vmax, (4, 3))
    f0 = sphere(x0)
    g = x0[np.argmin(f0)]
    r1, r2 = rng.random((4, 3)), rng.random((4, 3))
    v1 = np.clip(0.6 * v0 + 1.5 * r1 * (x0 - x0) + 1.5 * r2 * (g - x0), -vmax, vmax)
    np.testing.assert_array_equal(res.positions[0], x0)
    np.testing.assert_allclose(res.positions[1], np.clip(x0 + v1, lo, hi), rtol=1e-15)


@pytest.mark.filterwarnings("ignore:the pso tuning's best ESO gains")
def test_episode_tuning_is_reproducible_and_pruning_changes_nothing_but_the_work():
    plant = PlantConfig()
    a = tuning.tune(plant, NTSM, REF, SMALL, progress=False)
    b = tuning.tune(plant, NTSM, REF, SMALL, progress=False)
    full = tuning.tune(plant, NTSM, REF, SMALL.replace(prune=False), progress=False)
    np.testing.assert_array_equal(a.best, b.best)
    np.testing.assert_array_equal(a.history, b.history)
    np.testing.assert_array_equal(a.positions, full.positions)
    np.testing.assert_array_equal(a.history, full.history)
    assert a.info["pruned"] > 0 and full.info["pruned"] == 0
    assert a.info["samples"] < full.info["samples"] == 30 * REF.size
    # the scores pruning reports are exact; the others are known worse (inf)
    exact = np.isfinite(a.fitness)
    np.testing.assert_array_equal(a.fitness[exact], full.fitness[exact])
    assert np.all(full.fitness[~exact] > 0)
    assert a.info["config"].beta == tuple(a.best)


def test_linear_eso_candidates_failing_routh_hurwitz_score_worst_unsimulated():
    base = ControllerConfig(law="nlsef", eso="linear")
    s = SMALL.replace(parameters=("beta1", "beta2", "beta3"))
    res = tuning.tune(PlantConfig(), base, REF, s, progress=False)
    pos = res.positions.reshape(-1, 3)
    unstable = pos[:, 0] * pos[:, 1] <= pos[:, 2]
    assert unstable.any() and (~unstable).any()
    f = res.fitness.reshape(-1)
    assert np.all(np.isinf(f[unstable]))
    assert res.info["screened"] == unstable.sum()
    assert res.info["simulated"] == (~unstable).sum()


def test_nonlinear_eso_small_signal_failure_only_warns():
    # a box where every candidate fails the small-signal test: b1*b2/sqrt(d) < b3/d^0.75
    s = SMALL.replace(lower=(1.0, 1.0, 15000.0), upper=(5.0, 10.0, 20000.0))
    with pytest.warns(RuntimeWarning, match="small-signal"):
        res = tuning.tune(PlantConfig(), NTSM, REF, s, progress=False)
    assert res.info["simulated"] == 30 and res.info["screened"] == 0
    assert res.info["small_signal_unstable"] == 30 and not res.info["observer_stable"]
    assert np.isfinite(res.best_fitness)


def test_stable_result_gives_no_warning():
    s = SMALL.replace(lower=(100.0, 1000.0, 1.0), upper=(200.0, 5000.0, 100.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = tuning.tune(PlantConfig(), NTSM, REF, s, progress=False)
    assert res.info["observer_stable"]


def test_a_one_argument_fitness_still_works():
    res = pso.minimize(lambda p: sphere(p), SMALL, progress=False)
    assert np.isfinite(res.best_fitness)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError):
        pso.PSOSettings(lower=(1.0, 1.0), upper=(2.0, 2.0, 2.0))
    with pytest.raises(ValueError):
        pso.PSOSettings(lower=(5.0, 1.0, 1.0), upper=(2.0, 2.0, 2.0))
    with pytest.raises(ValueError):
        pso.PSOSettings(velocity_fraction=0.0)
