"""Nonlinear state error feedback (paper eqs. 17-18).

The block is its JIT-compiled law, :func:`nlsef_law`; its settings (``kp``, ``kd``,
``omega_c``, ``alpha1``, ``alpha2``, ``delta``, ``b0``) are
:class:`~adrc_controller.config.ControllerConfig` fields, checked there, and
:func:`~adrc_controller.controller.controller_step` runs it.
"""

from __future__ import annotations

from numba import njit

from .fal import fal


@njit(cache=True)
def nlsef_u0(e1, e2, kp, kd, alpha1, alpha2, delta):
    """u0 = kp fal(e1, a1, d) + kd fal(e2, a2, d), e1 = v1 - z1, e2 = v2 - z2."""
    return kp * fal(e1, alpha1, delta) + kd * fal(e2, alpha2, delta)


@njit(cache=True)
def nlsef_law(v1, v2, z1, z2, z3, kp, kd, alpha1, alpha2, delta, b0):
    """Voltage before the limit, (u0 - z3)/b0, and u0."""
    u0 = nlsef_u0(v1 - z1, v2 - z2, kp, kd, alpha1, alpha2, delta)
    return (u0 - z3) / b0, u0


def bandwidth_gains(omega_c: float) -> tuple[float, float]:
    """kp = wc^2, kd = 2 wc (model.md: the paper prints them swapped)."""
    return omega_c**2, 2.0 * omega_c
