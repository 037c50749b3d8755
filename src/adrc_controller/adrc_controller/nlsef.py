"""Nonlinear state error feedback (paper eqs. 17-18)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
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


@dataclass(frozen=True)
class NLSEFConfig:
    kp: float = 25.0
    kd: float = 10.0
    alpha1: float = 0.75
    alpha2: float = 1.25
    delta: float = 0.2
    b0: float = 1.7

    def __post_init__(self):
        for name in ("kp", "kd", "alpha1", "alpha2", "delta", "b0"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0 or (value == 0 and name in ("delta", "b0")):
                raise ValueError(f"NLSEF {name} must be finite and > 0, got {value}")


class NLSEF:
    """Stateless law; ``update`` returns (u before the limit, u0) for arrays."""

    def __init__(self, config: NLSEFConfig | None = None):
        self.config = config or NLSEFConfig()

    def reset(self):
        pass

    def update(self, v1, v2, z1, z2, z3):
        c = self.config
        law = np.vectorize(lambda *a: nlsef_law(*a, c.kp, c.kd, c.alpha1, c.alpha2, c.delta, c.b0))
        return law(v1, v2, z1, z2, z3)
