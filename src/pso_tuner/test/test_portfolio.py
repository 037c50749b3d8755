"""The portfolio method: it finds a narrow good well beside a wide poor basin, at a
budget where one PSO run does not; a seed fixes it; it keeps to the budget, prunes
exactly and says how many restarts agreed."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from adrc_controller.config import ControllerConfig
from pso_tuner import optimizers, portfolio, tuning
from pso_tuner.settings import OptimizerSettings
from theodolite_plant.config import PlantConfig

LOWER, UPPER = (1.0, 1.0, 1.0), (1000.0, 1000.0, 1000.0)
WELL = np.array([0.2, 0.35, 0.15])  # the narrow well's centre, unit log coordinates
FLOOR = 0.01  # the well's floor; the wide basin's floor is 1.0


def narrow(pos: np.ndarray) -> np.ndarray:
    """A wide basin (floor 1.0 at u = 0.7) and a narrow well (floor 0.01, width 0.03 in
    the unit log box: 0.4 % of its volume lies below 0.5)."""
    u = np.log(pos / 1.0) / np.log(1000.0)
    wide = 1.0 + np.sum((u - 0.7) ** 2, axis=1)
    well = 1.0 - (1.0 - FLOOR) * np.exp(-np.sum((u - WELL) ** 2, axis=1) / 0.03**2)
    return np.minimum(wide, well)


SLAB = (0.4, 0.38, 0.9)  # the slab's best point, unit log coordinates
SLAB_WIDTH = 0.003  # half its width along u1: 0.6 % of the box's volume


def slab(pos: np.ndarray) -> np.ndarray:
    """A plateau (1.0 and more) but for a thin slab |u1 - 0.38| < 0.003, inside which
    the score is a V along u1 (FLOOR at its centre, 0.5 at its edges) on a bowl in u0,
    u2: the shape of an NTSM tuning whose shaft stops by chance within a count of the
    target (BENCHMARKS.md "Tuning over problem instances"). Within 10 % of the optimum
    FLOOR needs |u1 - 0.38| < 6e-6."""
    u = np.log(pos / 1.0) / np.log(1000.0)
    plateau = 1.0 + np.sum((u - 0.7) ** 2, axis=1)
    s = np.abs(u[:, 1] - SLAB[1])
    bowl = FLOOR * (1 + 4 * ((u[:, 0] - SLAB[0]) ** 2 + (u[:, 2] - SLAB[2]) ** 2))
    return np.where(s < SLAB_WIDTH, bowl + (0.5 - FLOOR) * s / SLAB_WIDTH, plateau)


def settings(method: str = "portfolio", seed: int = 0, **kw) -> OptimizerSettings:
    values = {"iterations": 100, "particles": 30, "lower": LOWER, "upper": UPPER, **kw}
    return OptimizerSettings(seed=seed, method=method, **values)


def run(fitness, s):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return optimizers.minimize(fitness, s, progress=False)


def test_portfolio_is_the_default_method():
    assert OptimizerSettings().method == "portfolio"
    assert "pso" in optimizers.METHODS and "de" in optimizers.METHODS


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_finds_the_narrow_well(seed):
    res = run(narrow, settings(seed=seed))
    assert res.best_fitness <= FLOOR * 1.1  # within 10 % of the known optimum
    u = np.log(res.best) / np.log(1000.0)
    assert np.max(np.abs(u - WELL)) < 0.01
    assert res.info["agreed"] >= 2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_finds_the_bottom_of_a_thin_slab(seed):
    # random points (some on the box's faces) find the slab; the polish of the leader
    # goes on to steps of 1e-7 and reaches its centre line
    res = run(slab, settings(seed=seed))
    assert res.best_fitness <= FLOOR * 1.1
    u = np.log(res.best) / np.log(1000.0)
    assert abs(u[1] - SLAB[1]) < 6e-6
    # the paper's PSO at the same budget stays on the plateau or the slab's flanks
    assert run(slab, settings("pso", seed)).best_fitness > 1.1 * FLOOR


def test_pso_misses_it_at_the_same_budget():
    # the contrast that makes the test mean something: the paper's PSO, linear box
    assert all(run(narrow, settings("pso", seed)).best_fitness > 0.5 for seed in range(3))


def test_seeded_and_exact():
    a, b = run(narrow, settings(seed=4)), run(narrow, settings(seed=4))
    c = run(narrow, settings(seed=5))
    assert np.array_equal(a.positions, b.positions) and a.best_fitness == b.best_fitness
    assert not np.array_equal(a.positions, c.positions)
    state = np.random.get_state()[1].copy()  # noqa: NPY002 (the legacy state is the point)
    run(narrow, settings(seed=4))
    assert np.array_equal(np.random.get_state()[1], state)  # noqa: NPY002


def test_budget_counts_every_candidate_started():
    started = []

    def counted(pos, bound):
        started.append(len(pos))
        return np.where(narrow(pos) > bound, np.inf, narrow(pos))  # pruned: inf

    s = settings(iterations=37, particles=7)
    res = run(counted, s)
    assert sum(started) == s.iterations * s.particles == res.fitness.size
    assert set(started) == {7}


@pytest.mark.parametrize("iterations", [2, 20])
def test_every_candidate_screened_out_ends_in_a_result_not_a_crash(iterations):
    # every gain set refused (e.g. by the margins): no elite for the main run, and
    # scipy scores an all-inf population twice; the budget still holds
    started = []

    def refused(pos, bound=None):
        started.append(len(pos))
        return np.full(len(pos), np.inf)

    s = settings(iterations=iterations, particles=7)
    res = run(refused, s)
    assert res.best_fitness == np.inf and res.info["agreed"] == 0
    assert sum(started) <= s.iterations * s.particles


def test_pruning_changes_nothing():
    def pruned(pos, bound):
        f = narrow(pos)
        return np.where(f > bound, np.inf, f)

    a = run(pruned, settings(seed=3))
    b = run(narrow, settings(seed=3))
    assert np.array_equal(a.positions, b.positions)
    assert a.best_fitness == b.best_fitness and np.array_equal(a.best, b.best)


def test_warns_when_one_search_alone_found_the_best():
    # the wide basin everywhere but at one point the main DE run happens to try (its
    # fourth generation): the restarts cannot agree with it
    calls = []

    def lucky(pos):
        calls.append(1)
        f = 1.0 + np.sum((np.log(pos) / np.log(1000.0) - 0.7) ** 2, axis=1)
        if len(calls) == 20:  # 16 generations of restarts (20 % of 80), then the main run's
            f[0] = 0.01
        return f

    with pytest.warns(RuntimeWarning, match=r"only 1 of 4 searches"):
        res = optimizers.minimize(lucky, settings(iterations=80), progress=False)
    assert res.best_fitness == 0.01
    assert res.info["agreed"] == 1 and res.info["restarts"] == 4
    assert portfolio.agreement(res.info)[0]  # the tuner logs it as a warning
    assert not portfolio.agreement(run(narrow, settings(seed=0)).info)[0]


def test_too_few_particles_for_de_run_the_papers_pso():
    s = settings(particles=4, iterations=5)
    res = portfolio.minimize(narrow, s, False, "")
    ref = optimizers.minimize(narrow, s.replace(method="pso"), False)
    assert res.info["ran"] == "pso" and np.array_equal(res.positions, ref.positions)


def test_refuses_what_it_cannot_run():
    with pytest.raises(ValueError, match="restarts"):
        portfolio.minimize(narrow, settings(), False, "", restarts=0)


@pytest.mark.filterwarnings("ignore:the portfolio tuning's best ESO gains")
def test_tunes_an_episode_with_agreement_in_the_result():
    ref = np.full(400, np.radians(0.4))
    s = OptimizerSettings(iterations=12, particles=6, seed=2)
    base = ControllerConfig(law="ntsm")
    a = tuning.tune(PlantConfig(), base, ref, s, progress=False)
    b = tuning.tune(PlantConfig(), base, ref, s, progress=False)
    assert a.info["method"] == "portfolio" and a.best_fitness == b.best_fitness
    assert 0 <= a.info["agreed"] <= a.info["restarts"]
    assert a.info["simulated"] + a.info["screened"] == 12 * 6
    assert np.all(np.asarray(s.lower) <= a.best) and np.all(a.best <= np.asarray(s.upper))
