"""NTSM (Feng-Yu-Man) converges in finite time; its settings are checked.

Finite time, not exponential: on the sliding surface s = 0 the error obeys
e1' = -beta^(q/p) sig(e1, q/p) with q/p < 1, which reaches 0 in finite time, and each
decade of |e1| takes 10^-(1 - q/p) times as long as the one before (0.398 for p/q =
5/3); an exponential would take equally long for every decade. That ratio is what the
tests measure, together with the time to reach a tiny error.
"""

import math

import numpy as np
import pytest
from numba import njit

from adrc_controller.config import ControllerConfig
from adrc_controller.controller import S_S, S_V1, Controller
from adrc_controller.ntsm import check_exponents, ntsm_law
from theodolite_common.schema import ParameterError
from theodolite_plant.config import PlantConfig
from theodolite_plant.model import Plant

H = 1e-3
BETA, P, Q, K, LG, ETA, B0 = 5.0, 5.0, 3.0, 10.0, 0.78, 0.2, 1.7  # paper S4


@njit(cache=False)
def _ideal(e0, n, phi):
    """x'' = b0*u with the exact state fed to the law (perfect observer, fh = 0)."""
    x1, x2 = e0, 0.0
    e, s = np.zeros(n), np.zeros(n)
    for k in range(n):
        u, sk = ntsm_law(0.0, 0.0, 0.0, x1, x2, 0.0, BETA, P, Q, K, LG, ETA, phi, B0)
        e[k], s[k] = x1, sk
        x1, x2 = x1 + H * x2, x2 + H * B0 * u
    return e, s


def _settle_times(err, levels):
    """First time after which |err| stays below each level."""
    out = []
    for level in levels:
        above = np.nonzero(np.abs(err) >= level)[0]
        out.append((above[-1] + 1) * H if len(above) else 0.0)
    return np.array(out)


def _decade_ratios(err, e0, decades):
    times = _settle_times(err, [e0 * 10.0**-i for i in range(1, decades + 2)])
    spans = np.diff(times)
    return times, spans[1:] / spans[:-1]


def test_finite_time_on_an_ideal_double_integrator():
    e0 = 0.4
    err, s = _ideal(e0, 3000, 0.0)
    times, ratios = _decade_ratios(err, e0, 4)
    # measured: decades end at 0.776, 0.940, 1.002, 1.027, 1.038 s; ratios 0.38..0.44
    theory = 10.0 ** -(1.0 - Q / P)
    assert np.all(np.abs(ratios - theory) < 0.08), ratios
    assert times[-1] < 1.1  # 1e-5 of the initial error within 1.1 s
    # s is driven to (a sampling-sized neighbourhood of) zero and kept there
    reached = np.nonzero(np.abs(s) < 1e-4)[0][0]
    assert reached * H < 0.9
    assert np.max(np.abs(s[reached:])) < 1e-3
    assert np.max(np.abs(err[-500:])) < 1e-5 * e0


def test_finite_time_closed_loop_on_a_frictionless_plant():
    # the whole controller (linear ESO, TD, NTSM, limit) on the plant model with friction
    # and ripple off and an ideal encoder: the TD starts at the target, so the loop sees
    # a 0.4 deg error at t = 0. The ESO's lag ends the terminal decay near 1e-4 deg.
    plant = Plant(PlantConfig(fc=0.0, fs=0.0, ripple_amplitude=0.0, encoder_cpr=0))
    ctl = Controller(ControllerConfig(law="ntsm", eso="linear", omega_o=100.0))
    target = 0.4
    ctl.S[0, S_V1] = target  # model units (deg)
    n = 3000
    err, s = np.zeros(n), np.zeros(n)
    for k in range(n):
        y, _ = plant.measure()
        plant.step(ctl.update(y[0], math.radians(target))[0])
        err[k] = math.degrees(y[0]) - target
        s[k] = ctl.S[0, S_S]
    times, ratios = _decade_ratios(err, target, 2)
    # measured: 0.1, 0.01, 0.001 of the error by 0.792, 0.954, 1.015 s (ratio 0.38)
    assert np.all(ratios < 0.6), ratios
    assert _settle_times(err, [1e-4 * target])[0] < 1.2  # measured 1.036 s
    assert np.max(np.abs(s[-500:])) < 1e-4  # measured 2e-6
    assert np.max(np.abs(err[-500:])) < 1e-5  # deg; measured 1e-6


def test_boundary_layer_removes_the_switching_chatter():
    _, s_sign = _ideal(0.4, 3000, 0.0)
    _, s_layer = _ideal(0.4, 3000, 0.05)
    flips = lambda s: np.count_nonzero(np.diff(np.sign(s[1500:])) != 0)  # noqa: E731
    assert flips(s_sign) > 100
    assert flips(s_layer) < flips(s_sign) / 10


def test_law_is_sign_safe_and_finite():
    # negative rate errors with the fractional powers 5/3 and 1/3 (sig, not **)
    for e1, e2 in [(0.1, -0.2), (-0.1, 0.2), (0.0, -1e-12), (0.0, 0.0), (-3.0, -4.0)]:
        u, s = ntsm_law(0.0, 0.0, 0.0, e1, e2, 0.0, BETA, P, Q, K, LG, ETA, 0.0, B0)
        assert math.isfinite(u) and math.isfinite(s)
        u2, s2 = ntsm_law(0.0, 0.0, 0.0, -e1, -e2, 0.0, BETA, P, Q, K, LG, ETA, 0.0, B0)
        assert u2 == pytest.approx(-u) and s2 == pytest.approx(-s)


def test_cancels_disturbance_and_feeds_forward_the_profile():
    # at s = 0 and e2 = 0 the law asks exactly for (fh - z3)/b0
    u, s = ntsm_law(1.0, 2.0, 3.0, 1.0, 2.0, 0.5, BETA, P, Q, K, LG, ETA, 0.1, B0)
    assert s == 0.0
    assert u == pytest.approx((3.0 - 0.5) / B0)


@pytest.mark.parametrize(("p", "q"), [(5, 3), (7, 5), (9, 7), (11, 7), (13, 9), (5.0, 3.0)])
def test_valid_exponents(p, q):
    check_exponents(p, q)
    ControllerConfig(law="ntsm", ntsm_p=p, ntsm_q=q)


@pytest.mark.parametrize(
    ("p", "q", "why"),
    [
        (4, 3, "odd"),
        (5, 2, "odd"),
        (6, 4, "odd"),  # even p or q
        (3, 3, "q < p"),
        (3, 5, "q < p"),  # q >= p
        (7, 3, "2q"),
        (11, 5, "2q"),  # p >= 2q
        (-5, -3, "positive"),
        (math.nan, 3, "odd"),
        (5.5, 3, "odd"),
        (math.inf, 3, "odd"),
    ],
)
def test_invalid_exponents_refused(p, q, why):
    with pytest.raises(ValueError, match=why):
        check_exponents(p, q)
    # the schema may refuse first (range, integer), with its own reason
    with pytest.raises(ParameterError):
        ControllerConfig(law="ntsm", ntsm_p=p, ntsm_q=q)


@pytest.mark.parametrize(
    "bad",
    [
        {"ntsm_beta": 0.0},
        {"ntsm_beta": -1.0},
        {"b0": 0.0},
        {"ntsm_k": -1.0},
        {"ntsm_lg": math.nan},
        {"ntsm_eta": math.inf},
        {"ntsm_phi": -0.1},
    ],
)
def test_invalid_gains_refused(bad):
    # the law's settings are ControllerConfig's, checked there
    with pytest.raises(ParameterError):
        ControllerConfig(law="ntsm", **bad)
