"""The excitation: its design (lines, period, peak), its bounds, and where the step adds it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adrc_controller import excitation
from adrc_controller.config import ControllerConfig
from adrc_controller.controller import (
    N_STATE,
    S_EXC,
    S_U,
    S_UCMD,
    S_Z1,
    S_Z2,
    S_Z3,
    Controller,
    controller_step,
    controller_step_excited,
)
from theodolite_common.schema import ParameterError

T = 0.001


def test_multisine_lines_are_distinct_bins_log_spaced_over_the_band_and_the_peak_is_the_amplitude():
    e = excitation.multisine(2.0, 200.0, 20, 0.3, T)
    w = e.frequencies
    assert len(e.bins) == 20 and np.all(np.diff(e.bins) > 0)
    assert w[0] == pytest.approx(2.0, rel=0.01) and w[-1] == pytest.approx(200.0, rel=0.01)
    # log-spaced, as the period's grid allows (its lowest bins are 3, 4, 5, ...)
    assert np.allclose(w, np.geomspace(2.0, 200.0, 20), rtol=0.12)
    assert np.allclose(w[5:], np.geomspace(2.0, 200.0, 20)[5:], rtol=0.03)
    assert np.abs(e.table).max() == pytest.approx(0.3)
    # the table's spectrum has exactly those bins, equal in size
    spectrum = np.abs(np.fft.rfft(e.table))
    assert set(np.flatnonzero(spectrum > 1e-9 * spectrum.max())) == set(e.bins)
    assert np.ptp(spectrum[e.bins]) < 1e-9 * spectrum.max()
    # Schroeder phases: a crest factor well below the lines' peaks adding up (sqrt(2 M))
    crest = np.abs(e.table).max() / np.sqrt(np.mean(e.table**2))
    assert crest < 0.7 * math.sqrt(2 * 20)
    assert e.at(5) == e.at(5 + e.period)


def test_a_longer_period_keeps_the_band_on_its_finer_grid():
    short = excitation.multisine(5.0, 100.0, 8, 0.1, T)
    long = excitation.multisine(5.0, 100.0, 8, 0.1, T, period=10.0)
    assert long.period == 10_000 > short.period
    assert np.allclose(long.frequencies, np.geomspace(5, 100, 8), rtol=0.05)


def test_chirp_sweeps_the_band_once_a_period():
    e = excitation.chirp(5.0, 100.0, 0.2, T, period=4.0)
    assert e.period == 4000 and np.abs(e.table).max() == pytest.approx(0.2, rel=1e-3)
    w = e.frequencies
    assert w[0] >= 5.0 - 1e-9 and w[-1] <= 100.0 + 1e-9
    spectrum = np.abs(np.fft.rfft(e.table))
    inside = spectrum[e.bins]
    outside = np.delete(spectrum, np.r_[0, e.bins])
    assert inside.mean() > 10 * outside.mean()


@pytest.mark.parametrize(
    ("values", "why"),
    [
        ({"excitation_amplitude": 10.0}, "above voltage_limit"),
        ({"excitation_high": 4000.0}, "pi/sample_time"),
        ({"excitation_low": 300.0}, "excitation_low < excitation_high"),
        ({"excitation_lines": 2000, "excitation_low": 0.001}, "too long"),
    ],
)
def test_settings_without_a_usable_excitation_are_refused_with_the_reason(values, why):
    with pytest.raises(ParameterError, match=why):
        ControllerConfig(excitation="multisine", **values)
    assert ControllerConfig(**values).excitation == "none"  # checked when it is switched on


def test_off_by_default_and_design_follows_the_config():
    assert ControllerConfig().excitation == "none" and excitation.design(ControllerConfig()) is None
    cfg = ControllerConfig(excitation="chirp", excitation_low=5.0, excitation_high=50.0)
    e = excitation.design(cfg)
    assert e.kind == "chirp" and e.period == round(40 * math.pi / 5.0 / T)


def test_the_excitation_is_added_before_the_limit_and_the_eso_takes_the_controller_s_own_voltage():
    cfg = ControllerConfig(eso="linear", voltage_limit=9.0)
    ctl = Controller(cfg)
    g = ctl.G[0]
    plain, excited = np.zeros(N_STATE), np.zeros(N_STATE)
    ys = np.sin(np.arange(50) * 0.1) * 1e-3
    d = 0.5 * np.cos(np.arange(50) * 0.7)
    for y, dk in zip(ys, d, strict=True):
        u0 = controller_step(plain, g, y, 0.0)
        u1 = controller_step_excited(excited, g, y, 0.0, dk)
        # same measurements: the ESO and law see the same thing, the output differs by d
        assert excited[S_Z1] == plain[S_Z1] and excited[S_Z3] == plain[S_Z3]
        assert excited[S_Z2] == plain[S_Z2]
        assert u1 == pytest.approx(u0 + dk, abs=1e-12) and excited[S_EXC] == dk
    # before the limit: a large excitation saturates at voltage_limit, u_cmd holds it all
    S = np.zeros(N_STATE)
    assert controller_step_excited(S, g, 0.0, 0.0, 20.0) == 9.0
    assert S[S_UCMD] == 20.0 and S[S_U] == 9.0
