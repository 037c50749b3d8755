"""A walk along the floor of a sharp valley: the portfolio's last polish.

On NTSM plants in SI units the good gains lie on a thin sheet through the box: gains
whose shaft stops on the target at its first stop. Across the sheet the ITAE is a V
(the error the shaft is left with, weighted by t over the rest of the episode, grows
with the distance to it); along it the ITAE is the transient's, smooth, and falls
towards where the sheet meets a face of the box (BENCHMARKS.md "Tuning over problem
instances"). A pattern search along the axes stalls on such a floor wherever the sheet
is not aligned with an axis: every axis step leaves the floor, and the V's walls are a
thousand times steeper than the floor's slope.

The walk keeps to the floor. One axis is the valley's *normal*: of the axes not on a
face, the one along which the score rises most at ``+-probe``. The others are tangent:
each poll moves one tangent coordinate by ``+-step`` and finds the floor again along
the normal with a zooming grid (``points`` over ``+-window``, the window a third of
itself each level, down to ``fine``), centred where the floor is expected from the
slope of the last move along that axis. The polls' grids are scored together, level by
level. A poll whose floor is lower than the walk's point moves the walk there and the
step doubles (``grow``, up to ``max_step``); where none is, the step halves; the walk
ends below ``min_step``.
Where the walk reaches a face along its normal, the sheet ends there: the normal is
chosen again among the free axes and the walk goes on along the face.

:func:`walk` is a generator: it yields ``(points, bounds)`` (unit box rows and the
score above which a row is as bad as inf) and is sent their scores; it returns its
last point and score. A score above its bound is taken as inf whether or not the
fitness pruned it, so pruning changes nothing.
"""

from __future__ import annotations

import math
from collections.abc import Generator
from dataclasses import dataclass

import numpy as np

Rows = tuple[np.ndarray, np.ndarray]


@dataclass(frozen=True)
class WalkConfig:
    """The walk's settings, in the unit box.

    ``cutoff``: a score above ``cutoff`` times the walk's point is as bad as inf (its
    episode may stop there): the plateau beside a valley is a thousand times higher,
    and a grid's best point lies on the V's walls, far below it.
    """

    step: float = 0.02
    min_step: float = 1e-3
    probe: float = 1e-4
    window: float = 0.003
    fine: float = 1e-7
    points: int = 7
    grow: float = 2.0
    max_step: float = 0.25
    cutoff: float = 100.0
    face: float = 1e-3  # an axis this close to 0 or 1 lies on a face


def _scores(f, bounds) -> np.ndarray:
    f = np.asarray(f, dtype=float)
    return np.where(f <= bounds, f, math.inf)


def _normal(u: np.ndarray, c: WalkConfig) -> Generator[Rows, np.ndarray, int]:
    """The valley's normal at ``u``: of the free axes, the steepest at ``+-probe``."""
    d = len(u)
    eye = np.eye(d) * c.probe
    pts = np.clip(np.concatenate([u + eye, u - eye]), 0.0, 1.0)
    bounds = np.full(len(pts), math.inf)
    fp = _scores((yield pts, bounds), bounds)
    rise = np.minimum(fp[:d], fp[d:])  # inf where both sides leave the valley: steepest
    free = (u > c.face) & (u < 1.0 - c.face)
    if free.any() and not free.all():
        rise = np.where(free, rise, -math.inf)
    return int(np.argmax(rise))


def walk(u0: np.ndarray, f0: float, c: WalkConfig = WalkConfig()
         ) -> Generator[Rows, np.ndarray, tuple[np.ndarray, float]]:  # fmt: skip
    """Walk the valley floor from ``u0`` (score ``f0``); see the module."""
    u, f = np.array(u0, dtype=float), float(f0)
    d = len(u)
    if d < 2 or not math.isfinite(f):
        return u, f
    n = yield from _normal(u, c)
    slope = np.zeros(d)  # d(normal coordinate)/d(tangent coordinate) of the last moves
    step = c.step
    while step >= c.min_step:
        polls = _polls(u, n, step, slope, c)
        if not polls:
            break
        yield from _zoom(polls, n, f, c)
        best = min(polls, key=lambda p: p["f"])
        if best["f"] < f:
            slope[best["axis"]] = (best["u"][n] - u[n]) / best["delta"]
            u, f = best["u"], best["f"]
            step = min(step * c.grow, c.max_step)
            if not c.face < u[n] < 1.0 - c.face:  # the sheet meets a face: walk along it
                m = yield from _normal(u, c)
                if m != n:
                    n, slope = m, np.zeros(d)
        else:
            step /= 2
    return u, f


def _polls(u, n, step, slope, c: WalkConfig) -> list[dict]:
    """The polls of one step: each tangent coordinate +-step, clipped to the box (a
    step past a face lands on it, where the best gains often lie)."""
    polls = []
    for axis in range(len(u)):
        if axis == n:
            continue
        for sign in (1.0, -1.0):
            v = u.copy()
            v[axis] = min(max(u[axis] + sign * step, 0.0), 1.0)
            delta = v[axis] - u[axis]
            if delta != 0.0:
                centre = u[n] + delta * slope[axis]
                width = max(c.window, abs(delta * slope[axis]) / 2)
                polls.append({"axis": axis, "delta": delta, "at": v, "centre": centre,
                              "width": width, "f": math.inf, "u": v})  # fmt: skip
    return polls


def _zoom(polls: list[dict], n: int, f: float, c: WalkConfig) -> Generator[Rows, np.ndarray, None]:
    """Each poll's floor along the normal ``n``: zooming grids, scored together."""
    k = c.points
    while active := [p for p in polls if p["width"] > c.fine]:
        rows = []
        for p in active:
            grid = np.linspace(p["centre"] - p["width"], p["centre"] + p["width"], k)
            pts = np.tile(p["at"], (k, 1))
            pts[:, n] = np.clip(grid, 0.0, 1.0)
            rows.append(pts)
        pts = np.concatenate(rows)
        bounds = np.full(len(pts), c.cutoff * f)
        fs = _scores((yield pts, bounds), bounds)
        for i, p in enumerate(active):
            j = int(np.argmin(fs[i * k : (i + 1) * k]))
            if fs[i * k + j] < p["f"]:
                p["f"], p["u"] = float(fs[i * k + j]), pts[i * k + j].copy()
            if math.isfinite(p["f"]):
                p["centre"] = p["u"][n]
            p["width"] /= 3
