"""Extended state observer (paper eqs. 15 and 19).

z1 -> the angle, z2 -> its rate, z3 -> the total disturbance f. ``u`` is the voltage
actually applied during the last sample (after the limit).

The block is its JIT-compiled sample, :func:`eso_update`, and the gain and stability
helpers below; its settings (``eso``, ``beta1..3``, ``omega_o``, ``delta``, ``b0``) are
:class:`~adrc_controller.config.ControllerConfig` fields, checked there, and
:func:`~adrc_controller.controller.controller_step` runs it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .fal import fal

ESO_KINDS = ("nonlinear", "linear")


@njit(cache=True)
def eso_update(z1, z2, z3, y, u, b1, b2, b3, delta, b0, h, linear, substeps=1):
    """One ESO sample from measurement ``y``; returns (z1, z2, z3).

    ``substeps`` Euler steps of h / substeps with ``y`` and ``u`` held: 1 is the
    paper's discrete observer (model.md), many approach the exact solution of its
    differential equations over the sample (zero-order hold)."""
    hs = h / substeps
    for _ in range(substeps):
        e = z1 - y
        if linear:
            g2, g3 = e, e
        else:
            g2, g3 = fal(e, 0.5, delta), fal(e, 0.25, delta)
        z1, z2, z3 = (
            z1 + hs * (z2 - b1 * e),
            z2 + hs * (z3 - b2 * g2 + b0 * u),
            z3 + hs * (-b3 * g3),
        )
    return z1, z2, z3


def bandwidth_gains(omega0: float) -> tuple[float, float, float]:
    """beta1..3 that put all three observer poles at -omega0: 3w, 3w^2, w^3."""
    return 3.0 * omega0, 3.0 * omega0**2, omega0**3


def small_signal_gains(beta, delta: float, kind: str) -> tuple[float, float, float]:
    """The linear gains the ESO acts with near e = 0 (fal(e, a, d) ~ e d^(a-1))."""
    b1, b2, b3 = beta
    if kind == "linear":
        return b1, b2, b3
    return b1, b2 * delta ** (0.5 - 1.0), b3 * delta ** (0.25 - 1.0)


def hurwitz_stable(beta, delta: float = 0.2, kind: str = "linear") -> bool:
    """Routh-Hurwitz for s^3 + b1 s^2 + b2 s + b3: all b > 0 and b1*b2 > b3."""
    b1, b2, b3 = small_signal_gains(beta, delta, kind)
    return b1 > 0 and b2 > 0 and b3 > 0 and b1 * b2 > b3


def discrete_matrix(beta, h: float) -> np.ndarray:
    """The linear ESO's error dynamics matrix per sample (its poles are eigenvalues)."""
    b1, b2, b3 = beta
    return np.eye(3) + h * np.array([[-b1, 1.0, 0.0], [-b2, 0.0, 1.0], [-b3, 0.0, 0.0]])
