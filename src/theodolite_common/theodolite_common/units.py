"""Angle units. Interfaces are SI; the model and the laws work in ``model_units``
(../shared/paper/model.md "Units"): ``paper`` = degrees, ``si`` = radians."""

import math

MODEL_UNITS = ("paper", "si")
DEG_PER_RAD = 180.0 / math.pi


def model_per_rad(model_units: str) -> float:
    """How many model angle units make one radian."""
    if model_units == "paper":
        return DEG_PER_RAD
    if model_units == "si":
        return 1.0
    raise ValueError(f"model_units must be one of {MODEL_UNITS}, got {model_units!r}")


#: rad: the largest angle a node takes from a topic or a parameter (159 155 turns).
#: The laws square angle errors in model units: from about 1e150 rad on that
#: overflows, and a state gone inf or NaN stays so; 1e6 rad was run through both laws
#: in both units from rest with every state finite.
ANGLE_LIMIT = 1e6
