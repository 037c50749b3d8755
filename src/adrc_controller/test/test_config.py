"""ControllerConfig: one schema, whole-set validation, the flat gain array."""

import dataclasses
import math

import pytest

from adrc_controller import config as cfgmod
from adrc_controller.config import SCHEMA, ControllerConfig
from theodolite_common.schema import ParameterError


def test_dataclass_and_schema_declare_the_same_defaults():
    # two declarations of one thing: they must not drift apart
    fields = {f.name: f.default for f in dataclasses.fields(ControllerConfig)}
    assert fields == SCHEMA.defaults()
    ControllerConfig.from_values(SCHEMA.defaults())


def test_every_parameter_is_documented_and_bounded():
    unbounded = {"reference_target"}  # any angle is a target
    for spec in SCHEMA:
        assert spec.description, spec.name
        if spec.kind is not str and spec.name not in unbounded:
            assert spec.lo is not None, spec.name


def test_defaults_are_the_papers_conventional_adrc():
    c = ControllerConfig()
    assert (c.law, c.eso, c.model_units) == ("nlsef", "nonlinear", "paper")
    assert c.beta == (40.0, 1000.0, 8000.0)
    assert c.kp_kd == (25.0, 10.0)
    assert (c.r, c.h0, c.delta, c.alpha1, c.alpha2, c.b0) == (16.0, 0.001, 0.2, 0.75, 1.25, 1.7)
    assert (c.ntsm_beta, c.ntsm_p, c.ntsm_q, c.ntsm_k, c.ntsm_lg, c.ntsm_eta) == (
        5.0,
        5,
        3,
        10.0,
        0.78,
        0.2,
    )
    assert (c.voltage_limit, c.feedback_timeout) == (9.0, 0.02)


def test_gain_array():
    c = ControllerConfig(law="ntsm", eso="linear", omega_o=10.0, omega_c=20.0, model_units="si")
    g = c.gains()
    assert g.shape == (cfgmod.N_GAINS,)
    assert g[cfgmod.G_LAW] == 1.0 and g[cfgmod.G_LINEAR] == 1.0
    assert tuple(g[[cfgmod.G_B1, cfgmod.G_B2, cfgmod.G_B3]]) == (30.0, 300.0, 1000.0)
    assert tuple(g[[cfgmod.G_KP, cfgmod.G_KD]]) == (400.0, 40.0)
    assert g[cfgmod.G_MPR] == 1.0
    assert ControllerConfig().gains()[cfgmod.G_MPR] == pytest.approx(180.0 / math.pi)


def test_unlimited_voltage_only_in_the_core():
    # the paper's sweeps run unlimited; +inf is accepted by the dataclass (never via ROS,
    # whose schema check refuses non-finite values)
    assert ControllerConfig(voltage_limit=math.inf).gains()[cfgmod.G_UMAX] == math.inf
    with pytest.raises(ParameterError):
        SCHEMA.check({"voltage_limit": math.inf})


INVALID = [
    ({"ntsm_p": 4}, "odd"),
    ({"ntsm_q": 4, "ntsm_p": 5}, "odd"),
    ({"ntsm_p": 3, "ntsm_q": 3}, "q < p"),
    ({"ntsm_p": 3, "ntsm_q": 5}, "q < p"),
    ({"ntsm_p": 7, "ntsm_q": 3}, "2q"),
    ({"ntsm_p": 5.5}, "integer"),
    ({"ntsm_p": 0}, "ntsm_p"),
    ({"r": math.nan}, "finite"),
    ({"b0": math.nan}, "finite"),
    ({"beta2": math.inf}, "finite"),
    ({"b0": 0.0}, "b0"),
    ({"b0": -1.7}, "b0"),
    ({"omega_o": 0.0}, "omega_o"),
    ({"omega_o": -15.0}, "omega_o"),
    ({"omega_c": -1.0}, "omega_c"),
    ({"r": 0.0}, "r"),
    ({"h0": -1e-3}, "h0"),
    ({"delta": 0.0}, "delta"),
    ({"beta1": 0.0}, "beta1"),
    ({"beta3": -8000.0}, "beta3"),
    ({"alpha1": 0.0}, "alpha1"),
    ({"alpha2": 2.5}, "alpha2"),
    ({"kp": -25.0}, "kp"),
    ({"ntsm_beta": 0.0}, "ntsm_beta"),
    ({"ntsm_k": -1.0}, "ntsm_k"),
    ({"ntsm_phi": -0.1}, "ntsm_phi"),
    ({"voltage_limit": 0.0}, "voltage_limit"),
    ({"voltage_limit": -math.inf}, "voltage_limit"),
    ({"voltage_limit": math.nan}, "voltage_limit"),
    ({"feedback_timeout": 0.0}, "feedback_timeout"),
    ({"sample_time": 1.0}, "sample_time"),
    ({"law": "pid"}, "law"),
    ({"eso": "kalman"}, "eso"),
    ({"model_units": "furlongs"}, "model_units"),
    ({"reference_mode": "sine"}, "reference_mode"),
    ({"reference_mode": "ramp", "reference_rate": 0.0}, "reference_rate"),
    ({"r": "fast"}, "number"),
    ({"kp": True}, "number"),
    ({"law": 1}, "string"),
]


@pytest.mark.parametrize(("bad", "reason"), INVALID, ids=[str(b) for b, _ in INVALID])
def test_invalid_settings_refused_with_a_reason(bad, reason):
    with pytest.raises(ParameterError, match=reason):
        ControllerConfig(**bad)
    # the path of the node's ParameterGuard: per-value schema check, then the whole set
    with pytest.raises(ParameterError, match=reason):
        ControllerConfig.from_values(SCHEMA.merged(SCHEMA.defaults(), bad))


def test_integers_given_as_floats_are_converted():
    c = ControllerConfig(ntsm_p=7.0, ntsm_q=5.0, r=16)
    assert isinstance(c.ntsm_p, int) and isinstance(c.r, float)
