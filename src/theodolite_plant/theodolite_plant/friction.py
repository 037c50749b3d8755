"""Friction and the other torques acting on the shaft (paper eqs. 5-6).

Each function takes the flat coefficient array of :meth:`PlantConfig.coeffs`; they are
JIT-compiled so that the batch simulator inlines them in its inner loop.
"""

import math

from numba import njit

from .config import (
    P_FC,
    P_FS,
    P_KT,
    P_L0,
    P_LSIN_A,
    P_LSIN_PHI,
    P_LSIN_W,
    P_LSTEP,
    P_LSTEP_T,
    P_RA,
    P_RAD,
    P_RIPA,
    P_RIPN,
    P_RIPPHI,
    P_WS,
)


@njit(cache=True)
def stribeck_magnitude(w, c):
    """|Tf| while sliding at velocity ``w`` (model units/s): fc + (fs - fc)exp(-(w/ws)^2)."""
    r = w / c[P_WS]
    return c[P_FC] + (c[P_FS] - c[P_FC]) * math.exp(-r * r)


@njit(cache=True)
def ripple_torque(x1, c):
    """Cogging ripple locked to the physical angle: A sin(N theta_rad + phi)."""
    return c[P_RIPA] * math.sin(c[P_RIPN] * (x1 * c[P_RAD]) + c[P_RIPPHI])


@njit(cache=True)
def load_torque(t, c):
    """Load: constant + step at load_step_time + sinusoid."""
    tl = c[P_L0] + c[P_LSIN_A] * math.sin(c[P_LSIN_W] * t + c[P_LSIN_PHI])
    if t >= c[P_LSTEP_T]:
        tl += c[P_LSTEP]
    return tl


@njit(cache=True)
def drive_torque_at_rest(x1, u, t, c):
    """Everything but friction at w = 0: kT*u/ra - Tw - Tl (the stick test's torque)."""
    return c[P_KT] * u / c[P_RA] - ripple_torque(x1, c) - load_torque(t, c)
