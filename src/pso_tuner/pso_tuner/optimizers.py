"""Global optimisers behind one interface, on one evaluation budget.

:func:`minimize` runs the method ``settings.method`` names on a batch fitness
(m x D positions -> m scores) inside the box ``settings.lower .. upper``:

- ``"pso"``: the paper's PSO, :func:`pso.minimize` itself (the default, for
  reproduction; bit-identical to calling it directly).
- ``"de"``: scipy's differential evolution on log-scaled gains, one population of
  ``particles`` members from a Latin hypercube, ``rand1bin`` then ``best1bin``.

Every method gets the same budget: ``iterations`` generations of ``particles``
candidates, ``iterations x particles`` fitness evaluations, each generation one call of
the fitness. A seed fixes the run; no method reads or moves numpy's global random
state. The result is a :class:`pso.PSOResult`: ``history[g]`` the best score after
generation ``g``, ``fitness[g]``/``positions[g]`` that generation's candidates.

Pruning (the fitness's optional ``bound``) is used only where it cannot change the
run: PSO compares a particle with its own best, DE a trial with its target, so a
score known to exceed that reference may be reported as inf. A method that ranks a
whole generation (CMA-ES) would get no bound.

Why DE: measured on S4 at the paper's budget against the paper's PSO and CMA-ES
(``cma``), BENCHMARKS.md "Optimizers on S4 at the paper budget": with the observer
test as a constraint it lands within 0.1 % of the best known in 10 of 10 seeds, where
PSO does in 0 and CMA-ES in 0. CMA-ES was not kept: worse on every seed, and
``import cma`` pulls in matplotlib and scipy.stats (seconds); the benchmark still
runs it (``benchmarks/optimizer_quality.py``, with ``cma`` installed).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

import numpy as np

from . import pso
from .pso import PSOResult, PSOSettings

Fitness = Callable[..., np.ndarray]


class Budget:
    """One run's evaluations: maps to the box, counts, records and keeps the best.

    Every method but PSO searches the unit box and evaluates through :meth:`evaluate`,
    so the budget, the bounds, the record in the result and the progress bar exist
    once. ``space`` maps unit coordinates ``u`` to the box: ``"linear"`` is
    ``lower + u (upper - lower)``, ``"log"`` is ``lower (upper / lower)^u`` (positive
    bounds), which gives a gain between 1 and 10 the room of one between 1000 and
    10000.
    """

    def __init__(
        self, fitness: Fitness, s: PSOSettings, progress: bool, desc: str, space: str = "linear"
    ):
        from tqdm import tqdm

        self.fitness, self.s, self.space = fitness, s, space
        if space not in ("linear", "log"):
            raise ValueError(f"space must be 'linear' or 'log', not {space!r}")
        if space == "log" and not min(s.lower) > 0:
            raise ValueError("a log-scaled search needs positive lower bounds")
        self.takes_bound = pso._takes_bound(fitness)
        self.lo, self.hi = np.array(s.lower), np.array(s.upper)
        self.generations = s.iterations
        self.history: list[float] = []
        self.all_f: list[np.ndarray] = []
        self.all_pos: list[np.ndarray] = []
        self.best = (self.lo + self.hi) / 2
        self.best_f = math.inf
        self.start = time.perf_counter()
        self.bar = tqdm(
            total=s.iterations,
            desc=desc,
            file=sys.stderr,
            disable=not progress,
            dynamic_ncols=True,
            leave=False,
        )

    @property
    def left(self) -> int:
        """Generations not yet evaluated."""
        return self.generations - len(self.history)

    def position(self, u: np.ndarray) -> np.ndarray:
        """The box's points at unit coordinates ``u`` (rows), clipped against round-off."""
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        if self.space == "log":
            x = self.lo * (self.hi / self.lo) ** u
        else:
            x = self.lo + u * (self.hi - self.lo)
        return np.clip(x, self.lo, self.hi)

    def evaluate(self, u: np.ndarray, bound: np.ndarray | None = None) -> np.ndarray:
        """Scores of one generation (``particles`` x D unit coordinates); non-finite
        scores become inf.

        ``bound`` reaches the fitness only with ``settings.prune`` (and a fitness that
        takes it); the caller promises that a score above ``bound[i]`` changes nothing.
        """
        if self.left <= 0:
            raise RuntimeError("the evaluation budget is spent")
        pos = self.position(u)
        if pos.shape != (self.s.particles, self.s.dimensions):
            raise ValueError(f"a generation is {self.s.particles} x {self.s.dimensions}")
        if self.takes_bound:
            use = bound if (bound is not None and self.s.prune) else np.full(len(pos), math.inf)
            # a copy: the method's own record must not change under the fitness
            f = np.asarray(self.fitness(pos, np.array(use, dtype=float)), dtype=float)
        else:
            f = np.asarray(self.fitness(pos), dtype=float)
        if f.shape != (len(pos),):
            raise ValueError(f"fitness returned shape {f.shape}, expected ({len(pos)},)")
        f = np.where(np.isfinite(f), f, math.inf)
        j = int(np.argmin(f))
        if f[j] < self.best_f:
            self.best, self.best_f = pos[j].copy(), float(f[j])
        self.history.append(self.best_f)
        self.all_f.append(f)
        self.all_pos.append(pos)
        self.bar.update(1)
        self.bar.set_postfix_str(f"best W={self.best_f:.4g}", refresh=False)
        return f

    def result(self, **info) -> PSOResult:
        self.bar.close()
        return PSOResult(
            best=self.best,
            best_fitness=self.best_f,
            history=np.array(self.history),
            fitness=np.array(self.all_f),
            positions=np.array(self.all_pos),
            settings=self.s,
            wall_time=time.perf_counter() - self.start,
            info=dict(info),
        )


def _pso(fitness: Fitness, s: PSOSettings, progress: bool, desc: str) -> PSOResult:
    return pso.minimize(fitness, s, progress=progress, desc=desc)


def latin_hypercube(rng: np.random.Generator, m: int, d: int) -> np.ndarray:
    """``m`` points in [0, 1)^d, one in each of ``m`` equal slices of every dimension
    (scipy.stats.qmc's would do, but importing scipy.stats costs seconds)."""
    slices = np.argsort(rng.random((m, d)), axis=0)  # a random permutation per column
    return (slices + rng.random((m, d))) / m


def _de(
    fitness: Fitness,
    s: PSOSettings,
    progress: bool,
    desc: str,
    strategy: str = "rand1bin",
    finish: str = "best1bin",
    finish_share: float = 0.2,
    mutation: float | tuple[float, float] = (0.5, 1.0),
    recombination: float = 0.7,
    space: str = "log",
) -> PSOResult:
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

    Pruning: scipy keeps a trial iff its score <= its target's; :func:`_de_stage`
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
            population = _de_stage(budget, rng, population, name, generations, mutation,
                                   recombination)  # fmt: skip
    return budget.result(method="de", strategy=strategy, finish=finish, last=last, space=space)


def _de_stage(budget, rng, population, strategy, generations, mutation, recombination):
    """``generations`` of scipy's DE from ``population`` (unit box); its final one."""
    from scipy.optimize import differential_evolution

    targets: np.ndarray | None = None

    def generation(x: np.ndarray) -> np.ndarray:  # scipy passes D x S
        nonlocal targets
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


#: method name -> the function that runs it, ``(fitness, settings, progress, desc,
#: **options)``; :func:`minimize` dispatches through this table.
METHODS: dict[str, Callable[..., PSOResult]] = {"pso": _pso, "de": _de}


def check_method(method: str) -> str:
    """``method`` if it is known, else ValueError naming the choices."""
    if method not in METHODS:
        raise ValueError(f"unknown optimizer method {method!r}; choose one of {list(METHODS)}")
    return method


def minimize(
    fitness: Fitness,
    settings: PSOSettings | None = None,
    progress: bool = True,
    desc: str | None = None,
    **options,
) -> PSOResult:
    """Minimise ``fitness`` with ``settings.method`` on ``iterations x particles``
    evaluations; ``options`` go to that method (e.g. DE's ``strategy``)."""
    s = settings or PSOSettings()
    run = METHODS[check_method(s.method)]
    return run(fitness, s, progress, desc or s.method.upper(), **options)
