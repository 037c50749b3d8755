"""Nonsingular terminal sliding mode law (paper eqs. 20-21, Feng-Yu-Man)."""

from __future__ import annotations

from dataclasses import dataclass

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


@dataclass(frozen=True)
class NTSMConfig:
    beta: float = 5.0
    p: int = 5
    q: int = 3
    k: float = 10.0
    lg: float = 0.78
    eta: float = 0.2
    phi: float = 0.0
    b0: float = 1.7

    def __post_init__(self):
        check_exponents(self.p, self.q)
        for name in ("beta", "k", "lg", "eta", "phi", "b0"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0 or (value == 0 and name in ("beta", "b0")):
                raise ValueError(f"NTSM {name} must be finite and >= 0 (beta, b0 > 0), got {value}")


class NTSM:
    """Stateless law; ``update`` returns (u before the limit, s) for arrays."""

    def __init__(self, config: NTSMConfig | None = None):
        self.config = config or NTSMConfig()

    def reset(self):
        pass

    def update(self, v1, v2, fh, z1, z2, z3):
        c = self.config
        law = np.vectorize(
            lambda *a: ntsm_law(*a, c.beta, float(c.p), float(c.q), c.k, c.lg, c.eta, c.phi, c.b0)
        )
        return law(v1, v2, fh, z1, z2, z3)
