"""Global-best particle swarm optimisation with inertia (paper §5, eqs. 22-24).

``v <- w v + c1 r1 (P - l) + c2 r2 (G - l)``, ``l <- l + v``, with ``r1, r2 ~ U[0, 1]``
drawn per particle and dimension, velocities clamped to a fraction of each dimension's
range and positions clipped to the bounds (model.md "Tuning"). One seeded numpy
Generator draws everything, and the fitness is deterministic, so a seed fixes the run.

:func:`minimize` is the bare optimiser on any batch fitness, the ``"pso"`` method of
:mod:`optimizers`. The objective it tunes gains on is :mod:`objective`, the tuning
itself :func:`tuning.tune`. ``PSOSettings`` and ``PSOResult`` are importable from here
as before (:mod:`settings` defines them).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

import numpy as np

from . import budget
from .settings import OptimizerResult, OptimizerSettings, PSOResult, PSOSettings

__all__ = ["OptimizerResult", "OptimizerSettings", "PSOResult", "PSOSettings", "minimize"]


def minimize(
    fitness: Callable[[np.ndarray, np.ndarray], np.ndarray],
    settings: OptimizerSettings | None = None,
    progress: bool = True,
    desc: str = "PSO",
) -> OptimizerResult:
    """Minimise ``fitness`` (m x D positions -> m scores) by global-best PSO.

    A fitness that takes a second argument gets ``bound``: ``bound[i]`` is particle
    ``i``'s best score so far (inf without pruning, and in the first iteration). Where
    the true score exceeds it, the fitness may return any value above it instead (inf,
    say): only "better than the bound or not" enters the updates, so the run is the
    same. Non-finite scores count as the worst. A tqdm bar on stderr shows the
    iterations and the best fitness so far (``progress=False`` hides it).
    """
    from tqdm import tqdm

    s = settings or OptimizerSettings()
    takes_bound = budget.takes_bound(fitness)
    rng = np.random.default_rng(s.seed)
    lo, hi = np.array(s.lower), np.array(s.upper)
    vmax = s.velocity_fraction * (hi - lo)
    m, d, n_iter = s.particles, s.dimensions, s.iterations

    pos = lo + rng.random((m, d)) * (hi - lo)
    vel = rng.uniform(-vmax, vmax, (m, d))
    pbest, pbest_f = pos.copy(), np.full(m, math.inf)
    gbest, gbest_f = pos[0].copy(), math.inf
    history = np.empty(n_iter)
    all_f, all_pos = np.empty((n_iter, m)), np.empty((n_iter, m, d))

    start = time.perf_counter()
    with tqdm(
        total=n_iter,
        desc=desc,
        file=sys.stderr,
        disable=not progress,
        dynamic_ncols=True,
        leave=False,
    ) as bar:
        for it in range(n_iter):
            if it:
                r1, r2 = rng.random((m, d)), rng.random((m, d))
                vel = s.inertia * vel + s.c1 * r1 * (pbest - pos) + s.c2 * r2 * (gbest - pos)
                vel = np.clip(vel, -vmax, vmax)
                pos = np.clip(pos + vel, lo, hi)
            if takes_bound:
                bound = pbest_f.copy() if s.prune else np.full(m, math.inf)
                f = np.asarray(fitness(pos, bound), dtype=float)
            else:
                f = np.asarray(fitness(pos), dtype=float)
            if f.shape != (m,):
                raise ValueError(f"fitness returned shape {f.shape}, expected ({m},)")
            f = np.where(np.isfinite(f), f, math.inf)
            better = f < pbest_f
            pbest[better], pbest_f[better] = pos[better], f[better]
            j = int(np.argmin(pbest_f))
            if pbest_f[j] < gbest_f:
                gbest, gbest_f = pbest[j].copy(), float(pbest_f[j])
            history[it] = gbest_f
            all_f[it], all_pos[it] = f, pos
            bar.update(1)
            bar.set_postfix_str(f"best W={gbest_f:.4g}", refresh=False)
    return OptimizerResult(
        best=gbest,
        best_fitness=gbest_f,
        history=history,
        fitness=all_f,
        positions=all_pos,
        settings=s,
        wall_time=time.perf_counter() - start,
    )
