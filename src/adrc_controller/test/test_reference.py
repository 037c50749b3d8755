"""Episode reference profiles evaluated on the controller's clock."""

import math

import numpy as np
import pytest

from adrc_controller.reference import identification_profile, reference_at


def test_step_is_the_target_from_the_start():
    for t in (0.0, 1e-3, 10.0):
        assert reference_at("step", t, 0.007, 0.0, start=0.3) == 0.007


@pytest.mark.parametrize(("start", "target"), [(0.0, 0.026), (0.026, 0.0), (-0.01, 0.01)])
def test_ramp_from_the_start_angle_at_the_rate_then_held(start, target):
    rate = math.radians(0.3)  # S1: 0.3 deg/s
    span = abs(target - start)
    t_end = span / rate
    assert reference_at("ramp", 0.0, target, rate, start) == start
    mid = reference_at("ramp", t_end / 2, target, rate, start)
    assert mid == pytest.approx((start + target) / 2)
    assert reference_at("ramp", t_end * 1.0001, target, rate, start) == target
    assert reference_at("ramp", t_end + 100.0, target, rate, start) == target
    assert reference_at("ramp", -1.0, target, rate, start) == start  # before the episode


def test_ramp_needs_a_rate_and_modes_are_known():
    with pytest.raises(ValueError):
        reference_at("ramp", 1.0, 1.0, 0.0)
    with pytest.raises(ValueError):
        reference_at("topic", 1.0, 1.0, 1.0)


def test_identification_profile_scales_its_durations_not_its_rates():
    full, short = identification_profile(), identification_profile(scale=0.3)
    assert len(full) == pytest.approx(32_500, abs=12) and len(short) == pytest.approx(
        0.3 * len(full), abs=12
    )
    for ref in (full, short):
        rate = np.degrees(np.diff(ref)) / 1e-3
        assert ref[0] == 0.0 and np.isfinite(ref).all()
        assert np.isclose(rate, 5.0).sum() >= 0.999 * 4000 * len(ref) / len(full)  # fast run
        assert np.isclose(rate, 0.2).any() and np.isclose(rate, -0.5).any()  # slow ramps
    with pytest.raises(ValueError):
        identification_profile(scale=0.0)
