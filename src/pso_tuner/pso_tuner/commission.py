"""Commissioning an axis: from a recording of it to gains that hold on it.

The steps (``theodolite-commission`` runs them in turn, :data:`STEPS`):

1. ``identify``: the plant fitted to the recording (:func:`pso_tuner.identify.fit`),
   with its 1 sigma and its not-identifiable lines. J, kv, fc and fs must be
   identified: no spread can stand in for the plant's inertia and friction. The
   Stribeck speed and the ripple may be missing; they are then spread instead.
2. ``spread``: the robust scenario (:func:`fit_spread`). Every identified parameter is
   drawn from a normal with its fitted value as mean and its 1 sigma (times
   ``sigma_scale``) as standard deviation, truncated at 3 sigma
   (:data:`spread.NORMAL_CLIP_SD`); a missing Stribeck speed or ripple is drawn
   uniformly within +-``unidentified_spread`` of the value the fit stands in with (the
   ripple's phase anywhere); the user's own entries (a scenario's ``[spread]``, or
   ``--vary``) are added, and replace a fitted entry of the same parameter.
3. ``tune``: the law's gains over the spread's variations, worst ITAE
   (:func:`robust.robust_tune`), with the margin requirement on the fitted plant
   where the law has a linear model (NLSEF); NTSM's sign term has none.
4. ``check``: margins on the fitted plant; worst and median ITAE over fresh draws of
   the spread (another seed), tuned against the gains it started from.
5. ``live``: the fitted plant and the tuned controller as processes in lockstep
   (:mod:`commission_live`), live ITAE against the simulated one.
6. ``write``: fitted plant file, ``tuned.yaml``, ``commission.json``, ``COMMISSION.md``
   (:mod:`commission_report`).

A failure raises :class:`CommissionError`, whose message names its step. Nothing here
imports rclpy.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from adrc_controller.config import ControllerConfig
from theodolite_plant.config import PlantConfig

from . import robust, sim
from .analysis import MarginRequirement, analyse
from .identify import BLOCK_S, Fit
from .scenario import Scenario, ScenarioError, Spread, SpreadEntry
from .settings import OptimizerResult, OptimizerSettings

STEPS = ("identify", "spread", "tune", "check", "live", "write")
#: what the fit must identify: nothing can stand in for the plant's inertia and friction
MUST_IDENTIFY = ("J", "kv", "fc", "fs")
#: what a spread may stand in for when the recording does not excite it
SPREADABLE = ("omega_s", "ripple_amplitude")
#: the fitted parameters the spread draws (in name order, PlantConfig's names)
DRAWN = ("J", "kv", "fc", "fs", "omega_s", "ripple_amplitude", "ripple_phase", "load_torque")
POSITIVE = ("J", "fc", "fs", "omega_s")  # > 0 on a valid plant (kv, ripple >= 0)
#: the tuned parameters and their box, per law: NTSM on S4's ESO box (the scenario's
#: [pso] bounds); NLSEF/PD kp, kd (model angle unit) and S4's ESO box
NLSEF_BOX = (
    ("kp", "kd", "beta1", "beta2", "beta3"),
    (1.0, 0.1, 1.0, 1.0, 1.0),
    (500.0, 100.0, 200.0, 5000.0, 20000.0),
)
LAWS = ("ntsm", "nlsef")
MIN_RECORDING_S = 5.0  # s: five of the bootstrap's blocks, the least its 1 sigma is told by


class CommissionError(ValueError):
    """A step that failed; the message starts with the step's name."""

    def __init__(self, step: str, message: str):
        super().__init__(f"{step}: {message}")
        self.step = step


@dataclass(frozen=True)
class Options:
    """What the user chooses (``theodolite-commission --help`` names each)."""

    law: str = "ntsm"
    method: str | None = None  # None: the scenario's [tuning] method (the portfolio)
    budget: int | None = None  # candidates; None: the scenario's iterations x particles
    seed: int | None = None  # optimiser seed; None: the scenario's
    seeds: int = 1  # independent runs (seed, seed + 1, ...) sharing the budget; the best wins
    samples: int = 16  # variations the tuning scores a candidate on
    check_samples: int = 64  # fresh variations the check scores the gains on
    spread_seed: int = 0
    sigma_scale: float = 1.0
    unidentified_spread: float = 0.5
    min_gain_margin_db: float = 6.0
    min_phase_margin_deg: float = 30.0
    margin_delay: int = 1
    extra: tuple[SpreadEntry, ...] = ()  # the user's own spread entries
    live_tolerance: float = 1e-6  # relative |live - simulated| ITAE allowed

    def __post_init__(self):
        if self.law not in LAWS:
            raise ValueError(f"law must be one of {LAWS}, got {self.law!r}")
        if not (self.sigma_scale > 0 and 0 < self.unidentified_spread < 1):
            raise ValueError("sigma_scale must be > 0, unidentified_spread in (0, 1)")
        if self.budget is not None and self.budget < 1:
            raise ValueError("the budget must be at least 1 candidate")
        if self.seeds < 1:
            raise ValueError("seeds must be at least 1")


@dataclass
class Problem:
    """The commissioning's tuning problem, built from the fit and the options."""

    scenario: Scenario  # in the recording's model units
    plant: PlantConfig  # the fitted plant, with the scenario's friction model and limit
    key: str  # the scenario candidate whose gains are tuned
    base: ControllerConfig  # the gains it starts from
    settings: OptimizerSettings
    reference: np.ndarray  # rad, the tuning episode
    spread: Spread
    margins: MarginRequirement | None  # None: the law has no linear model
    notes: list[str] = field(default_factory=list)  # how the spread was made, per entry
    seeds: int = 1  # runs of ``settings`` (budget each: settings.budget), seeds in a row

    @property
    def initial_angle(self) -> float:
        return self.scenario.reference.initial


# -- 1. identify ------------------------------------------------------------------------


def check_fit(fit: Fit, duration: float) -> None:
    """CommissionError unless the recording is long enough for the fit's 1 sigma and
    the fit identified J, kv, fc and fs, each with a sigma > 0."""
    if not duration >= MIN_RECORDING_S:
        raise CommissionError(
            "identify",
            f"the recording holds {duration:.3g} s: too short to tune from (the fit's 1 "
            f"sigma is a bootstrap over {BLOCK_S:g} s blocks and needs at least "
            f"{MIN_RECORDING_S:g} s of them); record longer",
        )
    for key in MUST_IDENTIFY:
        if key in fit.unidentified:
            raise CommissionError("identify", f"{key} is not identifiable: {fit.unidentified[key]}")
        v, s = fit.values.get(key, math.nan), fit.sigma.get(key, math.nan)
        if not (math.isfinite(v) and math.isfinite(s) and s > 0):
            raise CommissionError("identify", f"{key} has no estimate with an uncertainty")


def fitted_plant(fit: Fit, base: PlantConfig, sc: Scenario) -> PlantConfig:
    """The fitted plant, with the scenario's friction model and driver limit."""
    try:
        return fit.config(base).replace(friction=sc.plant.friction, U0=sc.plant.U0)
    except ValueError as err:
        raise CommissionError("identify", f"the fit gives no valid plant: {err}") from None


# -- 2. spread --------------------------------------------------------------------------


def _normal(name: str, value: float, sd: float) -> SpreadEntry:
    low = (
        value * 0.05
        if name in POSITIVE
        else (0.0 if name in ("kv", "ripple_amplitude") else -math.inf)
    )
    # centred on the plant it is drawn around (mean None): the fitted one here
    return SpreadEntry(name, (name,), "normal", False, low, math.inf, None, sd)


def fit_entries(fit: Fit, plant: PlantConfig, opts: Options) -> tuple[list[SpreadEntry], list[str]]:
    """The spread entries of the fit's parameters, and a line on each."""
    entries, notes = [], []
    missing = set(fit.unidentified)
    for name in DRAWN:
        value = getattr(plant, name)
        sd = fit.sigma.get(name, math.nan) * opts.sigma_scale
        unsure = name in SPREADABLE and not (math.isfinite(sd) and sd > 0)  # no sigma
        stand_in = name in missing or unsure
        stand_in |= name == "ripple_phase" and "ripple_amplitude" in missing
        if stand_in:
            if name == "ripple_phase":
                entries.append(SpreadEntry(name, (name,), "uniform", False, 0.0, 2 * math.pi))
                notes.append(f"{name}: not identified, uniform in [0, 2 pi)")
                continue
            r = opts.unidentified_spread
            entries.append(SpreadEntry(name, (name,), "uniform", True, 1.0 - r, 1.0 + r))
            why = "not identified" if name in missing else "no sigma"
            notes.append(f"{name}: {why}, uniform within +-{100 * r:g} % of {value:.6g}")
            continue
        if not (math.isfinite(sd) and sd > 0):
            notes.append(f"{name}: no sigma, held at {value:.6g}")
            continue
        entries.append(_normal(name, value, sd))
        notes.append(f"{name}: normal {value:.6g} +- {sd:.3g} (1 sigma), truncated at 3 sigma")
    return _friction_apart(entries, notes, plant)


def _friction_apart(entries, notes, plant: PlantConfig):
    """fs drawn below fc would be no plant: where their 3 sigma ranges meet, fc's draws
    are truncated above and fs's below at the midpoint between the two."""
    by = {e.name: e for e in entries}
    fc, fs = by.get("fc"), by.get("fs")
    if fc is None or fs is None or fs.bounds(plant.fs)[0] >= fc.bounds(plant.fc)[1]:
        return entries, notes
    mid = 0.5 * (plant.fc + plant.fs)
    fc = dataclasses.replace(fc, high=mid)
    fs = dataclasses.replace(fs, low=max(fs.low, mid))
    keep = [e for e in entries if e.name not in ("fc", "fs")] + [fc, fs]
    notes = notes + [
        f"fc, fs: their 3 sigma ranges meet: fc truncated above and fs below at {mid:.6g} "
        "N*m, so that every variation keeps fs >= fc"
    ]
    return keep, notes


def fit_spread(fit: Fit, plant: PlantConfig, opts: Options) -> tuple[Spread, list[str]]:
    """The robust scenario's spread: the fit's entries, the user's in place of any of
    the same parameter; variation 0 is the fitted plant itself."""
    entries, notes = fit_entries(fit, plant, opts)
    user = {f for e in opts.extra for f in e.fields}
    kept = [e for e in entries if not set(e.fields) & user]
    dropped = sorted({e.name for e in entries} - {e.name for e in kept})
    notes = [n for n in notes if n.split(":")[0] not in dropped]
    notes += [f"{e.name}: the user's {e.dist} entry ({', '.join(e.fields)})" for e in opts.extra]
    seed = opts.spread_seed
    try:
        spread = Spread(
            tuple(kept) + tuple(opts.extra),
            samples=opts.samples,
            seed=seed,
            check_samples=opts.check_samples,
            check_seed=seed + 1,
            include_nominal=True,
        )
        spread.check(plant)
    except ScenarioError as err:
        raise CommissionError("spread", str(err)) from None
    return spread, notes


# -- 3. tune ----------------------------------------------------------------------------


def _candidate_key(sc: Scenario, law: str) -> str:
    keys = [sc.pso_tune] if sc.pso_tune else []
    keys += [c.key for c in sc.candidates]
    for key in keys:
        if sc.candidate(key).controller.law == law:
            return key
    raise CommissionError("tune", f"scenario {sc.id} has no candidate with the {law} law")


def problem(sc: Scenario, fit: Fit, plant: PlantConfig, opts: Options) -> Problem:
    """The tuning problem: the scenario in the plant's model units, its candidate of the
    law, the box, budget and margins, the spread of the fit."""
    sc = sc.variant(model_units=plant.model_units)
    if sc.pso is None:
        raise CommissionError("tune", f"scenario {sc.id} has no [tuning] table")
    key = _candidate_key(sc, opts.law)
    s = sc.pso
    if opts.law == "nlsef":
        names, lo, hi = NLSEF_BOX
        s = s.replace(parameters=names, lower=lo, upper=hi)
    if opts.method:
        s = s.replace(method=opts.method)
    if opts.seed is not None:
        s = s.replace(seed=opts.seed)
    total = s.budget if opts.budget is None else opts.budget
    s = s.replace(iterations=max(1, math.ceil(total / (s.particles * opts.seeds))))
    margins = None
    if opts.law == "nlsef":
        margins = MarginRequirement(
            opts.min_gain_margin_db, opts.min_phase_margin_deg, opts.margin_delay
        )
        s = s.replace(
            min_gain_margin_db=margins.gain_margin_db,
            min_phase_margin_deg=margins.phase_margin_deg,
            margin_delay=margins.delay,
        )
    spread, notes = fit_spread(fit, plant, opts)
    ref = sc.reference.series(sc.n_samples(sc.pso_duration or None), sc.sample_time)
    base = sc.candidate(key).controller
    return Problem(sc, plant, key, base, s, ref, spread, margins, notes, opts.seeds)


def tune(p: Problem, progress: bool = True, backend=None) -> OptimizerResult:
    """The robust tuning; CommissionError (step ``check`` for the margins) if no gains
    within the box keep the required margins, or none gives a finite score."""
    try:
        runs = [_robust_tune(p, i, progress, backend) for i in range(p.seeds)]
    except (RuntimeError, ValueError) as err:
        raise CommissionError("tune", f"the {p.settings.method} optimiser failed: {err}") from None
    res = _best_run(runs)
    if not math.isfinite(res.best_fitness):
        if p.margins is not None and p.margins.active:
            raise CommissionError(
                "check",
                f"margins not met: no {p.settings.budget * p.seeds} candidates within the box keep "
                f"{_need(p.margins)} on the fitted plant",
            )
        raise CommissionError("tune", "no candidate gave a finite worst ITAE over the spread")
    return res


def _best_run(runs: list[OptimizerResult]) -> OptimizerResult:
    """The run with the lowest worst ITAE (the first on a tie); its info says what each
    seed reached and how many came within 10 % of the best."""
    res = min(runs, key=lambda r: r.best_fitness)
    scores = [float(r.best_fitness) for r in runs]
    res.info["seed_scores"] = scores
    res.info["seeds"] = [int(r.settings.seed) for r in runs]
    res.info["seeds_agreed"] = sum(f <= 1.1 * res.best_fitness for f in scores)
    res.wall_time = sum(r.wall_time for r in runs)
    return res


def _robust_tune(p: Problem, i: int, progress: bool, backend) -> OptimizerResult:
    return robust.robust_tune(
        p.plant,
        p.base,
        p.reference,
        p.settings.replace(seed=p.settings.seed + i),
        p.spread,
        initial_angle=p.initial_angle,
        progress=progress,
        backend=backend,
        desc=f"commission {p.settings.method} x{p.spread.samples}",
    )


def _need(m: MarginRequirement) -> str:
    return (
        f"gain margin >= {m.gain_margin_db:g} dB and phase margin >= "
        f"{m.phase_margin_deg:g} deg (delay {m.delay} sample)"
    )


def tuned_config(p: Problem, res: OptimizerResult) -> ControllerConfig:
    return p.base.replace(**res.best_values())


# -- 4. check ---------------------------------------------------------------------------


def margin_figures(plant: PlantConfig, cfg: ControllerConfig, delay: int) -> dict:
    """Gain margin (dB), phase margin (deg), crossover, stable: of the linear(ised) loop."""
    m = analyse(plant, cfg, delay)
    gm = 20 * math.log10(m.gain_margin) if math.isfinite(m.gain_margin) else math.inf
    return {
        "gain_margin_db": gm,
        "phase_margin_deg": m.phase_margin,
        "crossover_rad_s": m.crossover,
        "stable": m.stable,
        "exact": m.exact,
    }


def meets(fig: dict, need: MarginRequirement) -> bool:
    return (
        fig["stable"]
        and fig["gain_margin_db"] >= need.gain_margin_db
        and fig["phase_margin_deg"] >= need.phase_margin_deg
    )


def check(p: Problem, tuned: ControllerConfig) -> dict:
    """Margins on the fitted plant (tuned and start), the ITAE of both on the fitted
    plant and over fresh draws; CommissionError if the tuned margins fall short."""
    out: dict = {"margins": None}
    if p.margins is not None:
        d = p.margins.delay
        after = margin_figures(p.plant, tuned, d)
        before = margin_figures(p.plant, p.base, d)
        out["margins"] = {"required": _need(p.margins), "before": before, "after": after}
        if p.margins.active and not meets(after, p.margins):
            raise CommissionError(
                "check",
                f"margins not met on the fitted plant: gain margin "
                f"{after['gain_margin_db']:.2f} dB, phase margin "
                f"{after['phase_margin_deg']:.2f} deg (required {_need(p.margins)})",
            )
    fresh = p.spread.variations(p.plant, p.spread.check_samples, p.spread.check_seed)
    for label, cfg in (("before", p.base), ("after", tuned)):
        w = robust.evaluate(cfg, fresh, p.reference, initial_angle=p.initial_angle)
        nominal = robust.evaluate(cfg, [p.plant], p.reference, initial_angle=p.initial_angle)
        out[label] = {
            "itae_fitted": float(nominal[0]),
            "itae_fresh_worst": float(np.max(w)),
            "itae_fresh_median": float(np.median(w)),
            "itae_fresh": [float(x) for x in w],
        }
    out["fresh"] = {"samples": len(fresh), "seed": p.spread.check_seed}
    return out


def traces(p: Problem, tuned: ControllerConfig) -> sim.Traces:
    """Start and tuned gains on the fitted plant over the tuning episode (figures)."""
    batch = sim.make_batch(p.plant, [p.base, tuned], p.reference, initial_angle=p.initial_angle)
    return sim.run_traces(batch, labels=["start", "tuned"])
