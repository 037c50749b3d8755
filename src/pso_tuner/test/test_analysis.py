"""The loop analysis where theory is exact, and against independent computations."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from adrc_controller.config import ControllerConfig
from adrc_controller.controller import S_V1, S_V2
from pso_tuner import analysis, sim, tuning
from theodolite_plant.config import PlantConfig

W0, WC = 20.0, 5.0
#: not in scripts/test.sh --quick (../../../conftest.py): python-control's grid, 9 s
SLOW = {"test_margins_agree_with_python_controls_frequency_data_margins"}
LINEAR = ControllerConfig(
    law="nlsef", eso="linear", omega_o=W0, omega_c=WC, alpha1=1.0, alpha2=1.0, b0=1.7
)


def test_continuous_loop_on_an_ideal_double_integrator_has_the_bandwidth_poles():
    g = analysis.linear_gains(LINEAR)
    poles = analysis.continuous_loop_poles(0.0, g.b0, g)  # b = b0, no viscous term
    # a triple root is ill-conditioned for eigenvalues; its polynomial is not
    expected = np.poly([-WC, -WC, -W0, -W0, -W0])
    np.testing.assert_allclose(np.real(np.poly(poles)), expected, rtol=1e-9)
    p = np.poly1d(np.real(np.poly(poles)))
    for root, mult in ((-WC, 2), (-W0, 3)):
        for d in range(mult):  # the root and its multiplicity
            scale = abs(np.polyder(p, d)(0.0)) + 1.0
            assert abs(np.polyder(p, d)(root)) / scale < 1e-6


def test_discrete_characteristic_polynomial_tends_to_the_continuous_one():
    plant = PlantConfig()
    g = analysis.linear_gains(LINEAR)
    cont = np.real(np.poly(analysis.continuous_loop_poles(plant.a, plant.b, g)))
    errors = []
    for h in (1e-3, 3e-4, 1e-4):
        cfg = LINEAR.replace(sample_time=h, h0=h)
        poles = analysis.closed_loop_poles(plant.replace(sample_time=h), cfg)
        # the five loop poles near z = 1 (the delay-free loop has one more at z ~ 0)
        poles = poles[np.argsort(-np.abs(poles))][:5]
        s = np.log(poles.astype(complex)) / h
        errors.append(np.max(np.abs(np.real(np.poly(s)) - cont) / np.abs(cont)))
    assert errors[0] < 0.1 and errors[2] < errors[1] < errors[0] and errors[2] < 0.2 * errors[0]


def test_margins_agree_with_python_controls_frequency_data_margins():
    plant = PlantConfig()
    for delay in (0, 1):
        L = analysis.loop_gain(plant, LINEAR, delay)
        m = analysis.margins(L)
        w = np.geomspace(1e-3, math.pi / LINEAR.sample_time * 0.999, 20000)
        gm, pm, _sm, wg, wp, _ws = control.stability_margins(control.frd(L, w))
        assert m.gain_margin == pytest.approx(gm, rel=1e-9)
        assert m.phase_margin == pytest.approx(pm, rel=1e-9)
        assert (m.gain_margin_at, m.crossover) == pytest.approx((wg, wp), rel=1e-9)
        assert m.stable and m.exact and m.sensitivity_peak > 1.0
    # one sample of computation delay costs margin
    assert (
        analysis.analyse(plant, LINEAR, 1).gain_margin < analysis.analyse(plant, LINEAR).gain_margin
    )


def test_linear_model_step_response_equals_the_batch_simulator_without_friction():
    cfg = LINEAR.replace(voltage_limit=1e9)
    plant = PlantConfig(fc=0.0, fs=0.0, ripple_amplitude=0.0, encoder_cpr=0, U0=1e9)
    ref = np.full(3000, math.radians(0.4))
    tr = sim.run_traces(sim.make_batch(plant, cfg, ref), record_state=True)
    y = analysis.step_response(plant, cfg, tr.state[0][:, [S_V1, S_V2]])
    assert np.abs(y - tr.y[0]).max() < 1e-6 * 1e-3  # far inside the 1e-6 rad asked
    assert tr.y[0].max() > 0.9 * math.radians(0.4)  # and it did move


def test_the_sliding_mode_law_is_refused_and_nonlinear_gains_are_labelled():
    with pytest.raises(analysis.NotLinearisable):
        analysis.linear_gains(LINEAR.replace(law="ntsm"))
    assert not analysis.linear_gains(LINEAR.replace(eso="nonlinear")).exact


def test_a_margin_requirement_screens_the_tuner_s_candidates():
    # tuning omega_c of S2's NLSEF loop: ITAE alone rewards a fast, thinly damped loop;
    # with 40 deg of phase margin required (one sample of delay) every candidate that
    # is scored keeps it, and so does the optimum, which then lies elsewhere
    from pso_tuner import pso, scenario

    sc = scenario.load("S2")
    base = sc.candidates[0].controller
    ref = sc.reference.series(1500, sc.sample_time)
    free = pso.PSOSettings(
        iterations=4, particles=6, parameters=("omega_c",), lower=(1.0,), upper=(40.0,), seed=2
    )
    need = analysis.MarginRequirement(phase_margin_deg=40.0, delay=1)
    tied = free.replace(min_phase_margin_deg=40.0)
    a = tuning.tune(sc.plant, base, ref, free, progress=False)
    b = tuning.tune(sc.plant, base, ref, tied, progress=False)
    assert not need.met(sc.plant, a.info["config"])  # the free optimum is thin
    assert need.met(sc.plant, b.info["config"])
    assert b.info["margin_screened"] > 0
    scored = np.isfinite(b.fitness.ravel())
    for x in b.positions.reshape(-1, 1)[scored]:
        assert need.met(sc.plant, base.replace(omega_c=float(x[0])))


def test_margins_refuse_a_law_without_a_linear_model():
    from pso_tuner import pso, scenario

    sc = scenario.load("S4")
    s = pso.PSOSettings(iterations=1, particles=2, min_gain_margin_db=6.0)
    ref = sc.reference.series(100, sc.sample_time)
    with pytest.raises(ValueError, match="linearisation"):
        tuning.tune(sc.plant, sc.candidate("proposed").controller, ref, s, progress=False)
