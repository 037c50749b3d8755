"""Global-best particle swarm optimisation with inertia (paper §5, eqs. 22-24).

``v <- w v + c1 r1 (P - l) + c2 r2 (G - l)``, ``l <- l + v``, with ``r1, r2 ~ U[0, 1]``
drawn per particle and dimension, velocities clamped to a fraction of each dimension's
range and positions clipped to the bounds (model.md "Tuning"). One seeded numpy
Generator draws everything, and the fitness is deterministic, so a seed fixes the run.

:func:`minimize` is the bare optimiser on any batch fitness; :class:`EpisodeFitness`
scores controller gain vectors by the ITAE of simulated episodes (the batch
simulator's fast path), with the observer-stability screening model.md asks for:
a linear ESO that fails Routh-Hurwitz (``b1 b2 > b3``) scores worst without an
episode; for the nonlinear ESO the small-signal test only counts and warns.
"""

from __future__ import annotations

import inspect
import math
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from adrc_controller.config import (
    G_B1,
    G_B2,
    G_B3,
    G_DELTA,
    G_LINEAR,
    GAIN_FIELDS,
    ControllerConfig,
)
from adrc_controller.eso import hurwitz_stable

from . import sim

#: Settings that enter the kernel's gain row unchanged: a particle dimension writes
#: them straight into it.
DIRECT_GAINS = ("beta1", "beta2", "beta3", "kp", "kd", "r", "b0",
                "ntsm_beta", "ntsm_k", "ntsm_lg", "ntsm_eta")  # fmt: skip
#: Index in the gain row of each of DIRECT_GAINS.
GAIN_INDEX = {name: GAIN_FIELDS.index(name) for name in DIRECT_GAINS}


@dataclass(frozen=True)
class PSOSettings:
    """The optimiser's settings; the defaults are the paper's (model.md "Tuning")."""

    iterations: int = 250  # G: swarm evaluations
    particles: int = 30  # m
    inertia: float = 0.6  # omega
    c1: float = 1.5  # pull towards the particle's own best
    c2: float = 1.5  # pull towards the swarm's best
    parameters: tuple[str, ...] = ("beta1", "beta2", "beta3")  # D = 3, the ESO gains
    lower: tuple[float, ...] = (1.0, 1.0, 1.0)
    upper: tuple[float, ...] = (200.0, 5000.0, 20000.0)
    velocity_fraction: float = 0.2  # |v_d| <= this share of (upper_d - lower_d)
    seed: int = 0
    screen: bool = True  # skip linear-ESO candidates that fail Routh-Hurwitz
    # also skip nonlinear-ESO candidates that fail the small-signal test (model.md only
    # counts them): the observer test as a constraint, not a warning
    observer_constraint: bool = False
    # stop an episode once it is sure to score worse than the particle's own best: the
    # swarm's moves are unchanged (exact); that particle's score is then reported as inf
    prune: bool = True
    # the optimiser optimizers.minimize runs on this budget (iterations x particles
    # evaluations): "pso" is this module's, the paper's; see optimizers.METHODS
    method: str = "pso"
    # minimum loop margins a candidate must keep on the plant's linear part (0: none),
    # with margin_delay samples of computation delay (pso_tuner.analysis): a candidate
    # short of them is screened out like an unstable observer. NLSEF law only
    min_gain_margin_db: float = 0.0
    min_phase_margin_deg: float = 0.0
    margin_delay: int = 1

    def __post_init__(self):
        object.__setattr__(self, "parameters", tuple(self.parameters))
        object.__setattr__(self, "lower", tuple(float(x) for x in self.lower))
        object.__setattr__(self, "upper", tuple(float(x) for x in self.upper))
        d = len(self.parameters)
        if d == 0 or len(self.lower) != d or len(self.upper) != d:
            raise ValueError("parameters, lower and upper need the same, non-zero length")
        if not all(lo < hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise ValueError(f"every lower bound must be below its upper bound: {self}")
        if self.iterations < 1 or self.particles < 1:
            raise ValueError("iterations and particles must be >= 1")
        if not 0 < self.velocity_fraction <= 1:
            raise ValueError("velocity_fraction must be in (0, 1]")
        from .optimizers import check_method  # here: optimizers imports this module

        check_method(self.method)
        self.margins  # noqa: B018 (checks the margin settings now)

    @property
    def margins(self):
        """The :class:`analysis.MarginRequirement` of these settings."""
        from .analysis import MarginRequirement

        return MarginRequirement(
            self.min_gain_margin_db, self.min_phase_margin_deg, self.margin_delay
        )

    @property
    def dimensions(self) -> int:
        return len(self.parameters)

    def replace(self, **changes) -> PSOSettings:
        from dataclasses import replace

        return replace(self, **changes)


@dataclass
class PSOResult:
    """Outcome of :func:`minimize`.

    ``history[g]`` is the swarm's best fitness after iteration ``g`` (the paper's
    Fig. 9); ``fitness[g]`` and ``positions[g]`` every particle's score and place at it.
    With :class:`EpisodeFitness`, inf marks a candidate screened out or an episode
    stopped early because it was sure to score worse than that particle's best.
    """

    best: np.ndarray
    best_fitness: float
    history: np.ndarray
    fitness: np.ndarray
    positions: np.ndarray
    settings: PSOSettings
    wall_time: float = 0.0
    info: dict = field(default_factory=dict)

    def best_values(self) -> dict[str, float]:
        return dict(zip(self.settings.parameters, self.best.tolist(), strict=True))


def minimize(
    fitness: Callable[[np.ndarray, np.ndarray], np.ndarray],
    settings: PSOSettings | None = None,
    progress: bool = True,
    desc: str = "PSO",
) -> PSOResult:
    """Minimise ``fitness`` (m x D positions -> m scores) by global-best PSO.

    A fitness that takes a second argument gets ``bound``: ``bound[i]`` is particle
    ``i``'s best score so far (inf without pruning, and in the first iteration). Where
    the true score exceeds it, the fitness may return any value above it instead (inf,
    say): only "better than the bound or not" enters the updates, so the run is the
    same. Non-finite scores count as the worst. A tqdm bar on stderr shows the
    iterations and the best fitness so far (``progress=False`` hides it).
    """
    from tqdm import tqdm

    s = settings or PSOSettings()
    takes_bound = _takes_bound(fitness)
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
    return PSOResult(
        best=gbest,
        best_fitness=gbest_f,
        history=history,
        fitness=all_f,
        positions=all_pos,
        settings=s,
        wall_time=time.perf_counter() - start,
    )


def _takes_bound(fitness) -> bool:
    """Does ``fitness`` take a second (bound) argument?"""
    try:
        params = list(inspect.signature(fitness).parameters.values())
    except (TypeError, ValueError):
        return False
    positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return len(positional) >= 2 or any(p.kind is p.VAR_POSITIONAL for p in params)


def eso_gains_of(row: np.ndarray) -> tuple[float, float, float]:
    return float(row[G_B1]), float(row[G_B2]), float(row[G_B3])


def observer_check(row: np.ndarray) -> tuple[bool, bool]:
    """(is the ESO linear, does it pass Routh-Hurwitz) for one gain row.

    Nonlinear ESOs are tested on fal's small-signal gains (model.md "Tuning").
    """
    linear = row[G_LINEAR] != 0.0
    kind = "linear" if linear else "nonlinear"
    return linear, hurwitz_stable(eso_gains_of(row), float(row[G_DELTA]), kind)


class EpisodeFitness:
    """ITAE of one simulated episode per particle, for PSO over controller gains.

    ``batch`` (from :func:`sim.make_batch`) is the episode every particle runs; its
    gain rows are the base the particle's dimensions ``parameters`` overwrite. Counts
    episodes simulated, candidates screened out (linear ESO, Routh-Hurwitz fails)
    and nonlinear-ESO candidates that fail the small-signal test (only counted).
    """

    def __init__(
        self,
        batch: sim.Batch,
        parameters: Sequence[str],
        base: ControllerConfig,
        screen: bool = True,
        margins=None,
        observer_constraint: bool = False,
    ):
        self.batch = batch
        self.parameters = tuple(parameters)
        self.base = base
        self.screen = screen
        self.observer_constraint = observer_constraint
        # (plant, analysis.MarginRequirement): candidates short of the margins on that
        # plant's linear part are screened out
        self.margins = margins if margins is not None and margins[1].active else None
        if self.margins is not None:
            self._check_margins_apply()
        self.margin_screened = 0
        self.base_gains = base.gains()
        self.simulated = 0
        self.screened = 0
        self.small_signal_unstable = 0
        self.samples = 0  # closed-loop samples simulated (fewer than episodes x length
        # when pruning stops episodes early)
        self.pruned = 0  # episodes stopped early

    def gain_rows(self, pos: np.ndarray) -> np.ndarray:
        """One kernel gain row per particle position (m x D)."""
        G = np.tile(self.base_gains, (pos.shape[0], 1))
        direct = all(p in GAIN_INDEX for p in self.parameters)
        for i, row in enumerate(pos):
            if direct:  # the fast way: write the gains into the row
                for name, value in zip(self.parameters, row, strict=True):
                    G[i, GAIN_INDEX[name]] = value
            else:  # derived gains (omega_o, omega_c, ...): let the config compute them
                values = dict(zip(self.parameters, row.tolist(), strict=True))
                G[i] = self.base.replace(**values).gains()
        return G

    def _check_margins_apply(self):
        from .analysis import linear_gains

        linear_gains(self.base)  # NotLinearisable (a ValueError) for NTSM: say so now
        try:
            self.base.replace(**dict.fromkeys(self.parameters, 1.0))
        except (TypeError, ValueError) as err:
            raise ValueError(
                f"margins need tuned parameters that are controller settings: {err}"
            ) from None

    def screen_margins(self, pos: np.ndarray, active: np.ndarray) -> None:
        """Clear ``active`` for the candidates short of the required margins."""
        if self.margins is None:
            return
        plant, need = self.margins
        for i in np.flatnonzero(active):
            cfg = self.base.replace(**dict(zip(self.parameters, pos[i].tolist(), strict=True)))
            if not need.met(plant, cfg):
                active[i] = False
                self.margin_screened += 1

    def __call__(self, pos: np.ndarray, bound: np.ndarray | None = None) -> np.ndarray:
        if pos.shape[0] != self.batch.n:  # the kernel would read past the batch's rows
            raise ValueError(f"{pos.shape[0]} positions for a batch of {self.batch.n}")
        G = self.gain_rows(pos)
        active = np.ones(G.shape[0], dtype=np.bool_)
        for i in range(G.shape[0]):
            linear, stable = observer_check(G[i])
            if linear and not stable and self.screen:
                active[i] = False
            elif not linear and not stable:
                self.small_signal_unstable += 1
                active[i] = not self.observer_constraint
        self.screen_margins(pos, active)
        self.screened += int(np.sum(~active))
        self.simulated += int(np.sum(active))
        self.batch.G = np.ascontiguousarray(G)
        W, used = sim.run_itae(self.batch, active, bound, return_used=True)
        self.samples += int(np.sum(used))
        # a stopped episode's partial sum is only a lower bound: report it as inf (worse
        # than that particle's best) so no one mistakes it for a score
        stopped = active & (used < self.batch.n_samples)
        self.pruned += int(np.sum(stopped))
        W[stopped] = math.inf
        return W


def best_of(fit, result, base, parameters):
    """The optimum's gain row; whether its ESO is linear and passes the observer test;
    its ControllerConfig, None where tuned beta1..3 meet a linear ESO (which takes its
    gains from omega_o, so they have no config form)."""
    best_row = fit.gain_rows(result.best[None, :])[0]
    linear, stable = observer_check(best_row)
    betas_on_linear = linear and any(p.startswith("beta") for p in parameters)
    config = None if betas_on_linear else base.replace(**result.best_values())
    return best_row, linear, stable, config


def tune(
    plant,
    base: ControllerConfig,
    reference: np.ndarray,
    settings: PSOSettings | None = None,
    progress: bool = True,
    initial_angle: float = 0.0,
    desc: str | None = None,
) -> PSOResult:
    """Tune ``settings.parameters`` of ``base`` on one episode of ``reference``, with
    the optimiser ``settings.method`` names (:func:`optimizers.minimize`; PSO by
    default).

    ``plant``: a PlantConfig; ``reference`` (rad) sets the episode length. The result's
    ``info`` holds the counts of :class:`EpisodeFitness`, the tuned config (None for
    beta1..3 of a linear ESO, which has no such fields) and gain row, whether
    its observer passes the stability test, and the fitness units (rad s^2).
    """
    s = settings or PSOSettings()
    batch = sim.make_batch(
        plant, np.tile(base.gains(), (s.particles, 1)), reference, initial_angle=initial_angle
    )
    fit = EpisodeFitness(
        batch,
        s.parameters,
        base,
        screen=s.screen,
        margins=(plant, s.margins),
        observer_constraint=s.observer_constraint,
    )
    from . import optimizers  # here: optimizers imports this module

    result = optimizers.minimize(fit, s, progress=progress, desc=desc)
    best_row, linear, stable, tuned = best_of(fit, result, base, s.parameters)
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
            f"{s.method.upper()}'s best ESO gains {eso_gains_of(best_row)} fail the small-signal "
            "Routh-Hurwitz test (fal gains near 0): the observer may limit-cycle or drift "
            "in episodes longer than the tuning one",
            RuntimeWarning,
            stacklevel=2,
        )
    return result
