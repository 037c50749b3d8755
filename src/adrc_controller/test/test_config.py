"""ControllerConfig: one schema, whole-set validation, the flat gain array."""

import dataclasses
import math

import pytest

from adrc_controller import config as cfgmod
from adrc_controller.config import SCHEMA, ControllerConfig
from theodolite_common.schema import ParameterError, SchemaConfig, config_dataclass


def test_fields_and_defaults_come_from_the_schema():
    fields = dataclasses.fields(ControllerConfig)
    assert [f.name for f in fields] == [spec.name for spec in SCHEMA]
    assert {f.name: f.default for f in fields} == SCHEMA.defaults()
    assert all(f.metadata["spec"] is SCHEMA.specs[f.name] for f in fields)
    ControllerConfig.from_values(SCHEMA.defaults())


def test_a_schema_parameter_cannot_be_declared_twice():
    with pytest.raises(TypeError, match="beta1"):

        @config_dataclass(SCHEMA)
        class _Twice(SchemaConfig):
            beta1: float = 41.0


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


def test_gain_array_copies_each_direct_setting_to_its_named_entry():
    c = ControllerConfig(r=17.0, h0=0.002, beta1=41.0, alpha1=0.7, ntsm_p=7, ntsm_q=5)
    g = c.gains()
    direct = [name for name in cfgmod.GAIN_FIELDS if name in SCHEMA and name != "law"]
    assert len(direct) == cfgmod.N_GAINS - 3  # law, linear, model_per_rad are coded
    for name in direct:
        assert g[cfgmod.GAIN_FIELDS.index(name)] == getattr(c, name), name
    named = {cfgmod.G_B1: "beta1", cfgmod.G_NB: "ntsm_beta", cfgmod.G_PHI: "ntsm_phi"}
    named |= {cfgmod.G_UMAX: "voltage_limit", cfgmod.G_H: "sample_time"}
    assert all(cfgmod.GAIN_FIELDS[i] == name for i, name in named.items())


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
    ({"r": -1.0}, "r"),
    ({"r": math.inf}, "finite"),
    ({"sample_time": math.nan}, "finite"),
    ({"kd": math.nan}, "finite"),
    ({"omega_o": math.nan}, "finite"),
    ({"ntsm_lg": math.nan}, "finite"),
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
