"""The tracking differentiator reaches a step in the time-optimal time 2*sqrt(A/r).

A double integrator with |acceleration| <= r goes from rest to rest over a distance A
in t* = 2*sqrt(A/r) at best (bang-bang). The discrete TD (h0 = h) does it within one
sample of t*, without overshoot, where "reached" and "overshoot" are measured with the
TD's own resolution d = r*h0^2 (the half-width of fhan's linear zone: inside it the
next steps land on the target). That tolerance is the honest one: with d the reach time
lies in [t* - h, t* + 0.1h] over 3000 random (A, r) (A in 1e-3..1e2, r in 0.1..1e3),
and the overshoot is at most d/8. Demanding 1e-9·A instead adds up to ~2.1 samples: the
last one or two steps shave off a residue far below d.
"""

import math

import numpy as np
import pytest
from numba import njit

from adrc_controller.config import ControllerConfig
from adrc_controller.td import td_update
from theodolite_common.schema import ParameterError

H = 1e-3


@njit(cache=False)
def _step_response(A, r, h0, h, n):
    v1s, v2s = np.zeros(n), np.zeros(n)
    v1 = v2 = 0.0
    for k in range(n):
        v1, v2, _ = td_update(v1, v2, A, r, h0, h)
        v1s[k], v2s[k] = v1, v2
    return v1s, v2s


def _reach(A, r, h0=H, h=H):
    t_opt = 2.0 * math.sqrt(abs(A) / r)
    n = int(t_opt / h) + 200
    v1, v2 = _step_response(A, r, h0, h, n)
    d = r * h0 * h0
    outside = np.nonzero(np.abs(v1 - A) > d)[0]
    t_reach = (outside[-1] + 2) * h  # v1[k] is the value at t = (k + 1) h
    overshoot = float(np.max(v1 * math.copysign(1.0, A)) - abs(A))
    return t_opt, t_reach, overshoot, d, v2


# the paper's cases (S3's r sweep on a 1.5 deg step, S4's 0.4 deg at r = 16), and odd ones
PAPER = [(1.5, 0.2), (1.5, 1.0), (1.5, 5.0), (1.5, 10.0), (1.5, 20.0), (0.4, 16.0)]
ODD = [(-3.0, 5.0), (0.01, 16.0), (100.0, 1000.0), (2.0e-3, 0.15), (7.3, 333.0)]


@pytest.mark.parametrize(("A", "r"), PAPER + ODD)
def test_time_optimal_within_a_sample_without_overshoot(A, r):
    t_opt, t_reach, overshoot, d, _ = _reach(A, r)
    assert t_opt - H <= t_reach <= t_opt + H
    assert overshoot <= d


def test_random_steps():
    rng = np.random.default_rng(7)
    for _ in range(300):
        A = 10 ** rng.uniform(-3, 2) * rng.choice([-1.0, 1.0])
        r = 10 ** rng.uniform(-1, 3)
        if 2 * math.sqrt(abs(A) / r) > 30.0:
            continue
        t_opt, t_reach, overshoot, d, _ = _reach(A, r)
        assert t_opt - H <= t_reach <= t_opt + H, (A, r)
        assert overshoot <= d, (A, r)


@pytest.mark.parametrize(
    ("A", "r", "vmax"), [(1.5, 0.2, 0.548), (1.5, 1.0, 1.225), (0.4, 16.0, 2.530)]
)
def test_peak_velocity_is_sqrt_r_A(A, r, vmax):
    # model.md: "the TD's peak velocity for a 1.5 deg step at r = 0.2 is 0.548 deg/s"
    *_, v2 = _reach(A, r)
    assert np.max(np.abs(v2)) == pytest.approx(math.sqrt(r * abs(A)), rel=2e-3)
    assert math.sqrt(r * A) == pytest.approx(vmax, abs=1e-3)


def test_larger_h0_filters_and_is_slower():
    # h0 > h is the filter factor: the profile then lags the time-optimal one
    t_opt = 2.0 * math.sqrt(0.4 / 16.0)
    n = int(t_opt / H)
    fast, _ = _step_response(0.4, 16.0, H, H, n + 1)
    slow, _ = _step_response(0.4, 16.0, 10 * H, H, n + 1)
    assert 0.4 - slow[n] > 100 * abs(0.4 - fast[n])


@pytest.mark.parametrize(
    "bad", [{"r": 0.0}, {"r": -1.0}, {"h0": 0.0}, {"sample_time": math.nan}, {"r": math.inf}]
)
def test_invalid_settings_refused(bad):
    # the TD's settings are ControllerConfig's, checked there
    with pytest.raises(ParameterError):
        ControllerConfig(**bad)
