"""Stiction from the samples where the shaft sticks and breaks away.

The sliding balance (:mod:`pso_tuner.torque_balance`) sees fs and the Stribeck speed
only through sliding slower than about 2 ws; a recording whose slow motion is mostly
stick-slip (the shaft stops, then breaks away) shows them in its breakaways instead.
Stuck here means the encoder's angle stays constant, as a noise-free encoder reports
a shaft at rest (the encoder's velocity is not read: a recorder's may be anything);
with a noisy encoder nothing here applies and the functions return None.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from theodolite_plant.config import PlantConfig
from theodolite_plant.model import plant_sample


def breakaway_torque(rec, base: PlantConfig, values: dict, still: int = 3):
    """fs from the samples where the shaft sticks: there the friction balances the
    drive torque kT*u/ra - ripple - load exactly, up to fs (the model's stick test), so
    fs is the largest drive torque the stuck shaft withstood. Stuck: the angle does
    not change over +-``still`` samples. Returns
    (fs or None, the number of stuck samples)."""
    theta, u = rec.theta, rec.u
    n = len(theta)
    if n < 2 * still + 2:
        return None, 0
    same = np.ones(n, dtype=bool)
    for d in range(1, still + 1):
        same[still:-still] &= (theta[still + d : n - still + d] == theta[still:-still]) & (
            theta[still - d : n - still - d] == theta[still:-still]
        )
    same[:still] = same[-still:] = False
    stuck = same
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


def breakaway_segments(rec, after: int = 40, before: int = 200):
    """(starts, ends): from the first sample of each stuck run (the angle constant) to
    ``after`` samples past the first motion."""
    moving = np.concatenate(([False], np.diff(rec.theta) != 0.0))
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


def shoot_stiction(rec, config: PlantConfig, fs_hi: float, ws_range):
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


def stuck_drive(x, u, w, threshold, base: PlantConfig, values: dict, margin: int = 10):
    """fs from a noisy encoder's stops: (the largest drive torque a stuck shaft
    withstood, the median step of the drive torque over one sample at the stops'
    ends) or None. Stuck: the local velocity ``w`` within half its noise threshold
    for ``margin`` samples each way (the angle of a noisy encoder is never constant);
    the shaft holds while |drive| <= fs, so every stuck sample's drive is a lower
    bound of fs, tight where the drive rose slowly to the breakaway."""
    still = np.abs(w) < 0.5 * threshold
    run = np.convolve((~still).astype(float), np.ones(2 * margin + 1), mode="same") == 0
    if run.sum() < 50:
        return None
    ripple = values["ripple_amplitude"] * np.sin(
        base.ripple_teeth * x * base.rad_per_model + values["ripple_phase"]
    )
    drive = np.abs(base.kT * u / base.ra - ripple - values["load_torque"])
    ends = np.flatnonzero(run[:-1] & ~run[1:])
    steps = np.abs(np.diff(drive))[np.clip(ends, 0, len(drive) - 2)]
    return float(np.max(drive[run])), float(np.median(steps)) if len(steps) else 0.0
