"""fhan, Han's discrete time-optimal synthesis function (paper eq. 9)."""

import math

import numpy as np
from numba import njit


@njit(cache=True)
def fhan(x1, x2, r, h0):
    """Branch-free fhan (model.md): the acceleration, bounded by r, that brings
    (x1, x2) to the origin in minimum time for a double integrator sampled at h0."""
    d = r * h0 * h0
    a0 = h0 * x2
    y = x1 + a0
    a1 = math.sqrt(d * (d + 8.0 * abs(y)))
    a2 = a0 + np.sign(y) * (a1 - d) / 2.0
    sy = (np.sign(y + d) - np.sign(y - d)) / 2.0
    a = (a0 + y - a2) * sy + a2
    sa = (np.sign(a + d) - np.sign(a - d)) / 2.0
    return -r * (a / d - np.sign(a)) * sa - r * np.sign(a)


def fhan_piecewise(x1, x2, r, h0):
    """Han's older piecewise form of fhan; the same function (kept to test fhan)."""
    d = r * h0
    d0 = h0 * d
    y = x1 + h0 * x2
    a0 = math.sqrt(d * d + 8.0 * r * abs(y))
    a = x2 + (a0 - d) / 2.0 * math.copysign(1.0, y) if abs(y) > d0 else x2 + y / h0
    return -r * math.copysign(1.0, a) if abs(a) > d else -r * a / d
