"""The frequency-response estimator on loops it did not make: a known linear system
simulated here sample by sample (also with measurement noise), the project's own
controller and plant offline; margins read from a measured L; the period
and the late-command share found in data."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adrc_controller import excitation
from adrc_controller.controller import S_UCMD, Controller, controller_step_excited
from pso_tuner import analysis, scenario
from pso_tuner import frequency_response as fr
from theodolite_plant.model import Plant

H = 0.001


def _tf(b, a, z):
    """b(z^-1)/a(z^-1) at the points z."""
    zi = 1.0 / z
    return np.polyval(b[::-1], zi) / np.polyval(a[::-1], zi)


def _known_loop(d, noise: float, seed: int = 0):
    """A plant y_k = (b1 z^-1 + b2 z^-2)/(1 + a1 z^-1 + a2 z^-2) u_k and a PI-like
    controller u_fb = -(c0 + c1 z^-1)/(1 - z^-1) (y + n), stepped by hand."""
    pb, pa = np.array([0.0, 2e-3, 1.8e-3]), np.array([1.0, -1.95, 0.951])
    cb, ca = np.array([0.9, -0.85]), np.array([1.0, -1.0])
    rng = np.random.default_rng(seed)
    n = len(d)
    y, u, ufb = np.zeros(n), np.zeros(n), np.zeros(n)
    ym = np.zeros(n)
    for k in range(n):
        y[k] = sum(pb[i] * u[k - i] for i in (1, 2) if k >= i) - sum(
            pa[i] * y[k - i] for i in (1, 2) if k >= i
        )
        ym[k] = y[k] + noise * rng.standard_normal()
        ufb[k] = -(cb[0] * ym[k] + (cb[1] * ym[k - 1] if k else 0.0)) + (ufb[k - 1] if k else 0.0)
        u[k] = ufb[k] + d[k]
    return ym, u, ufb, (pb, pa, cb, ca)


def test_the_estimates_are_the_known_system_s_and_coherence_tells_noise():
    e = excitation.multisine(2.0, 300.0, 15, 0.5, H)
    d = np.tile(e.table, 6)  # the loop's slowest pole (|z| 0.9969) dies out in four
    y, u, ufb, (pb, pa, cb, ca) = _known_loop(d, noise=0.0)
    m = fr.estimate(d, y, u, ufb, e.period, H, skip=4 * e.period)
    z = np.exp(1j * m.L.w * H)
    P = _tf(pb, pa, z)
    L = _tf(cb, ca, z) * P  # u_fb = -C' y: L = -(-C') P
    np.testing.assert_allclose(m.P.value, P, rtol=1e-9)
    np.testing.assert_allclose(m.L.value, L, rtol=1e-9)
    np.testing.assert_allclose(m.S.value, 1 / (1 + L), rtol=1e-9)
    np.testing.assert_allclose(m.T.value, L / (1 + L), rtol=1e-9)
    assert m.periods == 2 and m.P.coherence.min() > 1 - 1e-9
    # on a moving reference the angle has a ramp as well: taken out, not leaked
    ramp = 0.3 * H * np.arange(len(y))
    mr = fr.estimate(d, y + ramp, u, ufb, e.period, H, skip=3 * e.period + 123)
    np.testing.assert_allclose(mr.P.value, P, rtol=1e-9)
    # with measurement noise: still close, and the coherence says it is noisier
    noisy = _known_loop(d, noise=3e-3, seed=1)
    mn = fr.estimate(d, *noisy[:3], e.period, H, skip=4 * e.period)
    assert mn.P.coherence.min() < 0.9999
    assert np.abs(20 * np.log10(np.abs(mn.P.value / P))).max() < 1.0


@pytest.mark.parametrize("kind", ["multisine", "chirp"])
def test_the_project_s_loop_offline_is_the_analysis_s_prediction(kind):
    sc = scenario.load("S2")
    cfg = next(c.controller for c in sc.candidates if c.controller.omega_c == 20.0)
    plant = sc.plant.replace(fc=0.0, fs=0.0, ripple_amplitude=0.0, encoder_cpr=0)
    cfg = cfg.replace(excitation=kind, excitation_amplitude=0.05, excitation_lines=10)
    cfg = cfg.replace(excitation_low=5.0, excitation_high=150.0, excitation_period=3.0)
    exc = excitation.design(cfg)
    ctl, pl = Controller(cfg), Plant(plant)
    n = exc.period * 3 + 4000
    rec = np.zeros((n, 4))
    for k in range(n):
        y = float(pl.measure()[0][0])
        dk = exc.at(k)
        u = controller_step_excited(ctl.S[0], ctl.G[0], y, 0.0, dk)
        pl.step(u)
        rec[k] = (dk, y, u, ctl.S[0, S_UCMD] - dk)
    m = fr.estimate(*rec.T, exc.period, H, skip=4000, bins=exc.bins)  # 4 s to settle
    assert len(m.L.w) == (10 if kind == "multisine" else len(exc.bins)) and m.periods == 3
    pred = fr.prediction(plant, cfg, m.L.w)
    for name, (db, deg, coh) in fr.deviations(m, pred).items():
        assert db < 1e-5 and deg < 1e-4 and coh > 1 - 1e-9, name


def test_margins_read_from_twenty_lines_are_the_analysis_s():
    sc = scenario.load("S2")
    cfg = next(c.controller for c in sc.candidates if c.controller.omega_c == 20.0)
    L = analysis.loop_gain(sc.plant, cfg)
    w = excitation.multisine(2.0, 200.0, 20, 0.1, H).frequencies
    m = fr.margins(fr.Response(w, analysis.frequency_response(L, w), np.ones(len(w))))
    a = analysis.analyse(sc.plant, cfg)
    assert m.gain_margin == pytest.approx(a.gain_margin, rel=0.01)
    assert m.lower_gain_margin == pytest.approx(a.lower_gain_margin, rel=0.01)
    assert m.phase_margin == pytest.approx(a.phase_margin, abs=0.2)
    assert m.crossover == pytest.approx(a.crossover, rel=0.01)


def test_the_period_and_the_late_share_are_found_in_data():
    e = excitation.multisine(3.0, 100.0, 6, 1.0, H)
    assert fr.find_period(np.tile(e.table, 3)) == e.period
    with pytest.raises(fr.MeasurementError):
        fr.find_period(np.random.default_rng(0).standard_normal(5000))
    rng = np.random.default_rng(2)
    u = rng.standard_normal(20000)
    late = rng.random(20000) < 0.3
    applied = np.where(late, np.r_[0.0, u[:-1]], u)  # over [k, k+1]: u[k], or u[k-1] if late
    share, judged = fr.late_share(u, applied)
    assert judged == 19999 and share == pytest.approx(late[1:].mean(), abs=1e-12)


def test_too_short_a_record_is_refused_with_the_reason():
    e = excitation.multisine(5.0, 100.0, 5, 1.0, H)
    d = np.tile(e.table, 2)
    with pytest.raises(fr.MeasurementError, match="at least 2"):
        fr.estimate(d, d, d, d, e.period, H, skip=10)
    assert math.isfinite(fr.estimate(d, d, d, d, e.period, H).P.value[0].real)
