"""Commissioning's core (pso_tuner.commission) and the command's failures before it
starts a process: the spread it makes of a fit, and one failing test per offline step
(a recording too short to tune from, a parameter not identified, margins that cannot
be met), each a one-line error naming its step with nothing written."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pso_tuner import commission as cm
from pso_tuner import commission_tool, scenario
from pso_tuner.identify import Fit
from pso_tuner.identify_corpus import corpus, simulate, write_bag
from pso_tuner.spread import NORMAL_CLIP_SD, SpreadEntry
from theodolite_plant.config import PlantConfig

PLANT = PlantConfig(model_units="si")


def a_fit(unidentified=(), sigma=0.01) -> Fit:
    """A fit of Table 1's plant with each parameter's 1 sigma ``sigma`` of its value."""
    values = {k: float(getattr(PLANT, k)) for k in cm.DRAWN}
    values["load_torque"] = 0.01
    sig = {k: abs(v) * sigma for k, v in values.items()}
    sig["ripple_phase"] = sigma  # rad (Table 1's phase is 0)
    why = {k: "not excited" for k in unidentified}
    return Fit(values, sig, 0.0, 100, 1000, unidentified=why)


def test_spread_is_a_normal_of_each_sigma_truncated_at_3_sigma():
    fit = a_fit()
    spread, notes = cm.fit_spread(fit, PLANT, cm.Options())
    by = {e.name: e for e in spread.entries}
    assert set(by) == set(cm.DRAWN)
    for name in ("J", "kv", "omega_s", "ripple_amplitude"):
        e = by[name]
        assert (e.dist, e.relative, e.mean, e.sd) == (
            "normal",
            False,
            None,  # centred on the plant drawn around: the fitted one
            fit.sigma[name],
        )
        assert e.bounds(fit.values[name]) == pytest.approx(
            (fit.values[name] - 3 * e.sd, fit.values[name] + 3 * e.sd)
        )
    assert NORMAL_CLIP_SD == 3.0
    # variation 0 is the fitted plant; the others spread by about their sigma
    plants = spread.variations(PLANT, 200, 5)
    assert plants[0] == PLANT
    J = np.array([p.J for p in plants[1:]])
    assert np.std(J) == pytest.approx(fit.sigma["J"], rel=0.2)
    assert np.all(np.abs(J - PLANT.J) <= 3 * fit.sigma["J"] * (1 + 1e-12))
    assert any("truncated at 3 sigma" in n for n in notes)


def test_sigma_scale_widens_the_spread():
    spread, _ = cm.fit_spread(a_fit(), PLANT, cm.Options(sigma_scale=2.0))
    assert {e.name: e for e in spread.entries}["J"].sd == pytest.approx(2 * 0.01 * PLANT.J)


def test_unidentified_stribeck_speed_and_ripple_are_spread_over_the_users_range():
    fit = a_fit(unidentified=("omega_s", "ripple_amplitude"))
    spread, notes = cm.fit_spread(fit, PLANT, cm.Options(unidentified_spread=0.3))
    by = {e.name: e for e in spread.entries}
    assert (by["omega_s"].dist, by["omega_s"].relative) == ("uniform", True)
    assert (by["omega_s"].low, by["omega_s"].high) == pytest.approx((0.7, 1.3))
    assert (by["ripple_amplitude"].low, by["ripple_amplitude"].high) == pytest.approx((0.7, 1.3))
    assert (by["ripple_phase"].low, by["ripple_phase"].high) == (0.0, 2 * math.pi)
    assert any(n.startswith("omega_s: not identified") for n in notes)


def test_fc_and_fs_whose_ranges_meet_are_kept_apart_at_their_midpoint():
    plant = PLANT.replace(fs=PLANT.fc * 1.02)
    fit = a_fit(sigma=0.02)
    fit.values["fs"] = plant.fs
    spread, notes = cm.fit_spread(fit, plant, cm.Options())
    by = {e.name: e for e in spread.entries}
    mid = 0.5 * (plant.fc + plant.fs)
    assert by["fc"].bounds(plant.fc)[1] == mid == by["fs"].bounds(plant.fs)[0]
    plants = spread.variations(plant, 200, 3)
    assert all(p.fs >= p.fc for p in plants)
    assert any(p.fc > plant.fc for p in plants) and any(p.fs < plant.fs for p in plants)
    assert any("midpoint" in n or f"{mid:.6g}" in n for n in notes)


def test_a_users_entry_replaces_the_fitted_one():
    user = SpreadEntry("J", ("J",), "uniform", True, 0.8, 1.2)
    spread, notes = cm.fit_spread(a_fit(), PLANT, cm.Options(extra=(user,)))
    assert [e for e in spread.entries if "J" in e.fields] == [user]
    assert not any(n.startswith("J: normal") for n in notes)


@pytest.mark.parametrize("name", cm.MUST_IDENTIFY)
def test_a_parameter_nothing_can_stand_in_for_fails_the_identify_step(name):
    with pytest.raises(cm.CommissionError, match=f"^identify: {name} is not identifiable"):
        cm.check_fit(a_fit(unidentified=(name,)), 40.0)
    cm.check_fit(a_fit(unidentified=("omega_s", "ripple_amplitude")), 40.0)  # spread instead


def test_the_nlsef_problem_has_the_stated_box_and_margins():
    sc = scenario.load("S4")
    fit = a_fit()
    p = cm.problem(sc, fit, cm.fitted_plant(fit, PLANT, sc), cm.Options(law="nlsef", budget=95))
    assert p.settings.parameters == cm.NLSEF_BOX[0]
    assert (p.settings.lower, p.settings.upper) == (cm.NLSEF_BOX[1], cm.NLSEF_BOX[2])
    assert (p.settings.min_gain_margin_db, p.settings.min_phase_margin_deg) == (6.0, 30.0)
    assert p.settings.iterations == 4 and p.settings.method == "portfolio"
    assert p.base.law == "nlsef" and p.plant.model_units == "si" == p.base.model_units
    q = cm.problem(sc, fit, p.plant, cm.Options())
    assert q.base.law == "ntsm" and q.margins is None
    assert (q.settings.lower, q.settings.upper) == ((1.0,) * 3, (200.0, 5000.0, 20000.0))


def _bag(tmp_path, duration):
    case = corpus(1, 2026, duration=duration)[0]  # a PD loop on an si plant
    bag = tmp_path / "rec"
    write_bag(simulate(case), case, bag)
    return bag


def _fails(tmp_path, capsys, bag, *args) -> str:
    out = tmp_path / "out"
    rc = commission_tool.main([str(bag), "-o", str(out), "--model-units", "si", "--quiet", *args])
    err = capsys.readouterr().err.strip()
    assert rc == 1
    assert len(err.splitlines()) == 1, err
    assert not out.exists() and not (tmp_path / ".out.partial").exists()
    return err


def test_a_recording_too_short_fails_the_identify_step(tmp_path, capsys):
    err = _fails(tmp_path, capsys, _bag(tmp_path, 2.0), "--no-live", "--bootstrap", "10")
    assert err.startswith("theodolite-commission: identify: the recording holds 2 s: too short")


def test_margins_that_cannot_be_met_fail_the_check_step(tmp_path, capsys):
    # the paper's PSO: the portfolio fails when every candidate is screened out
    args = ["--law", "nlsef", "--budget", "60", "--method", "pso", "--no-live"]
    args += ["--bootstrap", "10"]
    args += ["--min-gain-margin", "60", "--min-phase-margin", "89"]
    err = _fails(tmp_path, capsys, _bag(tmp_path, 8.0), *args)
    assert err.startswith("theodolite-commission: check: margins not met"), err
    assert "gain margin >= 60 dB and phase margin >= 89 deg" in err


def test_a_spread_that_gives_no_plant_fails_the_spread_step(tmp_path, capsys):
    args = ["--no-live", "--bootstrap", "10", "--vary", "J=1.5"]
    err = _fails(tmp_path, capsys, _bag(tmp_path, 8.0), *args)
    assert err.startswith("theodolite-commission: spread: "), err


def test_the_check_reports_margins_and_fails_gains_short_of_them():
    sc = scenario.load("S4")
    fit = a_fit()
    plant = cm.fitted_plant(fit, PLANT, sc)
    easy = cm.Options(
        law="nlsef", min_gain_margin_db=1.0, min_phase_margin_deg=10.0, check_samples=4
    )
    p = cm.problem(sc, fit, plant, easy)
    out = cm.check(p, p.base)
    fig = out["margins"]["after"]
    assert out["margins"]["before"] == fig and fig["stable"]
    assert fig["gain_margin_db"] >= 1.0 and fig["phase_margin_deg"] >= 10.0
    assert len(out["after"]["itae_fresh"]) == 4
    assert out["after"]["itae_fresh_worst"] >= out["after"]["itae_fresh_median"]
    hard = cm.Options(law="nlsef", min_gain_margin_db=fig["gain_margin_db"] + 1.0)
    with pytest.raises(cm.CommissionError, match="^check: margins not met on the fitted plant"):
        cm.check(cm.problem(sc, fit, plant, hard), p.base)


def test_help_states_the_bounds_the_tuning_uses():
    text = commission_tool.parser().format_help()
    s4 = scenario.load("S4").pso
    for names, lo, hi in ((s4.parameters, s4.lower, s4.upper), cm.NLSEF_BOX):
        for name, a, b in zip(names, lo, hi, strict=True):
            assert f"{name} {a:g}..{b:g}" in text.replace("beta1..3 as above", ""), name


@pytest.mark.parametrize(
    "args",
    [["--budget", "0"], ["--seeds", "0"], ["--sigma-scale", "0"], ["--unidentified-spread", "1"]],
)
def test_bad_numbers_are_refused_before_any_work(tmp_path, capsys, args):
    rc = commission_tool.main([str(tmp_path / "none"), "-o", str(tmp_path / "out"), *args])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and args[0] in err
    assert not (tmp_path / "out").exists()
