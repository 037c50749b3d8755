"""Global optimisers behind one interface, on one evaluation budget.

:func:`minimize` runs the method ``settings.method`` names on a batch fitness
(m x D positions -> m scores) inside the box ``settings.lower .. upper``:

- ``"portfolio"`` (the default): DE restarts, a main DE run from their best points,
  random points with a pattern-search polish, then a walk along the best valley's floor
  (:mod:`valley`), on one budget (:mod:`portfolio`): it finds the narrow good wells and
  thin sheets a single run misses (BENCHMARKS.md "Tuning over problem instances").
- ``"pso"``: the paper's PSO, :func:`pso.minimize` itself (for the reproduction;
  bit-identical to calling it directly).
- ``"de"``: scipy's differential evolution on log-scaled gains (:mod:`de`).

Every method gets the same budget: ``iterations`` generations of ``particles``
candidates, ``iterations x particles`` fitness evaluations started (pruned or not),
each generation one call of the fitness. A seed fixes the run; no method reads or
moves numpy's global random state. The result is a :class:`settings.OptimizerResult`:
``history[g]`` the best score after generation ``g``, ``fitness[g]``/``positions[g]``
that generation's candidates.

Pruning (the fitness's optional ``bound``) is used only where it cannot change the
run: PSO compares a particle with its own best, DE a trial with its target, the
polish a poll point with its centre, so a score known to exceed that reference may be
reported as inf. A method that ranks a
whole generation (CMA-ES) would get no bound.

Why DE: measured on S4 at the paper's budget against the paper's PSO and CMA-ES
(``cma``), BENCHMARKS.md "Optimizers on S4 at the paper budget": with the observer
test as a constraint it lands within 0.1 % of the best known in 10 of 10 seeds, where
PSO does in 0 and CMA-ES in 0. CMA-ES was not kept: worse on every seed, and
``import cma`` pulls in matplotlib and scipy.stats (seconds); the benchmark still
runs it (``benchmarks/optimizer_quality.py``, with ``cma`` installed).
"""

from __future__ import annotations

from collections.abc import Callable

from . import de, portfolio, pso
from .budget import Budget, Fitness, latin_hypercube
from .settings import METHOD_NAMES, OptimizerResult, OptimizerSettings, check_method

__all__ = ["METHODS", "Budget", "OptimizerResult", "OptimizerSettings", "check_method",
           "latin_hypercube", "minimize", "register"]  # fmt: skip


def _pso(fitness: Fitness, s: OptimizerSettings, progress: bool, desc: str) -> OptimizerResult:
    return pso.minimize(fitness, s, progress=progress, desc=desc)


#: method name -> the function that runs it, ``(fitness, settings, progress, desc,
#: **options)``; :func:`minimize` dispatches through this table.
METHODS: dict[str, Callable[..., OptimizerResult]] = {
    "portfolio": portfolio.minimize,
    "pso": _pso,
    "de": de.minimize,
}


def register(name: str, run: Callable[..., OptimizerResult]) -> None:
    """Add a method (a benchmark's own, say) that settings may then name."""
    METHODS[name] = run
    if name not in METHOD_NAMES:
        METHOD_NAMES.append(name)


def minimize(
    fitness: Fitness,
    settings: OptimizerSettings | None = None,
    progress: bool = True,
    desc: str | None = None,
    **options,
) -> OptimizerResult:
    """Minimise ``fitness`` with ``settings.method`` on ``iterations x particles``
    evaluations; ``options`` go to that method (e.g. DE's ``strategy``)."""
    s = settings or OptimizerSettings()
    run = METHODS[check_method(s.method)]
    return run(fitness, s, progress, desc or s.method.upper(), **options)
