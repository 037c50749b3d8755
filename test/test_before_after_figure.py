"""The tuner's before/after figure is the bag tool's overlay figure of its recording.

A tuner run on the live graph (lockstep, one process) writes ``before_after.png``;
``theodolite-bag plot --overlay -e before -e after`` of its bag must draw the same
curves (each PNG carries what it draws: theodolite_bag.plot.curves_of), among them the
ESO's z3 and the true total disturbance on one scale, and the voltage as its moving
average with its band.
"""

from __future__ import annotations

import numpy as np
import pytest
import rosutil

from theodolite_bag import bag_tool
from theodolite_bag.plot import curves_of, moving_band


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    bag = tmp_path_factory.mktemp("figure") / "tune"
    with rosutil.ros_context() as ctx:
        tuner = rosutil.tune_online(ctx, bag, particles=2, seed=5)
    assert "error" not in tuner.result, tuner.result
    return bag


def _by_key(curves) -> dict:
    return {(c["panel"], c["episode"], c["series"]): c for c in curves}


@pytest.mark.slow  # a live tuning, as test_tuner's: not --quick
def test_the_tuner_figure_draws_what_the_bag_tool_draws(tuned, tmp_path, capsys):
    bag = tuned
    out = tmp_path / "overlay.png"
    argv = ["plot", str(bag), "--overlay", "-e", "before", "-e", "after", "-o", str(out)]
    assert bag_tool.main(argv) == 0
    capsys.readouterr()
    tuner, tool = _by_key(curves_of(bag / "before_after.png")), _by_key(curves_of(out))
    assert tuner and tuner == tool
    for name in ("before", "after"):
        z3 = tool["disturbance", name, "z3_mean"]
        f_true = tool["disturbance", name, "f_true_mean"]
        assert z3["samples"] == f_true["samples"] > 100
        # one scale: the estimate tracks the disturbance it estimates (a z3 left in
        # paper model units, deg/s^2 read as rad/s^2, would be 57x it)
        z3_peak = max(abs(z3["min"]), abs(z3["max"]))
        f_peak = max(abs(f_true["min"]), abs(f_true["max"]))
        assert f_peak / 5 < z3_peak < 5 * f_peak, (z3, f_true)
        assert ("voltage", name, "applied_mean") in tool


def test_the_voltage_band_of_a_switching_law_is_its_mean_and_envelope():
    # NTSM-like switching between +-9 V every sample, around a slow 2 V ramp
    t = np.arange(1000) * 1e-3
    u = 2.0 * t + np.where(np.arange(1000) % 2, 9.0, -9.0)
    mean, lo, hi = moving_band(u, 20)
    inner = slice(20, -20)
    np.testing.assert_allclose(mean[inner], 2.0 * t[inner], atol=0.05)
    ramp = 2.0 * t[inner]
    assert np.all(lo[inner] < ramp - 8.9) and np.all(hi[inner] > ramp + 8.9)
    # a gap (NaN) stays a gap only where the whole window is missing
    u[500:530] = np.nan
    mean, _, _ = moving_band(u, 20)
    assert np.isnan(mean[515]) and np.isfinite(mean[505])
