"""Differential evolution on the shared budget: scipy's, vectorised, log-scaled.

One population of ``particles`` members from a Latin hypercube, ``rand1bin`` then
``best1bin``, one generation per fitness call; pruning is exact (a trial is compared
with its target only). Why DE and these choices: BENCHMARKS.md "Optimizers on S4 at
the paper budget".
"""

from __future__ import annotations

import math

import numpy as np

from .budget import Budget, Fitness, latin_hypercube
from .settings import OptimizerResult, OptimizerSettings


def minimize(
    fitness: Fitness,
    s: OptimizerSettings,
    progress: bool,
    desc: str,
    strategy: str = "rand1bin",
    finish: str = "best1bin",
    finish_share: float = 0.2,
    mutation: float | tuple[float, float] = (0.5, 1.0),
    recombination: float = 0.7,
    space: str = "log",
) -> OptimizerResult:
    """scipy's differential evolution, vectorised, one generation per fitness call,
    in the unit box of :class:`Budget` (``space``).

    Two stages on one population of ``particles`` members: ``strategy`` for the first
    generations, then ``finish`` for the last ``finish_share`` of them (0: one stage).
    The defaults were chosen on S4 (BENCHMARKS.md): ``rand1bin`` explores, since S4's
    ITAE has many narrow wells (where the axis sticks near the target) and the greedy
    ``best1bin`` settles in the first one it finds; ``best1bin`` then takes the
    population to its best well's floor. ``log`` space because the good wells lie at
    gains of a few to a few tens, 2 % of the linear box. The second stage starts from
    the first's final population, which costs one generation to score again.

    The first population is ``particles`` Latin-hypercube points (any D, not scipy's
    popsize x D); ``maxiter`` is a stage's generations - 1 because scipy's first step
    scores the population and then one generation of trials. ``tol = 0``,
    ``atol = -inf`` turn its convergence stop off (the budget is the stop) and
    ``polish = False`` its L-BFGS-B finish, which would spend evaluations beyond the
    budget.

    Pruning: scipy keeps a trial iff its score <= its target's; :func:`stage`
    mirrors the population's scores and passes them as the bound, so a pruned trial
    is rejected exactly as its true score would have been.
    """
    if s.particles < 5:
        raise ValueError("differential evolution needs particles >= 5")
    if not 0 <= finish_share < 1:
        raise ValueError("finish_share must be in [0, 1)")
    budget = Budget(fitness, s, progress, desc, space)
    rng = np.random.default_rng(s.seed)
    last = int(round(finish_share * s.iterations))
    last = last if last >= 2 else 0  # one generation would only score the population again
    population = latin_hypercube(rng, s.particles, s.dimensions)
    stages = [(strategy, s.iterations - last), (finish, last)]
    for name, generations in stages:
        if generations:
            population = stage(budget, rng, population, name, generations, mutation,
                                   recombination)  # fmt: skip
    return budget.result(method="de", strategy=strategy, finish=finish, last=last, space=space)


def stage(budget, rng, population, strategy, generations, mutation, recombination):
    """``generations`` of scipy's DE from ``population`` (unit box); its final one."""
    from scipy.optimize import differential_evolution

    targets: np.ndarray | None = None

    def generation(x: np.ndarray) -> np.ndarray:  # scipy passes D x S
        nonlocal targets
        if budget.left <= 0:
            # scipy scores a population that is all inf again (it takes it for one
            # not yet scored): with the budget spent, nothing is started for it
            return np.full(x.shape[1], np.inf)
        if targets is None:
            f = budget.evaluate(x.T)
            targets = f.copy()
        else:
            f = budget.evaluate(x.T, bound=targets)
            targets = np.where(f <= targets, f, targets)  # scipy's deferred selection
        j = int(np.argmin(targets))  # and its _promote_lowest_energy: best to slot 0
        targets[[0, j]] = targets[[j, 0]]
        return f

    res = differential_evolution(
        generation,
        [(0.0, 1.0)] * population.shape[1],
        strategy=strategy,
        maxiter=generations - 1,
        init=population,
        mutation=mutation,
        recombination=recombination,
        tol=0.0,
        atol=-math.inf,
        polish=False,
        vectorized=True,
        updating="deferred",
        rng=rng,
    )
    return res.population
