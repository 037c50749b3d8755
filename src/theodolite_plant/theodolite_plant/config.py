"""Plant configuration: Table 1 of the paper as one schema and a frozen dataclass.

The schema is the single declaration of every plant parameter (name, default,
description, unit, range); the plant node declares its ROS parameters from it,
:class:`PlantConfig` takes its fields and defaults from it, and
:func:`PlantConfig.from_values` validates a whole set with the same rules.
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
from theodolite_common.units import MODEL_UNITS, model_per_rad

FRICTION_MODELS = ("stick", "slide")
SAMPLE_TIME = 0.001  # s, the loop's 1 kHz (model.md "Units")

_M = "model angle unit (deg in paper units, rad in si)"

SCHEMA = Schema(
    [
        ParamSpec(
            "model_units", "paper", "angle unit of the model equations", "", choices=MODEL_UNITS
        ),
        ParamSpec(
            "friction",
            "stick",
            "friction model: stick (Karnopp stiction) or slide "
            "(Stribeck curve with sgn(0)=0, no stick test)",
            "",
            choices=FRICTION_MODELS,
        ),
        ParamSpec("U0", 9.0, "driver voltage limit |u| <= U0", "V", lo=0.0, lo_open=True),
        ParamSpec("ra", 2.76, "armature resistance", "ohm", lo=0.0, lo_open=True),
        ParamSpec("kT", 1.2, "torque coefficient", "N*m/A", lo=0.0, lo_open=True),
        ParamSpec("kv", 0.2, "viscous friction coefficient", "N*m*s/rad", lo=0.0),
        ParamSpec("ke", 0.7, "back-EMF coefficient", "V*s/rad", lo=0.0),
        ParamSpec("J", 0.2, "total inertia", "kg*m^2", lo=0.0, lo_open=True),
        ParamSpec("fc", 2.0, "Coulomb friction torque", "N*m", lo=0.0),
        ParamSpec("fs", 2.6, "stiction (breakaway) torque, >= fc", "N*m", lo=0.0),
        ParamSpec("omega_s", 0.06, "Stribeck velocity", f"{_M}/s", lo=0.0, lo_open=True),
        ParamSpec("ripple_amplitude", 0.154, "cogging/ripple torque amplitude A", "N*m", lo=0.0),
        ParamSpec(
            "ripple_teeth",
            79,
            "tooth-slot number N (ripple periods per revolution)",
            "",
            lo=0,
            hi=100000,
            integer=True,
        ),
        ParamSpec("ripple_phase", 0.0, "ripple phase", "rad"),
        ParamSpec("load_torque", 0.0, "constant load torque", "N*m"),
        ParamSpec("load_step_time", 0.0, "time of the load step", "s", lo=0.0),
        ParamSpec("load_step_torque", 0.0, "load torque added from load_step_time on", "N*m"),
        ParamSpec("load_sine_amplitude", 0.0, "amplitude of a sinusoidal load", "N*m", lo=0.0),
        ParamSpec("load_sine_frequency", 0.0, "frequency of the sinusoidal load", "Hz", lo=0.0),
        ParamSpec("load_sine_phase", 0.0, "phase of the sinusoidal load", "rad"),
        # The count is chosen per friction model by measurement (test_model.py): stick
        # and frictionless runs converge at 4th order (halving 4 -> 8 changes a 5 s
        # closed loop by 1e-14 rad), slide's sgn(0) = 0 at every breakaway makes its error
        # first order, and 16 is the smallest count that keeps it under 1e-6 rad.
        ParamSpec(
            "substeps",
            4,
            "RK4 integration sub-steps per 1 ms sample with stick friction",
            "",
            lo=1,
            hi=1000,
            integer=True,
        ),
        ParamSpec(
            "substeps_slide",
            16,
            "RK4 integration sub-steps per 1 ms sample with slide friction",
            "",
            lo=1,
            hi=1000,
            integer=True,
        ),
        ParamSpec(
            "encoder_cpr",
            2**23,
            "encoder counts per revolution (0 = ideal)",
            "",
            lo=0,
            hi=2**40,
            integer=True,
        ),
        ParamSpec(
            "encoder_noise", 0.0, "standard deviation of Gaussian angle noise", "rad", lo=0.0
        ),
        ParamSpec(
            "noise_seed", 0, "seed of the encoder noise generator", "", lo=0, hi=2**62, integer=True
        ),
    ]
)

#: Entries of the flat coefficient array the JIT-compiled model reads, in order: the
#: parameter of that name, or the derived ``a``, ``b``, ``rad_per_model``, ``stick``
#: (1.0 for stick friction), ``load_sine_omega`` (rad/s) and ``effective_substeps``.
COEFF_FIELDS = ("a", "b", "J", "kT", "ra", "ke", "kv", "fc", "fs", "omega_s",
                "ripple_amplitude", "ripple_teeth", "ripple_phase", "rad_per_model", "U0",
                "stick", "load_torque", "load_step_time", "load_step_torque",
                "load_sine_amplitude", "load_sine_omega", "load_sine_phase",
                "effective_substeps", "sample_time")  # fmt: skip
(P_A, P_B, P_J, P_KT, P_RA, P_KE, P_KV, P_FC, P_FS, P_WS, P_RIPA, P_RIPN, P_RIPPHI,
 P_RAD, P_U0, P_STICK, P_L0, P_LSTEP_T, P_LSTEP, P_LSIN_A, P_LSIN_W, P_LSIN_PHI,
 P_SUBSTEPS, P_H) = range(len(COEFF_FIELDS))  # fmt: skip
N_COEFFS = len(COEFF_FIELDS)


@config_dataclass(SCHEMA)
class PlantConfig(SchemaConfig):
    """Every plant parameter, one field per :data:`SCHEMA` entry with its default
    (Table 1 of the paper, model.md), and the sample time, which is no parameter."""

    sample_time: float = SAMPLE_TIME

    def __post_init__(self):
        self.check_schema()
        if self.fs < self.fc:
            raise ParameterError(f"fs ({self.fs:g} N*m) must be >= fc ({self.fc:g} N*m)")
        if not (math.isfinite(self.sample_time) and self.sample_time > 0):
            raise ParameterError(f"sample_time must be > 0, got {self.sample_time}")
        # values in range can still make the model's coefficients overflow or divide
        # by zero (ra*J underflowing, ...): refuse them here, not in the 1 kHz loop
        try:
            with np.errstate(all="raise"):
                c = self.coeffs()
        except (OverflowError, ZeroDivisionError, FloatingPointError) as err:
            raise ParameterError(f"these plant parameters give no usable model: {err}") from None
        if not np.all(np.isfinite(c)):
            raise ParameterError("these plant parameters make a model coefficient overflow")

    @property
    def a(self) -> float:
        """Velocity coefficient of dx2/dt = a*x2 + b*u - T/J (1/s)."""
        return -(self.ke * self.kT / (self.ra * self.J) + self.kv / self.J)

    @property
    def b(self) -> float:
        """Voltage gain of dx2/dt (model angle unit per s^2 per V)."""
        return self.kT / (self.ra * self.J)

    @property
    def model_per_rad(self) -> float:
        return model_per_rad(self.model_units)

    @property
    def effective_substeps(self) -> int:
        """The sub-step count in force for this friction model."""
        return self.substeps_slide if self.friction == "slide" else self.substeps

    @property
    def encoder_resolution(self) -> float:
        """One encoder count in rad (0 for an ideal encoder)."""
        return 0.0 if self.encoder_cpr == 0 else 2.0 * math.pi / self.encoder_cpr

    @property
    def rad_per_model(self) -> float:
        return 1.0 / self.model_per_rad

    @property
    def stick(self) -> float:
        """1.0 for the stiction model, 0.0 for slide (the kernel's flag)."""
        return 1.0 if self.friction == "stick" else 0.0

    @property
    def load_sine_omega(self) -> float:
        """Angular frequency of the sinusoidal load (rad/s)."""
        return 2.0 * math.pi * self.load_sine_frequency

    def coeffs(self) -> np.ndarray:
        """The flat coefficient array of the JIT-compiled model, in COEFF_FIELDS order."""
        return np.array([getattr(self, name) for name in COEFF_FIELDS], dtype=np.float64)
