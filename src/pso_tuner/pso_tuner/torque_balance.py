"""The torque balance of a sliding shaft as linear regressions, from the angle alone.

Over a window of 2M sample intervals in which the shaft slides one way, weight the
balance (model.md "Plant", with the voltage held over each interval)

    J*dw/dt = (kT/ra)*u - D*w - sgn*(fc + (fs - fc)*exp(-(w/ws)^2)) - A*sin(N*theta + phi) - Tl,

D = kv + kT*ke/ra, by a triangle phi(t) rising from 0 to 1 over the first M intervals
and back to 0 over the last M, and integrate. Because phi vanishes at both ends, the
inertia term integrates by parts to angles only,

    J * (theta_b - 2*theta_p + theta_a) / (M*h)    (a, p, b: start, peak, end),

so no velocity or acceleration is differentiated out of the encoder and nothing is
smoothed into it (a modulating-function estimate, Shinbrot's method). The voltage
term is exact for a held voltage (phi's mean over each interval times its length),
the damping term is phi's mean times each interval's angle difference, the ripple is
taken at each interval's mid-angle. For a fixed Stribeck speed ws the balance is
linear in (J, D, fc, fs - fc, A*cos(phi), A*sin(phi), Tl). Only the Stribeck term
needs a velocity, inside the exponential: the angle's local linear fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: the regression's unknowns in column order (Stribeck last: it depends on ws)
COLUMNS = ("J", "D", "fc", "a1", "a2", "Tl", "dfs")
STRIBECK_HALF, STRIBECK_ORDER = 5, 1


@dataclass
class Windows:
    """The regression rows of every window: ``A0`` the columns that do not depend on
    ws (n x 6), ``speed`` |w| per interval (n x 2M), ``g`` phi's mean per interval
    times h (2M), ``sign`` the motion sign (n), ``b`` the voltage side (n), ``start``
    each window's first sample, ``x_start``/``x_end`` its first and last angle (model
    units)."""

    A0: np.ndarray
    speed: np.ndarray
    g: np.ndarray
    sign: np.ndarray
    b: np.ndarray
    start: np.ndarray
    x_start: np.ndarray
    x_end: np.ndarray
    M: int

    def __post_init__(self):
        self.slowest = self.speed.min(axis=1) if self.speed.size else np.zeros(len(self.b))

    def __len__(self) -> int:
        return len(self.b)

    def stribeck(self, ws: float) -> np.ndarray:
        # exp(-(w/ws)^2) < 1e-15 beyond 6 ws: only the slow windows need the exponential
        out = np.zeros(len(self.b))
        slow = np.flatnonzero(self.slowest < 6.0 * ws)
        out[slow] = self.sign[slow] * (np.exp(-((self.speed[slow] / ws) ** 2)) @ self.g)
        return out

    def matrix(self, ws: float) -> np.ndarray:
        return np.column_stack([self.A0, self.stribeck(ws)])

    def take(self, rows: np.ndarray) -> Windows:
        return Windows(
            self.A0[rows], self.speed[rows], self.g, self.sign[rows], self.b[rows],
            self.start[rows], self.x_start[rows], self.x_end[rows], self.M,
        )  # fmt: skip


def local_velocity(x: np.ndarray, h: float, half: int = 5, order: int = 1) -> np.ndarray:
    """Velocity from the angle: the slope at the centre of a local polynomial fit of
    ``order`` over 2*half+1 samples (order 3 is exact where the acceleration changes
    linearly, as it does through the Stribeck curve after a breakaway)."""
    k = np.arange(-half, half + 1, dtype=float)
    V = np.vander(k, order + 1, increasing=True)
    weights = np.linalg.pinv(V)[1] / h
    w = np.convolve(x, weights[::-1], mode="same")
    w[:half] = w[half]
    w[-half:] = w[-half - 1]
    return w


def triangle_weights(M: int) -> np.ndarray:
    """phi's mean over each of the 2M intervals (rising then falling)."""
    j = np.arange(2 * M, dtype=float)
    return np.where(j < M, (j + 0.5) / M, (2 * M - j - 0.5) / M)


def windows(
    x: np.ndarray,
    u: np.ndarray,
    h: float,
    M: int,
    sliding: np.ndarray,
    sign: np.ndarray,
    torque_per_volt: float,
    ripple_teeth: int,
    rad_per_model: float,
) -> Windows:
    """Rows for every window of 2M intervals (stride M) over which ``sliding`` holds
    at every sample with one ``sign``. ``x`` the angle (model units) on a uniform grid
    of step ``h``; ``u`` the voltage held from each sample to the next."""
    n = len(x)
    L = 2 * M
    ok = sliding & (sign != 0)
    # a window starting at a is usable if samples a..a+L all slide with one sign
    run = np.zeros(n + 1, dtype=np.int64)
    same = np.concatenate(([False], (sign[1:] == sign[:-1]) & ok[1:] & ok[:-1]))
    for k in range(1, n):  # length of the sliding run of one sign ending at k
        run[k] = run[k - 1] + 1 if same[k] else 0
    ends = np.flatnonzero(run[:n] >= L)
    starts = ends - L
    # a stride of M between windows (overlap half, not more)
    keep, last = [], -(10**9)
    for a in starts:
        if a - last >= M:
            keep.append(a)
            last = a
    starts = np.asarray(keep, dtype=np.int64)
    phi = triangle_weights(M)
    g = phi * h
    idx = starts[:, None] + np.arange(L)[None, :]
    dx = x[idx + 1] - x[idx]
    mid = 0.5 * (x[idx + 1] + x[idx]) * rad_per_model * ripple_teeth
    s = sign[starts].astype(float)
    T = M * h
    cols = [
        (x[starts + L] - 2.0 * x[starts + M] + x[starts]) / T,  # J
        dx @ phi,  # D
        s * g.sum(),  # fc
        np.sin(mid) @ g,  # a1: A*cos(phi) multiplies sin(N theta)
        np.cos(mid) @ g,  # a2: A*sin(phi) multiplies cos(N theta)
        np.full(len(starts), g.sum()),  # Tl
    ]
    w = local_velocity(x, h, STRIBECK_HALF, STRIBECK_ORDER)
    speed = np.abs(0.5 * (w[idx] + w[idx + 1]))
    b = torque_per_volt * (u[idx] @ g)
    return Windows(np.column_stack(cols), speed, g, s, b, starts, x[starts], x[starts + L], M)


def solve(A: np.ndarray, b: np.ndarray, ridge: float = 0.0) -> tuple[np.ndarray, float]:
    """Least squares with the columns scaled to one (their units differ by decades);
    returns the parameters and the sum of squared residuals."""
    scale = np.maximum(np.abs(A).max(axis=0), 1e-300)
    p, *_ = np.linalg.lstsq(A / scale, b, rcond=None)
    p = p / scale
    r = b - A @ p
    return p, float(r @ r)


def golden_min(cost, lo: float, hi: float, grid: int = 25, steps: int = 30):
    """Minimum of ``cost`` over [lo, hi] on a log scale: the best of a grid, then
    golden-section between its neighbours (one new evaluation a step). Returns
    (x, cost(x), grid, costs)."""
    xs = np.geomspace(lo, hi, grid)
    cs = np.array([cost(v) for v in xs])
    i = int(np.argmin(cs))
    a, c = math.log(xs[max(i - 1, 0)]), math.log(xs[min(i + 1, grid - 1)])
    r = (math.sqrt(5.0) - 1.0) / 2.0
    m1, m2 = c - r * (c - a), a + r * (c - a)
    f1, f2 = cost(math.exp(m1)), cost(math.exp(m2))
    for _ in range(steps):
        if f1 < f2:
            c, m2, f2 = m2, m1, f1
            m1 = c - r * (c - a)
            f1 = cost(math.exp(m1))
        else:
            a, m1, f1 = m1, m2, f2
            m2 = a + r * (c - a)
            f2 = cost(math.exp(m2))
    best, f = (m1, f1) if f1 < f2 else (m2, f2)
    if cs[i] < f:  # the grid point itself (at an end of the range, say)
        return float(xs[i]), float(cs[i]), xs, cs
    return math.exp(best), f, xs, cs
