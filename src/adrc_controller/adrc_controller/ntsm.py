"""Nonsingular terminal sliding mode law (paper eqs. 20-21, Feng-Yu-Man).

The block is its JIT-compiled law, :func:`ntsm_law`, and :func:`check_exponents`; its
settings (``ntsm_*``, ``b0``) are :class:`~adrc_controller.config.ControllerConfig`
fields, checked there, and :func:`~adrc_controller.controller.controller_step` runs it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .fal import sat, sig


@njit(cache=True)
def ntsm_law(v1, v2, fh, z1, z2, z3, beta, p, q, k, lg, eta, phi, b0):
    """Voltage before the limit and the sliding variable s.

    s = e1 + sig(e2, p/q)/beta with e1 = z1 - v1, e2 = z2 - v2;
    u = (fh - z3 - beta (q/p) sig(e2, 2 - p/q) - (lg + eta) sat(s/phi) - k s) / b0.
    """
    e1 = z1 - v1
    e2 = z2 - v2
    s = e1 + sig(e2, p / q) / beta
    u = (fh - z3 - beta * (q / p) * sig(e2, 2.0 - p / q) - (lg + eta) * sat(s, phi) - k * s) / b0
    return u, s


def check_exponents(p, q):
    """p, q positive odd integers with q < p < 2q, or ValueError saying which fails."""
    for name, v in (("p", p), ("q", q)):
        if not (np.isfinite(v) and float(v).is_integer() and v > 0 and int(v) % 2 == 1):
            raise ValueError(f"NTSM {name} must be a positive odd integer, got {v}")
    if not q < p < 2 * q:
        raise ValueError(f"NTSM exponents need q < p < 2q, got p={p:g}, q={q:g}")
