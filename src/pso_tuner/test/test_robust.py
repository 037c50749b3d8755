"""Robust objective: the plant's spread from TOML, and candidates scored over it."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from adrc_controller.config import ControllerConfig
from pso_tuner import objective, pso, robust, scenario, sim
from pso_tuner.scenario import RobustScoring, ScenarioError
from theodolite_plant.config import PlantConfig

REF = np.full(300, math.radians(0.4))  # 0.3 s episodes keep the tests quick
NTSM = ControllerConfig(law="ntsm")
PARAMS = ("beta1", "beta2", "beta3")
# gain sets in the box; the last two (S4's paper gains, and the 0.0630 point of issue
# 16) fail the nonlinear ESO's small-signal test
POS = np.array([[60.0, 600.0, 6000.0], [100.0, 1000.0, 10000.0], [150.0, 3000.0, 500.0],
                [31.2358, 141.5187, 6579.2368], [197.66, 1.0, 10213.3]])  # fmt: skip
HEAD = 'id = "X"\nduration = 1.0\n[reference]\nmode = "step"\ntarget_deg = 0.4\n'


@pytest.fixture(scope="module")
def s4r():
    return scenario.load("S4_robust")


@pytest.fixture(scope="module")
def plants(s4r):
    return s4r.spread.variations(s4r.plant, 4)


def fitness(plants, scoring=None, base=NTSM):
    vs = robust.VariationSet(plants, REF, base)
    return robust.RobustFitness(vs, PARAMS, base, scoring)


def test_s4_robust_is_s4_with_a_spread(s4r):
    s4 = scenario.load("S4")
    assert s4r.candidates == s4.candidates and s4r.pso == s4.pso
    assert s4r.plant == s4.plant and s4r.pso_duration == 5.0
    assert s4.spread is None and s4.robust is None  # S4 itself is unchanged
    assert s4r.spread.samples == 16 and s4r.spread.check_samples == 64
    assert s4r.spread.seed != s4r.spread.check_seed
    assert s4r.robust == RobustScoring(aggregate="worst", screening="linear")
    noise = {e.name: e for e in s4r.spread.entries}["encoder_noise_deg"]
    assert noise.fields == ("encoder_noise",) and noise.high == pytest.approx(
        math.radians(2.7778e-4)
    )


def test_variations_are_the_plant_with_only_the_spread_fields_drawn(s4r):
    a = s4r.spread.variations(s4r.plant)
    varied = {f for e in s4r.spread.entries for f in e.fields} | {"noise_seed"}
    for p in a:
        for f in dataclasses.fields(PlantConfig):
            if f.name not in varied:
                assert getattr(p, f.name) == getattr(s4r.plant, f.name), f.name
        assert 0.75 * 0.2 <= p.J <= 1.25 * 0.2
        # fc and fs share one factor: stiction stays 1.3 x Coulomb friction
        assert p.fs / p.fc == pytest.approx(2.6 / 2.0)
        assert 0.8 * 2.0 <= p.fc <= 1.2 * 2.0
        assert 1.0 <= p.load_step_time <= 4.0
        assert abs(p.load_step_torque) <= 3 * 0.05  # the normal draw's 3 sd clip
    assert len({p.J for p in a}) == len(a) == 16
    assert len({p.noise_seed for p in a}) == 16  # each its own noise


def test_draws_are_fixed_by_the_seed_and_a_longer_set_starts_with_the_shorter(s4r):
    sp = s4r.spread
    assert sp.variations(s4r.plant) == sp.variations(s4r.plant)
    assert sp.variations(s4r.plant, 64)[:16] == sp.variations(s4r.plant)
    fresh = sp.variations(s4r.plant, seed=sp.check_seed)
    assert not set(fresh) & set(sp.variations(s4r.plant))
    with_nominal = dataclasses.replace(sp, include_nominal=True).variations(s4r.plant, 3)
    assert with_nominal[0] == s4r.plant


def test_normal_and_relative_spreads_in_a_users_file(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(
        HEAD
        + """[plant]
load_torque = 0.2
[spread]
samples = 400
seed = 3
J = { dist = "normal", relative = 0.1 }
load_torque = { dist = "normal", sd = 0.05, low = 0.15 }
encoder_noise_deg = { dist = "normal", mean = 1e-4, sd = 2e-5 }
"""
    )
    sc = scenario.load(f)
    assert sc.spread.check_seed == 4  # a fresh set by default
    plants = sc.spread.variations(sc.plant)
    J = np.array([p.J for p in plants])
    assert abs(J.mean() / 0.2 - 1) < 0.02 and 0.07 < J.std() / 0.2 < 0.13
    assert J.min() >= 0.2 * 0.7 and J.max() <= 0.2 * 1.3
    load = np.array([p.load_torque for p in plants])
    assert load.min() >= 0.15 and load.max() <= 0.2 + 3 * 0.05  # clipped to low
    noise = np.array([p.encoder_noise for p in plants])
    assert noise.mean() == pytest.approx(math.radians(1e-4), rel=0.05)


@pytest.mark.parametrize(
    "spread, words",
    [
        ("J = { relativ = 0.2 }", "relativ"),
        ("Jay = { relative = 0.2 }", "'Jay' is no plant parameter"),
        ("ripple_teeth = { low = 70, high = 80 }", "ripple_teeth"),
        ("U0 = { relative = 0.1 }", "U0"),
        ("J = 0.2", "expected a table"),
        ("J = { low = 0.3, high = 0.1 }", "low"),
        ("J = { relative = 1.5 }", "J = -0.1 can be drawn"),
        ("J = { relative = -0.1 }", "relative must be > 0"),
        ("J = { relative = 0.1, low = 0.1 }", "relative takes no"),
        ("J = { dist = 'lognormal', relative = 0.1 }", "uniform or normal"),
        ("J = { dist = 'normal', sd = 0 }", "sd > 0"),
        ("fc = { relative = 0.4 }", "fs can be drawn below fc"),
        ("load_torque = { relative = 0.3 }", "is 0 on the nominal plant"),
        ("f = { fields = ['fc', 'fs'], low = 1, high = 2 }", "give relative"),
        ("f = { fields = ['J', 'J'], relative = 0.1 }", "more than one entry"),
        ("samples = 0\nJ = { relative = 0.1 }", "samples"),
        ("samples = 2.5\nJ = { relative = 0.1 }", "samples must be an integer"),
        ("seed = 4\ncheck_seed = 4\nJ = { relative = 0.1 }", "check_seed"),
        ("seed = 4", "no parameter to vary"),
    ],
)
def test_bad_spreads_say_what_is_wrong(tmp_path, spread, words):
    f = tmp_path / "bad.toml"
    f.write_text(HEAD + "[spread]\n" + spread + "\n")
    with pytest.raises(ScenarioError, match=words):
        scenario.load(f)


@pytest.mark.parametrize(
    "tables, words",
    [
        ("[robust]\naggregate = 'worst'", "no \\[spread\\]"),
        ("[spread]\nJ = { relative = 0.1 }\n[robust]\naggregate = 'median'", "median"),
        ("[spread]\nJ = { relative = 0.1 }\n[robust]\nscreen = 'x'", "screen"),
        ("[spread]\nJ = { relative = 0.1 }\n[robust]\nvoltage_penalty = -1.0", "penalty"),
    ],
)
def test_bad_robust_tables_say_what_is_wrong(tmp_path, tables, words):
    f = tmp_path / "bad.toml"
    f.write_text(HEAD + tables + "\n")
    with pytest.raises(ScenarioError, match=words):
        scenario.load(f)


def test_a_file_extends_another_table_by_table(tmp_path):
    (tmp_path / "a.toml").write_text('extends = "b.toml"\nid = "A"\n[plant]\nfc = 1.0\n')
    (tmp_path / "b.toml").write_text('extends = "S4"\nid = "B"\n[plant]\nJ = 0.3\n')
    sc = scenario.load(tmp_path / "a.toml")
    assert sc.id == "A" and sc.plant.J == 0.3 and sc.plant.fc == 1.0
    assert sc.plant.friction == "stick" and sc.pso == scenario.load("S4").pso
    (tmp_path / "c.toml").write_text('extends = "d.toml"\n')
    (tmp_path / "d.toml").write_text('extends = "c.toml"\n')
    with pytest.raises(ScenarioError, match="circle"):
        scenario.load(tmp_path / "c.toml")


def test_each_score_is_the_episode_on_that_plant_alone_and_worst_is_the_max(plants):
    fit = fitness(plants)
    worst = fit(POS)
    for v, p in enumerate(plants):
        alone = sim.run_itae(sim.make_batch(p, fit.gain_rows(POS), REF))
        np.testing.assert_array_equal(fit.last_scores[:, v], alone)
    np.testing.assert_array_equal(worst, fit.last_scores.max(axis=1))
    mean = fitness(plants, RobustScoring(aggregate="mean"))(POS)
    np.testing.assert_array_equal(mean, fit.last_scores.mean(axis=1))
    assert fit.simulated == POS.shape[0] * len(plants) and fit.candidates == POS.shape[0]


@pytest.mark.parametrize("aggregate", ["worst", "mean"])
def test_a_bound_changes_the_work_not_the_verdicts(plants, aggregate):
    scoring = RobustScoring(aggregate=aggregate)
    full = fitness(plants, scoring)(POS)
    fit = fitness(plants, scoring)
    fit(POS)  # learns which variations are the worst
    bound = np.array([full[0] * 1.01, full[1] * 0.99, full[2], full[3] * 0.01, math.inf])
    cut = fit(POS, bound)
    over = full > bound
    # past the bound any score above it will do (inf, where work was saved)
    assert over.any() and np.all(cut[over] > bound[over])
    if aggregate == "worst":
        assert np.all(np.isinf(cut[over])) and fit.cut > 0
    assert np.isinf(cut[3])  # one episode alone is past V x the bound: the mean is too
    np.testing.assert_array_equal(cut[~over], full[~over])
    assert fit.samples < 2 * POS.shape[0] * len(plants) * REF.size


def test_pruned_tuning_moves_the_swarm_as_the_unpruned_one(plants):
    s = pso.PSOSettings(iterations=5, particles=6, seed=3)
    runs = [pso.minimize(fitness(plants), s.replace(prune=p), progress=False) for p in (1, 0)]
    np.testing.assert_array_equal(runs[0].positions, runs[1].positions)
    np.testing.assert_array_equal(runs[0].history, runs[1].history)


def test_screening_as_a_constraint_a_warning_or_models_rule(plants):
    G = fitness(plants).gain_rows(POS)
    unstable = [not objective.observer_check(g)[1] for g in G]
    assert unstable == [False, False, False, True, True]  # nonlinear ESOs: small signal
    constraint = fitness(plants, RobustScoring(screening="constraint"))
    assert np.all(np.isinf(constraint(POS)[3:])) and constraint.screened == 2
    assert constraint.simulated == 3 * len(plants)
    for rule in ("linear", "warning"):  # a nonlinear ESO failing the test still runs
        fit = fitness(plants, RobustScoring(screening=rule))
        assert np.all(np.isfinite(fit(POS)[3:])) and fit.small_signal_unstable == 2


def test_a_linear_eso_failing_routh_hurwitz_is_screened_unless_told_to_warn(plants):
    base = ControllerConfig(law="ntsm", eso="linear", omega_o=10.0)
    pos = np.array([[30.0, 300.0, 1000.0], [1.0, 1.0, 5000.0]])  # b1 b2 > b3 fails for #2
    assert np.isinf(fitness(plants, None, base)(pos)[1])
    warned = fitness(plants, RobustScoring(screening="warning"), base)
    warned(pos)
    assert warned.screened == 0 and warned.small_signal_unstable == 1


def test_the_voltage_penalty_is_the_integral_of_the_command_beyond_the_limit(plants):
    w, above = 1e-3, 6.0
    plain = fitness(plants)
    base_scores = plain(POS[:3])
    fit = fitness(plants, RobustScoring(voltage_penalty=w, penalty_above=above))
    fit(POS[:3])
    excess = np.empty((3, len(plants)))
    for v, p in enumerate(plants):
        tr = sim.run_traces(sim.make_batch(p, plain.gain_rows(POS[:3]), REF))
        excess[:, v] = np.sum(np.maximum(np.abs(tr.u_cmd) - above, 0.0), axis=1) * 1e-3
    assert excess.max() > 0  # these gains do command more than 6 V
    np.testing.assert_allclose(fit.last_scores, plain.last_scores + w * excess, rtol=1e-12)
    # the traces path sums the ITAE as the fast kernel does: a vanishing weight
    tiny = fitness(plants, RobustScoring(voltage_penalty=1e-300, penalty_above=above))
    np.testing.assert_array_equal(tiny(POS[:3]), base_scores)
    with pytest.raises(ScenarioError, match="penalty_above"):
        fitness(plants, RobustScoring(voltage_penalty=w), NTSM.replace(voltage_limit=math.inf))


def test_evaluate_scores_given_gains_per_variation(plants):
    cfg = NTSM.replace(beta1=60.0, beta2=600.0, beta3=6000.0)
    scores = robust.evaluate(cfg, plants, REF)
    alone = [sim.run_itae(sim.make_batch(p, cfg, REF))[0] for p in plants]
    np.testing.assert_array_equal(scores, alone)
    np.testing.assert_array_equal(robust.evaluate(cfg.gains(), plants, REF), scores)


def test_robust_tune_returns_the_best_worst_case_and_its_scores(plants):
    s = pso.PSOSettings(iterations=4, particles=5, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = robust.robust_tune(plants, NTSM, REF, s, progress=False)
    info = res.info
    assert info["variations"] == 4 and info["aggregate"] == "worst"
    assert res.best_fitness == pytest.approx(info["scores"].max(), rel=0, abs=0)
    np.testing.assert_array_equal(info["scores"], robust.evaluate(info["config"], plants, REF))
    assert np.all(np.diff(res.history) <= 0)
    assert info["samples"] <= info["samples_full"] == info["simulated"] * REF.size
    # one plant and a spread give the same run as its drawn variations
    sc = scenario.load("S4_robust")
    spread = dataclasses.replace(sc.spread, samples=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        again = robust.robust_tune(sc.plant, NTSM, REF, s, spread, progress=False)
    np.testing.assert_array_equal(again.history, res.history)
