"""NLSEF (paper eqs. 17-18) and its bandwidth parameterisation."""

import math

import numpy as np
import pytest

from adrc_controller.config import ControllerConfig
from adrc_controller.fal import fal
from adrc_controller.nlsef import bandwidth_gains, nlsef_law, nlsef_u0
from theodolite_common.schema import ParameterError


def test_bandwidth_gains_are_the_unswapped_ones():
    # model.md: kp = wc^2, kd = 2 wc; the paper's kp = 25, kd = 10 is wc = 5
    assert bandwidth_gains(5.0) == (25.0, 10.0)
    kp, kd = bandwidth_gains(20.0)
    # s^2 + kd s + kp = (s + wc)^2: a double closed-loop pole at -wc
    assert np.allclose(np.roots([1.0, kd, kp]), -20.0, atol=1e-6)


def test_alpha_one_is_the_linear_pd_law():
    rng = np.random.default_rng(3)
    for e1, e2 in rng.normal(scale=3.0, size=(200, 2)):
        assert nlsef_u0(e1, e2, 25.0, 10.0, 1.0, 1.0, 0.2) == pytest.approx(25 * e1 + 10 * e2)


def test_law_cancels_the_disturbance_estimate():
    v1, v2, z1, z2, z3 = 0.4, 0.1, 0.3, 0.0, -2.0
    u, u0 = nlsef_law(v1, v2, z1, z2, z3, 25.0, 10.0, 0.75, 1.25, 0.2, 1.7)
    assert u0 == pytest.approx(25 * fal(0.1, 0.75, 0.2) + 10 * fal(0.1, 1.25, 0.2))
    assert u == pytest.approx((u0 - z3) / 1.7)


@pytest.mark.parametrize(
    "bad",
    [
        {"kp": -1.0},
        {"kd": math.nan},
        {"delta": 0.0},
        {"b0": 0.0},
        {"b0": -1.7},
        {"alpha1": math.inf},
    ],
)
def test_invalid_settings_refused(bad):
    # the law's settings are ControllerConfig's, checked there
    with pytest.raises(ParameterError):
        ControllerConfig(**bad)
