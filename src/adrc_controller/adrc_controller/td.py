"""Tracking differentiator (paper eq. 8): a time-optimal, bounded-acceleration
profile v1 of the command v, with its velocity v2 and acceleration fh."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .fhan import fhan


@njit(cache=True)
def td_update(v1, v2, v, r, h0, h):
    """One TD sample: returns (v1, v2, fh) with fh = fhan(v1 - v, v2, r, h0)."""
    fh = fhan(v1 - v, v2, r, h0)
    return v1 + h * v2, v2 + h * fh, fh


@dataclass(frozen=True)
class TDConfig:
    r: float = 16.0
    h0: float = 0.001
    h: float = 0.001

    def __post_init__(self):
        for name in ("r", "h0", "h"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"TD {name} must be finite and > 0, got {value}")


class TD:
    """TD on a batch of ``n`` commands (arrays), or on one (n = 1)."""

    def __init__(self, config: TDConfig | None = None, n: int = 1):
        self.config = config or TDConfig()
        self.v1, self.v2, self.fh = np.zeros(n), np.zeros(n), np.zeros(n)

    def reset(self, v1=0.0, v2=0.0):
        self.v1[:], self.v2[:], self.fh[:] = v1, v2, 0.0

    def update(self, v):
        c = self.config
        v = np.broadcast_to(np.asarray(v, dtype=float), self.v1.shape)
        for i in range(self.v1.size):
            self.v1[i], self.v2[i], self.fh[i] = td_update(
                self.v1[i], self.v2[i], v[i], c.r, c.h0, c.h
            )
        return self.v1, self.v2, self.fh
