"""Controller configuration: one schema for every gain (name, default, description,
unit, range), the frozen dataclass made from it and validated as a whole, and the flat
gain array the JIT-compiled step reads. Defaults are the paper's conventional ADRC
(model.md S4); :data:`SCHEMA` is the only place they are written.
"""

from __future__ import annotations

import math

import numpy as np

from theodolite_common.schema import (
    ParameterError,
    ParamSpec,
    Schema,
    SchemaConfig,
    config_dataclass,
)
from theodolite_common.units import ANGLE_LIMIT, MODEL_UNITS, model_per_rad

from . import eso, excitation, nlsef, ntsm

LAWS = ("nlsef", "ntsm")
REFERENCE_MODES = ("topic", "step", "ramp", "identify")

_A = "model angle unit (deg in paper units, rad in si)"

SCHEMA = Schema(
    [
        ParamSpec("model_units", "paper", "angle unit the gains act on", "", choices=MODEL_UNITS),
        ParamSpec(
            "law", "nlsef", "control law: nlsef (ADRC) or ntsm (sliding mode)", "", choices=LAWS
        ),
        ParamSpec(
            "eso",
            "nonlinear",
            "ESO: nonlinear (fal, beta1..3) or linear (omega_o)",
            "",
            choices=eso.ESO_KINDS,
        ),
        ParamSpec(
            "r",
            16.0,
            "TD speed factor (max profile acceleration)",
            f"{_A}/s^2",
            lo=0.0,
            lo_open=True,
        ),
        ParamSpec("h0", 0.001, "TD filter factor", "s", lo=0.0, lo_open=True),
        ParamSpec("beta1", 40.0, "nonlinear ESO gain beta1", "1/s", lo=0.0, lo_open=True),
        ParamSpec(
            "beta2", 1000.0, "nonlinear ESO gain beta2", "1/s^2 (on fal)", lo=0.0, lo_open=True
        ),
        ParamSpec(
            "beta3", 8000.0, "nonlinear ESO gain beta3", "1/s^3 (on fal)", lo=0.0, lo_open=True
        ),
        ParamSpec(
            "omega_o",
            15.0,
            "linear ESO bandwidth omega0 (beta = 3w, 3w^2, w^3)",
            "rad/s",
            lo=0.0,
            lo_open=True,
        ),
        ParamSpec(
            "eso_substeps",
            1,
            "Euler steps of the ESO per sample, y and u held (1: model.md's discrete ESO; "
            "many: its exact zero-order-hold solution)",
            "",
            lo=1,
            hi=1000,
            integer=True,
        ),
        ParamSpec("kp", 25.0, "NLSEF proportional gain (unused if omega_c > 0)", "1/s^2", lo=0.0),
        ParamSpec("kd", 10.0, "NLSEF derivative gain (unused if omega_c > 0)", "1/s", lo=0.0),
        ParamSpec(
            "omega_c", 0.0, "NLSEF bandwidth: kp = wc^2, kd = 2wc; 0 uses kp, kd", "rad/s", lo=0.0
        ),
        ParamSpec(
            "alpha1", 0.75, "fal exponent on the angle error", "", lo=0.0, hi=2.0, lo_open=True
        ),
        ParamSpec(
            "alpha2", 1.25, "fal exponent on the rate error", "", lo=0.0, hi=2.0, lo_open=True
        ),
        ParamSpec("delta", 0.2, "fal linear zone half-width", _A, lo=0.0, lo_open=True),
        ParamSpec("b0", 1.7, "control gain estimate b0", f"{_A}/s^2/V", lo=0.0, lo_open=True),
        ParamSpec("ntsm_beta", 5.0, "NTSM surface gain beta", "", lo=0.0, lo_open=True),
        ParamSpec(
            "ntsm_p",
            5,
            "NTSM exponent numerator p (odd, q < p < 2q)",
            "",
            lo=1,
            hi=99,
            integer=True,
        ),
        ParamSpec("ntsm_q", 3, "NTSM exponent denominator q (odd)", "", lo=1, hi=99, integer=True),
        ParamSpec("ntsm_k", 10.0, "NTSM proportional reaching gain k", "1/s^2", lo=0.0),
        ParamSpec("ntsm_lg", 0.78, "NTSM disturbance bound lg", f"{_A}/s^2", lo=0.0),
        ParamSpec("ntsm_eta", 0.2, "NTSM switching margin eta", f"{_A}/s^2", lo=0.0),
        ParamSpec("ntsm_phi", 0.0, "NTSM boundary layer width (0 = pure sign)", _A, lo=0.0),
        ParamSpec(
            "voltage_limit", 9.0, "output limit |u| <= voltage_limit", "V", lo=0.0, lo_open=True
        ),
        # read-only: the period is the plant's, fixed when the node starts (the timer and
        # the discrete gains are built on it)
        ParamSpec(
            "sample_time",
            0.001,
            "control period T (the plant's sample time)",
            "s",
            lo=1e-4,
            hi=0.1,
            read_only=True,
        ),
        ParamSpec(
            "feedback_timeout",
            0.02,
            "encoder age beyond which the output is 0 V (and at least two sample_time)",
            "s",
            # from two periods (one late sample is no outage) to what a servo may run
            # blind at full voltage; a bigger value would switch the watchdog off
            lo=0.002,
            hi=2.0,
        ),
        ParamSpec(
            "reference_mode",
            "topic",
            "reference source: topic, or a step/ramp/identify profile evaluated on the "
            "controller clock from the episode start (~/reset or a new encoder episode "
            "number); identify is the plant identification experiment (theodolite-identify)",
            "",
            choices=REFERENCE_MODES,
        ),
        ParamSpec(
            "reference_target",
            0.0,
            "profile target angle",
            "rad",
            lo=-ANGLE_LIMIT,
            hi=ANGLE_LIMIT,
        ),
        ParamSpec(
            "reference_rate", 0.0, "ramp rate towards the target (ramp mode)", "rad/s", lo=0.0
        ),
        ParamSpec(
            "reference_scale",
            1.0,
            "time scale of the identification experiment (identify mode): its segments "
            "last this many times their nominal durations (32.5 s at 1)",
            "",
            lo=0.1,
            hi=10.0,
        ),
        *excitation.SPECS,
    ]
)

#: Entries of the flat gain array the JIT-compiled step reads, in order: the setting
#: of that name in force (``beta1..3``, ``kp``, ``kd`` as the ESO kind and omega_c
#: make them), ``law`` as its LAW_CODE, ``linear`` 1.0 for the linear ESO, and
#: ``model_per_rad`` of ``model_units``.
GAIN_FIELDS = ("law", "linear", "eso_substeps", "r", "h0", "beta1", "beta2", "beta3", "kp", "kd",
               "alpha1", "alpha2", "delta", "b0", "ntsm_beta", "ntsm_p", "ntsm_q",
               "ntsm_k", "ntsm_lg", "ntsm_eta", "ntsm_phi", "voltage_limit",
               "sample_time", "model_per_rad")  # fmt: skip
(G_LAW, G_LINEAR, G_ESN, G_R, G_H0, G_B1, G_B2, G_B3, G_KP, G_KD, G_A1, G_A2, G_DELTA, G_B0,
 G_NB, G_P, G_Q, G_K, G_LG, G_ETA, G_PHI, G_UMAX, G_H, G_MPR) = range(len(GAIN_FIELDS))  # fmt: skip
N_GAINS = len(GAIN_FIELDS)
LAW_CODE = {name: i for i, name in enumerate(LAWS)}


@config_dataclass(SCHEMA)
class ControllerConfig(SchemaConfig):
    """Every controller setting, one field per :data:`SCHEMA` parameter (its default
    included), checked as a whole when made."""

    def __post_init__(self):
        # +inf is allowed in the core (unlimited sweeps), not through ROS
        unlimited = math.isinf(self.voltage_limit) and self.voltage_limit > 0
        self.check_schema(skip=("voltage_limit",) if unlimited else ())
        try:
            ntsm.check_exponents(self.ntsm_p, self.ntsm_q)
        except ValueError as err:
            raise ParameterError(str(err)) from None
        if self.feedback_timeout < 2 * self.sample_time:
            raise ParameterError(
                f"feedback_timeout ({self.feedback_timeout:g} s) must be at least two "
                f"sample_time ({2 * self.sample_time:g} s)"
            )
        if self.reference_mode == "ramp" and self.reference_rate <= 0:
            raise ParameterError("reference_rate must be > 0 in ramp mode")
        excitation.check(self)
        # each value may be finite and in range and the gains they make still not:
        # omega_c**2 overflows, r*h0^2 (fhan's d) underflows to 0
        try:
            g = self.gains()
        except (OverflowError, ZeroDivisionError) as err:
            raise ParameterError(f"these settings give no usable gains: {err}") from None
        if not np.all(np.isfinite(g[np.arange(N_GAINS) != G_UMAX])):
            raise ParameterError("these settings make a gain overflow (too large)")
        if not self.r * self.h0 * self.h0 > 0.0:
            raise ParameterError(f"r*h0^2 = {self.r * self.h0**2:g} underflows: TD unusable")

    @property
    def beta(self) -> tuple[float, float, float]:
        """ESO gains in force: beta1..3, or from omega_o for the linear ESO."""
        if self.eso == "linear":
            return eso.bandwidth_gains(self.omega_o)
        return self.beta1, self.beta2, self.beta3

    @property
    def kp_kd(self) -> tuple[float, float]:
        if self.omega_c > 0:
            return nlsef.bandwidth_gains(self.omega_c)
        return self.kp, self.kd

    def observer_stable(self) -> bool:
        """Routh-Hurwitz on the ESO's (small-signal) gains (model.md "Tuning")."""
        return eso.hurwitz_stable(self.beta, self.delta, self.eso)

    def gains(self) -> np.ndarray:
        """The flat gain array of the JIT-compiled step, in :data:`GAIN_FIELDS` order."""
        (b1, b2, b3), (kp, kd) = self.beta, self.kp_kd
        in_force = {
            "law": LAW_CODE[self.law],
            "linear": 1.0 if self.eso == "linear" else 0.0,
            "beta1": b1,
            "beta2": b2,
            "beta3": b3,
            "kp": kp,
            "kd": kd,
            "model_per_rad": model_per_rad(self.model_units),
        }
        return np.array(
            [in_force[name] if name in in_force else getattr(self, name) for name in GAIN_FIELDS],
            dtype=np.float64,
        )
