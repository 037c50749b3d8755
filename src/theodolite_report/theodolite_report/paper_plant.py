"""Which plant did the paper simulate? Table 1's model family fitted to the paper's own
numbers.

The targets are the claim rows that state a number a plant decides: S1's and S2's
convergence times, S2's peak voltage and overshoot, Table 2's velocities, convergence
times and voltages (S3), and S4's times and steady errors with the paper's own gains.
Their paper values, metrics and candidates come from the rows in :mod:`.claims`; only
which S4 candidate carries the paper's number is said here (the paper's PSO gains are
candidate ``proposed``). Table 2's tracking errors are left out: no error definition
we can form gives them (S3-3).

The free parameters are the plant's inertia J, viscous coefficient kv, Coulomb
friction fc, the ratio fs/fc and the Stribeck velocity (the motor constants stay
Table 1's: the paper gives them and nothing it reports separates them from J). The
misfit of a plant is the mean of |ln(ours / paper)| over the targets, a target never
reached (no convergence) counting as a factor of 10; it is minimised by differential
evolution (scipy), seeded, for each model-units reading and friction model.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from pso_tuner import scenario as scenarios
from pso_tuner import sim

from .claims import CLAIMS, close

#: the S4 candidate that carries each S4 row's paper value(s), in the row's order
S4_CANDIDATES = {
    "S4-4": ("proposed",),
    "S4-6": ("conventional",),
    "S4-7": ("conventional",),
    "S4-8": ("proposed", "conventional"),
}
SWEEP_ROWS = ("S1-2", "S2-3", "S2-4", "S2-5", "S3-1", "S3-2", "S3-4")
#: free parameters: name, lower, upper, log scale (J, kv, fc: Table 1 units; ws: model units/s)
PARAMETERS = (
    ("J", 0.02, 20.0, True),
    ("kv", 0.0, 20.0, False),
    ("fc", 0.0, 6.0, False),
    ("fs_over_fc", 1.0, 3.0, False),
    ("omega_s", 0.005, 5.0, True),
)
MISS = math.log(10.0)  # the misfit of a target never reached
#: the TD's filter factor h0 (s) as a free parameter (reading R2: model.md fixes h0 = T)
H0 = ("h0", 0.001, 0.2, True)
#: where the voltage limit acts: as the claims judge them (the sweeps unlimited, S4 at
#: +-U0 in controller and driver), or in every scenario at both, the controller only,
#: the driver only, or nowhere (reading R4)
LIMITS = ("claims", "both", "controller", "driver", "none")


@dataclass(frozen=True)
class Target:
    row: str
    scenario: str
    candidate: int | str  # sweep: index; S4: key
    metric: str
    scale: float  # SI -> the paper's unit
    paper: float
    label: str

    def misfit(self, ours: float) -> float:
        if not math.isfinite(ours) or ours <= 0.0:
            return MISS
        return min(abs(math.log(ours / self.paper)), MISS)


def targets(rows=CLAIMS) -> list[Target]:
    """Every number of the paper a plant decides, from the claim rows."""
    by_id = {r.id: r for r in rows}
    out = []
    for rid in SWEEP_ROWS:
        r = by_id[rid]
        sc = scenarios.load(r.scenario)
        labels = sc.labels
        if isinstance(r.measure.pick, int):
            picks = [(r.measure.pick, r.paper)]
        else:
            picks = list(enumerate(r.paper))
        for i, value in picks:
            out.append(
                Target(rid, r.scenario, i, r.measure.metric, r.measure.scale, value, labels[i])
            )
    for rid, keys in S4_CANDIDATES.items():
        r = by_id[rid]
        values = r.paper if isinstance(r.paper, tuple) else (r.paper,)
        for key, value in zip(keys, values, strict=True):
            out.append(Target(rid, "S4", key, r.measure.metric, r.measure.scale, value, key))
    return out


def plant_values(x) -> dict:
    """Plant parameters of a point of the search space (and the controller's h0 where
    the point has a sixth coordinate, :data:`H0`)."""
    p = dict(zip((name for name, *_ in PARAMETERS), x[: len(PARAMETERS)], strict=True))
    out = {
        "J": p["J"],
        "kv": p["kv"],
        "fc": p["fc"],
        "fs": p["fc"] * p["fs_over_fc"],
        "omega_s": p["omega_s"],
    }
    if len(x) > len(PARAMETERS):
        out["h0"] = float(x[len(PARAMETERS)])
    return out


def with_limit(v, name: str, limit: str):
    """Scenario ``v`` (named ``name``) with the voltage limit acting where ``limit`` says."""
    if limit not in LIMITS:
        raise ValueError(f"limit must be one of {', '.join(LIMITS)}, not {limit!r}")
    u0 = v.plant.U0 if name == "S4" else scenarios.load("S4").plant.U0
    if limit == "claims":
        return v if name == "S4" else v.variant(voltage_limit=math.inf)
    if limit in ("both", "controller"):
        v = v.variant(voltage_limit=u0)
        return v if limit == "both" else v.replace(plant=v.plant.replace(U0=scenarios.NO_LIMIT_U0))
    v = v.variant(voltage_limit=math.inf)
    return v if limit == "none" else v.replace(plant=v.plant.replace(U0=u0))


def with_eso_substeps(v, substeps: int):
    """Scenario ``v`` with every candidate's ESO integrated in ``substeps`` Euler steps
    per sample (reading R3: many approach the exact zero-order-hold observer)."""
    cands = [
        dataclasses.replace(c, controller=c.controller.replace(eso_substeps=substeps))
        for c in v.candidates
    ]
    return v.replace(candidates=tuple(cands))


def with_motor_units(v, scale: dict):
    """Scenario ``v`` with its plant's motor constants multiplied by ``scale`` (e.g.
    ``{"ke": pi / 180}``: reading R5, a constant in units other than the model's)."""
    plant = v.plant.replace(**{k: getattr(v.plant, k) * f for k, f in scale.items()})
    return v.replace(plant=plant)


def _with_h0(controllers: list, values: dict) -> list:
    if "h0" not in values:
        return controllers
    return [c.replace(h0=values["h0"]) for c in controllers]


def _plant_part(values: dict) -> dict:
    return {k: v for k, v in values.items() if k != "h0"}


class Evaluator:
    """Simulates every target's scenario on a plant and measures the targets.

    Sweeps run as the claims judge them (no voltage limit), S4 with its ±9 V, unless
    ``limit`` (:data:`LIMITS`) says otherwise; ``free_h0`` adds the TD's h0 to the free
    parameters (:data:`H0`); ``eso_substeps`` integrates the ESO in that many Euler
    steps per sample; ``motor_scale`` multiplies the plant's motor constants (ke, kT,
    ra); ``continuous_time`` runs controller and plant as one fixed-step simulation of
    step T: the controller's inputs one sample late (:func:`pso_tuner.sim.make_batch`),
    the plant in one RK4 step per sample. Each scenario simulates only the candidates
    some target needs."""

    def __init__(
        self, tgts: list[Target], model_units: str, friction: str, quick=False,
        limit: str = "claims", free_h0: bool = False, eso_substeps: int = 1,
        motor_scale: dict | None = None, continuous_time: bool = False,
    ):  # fmt: skip
        self.targets, self.model_units, self.quick = tgts, model_units, quick
        self.delay = 1 if continuous_time else 0
        self.parameters = PARAMETERS + ((H0,) if free_h0 else ())
        self.runs = {}
        for name in dict.fromkeys(t.scenario for t in tgts):
            sc = scenarios.load(name)
            v = with_limit(sc.variant(model_units=model_units, friction=friction), name, limit)
            v = with_eso_substeps(v, eso_substeps) if eso_substeps != 1 else v
            v = with_motor_units(v, motor_scale) if motor_scale else v
            if continuous_time:
                v = v.replace(plant=v.plant.replace(substeps=1, substeps_slide=1))
            wanted = [t.candidate for t in tgts if t.scenario == name]
            keys = [c.key for c in v.candidates]
            idx = sorted({keys.index(w) if isinstance(w, str) else w % len(keys) for w in wanted})
            cands = [v.candidates[i] for i in idx]
            duration = min(3.0, v.duration) if quick else v.duration
            self.runs[name] = (v, cands, {i: j for j, i in enumerate(idx)}, keys, duration)

    def measure(self, values: dict) -> list[float]:
        """Every target's value (the paper's unit) on the plant Table 1 + ``values``."""
        metrics = {}
        for name, (v, cands, _where, _keys, duration) in self.runs.items():
            plant = v.replace(plant=v.plant.replace(**_plant_part(values)))
            laws = _with_h0([c.controller for c in cands], values)
            cands = [
                dataclasses.replace(c, controller=law) for c, law in zip(cands, laws, strict=True)
            ]
            tr = plant.simulate(duration=duration, candidates=cands, input_delay=self.delay)
            metrics[name] = [tr.metrics(j) for j in range(tr.n)]
        return self._targets_of(metrics)

    def measure_many(self, plants: list[dict], chunk: int = 8) -> list[list[float]]:
        """:meth:`measure` of each plant, simulated ``chunk`` plants to a batch (every
        candidate of every plant a row of one kernel call: the cores share the rows,
        where one plant's few candidates leave them idle)."""
        metrics = [{} for _ in plants]
        for name, (v, cands, _where, _keys, duration) in self.runs.items():
            n = v.n_samples(duration)
            ref = v.reference.series(n, v.sample_time)
            for lo in range(0, len(plants), chunk):
                some = plants[lo : lo + chunk]
                group = [v.plant.replace(**_plant_part(values)) for values in some]
                rows = [p for p in group for _ in cands]
                laws = [
                    c for values in some for c in _with_h0([c.controller for c in cands], values)
                ]
                batch = sim.make_batch(
                    rows, laws, ref, n, initial_angle=v.reference.initial, input_delay=self.delay
                )
                tr = sim.run_traces(batch)
                for j in range(len(group)):
                    k = j * len(cands)
                    metrics[lo + j][name] = [tr.metrics(k + i) for i in range(len(cands))]
        return [self._targets_of(m) for m in metrics]

    def _targets_of(self, metrics: dict) -> list[float]:
        out = []
        for t in self.targets:
            _v, _c, where, keys, _d = self.runs[t.scenario]
            i = keys.index(t.candidate) if isinstance(t.candidate, str) else t.candidate
            out.append(metrics[t.scenario][where[i % len(keys)]][t.metric] * t.scale)
        return out

    def misfit(self, values: dict) -> float:
        return self.misfit_of(self.measure(values))

    def misfit_of(self, ours: list[float]) -> float:
        return float(np.mean([t.misfit(o) for t, o in zip(self.targets, ours, strict=True)]))


def table1_point(model_units: str = "paper", parameters=PARAMETERS) -> np.ndarray:
    """Table 1's plant as a point of the search space (with model.md's h0 = T where
    ``parameters`` hold :data:`H0`)."""
    from theodolite_plant.config import PlantConfig

    p = PlantConfig(model_units=model_units)
    x = [p.J, p.kv, p.fc, p.fs / p.fc, p.omega_s]
    return np.array(x + [p.sample_time] * (len(parameters) - len(PARAMETERS)))


def _to_search(x, parameters=PARAMETERS) -> np.ndarray:
    return np.array(
        [math.log10(v) if log else v for v, (*_, log) in zip(x, parameters, strict=True)]
    )


def _from_search(z, parameters=PARAMETERS) -> np.ndarray:
    return np.array([10.0**v if log else v for v, (*_, log) in zip(z, parameters, strict=True)])


class _BatchMap:
    """A ``workers`` map for differential evolution that takes the whole population
    to :meth:`Evaluator.measure_many` (scipy hands it every point of a generation)."""

    def __init__(self, evaluator: Evaluator):
        self.evaluator = evaluator

    def __call__(self, _func, points) -> list[float]:
        par = self.evaluator.parameters
        plants = [plant_values(_from_search(z, par)) for z in points]
        return [self.evaluator.misfit_of(o) for o in self.evaluator.measure_many(plants)]


class _Objective:
    """The misfit of a point of the (log-scaled) search space; picklable for workers."""

    def __init__(self, evaluator: Evaluator):
        self.evaluator = evaluator

    def __call__(self, z) -> float:
        return self.evaluator.misfit(plant_values(_from_search(z, self.evaluator.parameters)))


@dataclass
class Fit:
    model_units: str
    friction: str
    values: dict  # the fitted plant's parameters
    misfit: float
    table1_misfit: float
    ours: list[float]  # per target, fitted plant
    table1: list[float]  # per target, Table 1's plant
    evaluations: int
    wall_time: float
    #: every restart's best misfit (the first seeded with Table 1's plant, the others
    #: from a random population), after the polish
    restarts: list[float] = field(default_factory=list)
    limit: str = "claims"  # where the voltage limit acts (LIMITS)
    free_h0: bool = False  # the TD's h0 fitted too (values["h0"])
    eso_substeps: int = 1  # Euler steps of the ESO per sample
    motor_scale: dict | None = None  # factors on the plant's motor constants
    continuous_time: bool = False  # one Euler simulation of controller and plant
    #: [radius, median, lowest misfit] around the best point (paper_confirm.neighbourhood)
    around: list | None = None

    @property
    def confirmed(self) -> bool:
        """At least three restarts agree on the optimum (:func:`agreeing`)."""
        return agreeing(self.restarts) >= AGREE


CONFIRM = 0.05  # a restart's best misfit within 5 % of the lowest agrees on the optimum
AGREE = 3  # restarts that must agree to confirm it


def agreeing(misfits: list[float]) -> int:
    """How many restarts end within :data:`CONFIRM` of the lowest best misfit (the
    lowest counted): three of them have (max - min) / min <= 5 %."""
    if not misfits:
        return 0
    low = min(misfits)
    return sum(m - low <= CONFIRM * max(low, 1e-12) for m in misfits)


def _search(ev: Evaluator, seed: int, popsize: int, maxiter: int, map_fn, from_table1, progress):
    """One restart: differential evolution (from Table 1's plant or a random Latin
    hypercube), then a Nelder-Mead polish of its best point. Returns (z, misfit, nfev)."""
    from scipy.optimize import differential_evolution, minimize

    bounds = [
        (math.log10(lo), math.log10(hi)) if log else (lo, hi) for _, lo, hi, log in ev.parameters
    ]
    lo, hi = np.array(bounds).T
    generation = [0]

    def callback(intermediate_result):
        generation[0] += 1
        if progress:
            progress(generation[0], float(intermediate_result.fun))

    x1 = np.clip(_to_search(table1_point(ev.model_units, ev.parameters), ev.parameters), lo, hi)
    res = differential_evolution(
        _Objective(ev),
        bounds,
        x0=x1 if from_table1 else None,
        seed=seed,
        popsize=popsize,
        maxiter=maxiter,
        tol=0.0,
        polish=False,
        workers=map_fn or _BatchMap(ev),
        updating="deferred",
        callback=callback,
    )
    # the misfit is stepwise (times in whole samples): a simplex still finds the
    # floor of the basin DE ended in, where a gradient would see none; a quick smoke
    # run polishes a little (the polish is most of a tiny search's evaluations)
    step = 0.05 * (hi - lo)
    simplex = np.vstack([res.x, res.x + np.diag(step) * np.where(res.x + step > hi, -1, 1)])
    pol = minimize(
        _Objective(ev),
        res.x,
        method="Nelder-Mead",
        bounds=bounds,
        options={
            "initial_simplex": simplex,
            "maxfev": (2 if ev.quick else 20) * len(bounds),
            "xatol": 1e-4,
        },
    )
    if pol.fun < res.fun:
        return pol.x, float(pol.fun), int(res.nfev + pol.nfev)
    return res.x, float(res.fun), int(res.nfev + pol.nfev)


def fit(
    model_units: str,
    friction: str,
    *,
    seed: int = 1,
    popsize: int = 8,
    maxiter: int = 25,
    restarts: int = 3,
    max_restarts: int | None = None,
    resume: Fit | None = None,
    map_fn=None,
    quick: bool = False,
    progress=None,
    limit: str = "claims",
    free_h0: bool = False,
    eso_substeps: int = 1,
    motor_scale: dict | None = None,
    continuous_time: bool = False,
) -> Fit:
    """The best of ``restarts`` independent searches (seeds ``seed``, ``seed + 1``, ...;
    the first from a population that holds Table 1's plant, so the fit is never worse
    than it, the others from random ones), each polished; ``progress(restart,
    generation, best misfit)`` after each generation. Where fewer than three restarts
    agree (:func:`agreeing`), more run, up to ``max_restarts`` in all. ``resume``: a fit
    of the same reading and settings to go on from (its restarts count, its best stands
    unless beaten; a restart's seed is ``seed`` + its number either way, so resuming
    gives the fit that many restarts at once would). ``limit``, ``free_h0``,
    ``eso_substeps``, ``motor_scale`` and ``continuous_time``: the reading of the
    paper to fit under (:class:`Evaluator`).

    ``map_fn`` (e.g. a pool's ``map``) evaluates plants elsewhere, the final ones too:
    give it a pool of *spawned* processes, since a process that has run the compiled
    kernels (OpenMP) cannot safely fork."""
    import time

    tgts = targets()
    ev = Evaluator(
        tgts, model_units, friction, quick=quick, limit=limit, free_h0=free_h0,
        eso_substeps=eso_substeps, motor_scale=motor_scale, continuous_time=continuous_time,
    )  # fmt: skip
    t0 = time.perf_counter()
    found, nfev, spent = _resumed(resume, ev)
    cap = max(restarts, max_restarts or restarts, 1)
    while len(found) < max(1, restarts) or (
        len(found) < cap and agreeing([f[0] for f in found]) < AGREE
    ):
        r = len(found)
        report = (lambda g, m, r=r: progress(r, g, m)) if progress else None
        z, misfit, n = _search(ev, seed + r, popsize, maxiter, map_fn, r == 0, report)
        found.append((misfit, z))
        nfev += n
    misfit, z = min(found, key=lambda f: f[0])
    values = plant_values(_from_search(z, ev.parameters))
    pair = [values, plant_values(table1_point(model_units, ev.parameters))]
    ours, table1 = map_fn(ev.measure, pair) if map_fn else ev.measure_many(pair)
    return Fit(
        model_units,
        friction,
        values,
        misfit,
        ev.misfit_of(table1),
        list(ours),
        list(table1),
        nfev,
        spent + time.perf_counter() - t0,
        [f[0] for f in found],
        limit,
        free_h0,
        eso_substeps,
        motor_scale,
        continuous_time,
    )


def search_point(values: dict, parameters) -> np.ndarray:
    """The point of the search space (``parameters``') of a fit's ``values``."""
    v = values
    x = [v["J"], v["kv"], v["fc"], v["fs"] / v["fc"], v["omega_s"]]
    return _to_search(
        np.array(x + ([v["h0"]] if len(parameters) > len(PARAMETERS) else [])), parameters
    )


def _resumed(resume: Fit | None, ev: Evaluator) -> tuple[list, int, float]:
    """(misfit, point) per restart so far, evaluations, seconds: ``resume``'s, where
    only its best restart's point is known (the others can only be outdone)."""
    if resume is None:
        return [], 0, 0.0
    best = search_point(resume.values, ev.parameters)
    found = [(m, best if m == resume.misfit else None) for m in resume.restarts]
    return found, resume.evaluations, resume.wall_time


# -- verdicts ------------------------------------------------------------------------


def _tol(row_id: str) -> float:
    return next(r.tol for r in CLAIMS if r.id == row_id)


def hits(fit: Fit, which: str = "ours") -> list[bool]:
    """Per target: within its row's tolerance of the paper's number."""
    values = getattr(fit, which)
    return [close(v, t.paper, _tol(t.row)) for t, v in zip(targets(), values, strict=True)]


def claims_reproduced(fit: Fit, which: str = "ours") -> list[str]:
    """Claim ids all of whose targets the plant reproduces."""
    by_row: dict[str, list[bool]] = {}
    for t, ok in zip(targets(), hits(fit, which), strict=True):
        by_row.setdefault(t.row, []).append(ok)
    return [rid for rid, oks in by_row.items() if all(oks)]
