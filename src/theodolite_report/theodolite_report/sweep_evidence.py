"""What the claims of S1-S3 measure, and the numbers their texts quote.

Every claim of a sweep is judged on the paper-units runs without a voltage limit, as
the paper ran them. ``measure`` gives a row's values and ``FACTS[id]`` the fields its
texts need, computed from the same runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from theodolite_common.metrics import BAND, CHATTER_WINDOW

from .claims import Measured, Row, Study, close, trend
from .study import DEG, FRICTIONS, and_list, flist, fnum, span

#: The table's names of metrics shown beside the measured one.
SHOWN = {"max_tracking_error": "max\\|yr−θ\\|", "max_profile_error": "max\\|v1−θ\\|"}


@dataclass
class Ctx:
    row: Row
    runs: dict  # friction -> SweepRun, paper units, no limit
    sel: list[int]  # the picked candidates
    values: dict
    rating: float = math.nan  # the voltage limit of the limited variants

    @property
    def sc(self):
        return next(iter(self.runs.values())).scenario

    @property
    def labels(self) -> list[str]:
        return list(self.sc.labels)

    def metric(self, f: str, name: str, scale: float = 1.0) -> list[float]:
        return [m[name] * scale for m in self.runs[f].metrics]

    @property
    def change(self) -> float:
        """The reference change in degrees (the paper's model units)."""
        ref = self.sc.reference
        return abs(ref.target - ref.initial) * DEG


def per_friction(fmt, values: dict) -> str:
    """'stick: a; slide: b', or one 'a' where both print alike."""
    texts = {f: fmt(values[f]) for f in FRICTIONS if f in values}
    if len(set(texts.values())) == 1 and len(texts) == len(FRICTIONS):
        return next(iter(texts.values()))
    return "; ".join(f"{f}: {t}" for f, t in texts.items())


def with_unit(x: float, unit: str) -> str:
    return f"{fnum(x)}{'' if unit in ('°', '') else ' '}{unit}"


def measure(study: Study, row: Row) -> Measured | None:
    sweep = study.sweeps.get(row.scenario)
    if sweep is None:
        return None
    runs = {f: sweep[("paper", f, math.inf)] for f in FRICTIONS if ("paper", f, math.inf) in sweep}
    n = len(next(iter(runs.values())).metrics)
    pick = row.measure.pick
    sel = [range(n)[pick]] if isinstance(pick, int) else list(range(n))[pick or slice(None)]
    limits = [k[2] for k in sweep if math.isfinite(k[2])]
    ctx = Ctx(row, runs, sel, {}, max(limits, default=math.nan))
    metric = "voltage_chatter" if row.measure.metric == "chatter" else row.measure.metric
    for f in runs:
        v = [ctx.metric(f, metric, row.measure.scale)[i] for i in sel]
        ctx.values[f] = v[0] if isinstance(pick, int) else v
    fields = common_fields(ctx)
    fields.update(FACTS.get(row.id, lambda c: {})(ctx))
    ours = ours_text(ctx, study)
    return Measured(ctx.values, ours, fields)


def ours_text(ctx: Ctx, study: Study) -> str:
    row, unit = ctx.row, ctx.row.unit
    if isinstance(row.measure.pick, int):
        return per_friction(lambda v: with_unit(v, unit), ctx.values)
    text = per_friction(lambda v: flist(v, unit), ctx.values)
    if row.measure.metric == "chatter":
        noise = ctx.sc.plant.encoder_noise * DEG * 3600
        text = f"chatter with {noise:.3g} arcsec noise {text}"
        if study.noise_free:
            text += "; without noise " + per_friction(lambda v: flist(v, unit), study.noise_free)
    for name in row.measure.show:
        shown = {f: ctx.metric(f, name, row.measure.scale) for f in ctx.runs}
        text = f"{SHOWN[row.measure.metric]} {text}; {SHOWN[name]} "
        text += per_friction(lambda v: flist(v, unit), shown)
    if row.kind.startswith("≈ each"):
        hits = {f: sum(map(close, v, row.paper, [row.tol] * len(v))) for f, v in ctx.values.items()}
        text += f"; within {row.tol:.0%}: " + per_friction(lambda k: f"{k}/{len(row.paper)}", hits)
    if row.paper is None or not row.kind.startswith("≈ each"):
        text += " (" + ", ".join(ctx.labels[i] for i in ctx.sel) + ")"
    return text


def common_fields(ctx: Ctx) -> dict:
    labels = ctx.labels
    ref = ctx.sc.reference
    run = next(iter(ctx.runs.values()))
    return {
        "label": labels[ctx.sel[0]],
        "labels": and_list(labels[i] for i in ctx.sel),
        "first_label": labels[0],
        "last_label": labels[-1],
        "duration": f"{run.traces.t[-1] + ctx.sc.sample_time:g} s",
        "band": f"{fnum(BAND * ctx.change, 2)}°",
        "band_pct": f"{BAND:.0%}",
        "rate": f"{ref.rate * DEG:g} °/s",
        "rating": f"{ctx.rating:g} V",
        "step": f"{ctx.change:g}°",
    }


def _degrees(ctx: Ctx, name: str) -> dict:
    return {f: ctx.metric(f, name, DEG) for f in ctx.runs}


def _outside(ctx: Ctx, among) -> str:
    """The candidates whose steady error lies outside the convergence band."""
    steady = ctx.metric("stick", "steady_error", DEG)
    out = [ctx.labels[i] for i in among if steady[i] > BAND * ctx.change]
    return and_list(out) or "no loop"


def s1_hunting(ctx: Ctx) -> dict:
    steady = _degrees(ctx, "steady_error")
    return {
        "steady": per_friction(lambda v: flist(v, "°"), steady),
        "outside": _outside(ctx, range(len(ctx.labels))),
    }


def s1_fastest(ctx: Ctx) -> dict:
    steady = {f: v[-1] for f, v in _degrees(ctx, "steady_error").items()}
    return {
        "conv": per_friction(lambda v: f"{fnum(v)} s", ctx.values),
        "steady": per_friction(lambda v: f"{fnum(v, 2)}°", steady),
    }


def s1_slow(ctx: Ctx) -> dict:
    conv = ctx.metric("stick", "convergence_time")
    inside = [i for i in ctx.sel if not math.isnan(conv[i])]
    over = {f: [ctx.metric(f, "overshoot")[i] / 100 * ctx.change for i in inside] for f in ctx.runs}
    return {
        "outside": _outside(ctx, ctx.sel),
        "inside": and_list(ctx.labels[i] for i in inside) or "no loop",
        "inside_over": per_friction(lambda v: flist(v, "°"), over),
    }


def s1_chatter(ctx: Ctx) -> dict:
    return {"cutoff": f"{1 / CHATTER_WINDOW:g}"}


def s2_never(ctx: Ctx) -> dict:
    conv = ctx.metric("stick", "convergence_time")
    return {"never": and_list(ctx.labels[i] for i, c in enumerate(conv) if math.isnan(c)) or "None"}


def s2_overshoot(ctx: Ctx) -> dict:
    """Where the overshoot starts to fall at every step, and how alike it is before."""
    v = ctx.values["stick"]
    turn = next(i for i in range(len(v)) if i == len(v) - 1 or trend(v[i:]) == "monotone")
    if turn == 0:
        return {"shape": "It falls at every step."}
    head = [x for f in ctx.values for x in ctx.values[f][: turn + 1]]
    return {
        "shape": f"{and_list(ctx.labels[: turn + 1])} overshoot about equally "
        f"({span(head)} %); from {ctx.labels[turn]} on it falls."
    }


def ratio_of(a: float, b: float) -> float:
    return a / b if b else math.nan


def td_time(change: float, r: float) -> float:
    """How long the TD (fhan) takes for a step of ``change``: 2 sqrt(change / r)."""
    return 2.0 * math.sqrt(change / r)


def s2_fastest(ctx: Ctx) -> dict:
    r = ctx.sc.candidates[ctx.sel[0]].controller.r
    return {
        "conv": per_friction(lambda v: f"{fnum(v)} s", ctx.values),
        "td": f"{fnum(td_time(ctx.change, r), 2)} s",
    }


def s2_peak(ctx: Ctx) -> dict:
    return {"peak": per_friction(lambda v: f"{fnum(v)} V", ctx.values)}


def s2_overshoot_low(ctx: Ctx) -> dict:
    wc = ctx.sc.candidates[ctx.sel[0]].controller.omega_c
    return {
        "kp": f"{wc**2:g}",
        "kd": f"{2 * wc:g}",
        "over": per_friction(lambda v: f"{fnum(v, 2)} %", ctx.values),
        "fc": f"{ctx.sc.plant.fc:g}",
    }


def s2_undulation(ctx: Ctx) -> dict:
    return {
        "peaks": per_friction(lambda v: ctx.labels[int(np.argmax(v))], ctx.values),
        "lows": per_friction(lambda v: ctx.labels[int(np.argmin(v))], ctx.values),
    }


def _td_peak(ctx: Ctx) -> list[float]:
    """The TD's peak velocity for the step, sqrt(change r), per candidate (deg/s)."""
    return [math.sqrt(ctx.change * c.controller.r) for c in ctx.sc.candidates]


def s3_velocity(ctx: Ctx) -> dict:
    td = _td_peak(ctx)
    match = {f: [ctx.labels[i] for i, (a, b) in enumerate(zip(v, ctx.row.paper, strict=True))
                 if close(a, b, ctx.row.tol)] for f, v in ctx.values.items()}  # fmt: skip
    ours = [abs(x / t - 1) * 100 for v in ctx.values.values() for x, t in zip(v, td, strict=True)]
    below = [max(0.0, (1 - p / t) * 100) for p, t in zip(ctx.row.paper, td, strict=True)]
    n_match = max(len(m) for m in match.values())
    return {
        "match": per_friction(lambda m: and_list(m) or "none", match),
        "match_s": "es" if n_match == 1 else "",
        "ours_td": span(ours),
        "paper_below": ", ".join(f"{x:.0f}" for x in below),
        "labels": ", ".join(ctx.labels),
    }


def s3_convergence(ctx: Ctx) -> dict:
    ratio = [
        ratio_of(p, x) for v in ctx.values.values() for p, x in zip(ctx.row.paper, v, strict=True)
    ]
    td = [td_time(ctx.change, c.controller.r) for c in ctx.sc.candidates]
    v = ctx.values["stick"]
    best = int(np.nanargmin(v)) if not all(math.isnan(x) for x in v) else 0
    later = [ctx.labels[i] for i in range(best + 1, len(v)) if not v[i] <= v[best]]
    if trend(v) == "monotone":
        fall = "It falls at every step."
    else:
        fall = (
            f"The fall is only {trend(v)}: {and_list(later) or 'none'} "
            f"settle{'s' if len(later) == 1 else ''} later than "
            f"{ctx.labels[best]}."
        )
    tail = ctx.row.paper.index(ctx.row.paper[-1])
    return {"ratio": span(ratio, 1), "td": flist(td, "s"), "fall": fall,
            "paper_tail": ctx.labels[tail]}  # fmt: skip


def s3_error(ctx: Ctx) -> dict:
    profile = {f: ctx.metric(f, "max_profile_error", DEG) for f in ctx.runs}
    ratio = [
        ratio_of(p, x) for v in profile.values() for p, x in zip(ctx.row.paper, v, strict=True)
    ]
    t = trend(profile["stick"], decreasing=False)
    return {
        "ratio": span(ratio),
        "grow": {"monotone": "grow", "overall": "grow overall"}.get(t, "do not grow"),
    }


def s3_control(ctx: Ctx) -> dict:
    v = ctx.values["stick"]
    off = sum(not close(a, b, ctx.row.tol) for a, b in zip(v, ctx.row.paper, strict=True))
    return {"n_off": str(off), "n": str(len(v)), "tol": f"{ctx.row.tol:.0%}"}


FACTS = {
    "S1-1": s1_hunting,
    "S1-2": s1_fastest,
    "S1-3": s1_slow,
    "S1-4": s1_chatter,
    "S2-1": s2_never,
    "S2-2": s2_overshoot,
    "S2-3": s2_fastest,
    "S2-4": s2_peak,
    "S2-5": s2_overshoot_low,
    "S2-6": s2_undulation,
    "S3-1": s3_velocity,
    "S3-2": s3_convergence,
    "S3-3": s3_error,
    "S3-4": s3_control,
}
