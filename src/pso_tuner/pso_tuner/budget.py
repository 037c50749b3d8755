"""One run's evaluation budget, shared by the optimisers that search the unit box.

:class:`Budget` maps unit coordinates to the settings' box (linear or log), calls the
fitness one generation at a time, counts every candidate it starts (pruned or not),
keeps the best and the record an :class:`settings.OptimizerResult` holds, and shows a
progress bar. :func:`latin_hypercube` draws a stratified first population.
"""

from __future__ import annotations

import inspect
import math
import sys
import time
from collections.abc import Callable

import numpy as np

from .settings import OptimizerResult, OptimizerSettings

Fitness = Callable[..., np.ndarray]


def takes_bound(fitness) -> bool:
    """Does ``fitness`` take a second (bound) argument?"""
    try:
        params = list(inspect.signature(fitness).parameters.values())
    except (TypeError, ValueError):
        return False
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return len(positional) >= 2 or any(p.kind is p.VAR_POSITIONAL for p in params)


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
        self,
        fitness: Fitness,
        s: OptimizerSettings,
        progress: bool,
        desc: str,
        space: str = "linear",
    ):
        from tqdm import tqdm

        self.fitness, self.s, self.space = fitness, s, space
        if space not in ("linear", "log"):
            raise ValueError(f"space must be 'linear' or 'log', not {space!r}")
        if space == "log" and not min(s.lower) > 0:
            raise ValueError("a log-scaled search needs positive lower bounds")
        self.takes_bound = takes_bound(fitness)
        self.lo, self.hi = np.array(s.lower), np.array(s.upper)
        self.generations = s.iterations
        self.history: list[float] = []
        self.all_f: list[np.ndarray] = []
        self.all_pos: list[np.ndarray] = []
        self.all_bound: list[np.ndarray] = []  # the bound each score was asked under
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

    def unit(self, x: np.ndarray) -> np.ndarray:
        """The unit coordinates of the box's points ``x`` (rows): :meth:`position`'s
        inverse."""
        x = np.asarray(x, dtype=float)
        if self.space == "log":
            u = np.log(x / self.lo) / np.log(self.hi / self.lo)
        else:
            u = (x - self.lo) / (self.hi - self.lo)
        return np.clip(u, 0.0, 1.0)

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
        asked = np.full(len(pos), math.inf) if bound is None else np.array(bound, dtype=float)
        self.all_bound.append(asked)
        self.bar.update(1)
        self.bar.set_postfix_str(f"best W={self.best_f:.4g}", refresh=False)
        return f

    def exact(self) -> tuple[np.ndarray, np.ndarray]:
        """(every point so far, its score where pruning could not have hidden it, inf
        elsewhere): a score above the bound it was asked under is inf with pruning and
        finite without, so choices made from these are the same either way."""
        f = np.concatenate(self.all_f)
        known = np.where(f <= np.concatenate(self.all_bound), f, math.inf)
        return np.concatenate(self.all_pos), known

    def result(self, **info) -> OptimizerResult:
        self.bar.close()
        return OptimizerResult(
            best=self.best,
            best_fitness=self.best_f,
            history=np.array(self.history),
            fitness=np.array(self.all_f),
            positions=np.array(self.all_pos),
            settings=self.s,
            wall_time=time.perf_counter() - self.start,
            info=dict(info),
        )


def latin_hypercube(rng: np.random.Generator, m: int, d: int) -> np.ndarray:
    """``m`` points in [0, 1)^d, one in each of ``m`` equal slices of every dimension
    (scipy.stats.qmc's would do, but importing scipy.stats costs seconds)."""
    slices = np.argsort(rng.random((m, d)), axis=0)  # a random permutation per column
    return (slices + rng.random((m, d))) / m
