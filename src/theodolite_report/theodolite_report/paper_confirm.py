"""How far a fitted row's optimum can be trusted: the lowest misfit its restarts agree
on, and what the misfit is a little way from the best point.

A restart's best misfit agrees with another's when it is within
:data:`~.paper_plant.CONFIRM` of it (:func:`~.paper_plant.agreeing`). Where the best
point of a row was found by one restart only, the restarts may still agree on a level
above it: :func:`confirmed_level` is the lowest misfit that :data:`~.paper_plant.AGREE`
restarts reach within 5 %, the row's confirmed best. Whether the best point is a basin
the restarts missed or a narrow well of the stepwise misfit (convergence times
are whole samples, a target never reached counts as a factor of 10) shows in
:func:`neighbourhood`: the misfit at random points a fraction of each parameter's
range away.
"""

from __future__ import annotations

import math

import numpy as np

from . import paper_plant as pp

#: fractions of each search range (log10 where the parameter is searched in log)
RADII = (0.003, 0.01)
POINTS = 16  # random directions per radius
SEED = 0


def confirmed_level(misfits: list[float]) -> float | None:
    """The lowest best misfit m of a restart such that :data:`~.paper_plant.AGREE`
    restarts end within :data:`~.paper_plant.CONFIRM` above it (m counted); None if
    no level has that many. Where the row's optimum is confirmed it is that optimum."""
    ms = sorted(misfits)
    for m in ms:
        if sum(m <= x <= m + pp.CONFIRM * max(m, 1e-12) for x in ms) >= pp.AGREE:
            return m
    return None


def neighbourhood(fit: pp.Fit, quick: bool = False, map_fn=None) -> list[list[float]]:
    """[radius, median misfit, lowest misfit] per radius of :data:`RADII`: the misfit
    of :data:`POINTS` plants each that far from ``fit``'s best point (in random
    directions of the search space, seeded), under ``fit``'s reading."""
    ev = pp.Evaluator(
        pp.targets(), fit.model_units, fit.friction, quick=quick, limit=fit.limit,
        free_h0=fit.free_h0, eso_substeps=fit.eso_substeps, motor_scale=fit.motor_scale,
        continuous_time=fit.continuous_time,
    )  # fmt: skip
    bounds = np.array(
        [(math.log10(lo), math.log10(hi)) if log else (lo, hi) for _, lo, hi, log in ev.parameters]
    )
    lo, hi = bounds.T
    z = pp.search_point(fit.values, ev.parameters)
    rng = np.random.default_rng(SEED)
    points = []
    for radius in RADII:
        for _ in range(POINTS):
            d = rng.normal(size=len(z))
            points.append(np.clip(z + radius * (hi - lo) * d / np.linalg.norm(d), lo, hi))
    plants = [pp.plant_values(pp._from_search(p, ev.parameters)) for p in points]
    measured = map_fn(ev.measure, plants) if map_fn else ev.measure_many(plants)
    misfits = np.array([ev.misfit_of(m) for m in measured]).reshape(len(RADII), POINTS)
    return [[r, float(np.median(m)), float(m.min())] for r, m in zip(RADII, misfits, strict=True)]


def narrow(fit: pp.Fit) -> bool:
    """The best point lies in a narrow well: at the smallest radius most plants are more than
    :data:`~.paper_plant.CONFIRM` above it (a wide basin would hold them within it)."""
    if not fit.around:
        return False
    _, median, _ = fit.around[0]
    return median > (1 + pp.CONFIRM) * fit.misfit


def agreement(f: pp.Fit) -> str:
    """Whether the restarts confirm the optimum, in words: how many agree, the spread
    of the best three; where they do not, the level three agree on and whether the best
    point lies in a narrow well (:func:`narrow`)."""
    r = sorted(f.restarts)
    if len(r) < pp.AGREE:
        return f"unconfirmed ({len(r)} restart{'s' if len(r) != 1 else ''}, {pp.AGREE} needed)"
    spread = (r[pp.AGREE - 1] - r[0]) / max(r[0], 1e-12)
    text = (
        f"{'confirmed' if f.confirmed else 'unconfirmed'} ({pp.agreeing(r)} of {len(r)} "
        f"within {100 * pp.CONFIRM:.0f} %; best {pp.AGREE} spread {100 * spread:.1f} %)"
    )
    level = confirmed_level(r)
    if not f.confirmed and level is not None:
        text += f"; {pp.AGREE} agree on {level:.3f}"
    if narrow(f):
        radius, median, _ = f.around[0]
        text += (
            f"; the best in a narrow well (median misfit {median:.3f} at {100 * radius:g} % "
            "of each range from it)"
        )
    return text
