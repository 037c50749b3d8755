"""The robust page's runs: both tunings of the scenario's candidate, timed, and
every gain set scored on the tuning, fresh and nominal plants."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from pso_tuner import pso, robust, scenario, sim, tuning
from pso_tuner.scenario import Scenario, ScenarioError
from theodolite_common.units import DEG_PER_RAD
from theodolite_plant.config import PlantConfig

PROG = "theodolite-robust-report"
DEFAULT_SCENARIO = "S4_robust"
#: --quick: a budget that runs in seconds, for the test (iterations, particles,
#: tuning variations, fresh variations)
QUICK = {"iterations": 5, "particles": 6, "samples": 4, "check": 8}
#: The gain sets the page compares, in table order.
KEYS = ("nominal", "robust", "paper")
COLORS = {"nominal": "tab:blue", "robust": "tab:red", "paper": "tab:gray"}
GREEK = {"beta1": "β1", "beta2": "β2", "beta3": "β3", "omega_o": "ω0", "omega_c": "ωc"}
#: Plant units as people write them.
PRETTY_UNITS = {"kg*m^2": "kg·m²", "N*m": "N·m", "N*m*s/rad": "N·m·s/rad"}


@dataclass
class GainSet:
    """One gain set and its scores (rad s^2) on the three sets of plants."""

    key: str
    label: str
    config: object  # ControllerConfig
    wall_s: float | None  # its tuning's wall time; None: not tuned here
    best_fitness: float | None  # what its tuning scored it (rad s^2); None: not tuned
    fresh: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tuning: np.ndarray = field(default_factory=lambda: np.zeros(0))
    nominal_plant: float = math.nan


@dataclass
class Budget:
    """What one run tunes and checks on."""

    settings: pso.PSOSettings
    samples: int  # tuning variations
    check: int  # fresh variations
    quick: bool


def say(text: str) -> None:
    """Progress for the person waiting: stderr, so stdout stays the result line."""
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------- the runs


def load(name: str) -> Scenario:
    """The scenario, refused (ScenarioError) unless it has all this page needs."""
    sc = scenario.load(name)
    if sc.spread is None:
        raise ScenarioError(f"scenario {sc.id} has no [spread] of its plant to tune over")
    if sc.pso is None or not sc.pso_tune:
        raise ScenarioError(f"scenario {sc.id} has no [pso] tuning")
    return sc


def budget(sc: Scenario, quick: bool) -> Budget:
    """The scenario's own budget, or the tiny --quick one."""
    paper = sc.pso.replace(method="pso")  # the page compares the paper's PSO, both ways
    if not quick:
        return Budget(paper, sc.spread.samples, sc.spread.check_samples, False)
    s = paper.replace(iterations=QUICK["iterations"], particles=QUICK["particles"])
    return Budget(s, QUICK["samples"], QUICK["check"], True)


def reference(sc: Scenario) -> np.ndarray:
    """The PSO episode's reference (rad): what every ITAE here is taken over."""
    return sc.reference.series(sc.n_samples(sc.pso_duration), sc.sample_time)


def warm_up(sc: Scenario, b: Budget) -> None:
    """A tiny run of both tunings, so the timed ones do not include compiling."""
    tiny = b.settings.replace(iterations=2, particles=2)
    base = sc.candidate(sc.pso_tune).controller
    tuning.tune(
        sc.plant, base, reference(sc), tiny, progress=False, initial_angle=sc.reference.initial
    )
    robust.tune_scenario(sc, tiny, samples=2, progress=False)


def timed(fn):
    """(fn's result, its wall time in s)."""
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def tune_both(sc: Scenario, b: Budget, progress: bool) -> tuple[GainSet, GainSet]:
    """The nominal and the robust tuning with the same settings, each timed."""
    s, base, ref = b.settings, sc.candidate(sc.pso_tune).controller, reference(sc)
    say(f"nominal tuning: {s.iterations} x {s.particles} on {sc.id}'s nominal plant")
    nom, t_nom = timed(
        lambda: tuning.tune(
            sc.plant,
            base,
            ref,
            s,
            progress=progress,
            initial_angle=sc.reference.initial,
            desc=f"nominal PSO {sc.id}",
        )
    )
    say(f"nominal tuning done in {t_nom:.1f} s; robust tuning over {b.samples} variations")
    rob, t_rob = timed(lambda: robust.tune_scenario(sc, s, samples=b.samples, progress=progress))
    say(f"robust tuning done in {t_rob:.1f} s")
    return (
        GainSet(
            "nominal",
            "nominal PSO (the nominal plant only)",
            _config(nom),
            t_nom,
            nom.best_fitness,
        ),
        GainSet(
            "robust",
            f"robust PSO ({sc.robust.aggregate} of {b.samples} variations)",
            _config(rob),
            t_rob,
            rob.best_fitness,
        ),
    )


def _config(result: pso.PSOResult):
    config = result.info["config"]
    if config is None:  # a linear ESO's beta1..3 have no config form (pso.tune)
        raise ScenarioError("the tuned parameters have no controller config form")
    return config


def score(sets: list[GainSet], sc: Scenario, b: Budget) -> tuple[PlantConfig, ...]:
    """Fill every gain set's scores; returns the fresh plants (the check's)."""
    ref, x0, sp = reference(sc), sc.reference.initial, sc.spread
    fresh = sp.variations(sc.plant, b.check, sp.check_seed)
    groups = {
        "fresh": fresh,
        "tuning": sp.variations(sc.plant, b.samples),
        "nominal_plant": (sc.plant,),
    }
    say(f"checking {len(sets)} gain sets on {b.check} fresh variations (seed {sp.check_seed})")
    base = sets[0].config
    for attr, plants in groups.items():
        vs = robust.VariationSet(plants, ref, base, x0)
        for g in sets:
            w = robust.evaluate(g.config, vs, scoring=sc.robust)
            setattr(g, attr, float(w[0]) if attr == "nominal_plant" else w)
    return fresh


def summary(scores: np.ndarray) -> dict:
    """Worst, median, mean, 90th percentile and best of per-variation scores, deg s^2."""
    d = np.asarray(scores) * DEG_PER_RAD
    return {
        "worst": float(d.max()),
        "median": float(np.median(d)),
        "mean": float(d.mean()),
        "p90": float(np.percentile(d, 90)),
        "best": float(d.min()),
    }


def wins(sets: list[GainSet]) -> dict[str, int]:
    """On how many fresh variations each gain set scores lowest (ties: the first)."""
    best = np.argmin(np.stack([g.fresh for g in sets]), axis=0)
    return {g.key: int(np.sum(best == i)) for i, g in enumerate(sets)}


def verdict(by: dict[str, GainSet]) -> dict:
    """The issue's goal: the robust gains' worst fresh ITAE below the nominal gains'."""
    r, n = by["robust"].fresh, by["nominal"].fresh
    rw, nw = float(r.max() * DEG_PER_RAD), float(n.max() * DEG_PER_RAD)
    return {
        "met": rw < nw,
        "robust_worst": rw,
        "nominal_worst": nw,
        "change": rw / nw - 1.0,
        "robust_better_on": int(np.sum(r < n)),
        "fresh": int(r.size),
    }


def traces_on(plant, sets: list[GainSet], sc: Scenario) -> sim.Traces:
    """Every gain set's PSO episode on ``plant``."""
    batch = sim.make_batch(
        plant, [g.config for g in sets], reference(sc), initial_angle=sc.reference.initial
    )
    return sim.run_traces(batch, labels=[g.label for g in sets])
