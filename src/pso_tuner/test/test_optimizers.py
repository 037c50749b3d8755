"""Optimisers behind one interface: seeding, budget, bounds, quality, dispatch."""

from __future__ import annotations

import math
import tomllib
from importlib import resources

import numpy as np
import pytest

from adrc_controller.config import ControllerConfig
from pso_tuner import objective, optimizers, pso, scenario, tuning
from theodolite_plant.config import PlantConfig

METHODS = list(optimizers.METHODS)
SMALL = pso.PSOSettings(iterations=6, particles=5, seed=11)
REF = np.full(300, math.radians(0.4))  # 0.3 s episodes keep the tests quick
CENTRE = np.array([50.0, 2000.0, 10000.0])
SCALE = np.array([200.0, 5000.0, 20000.0])


def sphere(pos):
    """Minimum 0 at CENTRE, inside the default bounds."""
    return np.sum(((pos - CENTRE) / SCALE) ** 2, axis=1)


def rosenbrock(pos):
    """3-D Rosenbrock in the default box: minimum 0 where every u = pos/SCALE is 0.5."""
    u = 4.0 * (pos / SCALE - 0.5) + 1.0  # u = 1 at pos = SCALE / 2
    return np.sum(100.0 * (u[:, 1:] - u[:, :-1] ** 2) ** 2 + (1.0 - u[:, :-1]) ** 2, axis=1)


def run(method, fitness=sphere, settings=SMALL, **options):
    return optimizers.minimize(fitness, settings.replace(method=method), False, **options)


def test_an_unknown_method_is_refused_with_the_choices_named():
    with pytest.raises(ValueError, match=r"'nope'; choose one of \['portfolio', 'pso', 'de'\]"):
        pso.PSOSettings(method="nope")
    assert pso.PSOSettings().method == "portfolio"


def test_method_pso_is_the_papers_pso_bit_for_bit():
    a = pso.minimize(sphere, SMALL, progress=False)
    b = optimizers.minimize(sphere, SMALL.replace(method="pso"), progress=False)
    for field in ("positions", "fitness", "history", "best"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


@pytest.mark.parametrize("method", METHODS)
def test_a_seed_fixes_the_run_whatever_numpys_global_state(method):
    # the legacy global generator is the point here: libraries default to it
    np.random.seed(1)  # noqa: NPY002
    a = run(method)
    np.random.seed(2)  # noqa: NPY002
    state = np.random.get_state()[1].copy()  # noqa: NPY002
    b = run(method)
    c = run(method, settings=SMALL.replace(seed=12))
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.history, b.history)
    assert not np.array_equal(a.positions, c.positions)
    # and the run leaves the global generator alone
    np.testing.assert_array_equal(np.random.get_state()[1], state)  # noqa: NPY002


@pytest.mark.parametrize("method", METHODS)
def test_the_budget_is_spent_exactly_one_generation_per_call(method):
    calls = []
    s = SMALL.replace(iterations=9, particles=7)
    res = run(method, lambda p: calls.append(len(p)) or sphere(p), s)
    assert calls == [7] * 9
    assert res.history.shape == (9,) and res.fitness.shape == (9, 7)
    assert res.positions.shape == (9, 7, 3)


@pytest.mark.parametrize("method", METHODS)
def test_candidates_stay_in_bounds_even_when_the_minimum_is_outside(method):
    # scipy's DE redraws a trial's out-of-box components at random, never onto the
    # bound: it creeps up to a corner more slowly than clipping methods
    s = SMALL.replace(iterations=100, particles=10)
    res = run(method, lambda p: -np.sum(p / SCALE, axis=1), s)
    lo, hi = np.array(s.lower), np.array(s.upper)
    assert np.all(res.positions >= lo) and np.all(res.positions <= hi)
    np.testing.assert_allclose(res.best, hi, rtol=0.02)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(("fitness", "minimum"), [(sphere, CENTRE), (rosenbrock, SCALE / 2)])
def test_finds_a_known_minimum_and_the_best_never_gets_worse(method, fitness, minimum):
    s = pso.PSOSettings(iterations=150, particles=20, seed=3)
    res = run(method, fitness, s)
    # the paper's PSO stalls in Rosenbrock's curved valley, 5 % of the box short of it;
    # the portfolio spends 60 % of this small budget on random points and an axis-wise
    # polish, which creeps along the valley: it ends 21 % of the box short (seed 3)
    slow = method in ("pso", "portfolio") and fitness is rosenbrock
    tol = (0.25 if method == "portfolio" else 0.06) if slow else 0.01
    np.testing.assert_allclose(res.best / SCALE, minimum / SCALE, atol=tol)
    assert np.all(np.diff(res.history) <= 0)
    assert res.history[-1] == res.best_fitness == fitness(res.best[None])[0]
    assert res.best_fitness == res.fitness.min()


def pruning_sphere(log):
    """sphere that reports inf wherever the true score is above the bound."""

    def f(pos, bound):
        log.append(np.array(bound))
        w = sphere(pos)
        return np.where(w > bound, math.inf, w)

    return f


def test_unit_coordinates_map_onto_the_box_linearly_or_logarithmically():
    s = pso.PSOSettings(lower=(1.0, 10.0, 1.0), upper=(100.0, 20.0, 1e4))
    u = np.array([[0.0, 0.0, 0.0], [0.5, 0.5, 0.5], [1.0, 1.0, 1.0]])
    lin = optimizers.Budget(sphere, s, False, "", "linear").position(u)
    log = optimizers.Budget(sphere, s, False, "", "log").position(u)
    np.testing.assert_allclose(lin[1], [50.5, 15.0, 5000.5])
    np.testing.assert_allclose(log[1], [10.0, math.sqrt(200.0), 100.0])
    for x in (lin, log):
        np.testing.assert_array_equal(x[[0, 2]], [s.lower, s.upper])
    with pytest.raises(ValueError, match="positive"):
        optimizers.Budget(sphere, s.replace(lower=(0.0, 10.0, 1.0)), False, "", "log")


def test_the_latin_hypercube_has_one_point_in_every_slice():
    u = optimizers.latin_hypercube(np.random.default_rng(0), 7, 3)
    assert np.all((u >= 0) & (u < 1))
    for col in np.floor(u * 7).T:
        assert sorted(col) == list(range(7))


def test_de_prunes_exactly_against_each_trials_target():
    log_on, log_off = [], []
    s = SMALL.replace(iterations=30, particles=8)
    on = run("de", pruning_sphere(log_on), s)
    off = run("de", pruning_sphere(log_off), s.replace(prune=False))
    np.testing.assert_array_equal(on.positions, off.positions)
    np.testing.assert_array_equal(on.history, off.history)
    assert np.isinf(on.fitness).sum() > 0 and np.isinf(off.fitness).sum() == 0
    assert np.all(np.isinf(log_on[0])) and np.isfinite(log_on[1]).all()
    assert all(np.all(np.isinf(b)) for b in log_off)


@pytest.mark.filterwarnings("ignore:.*best ESO gains")
@pytest.mark.parametrize("method", ["pso", "de"])
def test_tune_dispatches_and_pruning_changes_only_the_work(method):
    s = SMALL.replace(method=method)
    a = tuning.tune(PlantConfig(), ControllerConfig(law="ntsm"), REF, s, progress=False)
    full = tuning.tune(
        PlantConfig(), ControllerConfig(law="ntsm"), REF, s.replace(prune=False), progress=False
    )
    np.testing.assert_array_equal(a.positions, full.positions)
    assert a.info["method"] == method and a.info["config"].beta == tuple(a.best)
    assert a.info["pruned"] > 0 and full.info["pruned"] == 0


def test_a_scenario_names_its_method_in_the_pso_table():
    text = (resources.files("pso_tuner") / "scenarios" / "S4.toml").read_text(encoding="utf-8")
    data = tomllib.loads(text)
    data["pso"]["method"] = "de"
    assert scenario.from_dict(data).pso.method == "de"
    data["pso"]["method"] = "simplex"
    with pytest.raises(ValueError, match="choose one of"):
        scenario.from_dict(data)


def test_an_episode_fitness_refuses_more_positions_than_its_batch():
    from pso_tuner import sim

    base = ControllerConfig(law="ntsm")
    batch = sim.make_batch(PlantConfig(), np.tile(base.gains(), (3, 1)), REF)
    fit = objective.EpisodeFitness(batch, ("beta1", "beta2", "beta3"), base)
    with pytest.raises(ValueError, match="4 positions for a batch of 3"):
        fit(np.full((4, 3), 50.0))


def test_the_observer_constraint_scores_a_failing_candidate_inf_and_keeps_the_rest():
    # PSOSettings.observer_constraint: the option optimizer_quality.py's "screened"
    # objective measures; failing the small-signal test makes a candidate inf, the
    # others score as without it
    from pso_tuner import scenario, sim

    sc = scenario.load("S4")
    base = sc.candidate("proposed").controller
    ref = sc.reference.series(300, sc.sample_time)
    pos = np.array([[31.2, 141.5, 6579.2], [173.6, 505.1, 15482.2], [197.7, 1.0, 10213.3]])

    def fitness(constraint):
        batch = sim.make_batch(sc.plant, np.tile(base.gains(), (3, 1)), ref)
        return objective.EpisodeFitness(batch, pso.PSOSettings().parameters, base,
                                  observer_constraint=constraint)  # fmt: skip

    free, tied = fitness(False), fitness(True)
    W, Wc = free(pos), tied(pos)
    fails = np.array([not objective.observer_check(r)[1] for r in free.gain_rows(pos)])
    assert fails.any() and not fails.all()
    assert np.all(np.isinf(Wc[fails])) and np.all(np.isfinite(W))
    assert np.array_equal(Wc[~fails], W[~fails])
