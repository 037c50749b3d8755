"""fal, sig and sat (paper eq. 12, model.md "Controller"): properties, not samples."""

import math

import numpy as np
import pytest

from adrc_controller.fal import fal, sat, sig

ALPHAS = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5)
DELTAS = (1e-3, 0.2, 1.0, 5.0)
E = np.concatenate([np.linspace(-10.0, 10.0, 2001), [-0.0, 1e-300, -1e-300]])


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("delta", DELTAS)
def test_odd_and_zero(alpha, delta):
    assert fal(0.0, alpha, delta) == 0.0
    for e in E:
        assert fal(-e, alpha, delta) == -fal(e, alpha, delta)


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("delta", DELTAS)
def test_linear_inside_the_zone_with_gain_delta_to_alpha_minus_one(alpha, delta):
    gain = delta ** (alpha - 1.0)
    for e in np.linspace(-delta, delta, 101):
        assert fal(e, alpha, delta) == pytest.approx(gain * e, rel=1e-12, abs=1e-300)


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("delta", DELTAS)
def test_power_law_outside_and_continuous_at_the_corner(alpha, delta):
    for e in (1.5 * delta, 3.0 * delta, 100.0 * delta):
        assert fal(e, alpha, delta) == pytest.approx(e**alpha, rel=1e-12)
    # both branches give delta^alpha at |e| = delta: no jump where the zone ends
    inside = fal(delta, alpha, delta)
    outside = fal(math.nextafter(delta, math.inf), alpha, delta)
    assert inside == pytest.approx(delta**alpha, rel=1e-12)
    assert outside == pytest.approx(inside, rel=1e-12)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_monotonic(alpha):
    values = np.array([fal(e, alpha, 0.2) for e in np.sort(E)])
    assert np.all(np.diff(values) >= 0.0)


def test_alpha_one_is_the_identity():
    for e in E:
        assert fal(e, 1.0, 0.2) == pytest.approx(e, rel=1e-15, abs=0.0)


def test_small_alpha_boosts_small_errors_and_bounds_large_ones():
    # why ADRC uses alpha < 1 on the angle error: high gain near 0, low gain far away
    assert fal(0.1, 0.5, 0.2) > 0.1
    assert fal(10.0, 0.5, 0.2) < 10.0
    # and alpha > 1 the other way round (the rate error in the paper, alpha2 = 1.25)
    assert fal(0.1, 1.25, 0.2) < 0.1


def test_sig_is_sign_safe_for_fractional_powers():
    assert sig(0.0, 0.6) == 0.0
    assert sig(-8.0, 1.0 / 3.0) == pytest.approx(-2.0, rel=1e-15)
    assert sig(8.0, 1.0 / 3.0) == pytest.approx(2.0, rel=1e-15)
    for x in E:
        for g in (1.0 / 3.0, 0.6, 5.0 / 3.0):
            v = sig(x, g)
            assert math.isfinite(v)
            assert v == -sig(-x, g)
            assert v == pytest.approx(math.copysign(abs(x) ** g, x), rel=1e-15, abs=0.0)


def test_sat_is_a_boundary_layer_and_sign_at_zero_width():
    assert [sat(x, 0.0) for x in (-3.0, -1e-300, 0.0, 1e-300, 3.0)] == [-1, -1, 0, 1, 1]
    assert sat(0.05, 0.1) == pytest.approx(0.5)
    assert sat(-0.05, 0.1) == pytest.approx(-0.5)
    assert sat(0.5, 0.1) == 1.0 and sat(-0.5, 0.1) == -1.0
