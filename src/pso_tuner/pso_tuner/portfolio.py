"""A portfolio on one budget: restarts of DE, random points with a pattern search, and
a walk along the best valley's floor.

One run of any global optimiser lands in a wide poor basin most of the time where the
good gains are rare (a narrow well of the ITAE): the issue the tuning benchmark
measures over many plants (BENCHMARKS.md "Tuning over problem instances"). On NTSM
plants in SI units the good gains lie on thin sheets: the shaft's first stop lands on
the target and the loop holds it; a few thousandths of the log box off, the ESO winds
up, the shaft breaks away and hunts (a plateau 1000x higher). Across a sheet the score
is a V some 1e-6 of the box wide at its floor; along it the score falls towards where
the sheet meets a face of the box. The portfolio spends the ``iterations x particles``
budget in four parts (``shares`` gives the first three; the walk has the rest):

1. explore (20 %): ``restarts`` independent differential evolutions (:mod:`de`,
   log-scaled gains), each from its own Latin hypercube and seed, ``rand1bin`` then
   ``best1bin``: independent chances at a well, and the wide wells of paper units;
2. main (30 %): one DE run whose first population holds the best distinct points the
   restarts reached (a third of it) and fresh Latin-hypercube points: it takes the best
   well found to its floor and keeps looking (on the SI plants it finds most sheets);
3. sample and polish (25 %): a compass (pattern) search from each search's best point,
   in the same log box: poll ``2 D`` points at +-step along each axis, move to the best
   poll point that improves, halve the step where none does. A centre within ``agree``
   of the run's best goes on down to ``deep_step`` (1e-7), any other stops at
   ``min_step``. Stick-slip makes the ITAE rough at small scales, which a pattern
   search tolerates and a gradient does not. Rows a generation has left over go to
   random points, drawn a little beyond the box and clipped so that some lie on its
   faces (where the best gains of many plants are); one that leads is polished, and
   once every search has ended the next distinct good point is polished;
4. walk (25 %): :mod:`valley`'s walk from the run's best point, which keeps to a
   sheet's floor where the compass search, stepping along the axes, leaves it; then
   from the next best distinct point. Its rows a generation has left over go to random
   points too.

Every candidate counts against the budget, pruned or not, and the run never exceeds it.
Pruning is exact: a DE trial is bounded by its target, a poll point by its centre's
score (only an improvement moves the centre), a random point by the run's best, a
walk's point by the score above which the walk takes it as inf.

The result's ``info`` says how many searches (the restarts and the main run)
``agreed`` on the best point: their polished best within ``agree`` (10 %) of the run's
best score, or within ``apart`` of its point or of the start of the walk that ended
there. One search alone finding it means the good region is narrow for this budget,
and :func:`minimize` warns.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from . import de, pso, valley
from .budget import Budget, Fitness, latin_hypercube
from .settings import OptimizerResult, OptimizerSettings


class Polish:
    """Batched compass searches in the unit box, one centre per start.

    Each centre's poll points are evaluated in the generations :meth:`rows` hands out;
    once a centre's whole poll is scored, :meth:`scored` moves it or halves its step.
    """

    def __init__(self, dims: int, step: float, min_step: float, apart: float,
                 deep_step: float, lead: float):  # fmt: skip
        self.d, self.step0, self.min_step, self.apart = dims, step, min_step, apart
        self.deep_step, self.lead = deep_step, lead
        self.best = math.inf  # the run's best score, which decides how deep a centre goes
        self.centres: list[dict] = []
        self.pending: list[tuple[int, np.ndarray]] = []  # (centre, point) not yet handed out

    def start(self, u: np.ndarray, f: float, tag: int) -> None:
        """A new centre at ``u`` (score ``f``) for restart ``tag`` (-1: none)."""
        c = {"u": np.array(u, float), "f": float(f), "step": self.step0, "tag": tag,
             "polls": [], "waiting": 0, "done": False}  # fmt: skip
        self.centres.append(c)
        self._poll(len(self.centres) - 1)

    def _poll(self, i: int) -> None:
        c = self.centres[i]
        eye = np.eye(self.d) * c["step"]
        points = np.clip(np.concatenate([c["u"] + eye, c["u"] - eye]), 0.0, 1.0)
        c["polls"], c["waiting"] = [], len(points)
        self.pending.extend((i, p) for p in points)

    @property
    def active(self) -> bool:
        return bool(self.pending)

    def rows(self, m: int) -> tuple[list[int], np.ndarray, np.ndarray]:
        """Up to ``m`` pending poll points: (their centres, points, bounds)."""
        take, self.pending = self.pending[:m], self.pending[m:]
        owners = [i for i, _ in take]
        pts = np.array([p for _, p in take]).reshape(len(take), self.d)
        return owners, pts, np.array([self.centres[i]["f"] for i in owners])

    def scored(self, owners: list[int], pts: np.ndarray, f: np.ndarray, best: float) -> None:
        self.best = best
        for i, p, fi in zip(owners, pts, f, strict=True):
            c = self.centres[i]
            c["polls"].append((fi, p))
            c["waiting"] -= 1
            if c["waiting"] == 0:
                self._move(i)

    def _move(self, i: int) -> None:
        c = self.centres[i]
        fb, pb = min(c["polls"], key=lambda t: t[0])
        if fb < c["f"]:
            c["u"], c["f"] = pb.copy(), float(fb)
        else:
            c["step"] /= 2
        leads = c["f"] <= self.best * (1 + self.lead)
        if c["step"] < (self.deep_step if leads else self.min_step) or not math.isfinite(c["f"]):
            c["done"] = True
        else:
            self._poll(i)


def _distinct_best(budget: Budget, n: int, apart: float, taken: list[np.ndarray]):
    """Up to ``n`` of the best points evaluated so far (unit coordinates), each at least
    ``apart`` (max-norm) from the others and from ``taken``."""
    x, f = budget.exact()
    x = budget.unit(x)
    out = []
    for j in np.argsort(f, kind="stable"):
        if not math.isfinite(f[j]) or len(out) >= n:
            break
        if all(np.max(np.abs(x[j] - t)) >= apart for t in taken + [u for u, _ in out]):
            out.append((x[j], float(f[j])))
    return out


def minimize(
    fitness: Fitness,
    s: OptimizerSettings,
    progress: bool,
    desc: str,
    restarts: int = 3,
    shares: tuple[float, float, float] = (0.2, 0.3, 0.25),
    step: float = 0.05,
    min_step: float = 2e-4,
    deep_step: float = 1e-7,
    apart: float = 0.05,
    agree: float = 0.1,
    mutation: float | tuple[float, float] = (0.5, 1.0),
    recombination: float = 0.7,
    walk: valley.WalkConfig | None = None,
) -> OptimizerResult:
    """The portfolio on ``s.iterations x s.particles`` evaluations (see the module).
    With fewer than 5 particles, too few for a DE population, it runs the paper's PSO
    (``info["ran"]`` says so).

    ``shares`` of the generations: the ``restarts`` exploring DE runs, the main DE run,
    the polish; the valley walks have the rest (``walk``: their settings). ``step``
    and ``min_step`` are the compass search's first and last step in the unit log box;
    ``apart`` how far apart (max-norm, unit box) the elites the main run starts from
    lie; ``agree`` the share above the best score within which a search's polished end
    counts as agreeing (as does one that ends within ``apart`` of the best point).
    """
    if s.particles < 5:  # no DE population: the paper's PSO, said so in the result
        res = pso.minimize(fitness, s, progress=progress, desc=desc)
        res.info.update(method="portfolio", ran="pso", restarts=1, agreed=1)
        return res
    if restarts < 1 or len(shares) != 3 or min(shares) < 0 or not 0 < sum(shares) <= 1:
        raise ValueError("restarts must be >= 1 and shares three non-negative parts of 1")
    budget = Budget(fitness, s, progress, desc, "log")
    seeds = np.random.SeedSequence(s.seed).spawn(restarts + 2)
    explore = int(round(shares[0] * s.iterations))
    restarts = max(1, min(restarts, explore // 4)) if explore >= 4 else 0
    main = max(2, int(round(shares[1] * s.iterations)))
    ends = []  # each search's best: (unit point, score); the main run's last
    for r in range(restarts):
        gens = explore // restarts + (r < explore % restarts)
        g0 = len(budget.history)
        population = latin_hypercube(np.random.default_rng(seeds[r]), s.particles, s.dimensions)
        _de_run(budget, np.random.default_rng(seeds[r]), population, gens, mutation,
                recombination)  # fmt: skip
        ends.append(_best_since(budget, g0))
    g0 = len(budget.history)
    rng = np.random.default_rng(seeds[-2])
    population = _elite_population(budget, rng, apart) if restarts else None
    if population is None:
        population = latin_hypercube(rng, s.particles, s.dimensions)
    _de_run(budget, rng, population, min(main, budget.left), mutation, recombination)
    ends.append(_best_since(budget, g0))
    polish = Polish(s.dimensions, step, min_step, apart, deep_step, agree)
    for r, (u, f) in enumerate(ends):
        polish.start(u, f, r)
    rng = np.random.default_rng(seeds[-1])
    walking = s.iterations - int(round(sum(shares) * s.iterations))
    _polish(budget, polish, rng, until=min(walking, budget.left))
    walks = _walks(budget, rng, apart, valley.WalkConfig() if walk is None else walk)
    return _result(budget, polish, ends, agree, apart, walks)


def _result(budget, polish: Polish, ends: list, agree: float, apart: float,
            walks: list) -> OptimizerResult:  # fmt: skip
    """The run's result, with how many searches agreed on its best; warns if one alone.
    A search agrees where its polished end lies near the best point, or near the start
    of the valley walk that ended there."""
    finals, near = [], []
    best_u = budget.unit(budget.best[None, :])[0]

    def close(a, b):
        return b is not None and bool(np.max(np.abs(a - b)) < apart)

    led = [u0 for u0, end in walks if close(best_u, end)]
    for r, (u, f) in enumerate(ends):
        polished = [(c["f"], c["u"]) for c in polish.centres if c["tag"] == r]
        f, u = min([(f, u), *polished], key=lambda t: t[0])
        finals.append(f)
        near.append(close(u, best_u) or any(close(u, u0) for u0 in led))
    best, n = budget.best_f, len(ends)
    agreed = 0
    if math.isfinite(best):
        agreed = sum(f <= best * (1 + agree) or at for f, at in zip(finals, near, strict=True))
    res = budget.result(method="portfolio", restarts=n, agreed=int(agreed),
                        search_scores=finals, polished=len(polish.centres),
                        walks=len(walks))  # fmt: skip
    if n > 1 and agreed < 2:
        warnings.warn(
            f"portfolio: only {agreed} of {n} searches reached the best score {best:.4g} "
            f"(within {agree:.0%}){_ELSEWHERE if agreed == 0 else ''}: the good gains "
            "are rare on this problem at this budget; a larger budget or another seed "
            "may find better ones",
            RuntimeWarning,
            stacklevel=3,
        )
    return res


#: what a warning adds when no search but a polish of another point found the best
_ELSEWHERE = "; the polish of another good point found it"


def agreement(info: dict) -> tuple[bool, str] | None:
    """(warn?, a line saying how many searches agreed on the best point) of a result's
    ``info``; None where no portfolio ran."""
    if "agreed" not in info or info.get("ran") == "pso":
        return None
    text = f"{info['agreed']} of {info['restarts']} searches agreed on the best point"
    if info["restarts"] > 1 and info["agreed"] < 2:
        return True, (f"{text}: the good gains are rare on this problem at this budget; "
                      "more iterations or another seed may find better ones")  # fmt: skip
    return False, text


def _elite_population(budget: Budget, rng, apart: float) -> np.ndarray:
    """The main run's first population: a third of it the best distinct points the
    restarts reached, the rest a Latin hypercube."""
    m, d = budget.s.particles, budget.s.dimensions
    elite = [u for u, _ in _distinct_best(budget, max(1, m // 3), apart, [])]
    fresh = latin_hypercube(rng, m, d)
    if elite:  # none where every candidate so far scored inf (all screened out)
        fresh[: len(elite)] = np.asarray(elite)
    return fresh


def _de_run(budget: Budget, rng, population, generations: int, mutation, recombination):
    """One DE run of ``generations`` from ``population``: rand1bin, then best1bin for
    the last fifth (de.minimize's two stages)."""
    last = generations // 5 if generations >= 10 else 0
    for name, gens in (("rand1bin", generations - last), ("best1bin", last)):
        if gens:
            population = de.stage(budget, rng, population, name, gens, mutation, recombination)


def _best_since(budget: Budget, g0: int) -> tuple[np.ndarray, float]:
    """The best point (unit coordinates) and score of the generations from ``g0``."""
    f = np.concatenate(budget.all_f[g0:])
    x = np.concatenate(budget.all_pos[g0:])
    j = int(np.argmin(f))
    return budget.unit(x[j : j + 1])[0], float(f[j])


def _sample(rng, n: int, d: int, reach: float = 0.1) -> np.ndarray:
    """``n`` random points of the unit box, drawn from ``[-reach, 1 + reach]`` and
    clipped: a share on the box's faces and edges, where good gains often lie."""
    return np.clip(rng.uniform(-reach, 1.0 + reach, (n, d)), 0.0, 1.0)


def _polish(budget: Budget, polish: Polish, rng, until: int = 0) -> None:
    """The compass searches until ``until`` generations are left; spare rows go to
    random points."""
    m, d = budget.s.particles, budget.s.dimensions
    while budget.left > until:
        owners, pts, bounds = polish.rows(m)
        spare = m - len(owners)
        u = np.concatenate([pts, _sample(rng, spare, d)]) if spare else pts
        bound = np.concatenate([bounds, np.full(spare, budget.best_f)])
        f = budget.evaluate(u, bound=bound)
        polish.scored(owners, pts, f[: len(owners)], budget.best_f)
        if spare and np.min(f[len(owners) :]) <= budget.best_f:
            j = len(owners) + int(np.argmin(f[len(owners) :]))
            polish.start(u[j], float(f[j]), -1)  # a random point that leads: polish it
        if not polish.active:  # every search ended: polish the next distinct good point
            taken = [c["u"] for c in polish.centres]
            for u0, f0 in _distinct_best(budget, 1, polish.apart, taken):
                polish.start(u0, f0, -1)


def _walks(budget: Budget, rng, apart: float, cfg: valley.WalkConfig) -> list:
    """Valley walks (:mod:`valley`) on the generations left, the first from the run's
    best point, each next one from the best point at least ``apart`` from where the
    walks so far began and ended; spare rows go to random points. Each walk's (start,
    end), the end None where the budget ran out first."""
    m, d = budget.s.particles, budget.s.dimensions
    taken: list[np.ndarray] = []
    walks = []
    while budget.left > 0:
        start = _distinct_best(budget, 1, apart, taken)
        if not start:  # nothing finite, or every good point walked: look elsewhere
            budget.evaluate(_sample(rng, m, d))
            continue
        u0, f0 = start[0]
        taken.append(u0)
        end = _walk(budget, valley.walk(u0, f0, cfg), rng)
        walks.append((u0, end if end is not None else budget.unit(budget.best[None, :])[0]))
        if end is not None:
            taken.append(end)
    return walks


def _walk(budget: Budget, gen, rng) -> np.ndarray | None:
    """Run one walk on the budget, its rows in generations padded with random points;
    the point it ended at (None where the budget ran out first)."""
    m, d = budget.s.particles, budget.s.dimensions
    try:
        pts, bounds = next(gen)
        while True:
            f = np.empty(len(pts))
            for a in range(0, len(pts), m):
                if budget.left <= 0:
                    return None
                chunk = pts[a : a + m]
                spare = m - len(chunk)
                u = np.concatenate([chunk, _sample(rng, spare, d)]) if spare else chunk
                bound = np.concatenate([bounds[a : a + m], np.full(spare, budget.best_f)])
                f[a : a + len(chunk)] = budget.evaluate(u, bound=bound)[: len(chunk)]
            pts, bounds = gen.send(f)
    except StopIteration as stop:
        return stop.value[0]
