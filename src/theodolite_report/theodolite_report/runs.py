"""The simulations behind the report: every variant of a sweep, and for S4 the PSO,
the comparison episode, the long episode and the load step."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from adrc_controller.eso import hurwitz_stable, small_signal_gains
from pso_tuner import pso, sim, tuning
from pso_tuner.scenario import Candidate, Scenario

from .study import FRICTIONS, LOAD_STEP, Mode


@dataclass
class SweepRun:
    scenario: Scenario
    traces: object
    metrics: list[dict]  # SI, one per candidate


def run_sweep(sc: Scenario, mode: Mode) -> dict[tuple, SweepRun]:
    """Every variant of a sweep scenario: (units, friction, limit) -> run."""
    out = {}
    for var in sc.variant_grid():
        v = sc.variant(**var)
        tr = v.simulate(duration=mode.sweep_duration)
        out[(v.model_units, v.friction, v.voltage_limit)] = SweepRun(
            v, tr, [tr.metrics(i) for i in range(tr.n)]
        )
    return out


def run_noise_free(sc: Scenario, mode: Mode) -> dict[str, list[float]]:
    """Chatter of a noisy sweep's paper-units, unlimited runs with the noise switched
    off: the baseline that tells noise-driven chatter from the loop's own."""
    out = {}
    for friction in FRICTIONS:
        v = sc.variant(model_units="paper", friction=friction, voltage_limit=math.inf)
        v = v.replace(plant=v.plant.replace(encoder_noise=0.0))
        tr = v.simulate(duration=mode.sweep_duration)
        out[friction] = [tr.metrics(i)["voltage_chatter"] for i in range(tr.n)]
    return out


@dataclass
class S4Run:
    scenario: Scenario  # with the PSO-tuned candidate appended
    result: pso.PSOResult
    traces: object
    metrics: list[dict]
    long_traces: object
    long_windows: list[list[tuple[float, float, float]]]  # (t0, t1, mean |e| rad)
    load_traces: object | None = None
    load_metrics: list[dict] = field(default_factory=list)
    stability: dict = field(default_factory=dict)

    @property
    def keys(self) -> list[str]:
        return [c.key for c in self.scenario.candidates]

    def metric(self, key: str, name: str) -> float:
        return self.metrics[self.keys.index(key)][name]


def observer_tests(cfg) -> dict:
    """Routh-Hurwitz of an ESO's gains: as a linear ESO, and on fal's small-signal gains."""
    beta = cfg.beta
    b1, b2, b3 = small_signal_gains(beta, cfg.delta, "nonlinear")
    return {
        "beta": tuple(float(b) for b in beta),
        "linear_pass": hurwitz_stable(beta, cfg.delta, "linear"),
        "linear_margin": beta[0] * beta[1] / beta[2],
        "small_signal_pass": hurwitz_stable(beta, cfg.delta, "nonlinear"),
        "small_signal_margin": b1 * b2 / b3,
    }


def tune(v: Scenario, mode: Mode, progress: bool) -> pso.PSOResult:
    """The PSO on the ESO gains of the candidate the scenario names, as the tuner runs it
    with ``method = "pso"``: the paper's optimiser, whatever the tuner's default."""
    settings = v.pso.replace(method="pso")
    if mode.pso_iterations:
        settings = settings.replace(iterations=mode.pso_iterations, particles=mode.pso_particles)
    duration = mode.pso_duration or v.pso_duration
    ref = v.reference.series(v.n_samples(duration), v.sample_time)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # reported in the text instead
        res = tuning.tune(
            v.plant,
            v.candidate(v.pso_tune).controller,
            ref,
            settings,
            progress=progress,
            initial_angle=v.reference.initial,
            desc=f"PSO {v.model_units}/{v.friction}",
        )
    res.info["duration"] = duration
    return res


def error_windows(traces, duration: float, n: int = 6) -> list[list[tuple]]:
    """Mean |yr - theta| of every candidate in ``n`` consecutive windows."""
    edges = np.linspace(0.0, duration, n + 1)
    out = []
    for i in range(traces.n):
        e = np.abs(traces.v[i] - traces.theta[i])
        rows = []
        for a, b in zip(edges, edges[1:], strict=False):
            sl = (traces.t >= a) & (traces.t < b)
            rows.append((float(a), float(b), float(np.mean(e[sl]))))
        out.append(rows)
    return out


def load_step(full: Scenario, mode: Mode):
    """The comparison episode with a load step half-way at most: traces and metrics,
    each with the step time and the largest error after it."""
    step_at = min(LOAD_STEP["load_step_time"], 0.5 * (mode.s4_duration or full.duration))
    loaded = full.replace(
        plant=full.plant.replace(
            load_step_time=step_at, load_step_torque=LOAD_STEP["load_step_torque"]
        )
    )
    tr = loaded.simulate(duration=mode.s4_duration)
    metrics = [tr.metrics(i) for i in range(tr.n)]
    after = tr.t >= step_at
    for i, m in enumerate(metrics):
        m["load_step_time"] = step_at
        m["max_error_after_load"] = float(np.max(np.abs(tr.v[i, after] - tr.theta[i, after])))
    return tr, metrics


def run_s4(sc: Scenario, mode: Mode, progress: bool) -> dict[tuple, S4Run]:
    """PSO on the NTSM-ADRC's ESO gains, then the 50 s comparison and the long check,
    for every variant: (units, friction) -> run."""
    long_duration = mode.long_duration or sc.long_duration
    out = {}
    for var in sc.variant_grid():
        v = sc.variant(**var)
        res = tune(v, mode, progress)
        tuned = Candidate("pso", "NTSM-ADRC, our PSO gains", res.info["config"])
        full = v.with_candidates(tuned)
        tr = full.simulate(duration=mode.s4_duration)
        long_tr = full.simulate(duration=long_duration)
        load_tr, load_m = load_step(full, mode) if v.model_units == "paper" else (None, [])
        out[(v.model_units, v.friction)] = S4Run(
            scenario=full,
            result=res,
            traces=tr,
            metrics=[tr.metrics(i) for i in range(tr.n)],
            long_traces=long_tr,
            long_windows=error_windows(long_tr, long_duration),
            load_traces=load_tr,
            load_metrics=load_m,
            stability={c.key: observer_tests(c.controller) for c in full.candidates},
        )
    return out


def pso_episode_itae(run: S4Run, key: str) -> float:
    """ITAE (rad s^2) of candidate ``key`` over the PSO's own episode, cached."""
    info = run.result.info
    cache = info.setdefault("episode_itae", {})
    if key not in cache:
        sc = run.scenario
        n = sc.n_samples(info["duration"])
        ref = sc.reference.series(n, sc.sample_time)
        batch = sim.make_batch(
            sc.plant, sc.candidate(key).controller, ref, initial_angle=sc.reference.initial
        )
        cache[key] = float(sim.run_itae(batch)[0])
    return cache[key]
