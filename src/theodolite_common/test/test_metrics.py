"""Metrics on signals whose values can be worked out by hand (model.md definitions)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from theodolite_common import metrics

H = 0.001


def _t(n):
    return np.arange(n) * H


def test_itae_of_a_constant_error_is_h_times_sum_of_t():
    # e = 0.5 at every sample: W = 0.5 h sum_k k h = 0.5 h^2 n(n-1)/2
    n = 1000
    t = _t(n)
    w = metrics.itae(t, np.full(n, 1.5), np.full(n, 1.0))
    assert w == pytest.approx(0.5 * H * H * n * (n - 1) / 2, rel=1e-12)


def test_itae_ignores_the_sign_of_the_error_and_weights_late_errors():
    t = _t(5)
    yr = np.zeros(5)
    early = np.array([0, 1.0, 0, 0, 0])
    late = np.array([0, 0, 0, 0, -1.0])
    assert metrics.itae(t, yr, early) == pytest.approx(1 * H * 1.0 * H)
    assert metrics.itae(t, yr, late) == pytest.approx(4 * H * 1.0 * H)


def test_convergence_time_is_the_first_sample_after_the_last_excursion():
    # step of 1 rad; band 2 % = 0.02 rad; error leaves the band last at sample 6
    yr = np.ones(10)
    y = np.array([0, 0.5, 0.9, 0.99, 1.01, 0.995, 0.97, 0.99, 1.0, 1.0])
    t = _t(10)
    assert metrics.convergence_time(t, yr, y) == pytest.approx(t[7])


def test_convergence_time_nan_if_the_last_sample_is_outside_and_t0_if_never_out():
    t = _t(4)
    assert math.isnan(metrics.convergence_time(t, np.ones(4), np.array([0, 1, 1, 0.9])))
    assert metrics.convergence_time(t, np.zeros(4), np.zeros(4), change=1.0) == 0.0


def test_convergence_band_scales_with_the_reference_change_from_the_initial_angle():
    # from 2 rad to 3 rad: change 1 rad, band 0.02 rad (not 2 % of 3 rad)
    t = _t(3)
    yr = np.full(3, 3.0)
    assert metrics.convergence_time(t, yr, np.array([2.0, 2.975, 3.0])) == pytest.approx(t[2])
    assert metrics.convergence_time(t, yr, np.array([2.0, 2.985, 3.0])) == pytest.approx(t[1])


def test_overshoot_percent_of_the_change_and_zero_when_none():
    yr = np.full(5, 2.0)
    assert metrics.overshoot(yr, np.array([0, 1.0, 2.5, 2.1, 2.0])) == pytest.approx(25.0)
    assert metrics.overshoot(yr, np.array([0, 1.0, 1.5, 1.9, 2.0])) == 0.0
    # negative move: 0 -> -1, the axis reaches -1.2: 20 %
    assert metrics.overshoot(np.full(3, -1.0), np.array([0, -1.2, -1.0])) == pytest.approx(20.0)


def test_peak_time_is_the_extreme_in_the_direction_of_travel():
    t = _t(5)
    assert metrics.peak_time(t, np.array([0, 1, 3, 2, 2]), 2.0) == pytest.approx(t[2])
    assert metrics.peak_time(t, np.array([0, -1, -3, -2, -2]), -2.0) == pytest.approx(t[2])


def test_steady_error_is_the_mean_over_the_last_tenth():
    # 20 samples: the last 2 have errors 0.1 and 0.3 -> 0.2
    yr = np.zeros(20)
    y = np.zeros(20)
    y[:18] = 5.0  # ignored
    y[18], y[19] = -0.1, 0.3
    assert metrics.steady_error(yr, y) == pytest.approx(0.2)


def test_max_tracking_error_max_control_and_max_velocity_are_absolute_maxima():
    assert metrics.max_tracking_error(np.ones(3), np.array([1.0, 3.0, -0.5])) == 2.0
    assert metrics.max_control(np.array([1.0, -18.2, 9.0])) == 18.2
    assert metrics.max_velocity(np.array([0.0, 0.5, -0.7])) == 0.7


def test_chatter_is_zero_for_a_ramp_and_counts_every_jump_of_a_sign_switching_voltage():
    n = 2001
    t = _t(n)
    assert metrics.voltage_chatter(t, 3.0 + 2.0 * t) == pytest.approx(0.0, abs=1e-9)
    # +-1 V alternating every sample: a 21-sample mean centred on a +1 sample is +1/21,
    # so the fast part alternates +-(20/21) V and jumps 40/21 V every 1 ms
    u = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    assert metrics.voltage_chatter(t, u) == pytest.approx(40 / 21 / H, rel=1e-9)
    # scales with the amplitude
    assert metrics.voltage_chatter(t, 3 * u) == pytest.approx(
        3 * metrics.voltage_chatter(t, u), rel=1e-12
    )


def test_velocity_undulation_zero_for_one_hump_and_counts_extra_swings():
    hump = np.array([0, 1.0, 2.0, 1.0, 0.0])
    assert metrics.velocity_undulation(hump) == 0.0
    # rise to 2, back to 0, swing to -1 and back: TV = 2 + 2 + 1 + 1 = 6, minus 2*2
    swing = np.array([0, 2.0, 0.0, -1.0, 0.0])
    assert metrics.velocity_undulation(swing) == pytest.approx(2.0)


def test_episode_metrics_has_every_key_with_a_unit_and_in_degrees_converts_angles():
    n = 1000
    t = _t(n)
    yr = np.full(n, 0.01)
    y = 0.01 * (1 - np.exp(-t / 0.05))
    m = metrics.episode_metrics(t, yr, y, np.full(n, 2.0), np.gradient(y, H), profile=yr)
    assert set(m) <= set(metrics.UNITS)
    d = metrics.in_degrees(m)
    assert d["steady_error"] == pytest.approx(math.degrees(m["steady_error"]))
    assert d["max_control"] == m["max_control"]  # volts stay volts
    assert d["overshoot"] == m["overshoot"]


def test_mismatched_or_empty_signals_are_refused():
    with pytest.raises(ValueError):
        metrics.itae(_t(3), np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError):
        metrics.max_control(np.array([]))
