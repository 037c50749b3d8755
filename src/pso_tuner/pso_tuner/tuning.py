"""Tuning: an optimiser of :mod:`optimizers` on the episode objective of one plant.

:func:`tune` builds the batch of one episode, the :class:`objective.EpisodeFitness`
on it, runs ``settings.method`` on the ``iterations x particles`` budget and reports
the tuned gains with the objective's counts; robust tuning over a spread of plants is
:mod:`robust`.
"""

from __future__ import annotations

import warnings

import numpy as np

from adrc_controller.config import ControllerConfig

from . import objective, optimizers, sim
from .settings import OptimizerResult, OptimizerSettings


def tune(
    plant,
    base: ControllerConfig,
    reference: np.ndarray,
    settings: OptimizerSettings | None = None,
    progress: bool = True,
    initial_angle: float = 0.0,
    desc: str | None = None,
) -> OptimizerResult:
    """Tune ``settings.parameters`` of ``base`` on one episode of ``reference``, with
    the optimiser ``settings.method`` names (:func:`optimizers.minimize`).

    ``plant``: a PlantConfig; ``reference`` (rad) sets the episode length. The result's
    ``info`` holds the counts of :class:`objective.EpisodeFitness`, the tuned config (None for
    beta1..3 of a linear ESO, which has no such fields) and gain row, whether
    its observer passes the stability test, and the fitness units (rad s^2).
    """
    s = settings or OptimizerSettings()
    batch = sim.make_batch(
        plant, np.tile(base.gains(), (s.particles, 1)), reference, initial_angle=initial_angle
    )
    fit = objective.EpisodeFitness(
        batch,
        s.parameters,
        base,
        screen=s.screen,
        margins=(plant, s.margins),
        observer_constraint=s.observer_constraint,
    )
    result = optimizers.minimize(fit, s, progress=progress, desc=desc)
    best_row, linear, stable, tuned = objective.best_of(fit, result, base, s.parameters)
    result.info.update(
        method=s.method,
        simulated=fit.simulated,
        screened=fit.screened,
        samples=fit.samples,
        pruned=fit.pruned,
        samples_full=fit.simulated * batch.n_samples,
        small_signal_unstable=fit.small_signal_unstable,
        margin_screened=fit.margin_screened,
        config=tuned,
        gains=best_row,
        observer_stable=stable,
        fitness_unit="rad*s^2",
    )
    if not stable and not linear:
        warnings.warn(
            f"the {s.method} tuning's best ESO gains {objective.eso_gains_of(best_row)} fail the "
            "small-signal Routh-Hurwitz test (fal gains near 0): the observer may "
            "limit-cycle or drift in episodes longer than the tuning one",
            RuntimeWarning,
            stacklevel=2,
        )
    return result
