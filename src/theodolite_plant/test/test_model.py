"""The plant model against physics (model.md "Plant"), not against its own output.

Expected values come from Table 1's raw coefficients and closed-form results (steady
speed, breakaway torque, ripple period, linear frequency response), computed here
independently of ``PlantConfig``'s derived ``a``/``b``. The batch and single-plant
paths, units, configuration and the golden trajectory: test_plant_api.py. Print the
sub-step convergence table (the figures behind the default) with

    .venv/bin/python src/theodolite_plant/test/test_model.py --convergence
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from theodolite_plant.config import SCHEMA, PlantConfig
from theodolite_plant.model import (
    Plant,
    friction_torque,
    noise_sequence,
    total_disturbance,
)

T = 0.001
UNITS = ("paper", "si")
FRICTIONS = ("stick", "slide")
MPR = {"paper": 180.0 / math.pi, "si": 1.0}  # model angle units per rad

# Table 1, typed in again on purpose: the tests must not trust config.py's copy.
U0, RA, KT, KV, KE, J, FC, FS, WS, A_RIP, N_TEETH = (
    9.0, 2.76, 1.2, 0.2, 0.7, 0.2, 2.0, 2.6, 0.06, 0.154, 79,
)  # fmt: skip
A_COEF = -(KE * KT / (RA * J) + KV / J)  # dx2/dt = a*x2 + b*u - T/J (model.md)
B_COEF = KT / (RA * J)


def run(config: PlantConfig, volts, x0=None, angle=0.0):
    """Step one plant through ``volts``; arrays (SI) of the state after every sample."""
    plant = Plant(config, angle=angle)
    if x0 is not None:
        plant.x[0] = x0
    n = len(volts)
    theta, omega, applied = np.empty(n), np.empty(n), np.empty(n)
    for k, u in enumerate(volts):
        applied[k] = plant.step(u)[0]
        theta[k] = plant.x[0, 0] / config.model_per_rad
        omega[k] = plant.x[0, 1] / config.model_per_rad
    return theta, omega, applied


def stribeck(w):
    """|Tf| while sliding at w (model units/s), eq. 5."""
    return FC + (FS - FC) * math.exp(-((w / WS) ** 2))


def analytic_steady_speed(u, load=0.0):
    """Root of a*w + b*u - (Tf(w) + Tl)/J = 0 beyond the Stribeck dip (model units/s)."""
    s = math.copysign(1.0, u)

    def g(w):
        return A_COEF * w + B_COEF * u - (stribeck(w) * s + load) / J

    lo, hi = s * 5 * WS, (B_COEF * u - load / J) / -A_COEF
    assert g(lo) * s > 0 > g(hi) * s, "no breakaway: no steady speed to compare with"
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(mid) * s > 0 else (lo, mid)
    return 0.5 * (lo + hi)


# --- steady state -----------------------------------------------------------------


@pytest.mark.parametrize("units", UNITS)
@pytest.mark.parametrize("friction", FRICTIONS)
@pytest.mark.parametrize("u", [9.0, 6.5, -7.5])
def test_steady_speed_equals_analytic(units, friction, u):
    # ripple off: with it the speed oscillates around (not exactly at) this value
    cfg = PlantConfig(model_units=units, friction=friction, ripple_amplitude=0.0)
    _, omega, _ = run(cfg, np.full(12000, u))  # 12 s = 30 time constants 1/|a| = 0.4 s
    expected = analytic_steady_speed(u) / MPR[units]
    assert omega[-1] == pytest.approx(expected, rel=1e-9)
    # same speed in SI whatever the units: paper's degrees are 57x slower in rad/s
    if units == "paper":
        assert omega[-1] == pytest.approx(analytic_steady_speed(u) * math.pi / 180, rel=1e-9)


def test_truth_torques_balance_at_steady_speed():
    plant = Plant(PlantConfig(ripple_amplitude=0.0, load_torque=0.3))
    for _ in range(12000):
        plant.step(9.0)
    tr = {k: v[0] for k, v in plant.truth().items()}
    net = tr["T_motor"] - tr["T_viscous"] - tr["T_friction"] - tr["T_ripple"] - tr["T_load"]
    assert abs(net) < 1e-9
    assert tr["T_friction"] == pytest.approx(FC, rel=1e-12)  # far beyond the Stribeck dip
    assert tr["T_load"] == 0.3
    w = tr["omega"] * 180 / math.pi
    assert tr["T_motor"] == pytest.approx(KT * (9.0 - KE * w) / RA, rel=1e-12)
    # at steady speed dw/dt = f + b0*u = 0 for any b0, so f = -b0*u
    f = total_disturbance(plant.truth(), plant.config, b0=B_COEF)
    assert f[0] + B_COEF * 9.0 == pytest.approx(0.0, abs=1e-8)


# --- stiction (Karnopp) -------------------------------------------------------------


def _rest_case(where, sign, excess, units):
    """Config, command and start angle whose drive at rest is sign*fs*(1 + excess)."""
    drive = sign * FS * (1.0 + excess)
    if where == "voltage":  # at theta = 0 the ripple torque is A*sin(0) = 0
        return PlantConfig(model_units=units), drive * RA / KT, 0.0
    if where == "load":  # Tl enters the drive with a minus sign
        return PlantConfig(model_units=units, load_torque=-drive), 0.0, 0.0
    # ripple: at N*theta = pi/2 the ripple torque is +A and takes A off the drive
    theta0 = math.pi / 2 / N_TEETH
    return PlantConfig(model_units=units), (drive + A_RIP) * RA / KT, theta0


@pytest.mark.parametrize("units", UNITS)
@pytest.mark.parametrize("where", ["voltage", "load", "ripple"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_at_rest_drive_up_to_fs_does_not_move(units, where, sign):
    cfg, u, theta0 = _rest_case(where, sign, -1e-9, units)
    plant = Plant(cfg, angle=theta0)
    x_start = plant.x.copy()
    for _ in range(2000):
        plant.step(u)
        assert plant.x[0, 1] == 0.0
    np.testing.assert_array_equal(plant.x, x_start)
    # static friction carries exactly the drive while stuck
    assert plant.truth()["T_friction"][0] == pytest.approx(sign * FS * (1 - 1e-9), rel=1e-12)


@pytest.mark.parametrize("units", UNITS)
@pytest.mark.parametrize("where", ["voltage", "load", "ripple"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_at_rest_drive_above_fs_breaks_away(units, where, sign):
    cfg, u, theta0 = _rest_case(where, sign, 1e-3, units)
    plant = Plant(cfg, angle=theta0)
    plant.step(u)
    w = plant.x[0, 1]
    assert w * sign > 0
    # the first millisecond accelerates with the surplus over the breakaway torque,
    # less back-EMF and viscous drag: dw/dt = a*w + surplus/J, so w(T) is
    surplus = sign * FS * 1e-3 / J * MPR[units] / cfg.model_per_rad
    assert w == pytest.approx(surplus * math.expm1(A_COEF * T) / A_COEF, rel=1e-4)
    for _ in range(500):  # (in si the ripple it runs into may stop it again: 0.154 > 2.6e-3)
        plant.step(u)
        assert plant.x[0, 1] * sign >= 0
    assert (plant.x[0, 0] - theta0 * cfg.model_per_rad) * sign > 0


# --- ripple -------------------------------------------------------------------------


@pytest.mark.parametrize("units", UNITS)
@pytest.mark.parametrize("teeth", [N_TEETH, 50])
def test_ripple_period_in_angle_is_2pi_over_n(units, teeth):
    """The velocity ripple of a shaft turning at constant voltage repeats every 2*pi/N rad."""
    cfg = PlantConfig(model_units=units, ripple_teeth=teeth, encoder_cpr=0)
    settle, record = (3000, 20000) if units == "paper" else (3000, 1000)
    theta, omega, _ = run(cfg, np.full(settle + record, 9.0))
    theta, omega = theta[settle:], omega[settle:]
    peaks = []
    for i in range(1, len(omega) - 1):
        if omega[i - 1] < omega[i] >= omega[i + 1]:
            # parabola through three samples: where in between the maximum lies
            den = omega[i - 1] - 2 * omega[i] + omega[i + 1]
            d = 0.5 * (omega[i - 1] - omega[i + 1]) / den
            peaks.append(theta[i] + d * 0.5 * (theta[i + 1] - theta[i - 1]))
    assert len(peaks) >= 8
    period = np.polyfit(np.arange(len(peaks)), peaks, 1)[0]
    assert period == pytest.approx(2 * math.pi / teeth, rel=1e-3)


@pytest.mark.parametrize("units", UNITS)
def test_ripple_is_locked_to_the_physical_angle(units):
    for theta in (0.0, 0.01, -0.3, 1.0):
        plant = Plant(PlantConfig(model_units=units, ripple_phase=0.4), angle=theta)
        expected = A_RIP * math.sin(N_TEETH * theta + 0.4)
        assert plant.truth()["T_ripple"][0] == pytest.approx(expected, rel=1e-12, abs=1e-15)


# --- slide versus stick ------------------------------------------------------------


def test_slide_equals_stick_while_sliding():
    """Away from w = 0 the two friction models are the same equations, bit for bit
    (at the same sub-step count: their defaults differ)."""
    t = np.arange(4000) * T
    volts = 7.0 + 2.0 * np.sin(2 * np.pi * t)  # steady speed stays above 0.3 deg/s
    x0 = np.array([0.5, 3.0])  # moving at 3 deg/s
    stick = run(PlantConfig(friction="stick", substeps=16), volts, x0=x0)
    slide = run(PlantConfig(friction="slide", substeps_slide=16), volts, x0=x0)
    assert stick[1].min() > 0.0
    for a, b in zip(stick, slide, strict=True):
        np.testing.assert_array_equal(a, b)


def test_at_rest_below_fs_stick_holds_slide_creeps():
    """|drive| < fs at rest: Karnopp holds the shaft; sgn(0) = 0 lets slide creep."""
    volts = np.full(2000, 5.0)  # kT*u/ra = 2.17 N*m < fs
    th_stick, w_stick, _ = run(PlantConfig(friction="stick"), volts)
    th_slide, w_slide, _ = run(PlantConfig(friction="slide"), volts)
    assert np.all(th_stick == 0.0) and np.all(w_stick == 0.0)
    assert th_slide[-1] > 1e-6 and np.all(w_slide != 0.0)
    # at rest, stick's static friction carries the drive; slide's sgn(0) = 0 gives none
    for friction, expected in [("stick", KT * 5.0 / RA), ("slide", 0.0)]:
        c = PlantConfig(friction=friction).coeffs()
        assert friction_torque(0.0, 0.0, 5.0, 0.0, c) == pytest.approx(expected, rel=1e-15)


def test_coasting_to_rest_stick_stops_slide_chatters():
    """A reversal inside a step ends it at w = 0: stick stops; slide oscillates around 0."""
    volts = np.zeros(3000)
    x0 = np.array([0.0, 2.0])
    th_stick, w_stick, _ = run(PlantConfig(friction="stick"), volts, x0=x0)
    th_slide, w_slide, _ = run(PlantConfig(friction="slide"), volts, x0=x0)
    stop = np.argmax(w_stick == 0.0)
    assert 0 < stop < 1000
    assert np.all(w_stick >= 0.0)  # never reversed
    assert np.all(w_stick[stop:] == 0.0) and np.all(th_stick[stop:] == th_stick[stop])
    late = w_slide[-1000:]
    assert np.count_nonzero(np.diff(np.sign(late))) > 100 and np.all(late != 0.0)


def test_breakaway_differs_by_slides_sgn0_only_first_order():
    """From rest with |drive| > fs both break away; slide's first RK4 stage sees Tf = 0,
    an O(h) difference that halves with the sub-step."""
    volts = np.full(1000, 9.0)
    diffs = []
    for n in (8, 16, 32):
        th_stick = run(PlantConfig(friction="stick", substeps=n), volts)[0]
        th_slide = run(PlantConfig(friction="slide", substeps_slide=n), volts)[0]
        diffs.append(np.max(np.abs(th_slide - th_stick)))
    assert diffs[0] > 0
    assert diffs[0] / diffs[1] == pytest.approx(2.0, rel=0.05)
    assert diffs[1] / diffs[2] == pytest.approx(2.0, rel=0.05)


# --- sub-step convergence ----------------------------------------------------------


def convergence_trajectories():
    """The 5 s trajectories the default sub-step count must resolve (config, volts)."""
    t = np.arange(5000) * T
    return {
        "frictionless": (PlantConfig(fc=0.0, fs=0.0), 9.0 * np.sin(2 * np.pi * 0.5 * t)),
        "frictionless_si": (
            PlantConfig(model_units="si", fc=0.0, fs=0.0),
            9.0 * np.sin(2 * np.pi * 0.5 * t),
        ),
        "slide": (PlantConfig(friction="slide"), np.full(5000, U0)),
        "stick": (PlantConfig(), 9.0 * np.sign(np.sin(2 * np.pi * 0.4 * t) + 1e-9)),
    }


def halving_change(config: PlantConfig, volts, substeps: int) -> float:
    """max |theta_n - theta_2n| (rad) over the trajectory."""
    a = run(config.replace(substeps=substeps, substeps_slide=substeps), volts)[0]
    b = run(config.replace(substeps=2 * substeps, substeps_slide=2 * substeps), volts)[0]
    return float(np.max(np.abs(a - b)))


@pytest.mark.parametrize("name", ["frictionless", "frictionless_si", "slide", "stick"])
def test_default_substeps_converged(name):
    config, volts = convergence_trajectories()[name]
    key = "substeps_slide" if config.friction == "slide" else "substeps"
    assert config.effective_substeps == SCHEMA.specs[key].default
    assert halving_change(config, volts, config.effective_substeps) < 1e-6


# --- invalid commands ---------------------------------------------------------------


@pytest.mark.parametrize("units", UNITS)
@pytest.mark.parametrize("friction", FRICTIONS)
def test_nan_and_inf_voltage_never_make_the_state_nan(units, friction):
    plant = Plant(PlantConfig(model_units=units, friction=friction))
    seq = [9.0] * 300 + [math.nan, math.inf, -math.inf] * 200 + [-3.0, math.nan] * 300
    for u in seq:
        applied = plant.step(u)[0]
        assert np.all(np.isfinite(plant.x))
        if math.isnan(u):
            assert applied == 0.0
        elif math.isinf(u):
            assert applied == math.copysign(U0, u)
    assert all(np.isfinite(v).all() for v in plant.truth().values())


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=40))
def test_any_float_command_is_limited_and_keeps_the_state_finite(volts):
    plant = Plant(PlantConfig(friction="slide"))
    plant.x[0, 1] = 1.0
    for u in volts:
        applied = plant.step(u)[0]
        assert abs(applied) <= U0 and np.all(np.isfinite(plant.x))
        if math.isfinite(u):
            assert applied == min(max(u, -U0), U0)


# --- encoder ------------------------------------------------------------------------


def test_encoder_quantises_angle_and_velocity_to_the_resolution():
    cfg = PlantConfig()  # 2^23 counts per revolution
    res = 2 * math.pi / 2**23
    plant = Plant(cfg, angle=0.1234567)
    for k in range(3000):
        plant.step(9.0 * math.sin(k * 0.004))
        theta, omega = (v[0] for v in plant.measure())
        true = plant.truth()
        counts = theta / res
        assert abs(counts - round(counts)) < 1e-6
        assert abs(theta - true["theta"][0]) <= res / 2 * (1 + 1e-9)
        vcounts = omega / (res / T)
        assert abs(vcounts - round(vcounts)) < 1e-6
        assert abs(omega - true["omega"][0]) <= res / T / 2 * (1 + 1e-9)


def test_coarse_encoder_rounds_to_the_nearest_count():
    cfg = PlantConfig(encoder_cpr=360)  # one count per degree
    for deg, reads in [(0.6, 1.0), (0.4, 0.0), (-0.6, -1.0), (10.49, 10.0)]:
        theta, _ = Plant(cfg, angle=math.radians(deg)).measure()
        assert theta[0] == pytest.approx(math.radians(reads), abs=1e-15)


def test_ideal_encoder_reads_the_true_state():
    plant = Plant(PlantConfig(encoder_cpr=0))
    for _ in range(500):
        plant.step(9.0)
    theta, omega = plant.measure()
    true = plant.truth()
    assert theta[0] == true["theta"][0] and omega[0] == true["omega"][0]


def test_encoder_noise_is_seeded_gaussian_and_restarts_on_reset():
    cfg = PlantConfig(encoder_cpr=0, encoder_noise=1e-5, noise_seed=42)
    plant = Plant(cfg)
    draws = np.array([plant.measure()[0][0] for _ in range(20000)])
    assert draws.std() == pytest.approx(1e-5, rel=0.03)
    assert abs(draws.mean()) < 4 * 1e-5 / math.sqrt(len(draws))
    np.testing.assert_array_equal(draws, noise_sequence(cfg, len(draws)))
    plant.reset()
    assert plant.measure()[0][0] == draws[0]
    other = Plant(cfg.replace(noise_seed=43)).measure()[0][0]
    assert other != draws[0]


# --- load ---------------------------------------------------------------------------


def test_load_step_changes_the_steady_speed_at_its_time():
    base = PlantConfig(ripple_amplitude=0.0)
    loaded = base.replace(load_step_time=4.0, load_step_torque=0.5)
    volts = np.full(16000, 9.0)  # 12 s = 30 time constants after the step
    _, w_base, _ = run(base, volts)
    _, w_load, _ = run(loaded, volts)
    # identical up to the step (the last sample before 4 s may see it at its end)
    np.testing.assert_array_equal(w_load[:3999], w_base[:3999])
    to_rad = math.pi / 180
    assert w_load[3998] == pytest.approx(analytic_steady_speed(9.0) * to_rad, rel=1e-4)
    assert w_load[-1] == pytest.approx(analytic_steady_speed(9.0, load=0.5) * to_rad, rel=1e-9)


@pytest.mark.parametrize("units", UNITS)
def test_sine_load_frequency_response(units):
    """Frictionless, no ripple, 0 V: dw/dt = a*w - Tl/J, a first-order low pass."""
    amp, freq = 1.0, 1.0
    cfg = PlantConfig(model_units=units, fc=0.0, fs=0.0, ripple_amplitude=0.0)
    cfg = cfg.replace(load_sine_amplitude=amp, load_sine_frequency=freq)
    n = 10000
    _, omega, _ = run(cfg, np.zeros(n))
    w = 2 * math.pi * freq
    gain = -(amp / J) / complex(-A_COEF, w)  # phasor of w for a unit sin(w t) load
    t = (np.arange(n) + 1) * T  # state after sample k is at (k + 1) T
    tail = slice(5000, None)  # 12 time constants in
    basis = np.column_stack([np.sin(w * t[tail]), np.cos(w * t[tail])])
    (p, q), *_ = np.linalg.lstsq(basis, omega[tail] * MPR[units], rcond=None)
    assert p == pytest.approx(gain.real, rel=1e-5)
    assert q == pytest.approx(gain.imag, rel=1e-5)


@pytest.mark.parametrize("amp,moves", [(2.0, False), (3.0, True)])
def test_sine_load_below_fs_is_held_above_breaks_away(amp, moves):
    cfg = PlantConfig(load_sine_amplitude=amp, load_sine_frequency=2.0)
    _, omega, _ = run(cfg, np.zeros(1000))
    assert np.any(omega != 0.0) == moves


def test_load_can_change_between_samples():
    plant = Plant(PlantConfig(ripple_amplitude=0.0))
    for _ in range(500):
        plant.step(0.0)
    plant.reconfigure(plant.config.replace(load_torque=-3.0))  # pushes positive, > fs
    plant.step(0.0)
    assert plant.x[0, 1] > 0 and plant.truth()["T_load"][0] == -3.0


def _print_convergence():
    print("max |theta_n - theta_2n| over 5 s (rad)")
    counts = (1, 2, 4, 8, 16, 32)
    print(f"{'trajectory':18s}" + "".join(f"{f'{n}->{2 * n}':>11s}" for n in counts))
    for name, (cfg, volts) in convergence_trajectories().items():
        cells = "".join(f"{halving_change(cfg, volts, n):11.2e}" for n in counts)
        print(f"{name:18s}{cells}")


if __name__ == "__main__":
    if "--convergence" in sys.argv:
        _print_convergence()
    else:
        print(__doc__)
