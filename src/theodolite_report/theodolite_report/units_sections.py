"""The report's two comparison sections: what the ±9 V limit changes in the sweeps,
and what changes when the same equations run in SI model units."""

from __future__ import annotations

import math

from .claims import CLAIMS
from .study import DEG, fnum


def _paper_voltages() -> str:
    """The peak voltages the paper reports for its unlimited sweeps (S2-4, S3-4)."""
    rows = {r.id: r for r in CLAIMS}
    return f"{rows['S2-4'].paper:g} V and {rows['S3-4'].paper[-1]:g} V"


def write_limit_section(md: list[str], sweeps: dict):
    limits = {k[2] for runs in sweeps.values() for k in runs if math.isfinite(k[2])}
    if not limits:
        return
    limit = max(limits)
    md += [
        f"## What the ±{limit:g} V limit changes",
        "",
        f"The paper ran its sweeps without a limit (it reports {_paper_voltages()}). With "
        "the motor's rating enforced the commanded voltage (before the limit) can grow "
        f"far beyond {limit:g} V, because the error the law sees grows while the driver "
        f"saturates; the applied voltage stays at ±{limit:g} V.",
        "",
        "| scenario | candidate | friction | max u cmd, no limit (V) | "
        f"max u cmd, ±{limit:g} V (V) | conv. no limit (s) | conv. ±{limit:g} V (s) | "
        f"overshoot no limit (%) | ±{limit:g} V (%) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, runs in sweeps.items():
        for f in ("stick", "slide"):
            a, b = runs.get(("paper", f, math.inf)), runs.get(("paper", f, limit))
            if a is None or b is None:
                continue
            for label, ma, mb in zip(a.scenario.labels, a.metrics, b.metrics, strict=True):
                if ma["max_control"] <= limit and mb["max_control"] <= limit:
                    continue  # the limit never acts: identical runs
                md.append(
                    f"| {name} | {label} | {f} | {fnum(ma['max_control'])} | "
                    f"{fnum(mb['max_control'])} | {fnum(ma['convergence_time'])} | "
                    f"{fnum(mb['convergence_time'])} | {fnum(ma['overshoot'])} | "
                    f"{fnum(mb['overshoot'])} |"
                )
    md += [
        "",
        f"Rows where the command never exceeds {limit:g} V are left out (the runs are identical).",
        "",
    ]


def _si_intro(sweeps: dict) -> str:
    sc = next(iter(next(iter(sweeps.values())).values())).scenario
    step = abs(sc.reference.target - sc.reference.initial)
    delta = sc.candidates[0].controller.delta
    plant = sc.plant
    return (
        "In `si` the same equations and the same gain numbers act on radians. The step "
        f"of {step * DEG:g}° is {step:.2g} rad of model angle instead of {step * DEG:g}, fal's "
        f"δ = {delta:g} rad is {delta / step:.0f}× the whole step (fal is linear), while the "
        "torques, the friction and the breakaway voltage "
        f"(fs·Ra/kT = {plant.fs * plant.ra / plant.kT:.2g} V) stay: in model units the plant "
        f"is {DEG:.0f}× livelier for the same move, and the paper's gains are far off. Every "
        "loop overshoots wildly or hunts; none of the paper's claims can be judged there."
    )


def _si_row(name, label, f, ma, mb) -> str:
    return (
        f"| {name} | {label} | {f} | {fnum(ma['convergence_time'])} | "
        f"{fnum(mb['convergence_time'])} | {fnum(ma['overshoot'])} | "
        f"{fnum(mb['overshoot'])} | {fnum(ma['steady_error'] * DEG)} | "
        f"{fnum(mb['steady_error'] * DEG)} |"
    )


def write_si_section(md: list[str], sweeps: dict, s4: dict):
    md += ["## What changes in SI model units", ""]
    if sweeps:
        md += [_si_intro(sweeps), ""]
    md += [
        "| scenario | candidate | friction | conv. paper units (s) | conv. si (s) | "
        "overshoot paper (%) | overshoot si (%) | steady err paper (°) | si (°) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, runs in sweeps.items():
        for f in ("stick", "slide"):
            a, b = runs.get(("paper", f, math.inf)), runs.get(("si", f, math.inf))
            if a is None or b is None:
                continue
            for label, ma, mb in zip(a.scenario.labels, a.metrics, b.metrics, strict=True):
                md.append(_si_row(name, label, f, ma, mb))
    for f in ("stick", "slide"):
        a, b = s4.get(("paper", f)), s4.get(("si", f))
        if a is None or b is None:
            continue
        for c, ma, mb in zip(a.scenario.candidates, a.metrics, b.metrics, strict=True):
            label = c.label + (" (tuned per units)" if c.key == "pso" else "")
            md.append(_si_row("S4", label, f, ma, mb))
    md.append("")
