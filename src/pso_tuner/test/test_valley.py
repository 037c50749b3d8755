"""The valley walk: it follows a thin sheet that is not aligned with any axis to where
the sheet meets a face of the box, where a compass search along the axes stalls; the
portfolio with it finds the sheet's best point; pruning changes nothing."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from pso_tuner import optimizers, portfolio, valley
from pso_tuner.settings import OptimizerSettings

FLOOR = 0.01
BEST = np.array([0.25, 0.6, 1.0])  # the sheet's best point: on the face u2 = 1
WIDTH = 0.002  # half the sheet's width along u1


def sheet_offset(u: np.ndarray) -> np.ndarray:
    """Signed distance along u1 to the sheet u1 = 0.3 + 0.4 u0 + 0.2 u2: tilted
    against every axis, as the SI NTSM tunings' sheets are (BENCHMARKS.md)."""
    return u[:, 1] - (0.3 + 0.4 * u[:, 0] + 0.2 * u[:, 2])


def tilted(u: np.ndarray) -> np.ndarray:
    """Unit box scores: a plateau (1 and more) but on the sheet, where the score is a
    V across it (from a floor at its centre to 0.5 at its edges) on a floor that falls
    towards the face u2 = 1 and is lowest at u0 = 0.25: FLOOR at BEST."""
    u = np.atleast_2d(u)
    g = np.abs(sheet_offset(u))
    floor = FLOOR * (1 + 4 * (u[:, 0] - BEST[0]) ** 2 + 2 * (1 - u[:, 2]))
    plateau = 1.0 + np.sum((u - 0.8) ** 2, axis=1)
    return np.where(g < WIDTH, floor + (0.5 - floor) * g / WIDTH, plateau)


def drive(gen, score, prune: bool = False):
    """Run a walk to its end on ``score``: (end point, end score, evaluations)."""
    used = 0
    try:
        pts, bounds = next(gen)
        while True:
            f = score(pts)
            used += len(pts)
            gen_f = np.where(f > bounds, math.inf, f) if prune else f
            pts, bounds = gen.send(gen_f)
    except StopIteration as stop:
        u, f = stop.value
        return u, f, used


START = np.array([0.7, 0.3 + 0.4 * 0.7 + 0.2 * 0.5, 0.5])  # on the sheet, far from BEST


def test_walk_follows_a_tilted_sheet_to_its_best_point():
    f0 = float(tilted(START)[0])
    assert f0 > 2.5 * FLOOR
    u, f, used = drive(valley.walk(START, f0), tilted)
    assert f <= 1.1 * FLOOR
    assert np.max(np.abs(u - BEST)) < 0.03
    assert used < 10000


def test_a_compass_search_from_there_stalls():
    # the contrast: the portfolio's pattern search along the axes, from the same point,
    # with the same smallest step, ends on the sheet far above its floor
    polish = portfolio.Polish(3, 0.05, 1e-7, 0.05, 1e-7, 0.1)
    polish.start(START, float(tilted(START)[0]), 0)
    used = 0
    while polish.active and used < 20000:
        owners, pts, _ = polish.rows(30)
        f = tilted(pts)
        used += len(pts)
        polish.scored(owners, pts, f, min(c["f"] for c in polish.centres))
    assert polish.centres[0]["f"] > 2 * FLOOR


def test_pruning_changes_nothing():
    f0 = float(tilted(START)[0])
    a = drive(valley.walk(START, f0), tilted, prune=False)
    b = drive(valley.walk(START, f0), tilted, prune=True)
    assert np.array_equal(a[0], b[0]) and a[1:] == b[1:]


def test_walk_needs_a_finite_start():
    u, f, used = drive(valley.walk(START, math.inf), tilted)
    assert used == 0 and f == math.inf


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_portfolio_finds_the_sheets_best_point(seed):
    # the whole portfolio, its walks on the last quarter: within 10 % of the floor
    # (so is the portfolio without walks on this plane sheet; the real sheets are
    # curved and meet a face, where the walk is what reaches the floor: BENCHMARKS.md)
    lower, upper = (1.0, 1.0, 1.0), (1000.0, 1000.0, 1000.0)

    def score(pos):
        return tilted(np.log(pos) / np.log(1000.0))

    s = OptimizerSettings(iterations=300, particles=30, lower=lower, upper=upper, seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = optimizers.minimize(score, s, progress=False)
    assert res.best_fitness <= 1.1 * FLOOR
    assert res.info["walks"] >= 1
