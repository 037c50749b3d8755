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
needs a velocity, inside the exponential: the slope of a local cubic through the
angle (a line's is biased where the acceleration changes, as at every breakaway: kv
came out 0.02 % low on exact data), its noise undone by a corrected score.

:class:`Problem` holds one recording's windows (on the uniform grid of
:func:`grid_of`) and solves the balance with the encoder noise's covariance taken out
of the normal equations (:func:`encoder_noise`, :func:`noise_cov`): least squares on
columns made of noisy angles would otherwise bias J and the damping low.

The windows come in several lengths (:class:`Stack`: 2M, 4M, 8M and 16M intervals), each
length's rows weighted by the inverse of its own residual variance. The angle's noise enters
the inertia column as noise/(M*h) while the torques grow with M*h, so a window twice
as long is four times less noisy: where the shaft slides long enough one way (a slow
constant-speed run, where the Stribeck speed shows) the long windows carry the
estimate; the short ones still reach the brief sliding between stops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from theodolite_plant.config import PlantConfig

#: the regression's unknowns in column order (Stribeck last: it depends on ws)
COLUMNS = ("J", "D", "fc", "a1", "a2", "Tl", "dfs")
STRIBECK_HALF, STRIBECK_ORDER = 5, 3
DILATE = 10  # samples kept off a stop on each side (the local fit's half-width)
SCALES = 4  # window lengths: 2M, 4M, 8M, 16M intervals
MIN_PART = 20  # windows a longer length needs to take part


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
    speed_var: float = 0.0

    def __post_init__(self):
        self.slowest = self.speed.min(axis=1) if self.speed.size else np.zeros(len(self.b))

    def __len__(self) -> int:
        return len(self.b)

    def stribeck(self, ws: float) -> np.ndarray:
        # exp(-(w/ws)^2) < 1e-15 beyond 6 ws: only the slow windows need the exponential
        out = np.zeros(len(self.b))
        slow = np.flatnonzero(self.slowest < 6.0 * ws)
        # the speed is an estimate, w + n with n normal of variance v: the mean of
        # exp(-(w+n)^2/a^2) is a/sqrt(a^2+2v) exp(-w^2/(a^2+2v)), so with a^2 = ws^2 - 2v
        # and that factor undone the column's mean is the true speed's exp(-(w/ws)^2)
        # (a corrected score; kept to a factor 2 where the noise nears ws)
        a2 = max(ws * ws - 2.0 * self.speed_var, 0.25 * ws * ws)
        sp = self.speed[slow]
        e = np.exp(-(sp * sp) / a2) * (ws / math.sqrt(a2))
        out[slow] = self.sign[slow] * (e @ self.g)
        return out

    def matrix(self, ws: float) -> np.ndarray:
        return np.column_stack([self.A0, self.stribeck(ws)])

    def take(self, rows: np.ndarray) -> Windows:
        return Windows(
            self.A0[rows], self.speed[rows], self.g, self.sign[rows], self.b[rows],
            self.start[rows], self.x_start[rows], self.x_end[rows], self.M, self.speed_var,
        )  # fmt: skip


@dataclass
class Stack:
    """The windows of several lengths as one regression: ``parts`` one
    :class:`Windows` per length (the shortest first), ``weight`` each part's row
    weight (the inverse of its residual variance, relative to the shortest's)."""

    parts: list[Windows]
    weight: np.ndarray

    def __post_init__(self):
        self.part = np.concatenate([np.full(len(w), i) for i, w in enumerate(self.parts)])
        self.b = np.concatenate([w.b for w in self.parts])
        self.start = np.concatenate([w.start for w in self.parts])
        self.x_start = np.concatenate([w.x_start for w in self.parts])
        self.x_end = np.concatenate([w.x_end for w in self.parts])
        self._A0 = np.vstack([w.A0 for w in self.parts])

    def __len__(self) -> int:
        return len(self.b)

    @property
    def row_weight(self) -> np.ndarray:
        return self.weight[self.part]

    def matrix(self, ws: float) -> np.ndarray:
        return np.column_stack([self._A0, np.concatenate([w.stribeck(ws) for w in self.parts])])

    def take(self, rows: np.ndarray) -> Stack:
        rows = np.asarray(rows)
        offsets = np.cumsum([0] + [len(w) for w in self.parts])
        parts = [
            w.take(rows[(rows >= a) & (rows < b)] - a)
            for w, a, b in zip(self.parts, offsets[:-1], offsets[1:], strict=True)
        ]
        return Stack(parts, self.weight.copy())


def local_velocity(x: np.ndarray, h: float, half: int = 5, order: int = 1) -> np.ndarray:
    """Velocity from the angle: the slope at the centre of a local polynomial fit of
    ``order`` over 2*half+1 samples (order 3 is exact where the acceleration changes
    linearly, as it does through the Stribeck curve after a breakaway)."""
    weights = velocity_weights(h, half, order)
    w = np.convolve(x, weights[::-1], mode="same")
    w[:half] = w[half]
    w[-half:] = w[-half - 1]
    return w


def velocity_weights(h: float, half: int, order: int) -> np.ndarray:
    """The weights of :func:`local_velocity` over the 2*half+1 samples."""
    k = np.arange(-half, half + 1, dtype=float)
    return np.linalg.pinv(np.vander(k, order + 1, increasing=True))[1] / h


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
    noise_var: float = 0.0,
) -> Windows:
    """Rows for every window of 2M intervals (stride M) over which ``sliding`` holds
    at every sample with one ``sign``. ``x`` the angle (model units) on a uniform grid
    of step ``h``; ``u`` the voltage held from each sample to the next; ``noise_var``
    the angle's noise variance (for the Stribeck speed's corrected score)."""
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
    # the interval's speed: the mean of two local fits a sample apart
    c = velocity_weights(h, STRIBECK_HALF, STRIBECK_ORDER)
    mean_of_two = 0.5 * (np.append(c, 0.0) + np.append(0.0, c))
    speed_var = float(mean_of_two @ mean_of_two) * noise_var
    b = torque_per_volt * (u[idx] @ g)
    A0 = np.column_stack(cols)
    return Windows(A0, speed, g, s, b, starts, x[starts], x[starts + L], M, speed_var)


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


# -- a recording, as the regression needs it ---------------------------------------


@dataclass
class Grid:
    x: np.ndarray  # model units, on the uniform sample grid (NaN where missing)
    u: np.ndarray  # V, held over each interval (NaN where missing)
    valid: np.ndarray  # bool: the sample and its voltage are there
    h: float


def grid_of(t, theta, u, base: PlantConfig) -> Grid:
    """The samples on the uniform grid of ``base.sample_time`` (angle in model units,
    the voltage limited to U0); a repeated or backward stamp is dropped."""
    h = base.sample_time
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        raise ValueError("the recording has fewer than two samples: nothing to fit")
    k = np.rint((t - t[0]) / h).astype(np.int64)
    ok = np.concatenate(([True], np.diff(k) > 0))
    k = k[ok]
    n = int(k[-1]) + 1
    xg = np.full(n, np.nan)
    ug = np.full(n, np.nan)
    xg[k] = np.asarray(theta, dtype=float)[ok] * base.model_per_rad
    ug[k] = np.clip(np.asarray(u, dtype=float)[ok], -base.U0, base.U0)
    return Grid(xg, ug, np.isfinite(xg) & np.isfinite(ug), h)


def encoder_noise(x: np.ndarray, quantum: float, half: int = 10) -> float:
    """The angle's noise (1 sigma, units of ``x``) from its residual around a local
    cubic over 2*half+1 samples (the trajectory of a held voltage is smooth at that
    scale: its residual is the encoder's), trimmed of the top 2 % (voltage switches,
    the trimmed mean of a normal's square being 0.873 of its variance); at least the
    quantisation's quantum/sqrt(12)."""
    k = np.arange(-half, half + 1, dtype=float)
    V = np.vander(k, 4, increasing=True)
    c = (V @ np.linalg.pinv(V))[half]
    finite = np.isfinite(x)
    filled = np.where(finite, x, 0.0)
    r = filled[half:-half] - np.convolve(filled, c[::-1], mode="valid")
    good = np.convolve(finite.astype(float), np.ones(len(k)), mode="valid") == len(k)
    r2 = np.sort(r[good] ** 2)
    r2 = r2[: max(1, int(0.98 * len(r2)))]
    var = float(r2.mean()) / (1.0 - c[half]) / 0.873 if len(r2) else 0.0
    return math.sqrt(max(var, quantum * quantum / 12.0))


def noise_cov(M: int, h: float, var: float) -> np.ndarray:
    """Covariance of the noise the angle puts into the J and D columns of one window."""
    L = 2 * M
    wJ = np.zeros(L + 1)
    wJ[[0, M, L]] = (1.0, -2.0, 1.0)
    wJ /= M * h
    phi = triangle_weights(M)
    wD = np.zeros(L + 1)
    wD[1:] += phi
    wD[:-1] -= phi
    return var * np.array([[wJ @ wJ, wJ @ wD], [wD @ wJ, wD @ wD]])


class Problem:
    """The windows of one recording and the bias-compensated solve over them."""

    def __init__(
        self, g: Grid, base: PlantConfig, M: int, noise: float, lag: int, scales: int = SCALES
    ):
        self.base, self.M = base, M
        u = g.u.copy()
        if lag > 0:
            u[:-lag], u[-lag:] = g.u[lag:], np.nan
        elif lag < 0:
            u[-lag:], u[:-lag] = g.u[:lag], np.nan
        valid = g.valid & np.isfinite(u)
        x = np.interp(np.arange(len(g.x)), np.flatnonzero(np.isfinite(g.x)), g.x[np.isfinite(g.x)])
        self.w = local_velocity(x, g.h, half=10)
        # the local fit's noise: sqrt(3 / (half (half + 1) (2 half + 1))) sigma / h
        self.threshold = 4.0 * noise * math.sqrt(3.0 / (10 * 11 * 21)) / g.h
        near_gap = np.convolve((~valid).astype(float), np.ones(21), mode="same") > 0
        # the local fit spreads a stop over +-10 samples: a window that reaches into
        # one would hold static friction where the balance has the Stribeck curve
        moving = np.abs(self.w) > self.threshold
        near_stop = np.convolve((~moving).astype(float), np.ones(2 * DILATE + 1), mode="same") > 0
        sliding = moving & ~near_gap & ~near_stop
        sign = np.sign(self.w).astype(np.int64)
        parts = []
        for k in range(scales):
            w = windows(
                x, np.where(valid, u, 0.0), g.h, M << k, sliding, sign, base.kT / base.ra,
                base.ripple_teeth, base.rad_per_model, noise * noise,
            )  # fmt: skip
            if k == 0 or len(w) >= MIN_PART:
                parts.append(w)
        # rows in torque units to start with (the integrals grow with the window)
        self.win = Stack(parts, np.array([(M / w.M) ** 2 for w in parts]))
        self.cov = [noise_cov(w.M, g.h, noise * noise) for w in parts]
        self.drop: tuple[int, ...] = ()  # columns left out (not identifiable)
        self.fixed_ws: float | None = None  # ws from elsewhere (the breakaways)
        self.fs_sliding = float("nan")  # the sliding fit's fs where fs is the breakaways'
        self.fs_held: tuple[float, float] | None = None  # fs from the stops, and its step
        self.structural: dict[str, float] = {}  # what a column left out moves, per parameter
        self.x, self.u = x, np.where(valid, u, 0.0)

    @property
    def count(self) -> int:
        """The shortest windows' number: what the data allow at all."""
        return len(self.win.parts[0])

    def columns(self) -> list[int]:
        return [i for i in range(len(COLUMNS)) if i not in self.drop]

    def solve(self, ws: float, weights=None, parts=None):
        """(parameters in COLUMNS order, NaN where dropped; SSE) at Stribeck speed
        ws; ``weights``: each window's count (a bootstrap draw), else 1. The Stribeck
        bump fs - fc is kept >= 0 (the model's friction never rises with speed): a
        negative one is solved again without it. ``parts``: the window lengths to
        solve over (all)."""
        cols = self.columns()
        A = self.win.matrix(ws)[:, cols]
        p, sse = self._lsq(A, weights, parts)
        if p[-1] < 0.0 and cols[-1] == len(COLUMNS) - 1:
            cols = cols[:-1]
            p, sse = self._lsq(A[:, :-1], weights, parts)
            p = np.append(p, 0.0)
            cols = [*cols, len(COLUMNS) - 1]
        full = np.full(len(COLUMNS), np.nan)
        full[cols] = p
        return full, sse

    def _lsq(self, A: np.ndarray, weights, parts=None):
        """Weighted least squares, the noise the angle puts into the J and D columns
        taken out of the normal equations; ``parts``: the lengths to use (all)."""
        win = self.win
        rw = win.row_weight * (1.0 if weights is None else weights)
        if parts is not None:
            rw = rw * np.isin(win.part, parts)
        b = win.b
        scale = np.maximum(np.abs(A).max(axis=0), 1e-300)
        As = A / scale
        wA = As * rw[:, None]
        G = wA.T @ As
        n = np.bincount(win.part, weights=rw, minlength=len(win.parts))
        cov = sum(nk * c for nk, c in zip(n, self.cov, strict=True))
        G[:2, :2] -= cov / np.outer(scale[:2], scale[:2])
        p = np.linalg.lstsq(G, wA.T @ b, rcond=None)[0] / scale
        r = b - A @ p
        return p, float(r @ (rw * r))

    def calibrate(self, ws: float) -> None:
        """Each length's weight from its own residual variance at ``ws`` (the
        shortest's weight 1): least squares over rows of unequal noise weights each
        by the inverse of its variance."""
        A = self.win.matrix(ws)[:, self.columns()]
        unit = self.win.weight.copy()
        self.win.weight = np.ones(len(unit))
        var = []
        for k, w in enumerate(self.win.parts):
            _, sse = self._lsq(A, None, parts=[k])
            var.append(sse / max(len(w) - A.shape[1], 1))
        var = np.array(var)
        self.win.weight = np.where(var > 0, var[0] / np.maximum(var, 1e-300), unit)

    def search_ws(self, lo: float, hi: float, weights=None, grid: int = 25, steps: int = 25):
        if self.fixed_ws is not None:
            return (
                self.fixed_ws,
                self.solve(self.fixed_ws, weights)[1],
                np.array([self.fixed_ws]),
                np.array([0.0]),
            )
        return golden_min(lambda v: self.solve(v, weights)[1], lo, hi, grid, steps)

    def trim(self, ws: float) -> int:
        """Leave out the few windows the model does not describe (a stop inside, a
        spike): beyond 6 robust sigmas, at most 2 % of them. Returns how many."""
        p, _ = self.solve(ws)
        cols = self.columns()
        r = np.abs(self.win.b - self.win.matrix(ws)[:, cols] @ p[cols])
        r *= np.sqrt(self.win.row_weight)  # in the shortest windows' units
        robust = 1.4826 * float(np.median(r))
        worst = np.argsort(r)[::-1][: int(0.02 * len(r))]
        out = worst[r[worst] > 6.0 * robust]
        keep = np.setdiff1d(np.arange(len(r)), out)
        self.win = self.win.take(keep)
        return int(len(out))
