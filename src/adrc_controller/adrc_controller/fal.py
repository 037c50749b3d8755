"""fal, the nonlinear gain function of ADRC (paper eq. 12), and sig."""

import math

from numba import njit


@njit(cache=True)
def fal(e, alpha, delta):
    """fal(e, a, d) = e / d^(1-a) for |e| <= d, else |e|^a sgn(e).

    Linear with gain d^(a-1) inside +-d (which avoids the infinite slope of |e|^a at
    0 for a < 1), continuous at |e| = d.
    """
    if abs(e) <= delta:
        return e / delta ** (1.0 - alpha)
    return math.copysign(abs(e) ** alpha, e)


@njit(cache=True)
def sig(x, gamma):
    """sig(x, g) = |x|^g sgn(x), finite for every real x and g > 0 (sig(0) = 0)."""
    if x == 0.0:
        return 0.0
    return math.copysign(abs(x) ** gamma, x)


@njit(cache=True)
def sat(x, width):
    """sgn(x) softened to x/width inside +-width (boundary layer); width 0 is sgn."""
    if width > 0.0:
        y = x / width
        return min(max(y, -1.0), 1.0)
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0
