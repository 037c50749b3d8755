"""The extended state observer: discrete poles, and tracking a known disturbance."""

import math

import numpy as np
import pytest

from adrc_controller.config import ControllerConfig
from adrc_controller.controller import S_Z3, Controller
from adrc_controller.eso import (
    bandwidth_gains,
    discrete_matrix,
    eso_update,
    hurwitz_stable,
    small_signal_gains,
)
from theodolite_common.schema import ParameterError
from theodolite_plant.config import PlantConfig
from theodolite_plant.model import Plant, total_disturbance

T = 1e-3


def _transition_matrix(omega0, h=T):
    """The linear ESO's one-sample map of the estimation error, read off eso_update.

    With y = 0 and u = 0 the update is z <- M z, and since the plant obeys the same
    forward-Euler model, M is also the error map: feed it the unit vectors.
    """
    b1, b2, b3 = bandwidth_gains(omega0)
    cols = [eso_update(*e, 0.0, 0.0, b1, b2, b3, 0.2, 1.7, h, True) for e in np.eye(3)]
    return np.array(cols).T


@pytest.mark.parametrize("omega0", [1.0, 5.0, 15.0, 50.0, 200.0])
def test_linear_eso_poles(omega0):
    # model.md fixes beta = (3w, 3w^2, w^3): the continuous poles are all at -w. Forward
    # Euler maps a pole s to 1 + s*T, so the discrete triple pole is exactly 1 - w*T; the
    # exp(-w*T), the exact (ZOH) image of -w, equals 1 - w*T to
    # O((w*T)^2): 0 <= exp(-x) - (1 - x) <= x^2/2 for x >= 0 (Taylor with remainder).
    M = _transition_matrix(omega0)
    assert np.allclose(M, discrete_matrix(bandwidth_gains(omega0), T), rtol=0, atol=1e-15)
    pole = 1.0 - omega0 * T
    # A triple pole is ill-conditioned as an eigenvalue (numerical error ~ eps^(1/3) ~
    # 6e-6), so compare the characteristic polynomial, which is exact to rounding.
    assert np.allclose(np.poly(M), np.poly([pole] * 3), rtol=0, atol=1e-12)
    assert np.allclose(np.linalg.eigvals(M), pole, rtol=0, atol=5e-5)
    x = omega0 * T
    gap = math.exp(-x) - pole
    assert 0.0 <= gap <= x * x / 2
    if omega0 <= 50.0:  # the paper's bandwidths: pole within 1.3e-3 of exp(-w0*T)
        assert abs(pole - math.exp(-omega0 * T)) <= 1.3e-3


def _zoh_matrices(beta, b0: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """The linear ESO solved exactly over one sample with y and u held (zero-order
    hold): z(k+1) = Ad z(k) + Bd [y, u], from the matrix exponential of the augmented
    system (scipy.linalg.expm), not from any Euler step."""
    from scipy.linalg import expm

    b1, b2, b3 = beta
    m = np.zeros((5, 5))
    m[:3, :3] = [[-b1, 1.0, 0.0], [-b2, 0.0, 1.0], [-b3, 0.0, 0.0]]
    m[:3, 3] = [b1, b2, b3]  # the measurement enters through e = z1 - y
    m[1, 4] = b0
    e = expm(m * h)
    return e[:3, :3], e[:3, 3:]


@pytest.mark.parametrize("omega0", [15.0, 200.0])
def test_substeps_approach_the_exact_zero_order_hold_solution(omega0):
    # the ZOH solution comes from the matrix exponential (scipy), not from Euler: the
    # substepped update must converge to it at Euler's first order in h / substeps
    beta, b0, y, u = bandwidth_gains(omega0), 1.7, 0.3, 2.0
    ad, bd = _zoh_matrices(beta, b0, T)
    z0 = np.array([0.1, -0.5, 4.0])
    exact = ad @ z0 + bd @ [y, u]
    errors = []
    for n in (1, 10, 100, 1000):
        z = np.array(eso_update(*z0, y, u, *beta, 0.2, b0, T, True, n))
        errors.append(np.max(np.abs(z - exact) / np.abs(exact)))
    assert errors[0] > errors[1]
    for coarse, fine in zip(errors[1:-1], errors[2:], strict=True):  # first order: 10x
        assert coarse / fine == pytest.approx(10.0, rel=0.1)  # the steps, a tenth the error
    assert errors[-1] < 5e-4


def test_one_substep_is_the_paper_s_discrete_observer_bit_for_bit():
    z = (0.1, -0.5, 4.0)
    args = (0.3, 2.0, 40.0, 1000.0, 8000.0, 0.2, 1.7, T, False)
    assert eso_update(*z, *args, 1) == eso_update(*z, *args)
    e = z[0] - 0.3
    from adrc_controller.fal import fal

    assert eso_update(*z, *args) == (
        z[0] + T * (z[1] - 40.0 * e),
        z[1] + T * (z[2] - 1000.0 * fal(e, 0.5, 0.2) + 1.7 * 2.0),
        z[2] + T * (-8000.0 * fal(e, 0.25, 0.2)),
    )


def test_error_decays_like_the_triple_pole():
    omega0 = 20.0
    M = _transition_matrix(omega0)
    err = np.array([1.0, 0.0, 0.0])
    for _ in range(2000):
        err = M @ err
    # a triple pole p decays like k^2 p^k: after 2000 samples, (0.98)^2000 * 2000^2
    assert np.max(np.abs(err)) < 2000**2 * (1 - omega0 * T) ** 2000 * 100


def test_hurwitz_screen():
    assert hurwitz_stable(bandwidth_gains(15.0), kind="linear")
    assert not hurwitz_stable((1.0, 1.0, 2.0), kind="linear")
    # nonlinear ESO: fal's small-signal gains b2 d^-0.5, b3 d^-0.75 are what counts
    assert small_signal_gains((40, 1000, 8000), 0.2, "nonlinear")[1] == pytest.approx(
        1000 * 0.2**-0.5
    )
    assert hurwitz_stable((40.0, 1000.0, 8000.0), 0.2, "nonlinear")  # conventional S4
    # the paper's PSO result fails it (model.md asks reports to say so)
    assert not hurwitz_stable((31.2358, 141.5187, 6579.2368), 0.2, "nonlinear")


def _hold_with_load(omega0, seconds, **load):
    """Hold 0 rad on a frictionless, ripple-free plant under a load; z3 and true f.

    The encoder is ideal: quantisation (2^23 counts) through beta3 = w0^3 would add
    estimation noise that has nothing to do with tracking the load.
    """
    plant_cfg = PlantConfig(fc=0.0, fs=0.0, ripple_amplitude=0.0, encoder_cpr=0, **load)
    ctl_cfg = ControllerConfig(eso="linear", omega_o=omega0)
    plant, ctl = Plant(plant_cfg), Controller(ctl_cfg)
    n = int(round(seconds / T))
    z3, f = np.zeros(n), np.zeros(n)
    for k in range(n):
        truth = plant.truth()  # at sample k, with the voltage applied up to it
        y, _ = plant.measure()
        u = ctl.update(y[0], 0.0)[0]
        z3[k] = ctl.S[0, S_Z3]
        f[k] = total_disturbance(truth, plant_cfg, ctl_cfg.b0)[0]
        plant.step(u)
    return z3, f


@pytest.mark.parametrize("omega0", [50.0, 100.0])
def test_tracks_a_load_step(omega0):
    # 1 N*m at 0.5 s: f jumps by -Tl/J = -5 (deg/s^2 in paper units); the closed loop
    # then moves, so f keeps changing a little (a*x2 and (b - b0)*u terms) while z3
    # converges onto it.
    z3, f = _hold_with_load(omega0, 1.5, load_step_time=0.5, load_step_torque=1.0)
    err = np.abs(z3 - f)
    k0 = 500
    jump = abs(f[k0 + 1] - f[k0 - 1])
    assert jump == pytest.approx(5.0, rel=0.02)
    assert np.max(err[:k0]) < 1e-9  # nothing to estimate before the load
    assert np.max(err[k0 + 300 :]) < 0.05 * jump  # measured 2.1 % (w0 50), 0.44 % (100)
    assert np.max(err[-200:]) < 0.01 * jump  # measured 0.43 %, 0.11 %


@pytest.mark.parametrize("omega0", [20.0, 50.0, 100.0])
def test_tracks_a_sinusoidal_load_within_the_observer_lag(omega0):
    # For slowly varying f the linear ESO's z3 error is -(beta2/beta3)*df/dt =
    # -(3/w0)*df/dt (low-frequency limit of its error transfer function, higher terms
    # in (w/w0)^2 aside). Measured ratio of the error to that estimate: 0.89 (w0 20),
    # 0.98 (50), 0.99 (100) for a 1 Hz load.
    z3, f = _hold_with_load(omega0, 3.0, load_sine_amplitude=0.5, load_sine_frequency=1.0)
    settled = slice(1000, None)
    err = np.max(np.abs(z3 - f)[settled])
    bound = 3.0 / omega0 * np.max(np.abs(np.gradient(f, T))[settled])
    assert 0.8 * bound <= err <= 1.05 * bound
    assert np.max(np.abs(f)) > 1.5  # the disturbance is really there


@pytest.mark.parametrize(
    "bad",
    [
        {"beta1": 0.0},
        {"beta2": math.nan},
        {"b0": 0.0},
        {"b0": -1.7},
        {"delta": 0.0},
        {"sample_time": -1e-3},
        {"eso": "kalman"},
    ],
)
def test_invalid_settings_refused(bad):
    # the ESO's settings are ControllerConfig's, checked there
    with pytest.raises(ParameterError):
        ControllerConfig(**bad)


@pytest.mark.parametrize("omega0", [0.0, -5.0, math.nan, math.inf])
def test_invalid_bandwidth_refused(omega0):
    with pytest.raises(ParameterError, match="omega_o"):
        ControllerConfig(eso="linear", omega_o=omega0)
