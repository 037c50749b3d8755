"""fhan: Han's branch-free form (the one the TD uses) equals his older piecewise form.

The two compute the same function in different scalings (the branch-free form works
on ``a`` and ``d`` multiplied by h0), so they agree to rounding only: the tolerance
is 1e-12·r (measured: about 2e-14·r). Both are continuous at the zone edges |y| = d
and |a| = d, which is what makes rounding-level agreement possible right on them.
"""

import math

import numpy as np
import pytest
from numba import njit

from adrc_controller.fhan import fhan, fhan_piecewise

piecewise = njit(cache=False)(fhan_piecewise)
CASES = [(16.0, 1e-3), (0.2, 1e-3), (1000.0, 1e-2), (1.0, 1.0), (5.0, 0.05)]


@njit(cache=False)
def _max_difference(x1s, x2s, r, h0):
    worst = 0.0
    for x1 in x1s:
        for x2 in x2s:
            worst = max(worst, abs(fhan(x1, x2, r, h0) - piecewise(x1, x2, r, h0)))
    return worst


def _around(x, n=3):
    """``x`` and its n nearest floats on each side."""
    out = [x]
    lo = hi = x
    for _ in range(n):
        lo, hi = math.nextafter(lo, -math.inf), math.nextafter(hi, math.inf)
        out += [lo, hi]
    return out


@pytest.mark.parametrize(("r", "h0"), CASES)
def test_dense_grid(r, h0):
    d = r * h0 * h0  # the position zone of the branch-free form
    v = r * h0  # the matching velocity scale
    x1s = np.concatenate([np.linspace(-60 * d, 60 * d, 1201), np.linspace(-1e4 * d, 1e4 * d, 801)])
    x2s = np.concatenate([np.linspace(-60 * v, 60 * v, 1201), np.linspace(-300 * v, 300 * v, 301)])
    assert _max_difference(x1s, x2s, r, h0) <= 1e-12 * r


@pytest.mark.parametrize(("r", "h0"), CASES)
def test_edge_cases(r, h0):
    d = r * h0 * h0
    points = [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)]
    # |y| = d with y = x1 + h0*x2, from either coordinate
    for y in _around(d) + _around(-d):
        points += [(y, 0.0), (0.0, y / h0), (y - h0 * 2 * d / h0, 2 * d / h0)]
    # |a| = d inside the linear zone: a = 2*h0*x2 + x1 (scaled); take x1 = 0
    for a in _around(d) + _around(-d):
        points.append((0.0, a / (2.0 * h0)))
    # |a| = d outside it: y > d with a = a0 + sgn(y)(a1 - d)/2 = +-d
    for y in (1.5 * d, 10 * d, 1e3 * d):
        a1 = math.sqrt(d * (d + 8.0 * y))
        for sign in (1.0, -1.0):
            a0 = sign * d - (a1 - d) / 2.0
            for a0x in _around(a0):
                points += [(y - a0x, a0x / h0), (-(y - a0x), -a0x / h0)]
    for x1, x2 in points:
        a, b = fhan(x1, x2, r, h0), piecewise(x1, x2, r, h0)
        assert abs(a - b) <= 1e-12 * r, (x1, x2, a, b)


@pytest.mark.parametrize(("r", "h0"), CASES)
def test_bounded_by_r_and_zero_at_the_origin(r, h0):
    assert fhan(0.0, 0.0, r, h0) == 0.0
    rng = np.random.default_rng(0)
    for x1, x2 in rng.normal(size=(2000, 2)) * np.array([100 * r * h0 * h0, 100 * r * h0]):
        f = fhan(x1, x2, r, h0)
        assert abs(f) <= r * (1 + 1e-12)
        assert fhan(-x1, -x2, r, h0) == pytest.approx(-f, abs=1e-12 * r)  # odd
