"""What the claims of S4 measure, and the numbers their texts quote.

S4's claims are judged on the paper-units runs with the ±9 V limit, both friction
models. ``measure`` gives a row's values and ``FACTS[id]`` the fields its texts need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from theodolite_common.metrics import BAND

from .claims import Measured, Row, Study
from .runs import pso_episode_itae
from .study import DEG, LOAD_STEP, fnum, span
from .sweep_evidence import per_friction, td_time, with_unit

#: Short names of the S4 candidates in the claim table.
SHORT = {"conventional": "conventional", "proposed": "paper's gains", "pso": "our PSO gains"}
#: How long "the beginning" of S4-9 lasts (s).
EARLY = 0.5
#: The fraction of the step by which a response counts as started (S4-9).
STARTED = 0.01
#: A long-episode window counts as in the limit cycle within this of the last one (S4-3).
CYCLE = 0.1


@dataclass
class Ctx:
    row: Row
    runs: dict  # friction -> S4Run, paper units
    values: dict

    @property
    def sc(self):
        return next(iter(self.runs.values())).scenario

    @property
    def step(self) -> float:
        ref = self.sc.reference
        return abs(ref.target - ref.initial) * DEG

    def metric(self, key: str, name: str, scale: float = 1.0) -> dict:
        return {f: run.metric(key, name) * scale for f, run in self.runs.items()}


def measure(study: Study, row: Row) -> Measured | None:
    runs = {f: study.s4[("paper", f)] for f in ("stick", "slide") if ("paper", f) in study.s4}
    if not runs:
        return None
    ctx = Ctx(row, runs, {})
    m = row.measure
    special = SPECIAL.get(m.metric)
    if special:
        ours = special(ctx)
        names = ()
    else:
        for f, run in runs.items():
            v = [run.metric(k, m.metric) * m.scale for k in m.pick]
            ctx.values[f] = v[0] if len(v) == 1 else v
        keys = (*m.pick, *m.show)
        ours = per_friction(
            lambda f: ", ".join(
                f"{SHORT[k]} {with_unit(runs[f].metric(k, m.metric) * m.scale, row.unit)}"
                for k in keys
            ),
            {f: f for f in runs},
        )
        if len(keys) == 1:
            ours = per_friction(lambda v: with_unit(v, row.unit), ctx.values)
        names = tuple(SHORT[k] for k in m.pick)
    fields = common_fields(ctx)
    fields.update(FACTS.get(row.id, lambda c: {})(ctx))
    return Measured(ctx.values, ours, fields, names)


def common_fields(ctx: Ctx) -> dict:
    run = next(iter(ctx.runs.values()))
    return {
        "duration": f"{run.traces.t[-1] + ctx.sc.sample_time:g} s",
        "band": f"{fnum(BAND * ctx.step, 2)}°",
        "step": f"{ctx.step:g}°",
        "iterations": str(ctx.sc.pso.iterations),
        "long": f"{run.long_windows[0][-1][1]:g} s",
        "pso_duration": f"{run.result.info['duration']:g} s",
    }


def pso_history(ctx: Ctx) -> str:
    hist = {f: run.result.history * DEG for f, run in ctx.runs.items()}
    ctx.values.update({f: list(h) for f, h in hist.items()})
    return per_friction(lambda h: f"W {fnum(h[0])} → {fnum(h[-1])} deg·s²", hist)


def pso_best(ctx: Ctx) -> str:
    ctx.values.update({f: tuple(float(b) for b in run.result.best) for f, run in ctx.runs.items()})
    return per_friction(lambda b: "(" + ", ".join(f"{x:.4g}" for x in b) + ")", ctx.values)


def observer_tests(ctx: Ctx) -> str:
    st = next(iter(ctx.runs.values())).stability[ctx.row.measure.pick]
    ctx.values.update({f: (st["linear_pass"], st["small_signal_pass"]) for f in ctx.runs})
    verdicts = {True: "pass", False: "fail"}
    return (
        f"β1β2/β3 = {st['linear_margin']:.3f} as a linear ESO "
        f"({verdicts[st['linear_pass']]}), {st['small_signal_margin']:.3f} on fal's "
        f"small-signal gains ({verdicts[st['small_signal_pass']]})"
    )


def _start_time(tr, i: int, step: float) -> float:
    """When candidate ``i``'s shaft has moved by STARTED of the step (s)."""
    moved = np.nonzero(np.abs(tr.theta[i] - tr.theta[i, 0]) * DEG >= STARTED * step)[0]
    return float(tr.t[moved[0]]) if moved.size else math.nan


def early_difference(ctx: Ctx) -> str:
    diff = {}
    for f, run in ctx.runs.items():
        tr, keys = run.traces, run.keys
        k = min(tr.t.size, int(round(EARLY / run.scenario.sample_time)) + 1)
        d = tr.theta[keys.index("conventional"), :k] - tr.theta[keys.index("proposed"), :k]
        diff[f] = float(np.max(np.abs(d))) * DEG
        ctx.values[f] = diff[f] / ctx.step
    return per_friction(
        lambda d: (
            f"max difference over the first {EARLY:g} s {fnum(d)}° ({d / ctx.step:.0%} of the step)"
        ),
        diff,
    )


def load_error(ctx: Ctx) -> str:
    parts = {}
    for f, run in ctx.runs.items():
        errs = {c.key: m["max_error_after_load"] * DEG for c, m in
                zip(run.scenario.candidates, run.load_metrics, strict=True)}  # fmt: skip
        if not errs:
            continue
        ctx.values[f] = errs[ctx.row.measure.pick] / ctx.step
        parts[f] = ", ".join(f"{SHORT[k]} {fnum(e)}°" for k, e in errs.items())
    return per_friction(lambda p: f"max error after the step {p}", parts)


SPECIAL = {
    "pso_history": pso_history,
    "pso_best": pso_best,
    "observer_tests": observer_tests,
    "early_difference": early_difference,
    "load_error": load_error,
}


def s4_optimum(ctx: Ctx) -> dict:
    scores = per_friction(
        lambda f: (
            f"W = {fnum(ctx.runs[f].result.best_fitness * DEG)}, the paper's "
            f"{fnum(pso_episode_itae(ctx.runs[f], 'proposed') * DEG)} deg·s²"
        ),
        {f: f for f in ctx.runs},
    )
    r = ctx.sc.candidate("proposed").controller.r
    hit = [f for f, run in ctx.runs.items()
           if run.result.best[2] >= 0.99 * run.result.settings.upper[2]]  # fmt: skip
    return {
        "scores": scores,
        "rise": f"{fnum(td_time(ctx.step, r), 2)} s",
        "r": f"{r:g}",
        "bound": f"; β3 runs into its upper bound ({', '.join(hit)})." if hit else ".",
    }


def s4_cycle(ctx: Ctx) -> dict:
    level, reached = {}, {}
    for f, run in ctx.runs.items():
        rows = run.long_windows[run.keys.index(ctx.row.measure.pick)]
        last = rows[-1][2]
        level[f] = last * DEG
        reached[f] = next(a for a, _, e in rows if abs(e - last) <= CYCLE * last)
    return {
        "level": per_friction(lambda v: f"{fnum(v)}°", level),
        "reached": per_friction(lambda a: f"{a:g} s", reached),
    }


def s4_convergence(ctx: Ctx) -> dict:
    return {
        "order": f"{1 + ctx.row.partial_tol:g}",
        "conv_p": per_friction(
            lambda v: f"{fnum(v)} s", ctx.metric("proposed", "convergence_time")
        ),
    }


def s4_overshoot(ctx: Ctx) -> dict:
    ntsm = per_friction(
        lambda f: (
            f"{SHORT['proposed']} {fnum(ctx.runs[f].metric('proposed', 'overshoot'))} %, "
            f"{SHORT['pso']} {fnum(ctx.runs[f].metric('pso', 'overshoot'))} %"
        ),
        {f: f for f in ctx.runs},
    )
    conv = ctx.metric("conventional", "overshoot")
    return {"ntsm": ntsm, "conv": f"{span(conv.values())} %"}


def s4_peak(ctx: Ctx) -> dict:
    return {f: f"{fnum(v)} s" for f, v in ctx.values.items()}


def s4_settling(ctx: Ctx) -> dict:
    return {"conv": per_friction(lambda v: f"{fnum(v)} s", ctx.values)}


def s4_steady(ctx: Ctx) -> dict:
    def deg(key):
        return per_friction(lambda v: f"{fnum(v)}°", ctx.metric(key, "steady_error", DEG))

    return {"pso": deg("pso"), "conv": deg("conventional"), "prop": deg("proposed")}


def s4_start(ctx: Ctx) -> dict:
    plant = ctx.sc.plant
    delay = {}
    for f, run in ctx.runs.items():
        keys = run.keys
        a = _start_time(run.traces, keys.index("conventional"), ctx.step)
        b = _start_time(run.traces, keys.index("proposed"), ctx.step)
        delay[f] = a - b
    return {
        "breakaway": f"{fnum(plant.fs * plant.ra / plant.kT, 2)} V",
        "delay": per_friction(lambda d: f"{fnum(d, 2)} s", delay),
        "started": f"{STARTED:.0%}",
    }


def s4_load(ctx: Ctx) -> dict:
    run = next(r for r in ctx.runs.values() if r.load_metrics)
    worst = max(m["max_error_after_load"] * DEG for r in ctx.runs.values() for m in r.load_metrics)
    return {
        "torque": f"{LOAD_STEP['load_step_torque']:g}",
        "at": f"{run.load_metrics[0]['load_step_time']:g} s",
        "worst": f"{worst / ctx.step:.1%}",
        "pso": per_friction(lambda v: f"{v:.2%}", ctx.values),
    }


FACTS = {
    "S4-2": s4_optimum,
    "S4-3": s4_cycle,
    "S4-4": s4_convergence,
    "S4-5": s4_overshoot,
    "S4-6": s4_peak,
    "S4-7": s4_settling,
    "S4-8": s4_steady,
    "S4-9": s4_start,
    "S4-10": s4_load,
}
