"""Robust tuning: controller gains scored over a spread of plants, not one plant.

A variation is the same plant model with other parameters (``PlantConfig.replace``,
drawn by :meth:`scenario.Spread.variations`). :class:`RobustFitness` takes the call of
:class:`objective.EpisodeFitness` (m x D positions [, bound] -> m scores) and runs the m x V
episodes of a call as one batch, row ``i*V + v`` candidate ``i`` on variation ``v``,
then aggregates each candidate's V scores (:class:`scenario.RobustScoring`: worst or
mean ITAE, an optional penalty on commanded voltage beyond a limit, observer screening
as a constraint or a warning). A backend (:mod:`distribute`) runs the batch, in this
process or over a Dask cluster, with the same figures.

:func:`robust_tune` runs the optimiser on it; :func:`evaluate` scores given gains over a
set of variations (a fresh set: the check that robust gains hold beyond the plants they
were tuned on). :func:`tune_scenario` and :func:`check_scenario` take both from a
scenario's [spread] and [robust] tables.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
from numba import njit

from adrc_controller.config import G_MPR, G_UMAX, ControllerConfig
from theodolite_plant.config import PlantConfig

from . import distribute, objective, optimizers, sim
from .scenario import RobustScoring, Scenario, ScenarioError, Spread
from .settings import OptimizerResult, OptimizerSettings

#: A mean-aggregated episode may stop once its own ITAE exceeds V x the candidate's
#: bound (its ITAE alone then puts the mean over the bound). The margin keeps that
#: true through the rounding of the V x bound product and of the mean's sum.
_MEAN_BOUND_MARGIN = 1e-9
#: Variations run one at a time before the others when at least 1/_OFTEN of the fully
#: scored candidates had their worst score on them (at most _MAX_STAGES such): on S4
#: three of 16 variations are the worst of nearly every candidate, and most candidates
#: of a PSO iteration are worse than their particle's best, so most stop after one or
#: two of those episodes.
_OFTEN = 20
_MAX_STAGES = 4


class VariationSet:
    """The kernel arrays of V plant variations on one reference and start angle.

    Every candidate's episodes share them; :meth:`batch` is the batch in which row
    ``r`` runs gain row ``G[r]`` on variation ``variation[r]``.
    """

    def __init__(
        self,
        plants: Sequence[PlantConfig],
        reference: np.ndarray,
        base: ControllerConfig | np.ndarray,
        initial_angle: float = 0.0,
    ):
        self.plants = tuple(plants)
        if not self.plants:
            raise ValueError("a variation set needs at least one plant")
        gains = base.gains() if isinstance(base, ControllerConfig) else np.asarray(base, float)
        self.base = sim.make_batch(
            self.plants, gains[None, :], reference, initial_angle=initial_angle
        )

    @property
    def V(self) -> int:
        return len(self.plants)

    @property
    def n_samples(self) -> int:
        return self.base.n_samples

    def batch(self, G: np.ndarray, variation: np.ndarray) -> sim.Batch:
        """Rows ``G[r]`` on variations ``variation[r]`` (the controllers start from the
        base batch's state, so every row must keep the base's model units)."""
        b = self.base
        if not np.all(G[:, G_MPR] == b.G[0, G_MPR]):
            raise ValueError("every gain row must keep the variation set's model units")
        C, R, NOISE, X0 = (np.ascontiguousarray(a[variation]) for a in (b.C, b.R, b.NOISE, b.X0))
        return sim.Batch(
            G=np.ascontiguousarray(G, dtype=np.float64),
            C=C,
            R=R,
            V=b.V,
            NOISE=NOISE,
            X0=X0,
            S0=b.S0,
            n=G.shape[0],
            n_samples=b.n_samples,
            sample_time=b.sample_time,
        )


@njit(cache=True)
def _itae_and_excess(Y, VR, UCMD, T, above, W, E):
    """ITAE of each trace row, summed as :func:`sim._itae_kernel` sums it (same terms,
    same order: the same bits), and the integral of ``max(|u_cmd| - above, 0)`` (V s)."""
    for i in range(Y.shape[0]):
        acc = 0.0
        excess = 0.0
        for k in range(Y.shape[1]):
            t = k * T
            acc += t * abs(VR[i, k] - Y[i, k])
            over = abs(UCMD[i, k]) - above
            if over > 0.0:
                excess += over
            elif over != over:  # a NaN command: as bad as it gets
                excess = math.inf
        W[i] = acc * T if math.isfinite(acc) else math.inf
        E[i] = excess * T


def score_rows(
    variations: VariationSet,
    G: np.ndarray,
    variation: np.ndarray,
    active: np.ndarray,
    bound: np.ndarray,
    penalty_above: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ITAE rad s^2, samples simulated, voltage excess V s) of every row.

    Inactive rows score inf. Without ``penalty_above`` the ITAE kernel runs with early
    exit at ``bound`` (see :func:`sim.run_itae`) and the excess is 0; with it the traces
    kernel runs every active row to the end, for the commanded voltage it records.
    """
    n = G.shape[0]
    if penalty_above is None:
        W, used = sim.run_itae(variations.batch(G, variation), active, bound, return_used=True)
        return W, used, np.zeros(n)
    W, used, E = np.full(n, math.inf), np.zeros(n, dtype=np.int64), np.zeros(n)
    idx = np.flatnonzero(active)
    if idx.size:
        tr = sim.run_traces(variations.batch(G[idx], variation[idx]))
        w, e = np.empty(idx.size), np.empty(idx.size)
        _itae_and_excess(tr.y, tr.v, tr.u_cmd, variations.base.sample_time, penalty_above, w, e)
        W[idx], E[idx], used[idx] = w, e, variations.n_samples
    return W, used, E


class RobustFitness(objective.EpisodeFitness):
    """Each candidate's aggregate score over V plant variations, for an optimiser.

    Counts (as :class:`objective.EpisodeFitness`, per episode): ``simulated`` episodes,
    ``samples``, ``pruned`` episodes stopped early; per candidate: ``candidates``,
    ``screened`` (scored worst without an episode), ``cut`` (found past their bound
    before all variations ran) and ``small_signal_unstable`` (run although their
    observer fails its stability test). ``last_scores`` (m x V): the last call's
    per-variation scores, inf where not run to the end.

    Bound (exact, as :func:`pso.minimize` allows): a candidate's score exceeds its bound
    as soon as one variation's score exceeds it (worst), or V times it (mean). So the
    variations that were most often the worst run first, one at a time (see
    :data:`_OFTEN`); only the candidates still within their bound run the next, and
    every episode stops once past it (the ITAE kernel's early exit; with a voltage
    penalty the episodes run to the end). A candidate found past its bound reports inf.
    """

    def __init__(
        self,
        variations: VariationSet,
        parameters: Sequence[str],
        base: ControllerConfig,
        scoring: RobustScoring | None = None,
        backend: distribute.InProcess | distribute.DaskCluster | None = None,
        margins=None,
    ):
        self.scoring = scoring or RobustScoring()
        screen = self.scoring.screening != "warning"
        super().__init__(variations.base, parameters, base, screen=screen, margins=margins)
        self.variations = variations
        self.backend = backend or distribute.InProcess()
        self.penalty_above = _penalty_threshold(self.scoring, base.voltage_limit)
        self.candidates = 0
        self.cut = 0
        self.last_scores: np.ndarray | None = None
        # how often each variation was a fully scored candidate's worst: the most
        # frequent is the one to try first
        self.worst_counts = np.zeros(variations.V, dtype=np.int64)

    def _active(self, G: np.ndarray) -> np.ndarray:
        """Which candidates get episodes, by the scoring's screening rule."""
        rule = self.scoring.screening
        active = np.ones(G.shape[0], dtype=np.bool_)
        for i in range(G.shape[0]):
            linear, stable = objective.observer_check(G[i])
            if stable:
                continue
            if rule == "constraint" or (rule == "linear" and linear):
                active[i] = False
            else:
                self.small_signal_unstable += 1
        return active

    def _episode_bound(self, bound: np.ndarray | None, m: int) -> np.ndarray:
        """Each candidate's bound as the bound of each of its episodes (see class doc)."""
        if bound is None:
            return np.full(m, math.inf)
        bound = np.asarray(bound, dtype=np.float64)
        if self.scoring.aggregate == "worst":
            return bound
        return bound * self.variations.V * (1.0 + _MEAN_BOUND_MARGIN)

    def _run(self, G, cands, variations, limit, scores) -> None:
        """Episodes of candidates ``cands`` on ``variations`` into ``scores`` (m x V);
        an episode stopped past its candidate's ``limit`` scores inf."""
        if cands.size == 0 or variations.size == 0:
            return
        k = variations.size
        arrays = (
            np.repeat(G[cands], k, axis=0),
            np.tile(variations, cands.size),
            np.ones(cands.size * k, dtype=np.bool_),
            np.repeat(limit[cands], k),
        )
        W, used, excess = self.backend.rows(score_rows, self.variations, arrays, self.penalty_above)
        score = W if self.penalty_above is None else W + self.scoring.voltage_penalty * excess
        stopped = used < self.variations.n_samples
        score = np.where(stopped, math.inf, score)  # a partial sum is only a lower bound
        scores[np.repeat(cands, k), np.tile(variations, cands.size)] = score
        self.simulated += cands.size * k
        self.samples += int(np.sum(used))
        self.pruned += int(np.sum(stopped))

    def _stages(self) -> list[np.ndarray]:
        """Variations in the order they run: one at a time those that have often been
        a candidate's worst (most often first), then all the others at once."""
        total = int(self.worst_counts.sum())
        order = np.argsort(-self.worst_counts, kind="stable")
        often = [v for v in order[:_MAX_STAGES] if self.worst_counts[v] * _OFTEN >= total > 0]
        rest = np.setdiff1d(np.arange(self.variations.V), often)
        return [np.array([v]) for v in often] + ([rest] if rest.size else [])

    def __call__(self, pos: np.ndarray, bound: np.ndarray | None = None) -> np.ndarray:
        G = self.gain_rows(np.atleast_2d(pos))
        m = G.shape[0]
        active = self._active(G)
        self.screen_margins(np.atleast_2d(pos), active)
        limit = self._episode_bound(bound, m)
        scores = np.full((m, self.variations.V), math.inf)
        todo = np.flatnonzero(active)
        staged = np.any(np.isfinite(limit[todo]))
        stages = self._stages() if staged else [np.arange(self.variations.V)]
        for j, stage in enumerate(stages):
            self._run(G, todo, stage, limit, scores)
            if j < len(stages) - 1:  # drop the candidates already past their bound
                within = np.all(scores[np.ix_(todo, stage)] <= limit[todo, None], axis=1)
                self.cut += int(np.sum(~within))
                todo = todo[within]
        self.candidates += m
        self.screened += int(np.sum(~active))
        full = np.zeros(m, dtype=np.bool_)
        full[todo] = True
        full &= np.all(np.isfinite(scores), axis=1)
        np.add.at(self.worst_counts, np.argmax(scores[full], axis=1), 1)
        self.last_scores = scores
        out = scores.max(axis=1) if self.scoring.aggregate == "worst" else scores.mean(axis=1)
        out[~np.isin(np.arange(m), todo)] = math.inf
        return out


def _penalty_threshold(scoring: RobustScoring, voltage_limit: float) -> float | None:
    """The voltage (V) beyond which commands are penalised (the scoring's, else the
    controller's ``voltage_limit``), None without a penalty."""
    if scoring.voltage_penalty == 0.0:
        return None
    above = voltage_limit if scoring.penalty_above is None else scoring.penalty_above
    if not math.isfinite(above):
        raise ScenarioError(
            "robust: a voltage penalty needs penalty_above, the controller has no limit"
        )
    return float(above)


def _plants(plant, spread: Spread | None) -> tuple[PlantConfig, ...]:
    """The variations: ``spread``'s draws of ``plant``, or ``plant`` if a sequence."""
    if isinstance(plant, PlantConfig):
        return (plant,) if spread is None else spread.variations(plant)
    if spread is not None:
        raise ValueError("give one nominal plant with a spread, or the variations alone")
    return tuple(plant)


def robust_tune(
    plant: PlantConfig | Sequence[PlantConfig],
    base: ControllerConfig,
    reference: np.ndarray,
    settings: OptimizerSettings | None = None,
    spread: Spread | None = None,
    *,
    scoring: RobustScoring | None = None,
    initial_angle: float = 0.0,
    progress: bool = True,
    backend: distribute.InProcess | distribute.DaskCluster | None = None,
    desc: str = "robust PSO",
) -> OptimizerResult:
    """Tune ``settings.parameters`` of ``base`` over plant variations.

    ``plant``: the nominal plant with ``spread`` (its :meth:`Spread.variations`), or the
    variations themselves. ``scoring`` defaults to the worst ITAE with the screening
    ``settings.screen`` asks for. The result's ``info`` holds what :func:`tuning.tune`'s
    does (counts, tuned config and gain row, observer test), plus ``variations`` (V),
    ``scores`` (the best gains' per-variation scores) and the scoring.
    """
    s = settings or OptimizerSettings()
    if scoring is None:
        scoring = RobustScoring(screening="linear" if s.screen else "warning")
    vs = VariationSet(_plants(plant, spread), reference, base, initial_angle)
    # required margins (settings.min_*_margin_*) hold on the nominal plant's linear part
    # (the first variation when given variations only)
    nominal = plant if isinstance(plant, PlantConfig) else vs.plants[0]
    fit = RobustFitness(vs, s.parameters, base, scoring, backend, margins=(nominal, s.margins))
    result = optimizers.minimize(fit, s, progress=progress, desc=desc)
    best_row, _linear, stable, tuned = objective.best_of(fit, result, base, s.parameters)
    scores = evaluate(best_row, vs, scoring=scoring, backend=backend)
    result.info.update(
        simulated=fit.simulated,
        screened=fit.screened,
        candidates=fit.candidates,
        cut=fit.cut,
        samples=fit.samples,
        pruned=fit.pruned,
        samples_full=fit.simulated * vs.n_samples,
        small_signal_unstable=fit.small_signal_unstable,
        config=tuned,
        gains=best_row,
        observer_stable=stable,
        variations=vs.V,
        scores=scores,
        aggregate=scoring.aggregate,
        screening=scoring.screening,
        method=s.method,
        fitness_unit="rad*s^2",
    )
    if not stable and scoring.screening != "constraint":
        warnings.warn(
            f"robust tuning's best ESO gains {objective.eso_gains_of(best_row)} fail the observer "
            "stability test: the observer may limit-cycle or drift in longer episodes",
            RuntimeWarning,
            stacklevel=2,
        )
    return result


def evaluate(
    gains: ControllerConfig | np.ndarray,
    variations: VariationSet | Sequence[PlantConfig],
    reference: np.ndarray | None = None,
    *,
    initial_angle: float = 0.0,
    scoring: RobustScoring | None = None,
    backend: distribute.InProcess | distribute.DaskCluster | None = None,
) -> np.ndarray:
    """Each variation's score (rad s^2) of one gain set: its ITAE, plus the scoring's
    voltage penalty if it has one; no screening, no early exit.

    ``gains``: a controller or its gain row; ``variations``: a :class:`VariationSet`,
    or plants with the ``reference`` (rad) and ``initial_angle`` of the episode.
    """
    row = gains.gains() if isinstance(gains, ControllerConfig) else np.asarray(gains, float)
    if not isinstance(variations, VariationSet):
        if reference is None:
            raise ValueError("plants need the episode's reference")
        variations = VariationSet(variations, reference, row, initial_angle)
    scoring = scoring or RobustScoring()
    V = variations.V
    above = _penalty_threshold(scoring, float(row[G_UMAX]))
    arrays = (np.tile(row, (V, 1)), np.arange(V), np.ones(V, dtype=np.bool_), np.full(V, math.inf))
    be = backend or distribute.InProcess()
    W, _, excess = be.rows(score_rows, variations, arrays, above)
    return W + scoring.voltage_penalty * excess if above is not None else W


def tune_scenario(
    sc: Scenario,
    settings: OptimizerSettings | None = None,
    *,
    candidate: str | None = None,
    samples: int | None = None,
    seed: int | None = None,
    progress: bool = True,
    backend: distribute.InProcess | distribute.DaskCluster | None = None,
) -> OptimizerResult:
    """:func:`robust_tune` of a scenario's candidate (default its [pso] tune) over its
    [spread] (``samples`` variations from ``seed``: default the file's), scored by its
    [robust] table, with its [pso] settings over its PSO episode."""
    spread = _spread_of(sc)
    s = settings or sc.pso
    if s is None:
        raise ScenarioError(f"scenario {sc.id} has no [pso] settings")
    base = sc.candidate(candidate or sc.pso_tune).controller
    plants = spread.variations(sc.plant, samples, seed)
    ref = sc.reference.series(sc.n_samples(sc.pso_duration), sc.sample_time)
    return robust_tune(
        plants,
        base,
        ref,
        s,
        scoring=sc.robust,
        progress=progress,
        initial_angle=sc.reference.initial,
        backend=backend,
        desc=f"robust PSO {sc.id} x{len(plants)}",
    )


def check_scenario(
    sc: Scenario,
    gains: ControllerConfig | np.ndarray,
    *,
    samples: int | None = None,
    seed: int | None = None,
    backend: distribute.InProcess | distribute.DaskCluster | None = None,
) -> np.ndarray:
    """Per-variation scores of ``gains`` on the scenario's fresh set of variations
    (``check_samples`` from ``check_seed`` unless told), over its PSO episode."""
    spread = _spread_of(sc)
    n = spread.check_samples if samples is None else samples
    plants = spread.variations(sc.plant, n, spread.check_seed if seed is None else seed)
    ref = sc.reference.series(sc.n_samples(sc.pso_duration or None), sc.sample_time)
    return evaluate(
        gains, plants, ref, initial_angle=sc.reference.initial, scoring=sc.robust, backend=backend
    )


def _spread_of(sc: Scenario) -> Spread:
    if sc.spread is None:
        raise ScenarioError(f"scenario {sc.id} has no [spread] of its plant")
    return sc.spread
