"""Plant identification: the parameters of theodolite_plant's model from a recording.

The experiment (:func:`experiment_reference`) moves the axis through what each
parameter shows in: steps of both signs and sizes (inertia, Coulomb friction), slow
ramps through zero velocity (the Stribeck curve and stiction), a constant-speed run
(the cogging ripple over several of its periods). It is a reference for the closed
loop, so the same profile runs on the emulated graph and on a real axis.

The fit is an equation-error fit of the torque balance (paper eqs. 1-6), integrated
over each sample interval so that no acceleration is differentiated out of quantised
data. Over an interval of length h with the voltage u held (zero-order hold):

    J*(w[k+1] - w[k]) + kv*dx + sgn*h*(fc + (fs - fc)*exp(-(w_mean/ws)^2))
        + h*A*sin(N*theta_mid + phi) + h*Tl  =  (kT/ra)*u*h - (kT*ke/ra)*dx

where dx = x[k+1] - x[k] is exact from the encoder (the integral of the velocity),
and the motor constants kT, ra, ke are known (given or from the bag's parameters).
For a fixed Stribeck speed ws this is linear in (J, kv, fc, fs - fc, A cos phi,
A sin phi, Tl), so least squares gives its global optimum; ws, the one nonlinear
parameter, is found by a search over a grid, refined by golden-section, so no local
minimum is taken for the answer. Intervals where the shaft sticks (no sliding
friction law) are left out. Sums over windows of ``window`` intervals of constant
motion sign average the encoder's quantisation. Uncertainties come from a bootstrap
over the windows.

Everything is in the plant's model units (``model_units``: the paper's numerics
integrate degrees), as PlantConfig holds them, so the result is a parameter set the
plant node takes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from adrc_controller.reference import identification_profile
from theodolite_plant.config import PlantConfig
from theodolite_plant.model import plant_sample

#: the parameters the fit estimates, in PlantConfig's names
FITTED = ("J", "kv", "fc", "fs", "omega_s", "ripple_amplitude", "ripple_phase", "load_torque")


def random_plant(rng: np.random.Generator, base: PlantConfig, spread: float = 0.5) -> dict:
    """Parameters of a plant drawn around ``base``: J, kv, fc, fs, the Stribeck speed
    and the ripple amplitude each uniform within +-``spread`` of it (fs kept at least
    5 % above fc), the ripple phase uniform. For testing the fit against known truth."""

    def f(v):
        return float(v * rng.uniform(1.0 - spread, 1.0 + spread))

    fc = f(base.fc)
    return {
        "J": f(base.J),
        "kv": f(base.kv),
        "fc": fc,
        "fs": max(1.05 * fc, f(base.fs)),
        "omega_s": f(base.omega_s),
        "ripple_amplitude": f(base.ripple_amplitude),
        "ripple_phase": float(rng.uniform(-math.pi, math.pi)),
    }


def experiment_reference(sample_time: float = 0.001, scale: float = 1.0) -> np.ndarray:
    """The identification profile (rad per sample, from 0), ``scale`` x its length: the
    controller's ``identify`` reference mode
    (:func:`adrc_controller.reference.identification_profile`)."""
    return identification_profile(sample_time, scale)


@dataclass
class Recording:
    """What the fit needs, SI: sample times, encoder angle and velocity, the voltage
    applied from each sample to the next."""

    t: np.ndarray
    theta: np.ndarray  # rad
    omega: np.ndarray  # rad/s
    u: np.ndarray  # V, held from t[k] to t[k+1]


@dataclass
class Fit:
    values: dict[str, float]
    sigma: dict[str, float]
    residual_rms: float  # N*m, of the per-interval torque balance
    windows: int
    intervals: int
    omega_s_grid: list[tuple[float, float]] = field(default_factory=list)  # (ws, cost)

    def config(self, base: PlantConfig) -> PlantConfig:
        return base.replace(**{k: v for k, v in self.values.items() if k in FITTED})


def smooth_velocity(theta: np.ndarray, h: float, half: int = 5) -> np.ndarray:
    """Velocity (rad/s) from the encoder angle by a local quadratic fit over
    2*half+1 samples (Savitzky-Golay): the angle's quantum over a few milliseconds is
    far finer than the encoder velocity's (one count per sample time)."""
    k = np.arange(-half, half + 1, dtype=float)
    weights = k / (k @ k) / h  # the slope of a centred quadratic fit is its linear part
    w = np.convolve(theta, weights[::-1], mode="same")
    w[:half] = w[half]
    w[-half:] = w[-half - 1]
    return w


def _windows(rec: Recording, base: PlantConfig, window: int):
    """Per window of sliding intervals of one motion sign: the rows of the linear
    system, split into the parts that depend on ws (the Stribeck column) or not."""
    m = base.model_per_rad
    h = np.diff(rec.t)
    x = rec.theta * m
    w = smooth_velocity(rec.theta, base.sample_time) * m
    dx = np.diff(x)
    dw = np.diff(w)
    # the encoder's own velocity is exactly 0 while the shaft sticks: it tells sliding
    s = np.sign(rec.omega)
    # sliding through the whole interval: the encoder velocity is nonzero at both ends
    # with one sign, and the shaft moved that way
    slide = (s[:-1] != 0) & (s[:-1] == s[1:]) & (np.sign(dx) == s[:-1])
    mid = 0.5 * (rec.theta[:-1] + rec.theta[1:])
    n_teeth = base.ripple_teeth
    u = rec.u[:-1]
    lhs = (base.kT / base.ra) * u * h - (base.kT * base.ke / base.ra) * dx
    cols = {
        "J": dw,
        "kv": dx,
        "fc": s[:-1] * h,
        "a1": h * np.sin(n_teeth * mid),
        "a2": h * np.cos(n_teeth * mid),
        "Tl": h,
    }
    w_mean = np.abs(0.5 * (w[:-1] + w[1:]))
    groups = []
    k = 0
    n = len(h)
    while k < n:
        if not slide[k]:
            k += 1
            continue
        j = k
        while j < n and slide[j] and s[j] == s[k] and j - k < window:
            j += 1
        if j - k == window:
            groups.append((k, j))
        k = j if j > k else k + 1
    starts = np.array([g[0] for g in groups], dtype=np.int64)
    ends = np.array([g[1] for g in groups], dtype=np.int64)
    return (starts, ends), lhs, cols, s[:-1] * h, w_mean, int(slide.sum())


def _window_sums(col: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    c = np.concatenate(([0.0], np.cumsum(col)))
    return c[ends] - c[starts]


def _system(groups, lhs, cols, stribeck_h, w_mean, ws):
    starts, ends = groups
    A = np.column_stack(
        [_window_sums(col, starts, ends) for col in cols.values()]
        + [_window_sums(stribeck_h * np.exp(-((w_mean / ws) ** 2)), starts, ends)]
    )
    return A, _window_sums(lhs, starts, ends)


def _solve(A, b, scale):
    p, *_ = np.linalg.lstsq(A / scale, b, rcond=None)
    p = p / scale
    r = b - A @ p
    return p, float(r @ r)


def fit(
    rec: Recording,
    base: PlantConfig,
    window: int = 10,
    ws_range: tuple[float, float] | None = None,
    bootstrap: int = 200,
    seed: int = 0,
) -> Fit:
    """Fit :data:`FITTED` to ``rec`` with the motor constants and model units of ``base``."""
    groups, lhs, cols, strib_h, w_mean, intervals = _windows(rec, base, window)
    if len(groups[0]) < 20:
        raise ValueError(
            f"only {len(groups[0])} windows of {window} sliding samples: the recording does "
            "not move the axis enough (run the identification experiment)"
        )
    lo, hi = ws_range or speed_range(rec, base)

    def sliding(ws):  # the torque balance's least squares at Stribeck speed ws
        A, b = _system(groups, lhs, cols, strib_h, w_mean, ws)
        scale = np.maximum(np.abs(A).max(axis=0), 1e-300)
        return (*_solve(A, b, scale), A, b, scale)

    grid = np.geomspace(lo, hi, 41)
    costs = [sliding(ws)[1] for ws in grid]
    ws = _golden(lambda w: sliding(w)[1], grid, steps=40, log=True, costs=costs)
    p, sse, A, b, scale = sliding(ws)
    values = _values(p, ws)
    fs_max, _ = breakaway_torque(rec, base, values)
    try:
        fitted = base.replace(
            **{k: v for k, v in values.items() if k in FITTED and k != "fs"},
            fs=max(values["fs"], values["fc"]),
        )
    except ValueError as err:  # e.g. a negative friction: the data did not pin it down
        raise ValueError(
            f"the fit gives no valid plant ({err}): the recording does not excite every "
            "parameter; record the identification experiment (theodolite-identify run)"
        ) from None
    # the search range comes from the stuck samples: the largest torque the shaft
    # withstood is at most a little above fs (it creeps unseen after breakaway). The
    # sliding fit's fs is no bound: with a small Stribeck bump (fs near fc) it is
    # ill-determined and can come out at any size
    fs_hi = 1.5 * (fs_max if fs_max is not None else max(values["fs"], values["fc"]))
    shot = shoot_stiction(rec, fitted, max(fs_hi, 1.01 * values["fc"]), (lo, hi))
    if shot is not None:
        # the sliding data hardly see ws (their cost can be flat over decades of it when
        # the Stribeck bump is small); the breakaways do: solve again at their ws
        fs, ws = shot
        p, sse, A, b, scale = sliding(ws)
        values = _values(p, ws)
        values["fs"] = fs
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(bootstrap):
        pick = rng.integers(0, len(b), len(b))
        q, _ = _solve(A[pick], b[pick], scale)
        draws.append(_values(q, ws))
    sigma = {k: float(np.std([d[k] for d in draws])) for k in draws[0]}
    # ws's spread: the grid's curvature is a poor guide on quantised data; say none
    sigma["omega_s"] = float("nan")
    return Fit(
        values=values,
        sigma=sigma,
        residual_rms=math.sqrt(sse / len(b)) / (window * base.sample_time),
        windows=len(b),
        intervals=intervals,
        omega_s_grid=[(float(g), float(cst)) for g, cst in zip(grid, costs, strict=True)],
    )


def breakaway_torque(rec: Recording, base: PlantConfig, values: dict, still: int = 2):
    """fs from the samples where the shaft sticks: there the friction balances the
    drive torque kT*u/ra - ripple - load exactly, up to fs (the model's stick test), so
    fs is the largest drive torque the stuck shaft withstood. Stuck: the encoder
    velocity is 0 and the angle does not change over +-``still`` samples. Returns
    (fs or None, the number of stuck samples)."""
    theta, w, u = rec.theta, rec.omega, rec.u
    n = len(theta)
    if n < 2 * still + 2:
        return None, 0
    same = np.ones(n, dtype=bool)
    for d in range(1, still + 1):
        same[still:-still] &= (theta[still + d : n - still + d] == theta[still:-still]) & (
            theta[still - d : n - still - d] == theta[still:-still]
        )
    same[:still] = same[-still:] = False
    stuck = same & (w == 0.0)
    stuck[:-1] &= w[1:] == 0.0
    if stuck.sum() < 10:
        return None, int(stuck.sum())
    ripple = values["ripple_amplitude"] * np.sin(base.ripple_teeth * theta + values["ripple_phase"])
    drive = base.kT * u / base.ra - ripple - values["load_torque"]
    return float(np.max(np.abs(drive[stuck]))), int(stuck.sum())


@njit(cache=True)
def _shooting_sse(starts, ends, theta_model, u, t, c):
    """Sum of squared angle errors (model units) of the plant simulated from rest at
    each segment's start with the recorded voltages, against the encoder."""
    x = np.zeros(2)
    sse = 0.0
    for i in range(starts.size):
        x[0], x[1] = theta_model[starts[i]], 0.0
        for k in range(starts[i], ends[i]):
            plant_sample(x, u[k], t[k], c)
            e = x[0] - theta_model[k + 1]
            sse += e * e
    return sse


def breakaway_segments(rec: Recording, after: int = 40, before: int = 200):
    """(starts, ends): from the first sample of each stuck run (the encoder velocity 0
    and the angle constant) to ``after`` samples past the first motion."""
    moving = (rec.omega != 0.0) | np.concatenate(([False], np.diff(rec.theta) != 0.0))
    starts, ends = [], []
    k, n = 0, len(moving)
    while k < n:
        if moving[k]:
            k += 1
            continue
        j = k
        while j < n and not moving[j]:
            j += 1
        if j - k >= 5 and j + after < n:  # a real stop, then a breakaway
            starts.append(max(k, j - before))
            ends.append(j + after)
        k = j
    return np.array(starts, dtype=np.int64), np.array(ends, dtype=np.int64)


def _golden(cost, grid: np.ndarray, steps: int = 30, log: bool = False, costs=None) -> float:
    """Minimum of ``cost`` over the span of ``grid``: the best grid point, then
    golden-section between its neighbours (a global look first, so a local dip is not
    taken for the answer); on log x with ``log``. ``costs``: the grid's, if known."""
    costs = [cost(g) for g in grid] if costs is None else costs
    i = int(np.argmin(costs))
    fwd, back = (math.log, math.exp) if log else (float, float)
    a, c = fwd(grid[max(i - 1, 0)]), fwd(grid[min(i + 1, len(grid) - 1)])
    for _ in range(steps):
        m1, m2 = c - 0.618 * (c - a), a + 0.618 * (c - a)
        if cost(back(m1)) < cost(back(m2)):
            c = m2
        else:
            a = m1
    return back(0.5 * (a + c))


def speed_range(rec: Recording, base: PlantConfig) -> tuple[float, float]:
    """Where a Stribeck speed can be seen in ``rec`` (model units): from one encoder
    count per sample to the fastest speed recorded. From the data, not from ``base``:
    a guess of ws must not steer its estimate."""
    q = base.encoder_resolution * base.model_per_rad / base.sample_time
    fastest = float(np.max(np.abs(rec.omega))) * base.model_per_rad
    return q, max(fastest, 10.0 * q)


def shoot_stiction(rec: Recording, config: PlantConfig, fs_hi: float, ws_range):
    """(fs, ws) by multiple shooting over the breakaway segments: the pair whose
    simulated breakaways, from the measured rest state and with the recorded voltage,
    follow the encoder best. For each ws (a log grid over ``ws_range``, then
    golden-section) the best fs in [fc, fs_hi] (a grid, then golden-section). The
    sliding fit rests on the few, coarsely quantised samples below the Stribeck speed;
    the moment of breakaway, and how fast the friction then falls to fc, pin both
    down. None if the recording never sticks."""
    starts, ends = breakaway_segments(rec)
    if starts.size < 3:
        return None
    theta = rec.theta * config.model_per_rad
    u, t = np.asarray(rec.u, dtype=float), np.asarray(rec.t, dtype=float)
    fs_grid = np.linspace(config.fc, fs_hi, 13)

    def sse(fs, ws):
        return _shooting_sse(starts, ends, theta, u, t, config.replace(fs=fs, omega_s=ws).coeffs())

    def best_fs(ws):
        return _golden(lambda fs: sse(fs, ws), fs_grid, steps=20)

    def cost(ws):
        return sse(best_fs(ws), ws)

    # 16 points over the 2-3 decades of ws_range: ~2.5 a decade
    ws = _golden(cost, np.geomspace(*ws_range, 16), steps=10, log=True)
    return best_fs(ws), ws


def _values(p, ws) -> dict[str, float]:
    J, kv, fc, a1, a2, tl, dfs = p
    return {
        "J": float(J),
        "kv": float(kv),
        "fc": float(fc),
        "fs": float(fc + dfs),
        "omega_s": float(ws),
        "ripple_amplitude": float(math.hypot(a1, a2)),
        "ripple_phase": float(math.atan2(a2, a1)),
        "load_torque": float(tl),
    }
