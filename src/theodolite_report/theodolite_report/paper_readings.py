"""What did the paper simulate? Readings of the paper's text, each fitted as the plant is.

:mod:`.paper_plant` fits Table 1's plant family to the paper's numbers under model.md's
reading of the text (R0). The paper's times and Table 2's velocities fit readings of
the controller side just as well, so each reading here is a variant of the simulation,
fitted by the same restarts of the same search (the plant free, and what the reading
frees), with the sentence of the paper it rests on, or the value it contradicts.

A reading that needs a simulator the project does not have yet is a row too, marked not
run, with what it needs: the table says what was tried and what was not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from . import paper_confirm as confirm
from . import paper_plant as pp
from .paper_confirm import agreement, confirmed_level, narrow
from .study import fnum


@dataclass(frozen=True)
class Reading:
    id: str
    title: str
    rests_on: str  # the paper's words (seed-paper.txt line), or model.md's
    contradicts: str = ""  # a value the paper states that the reading goes against
    options: dict = field(default_factory=dict)  # paper_plant.fit keywords; None: not run
    needs: str = ""  # what running it takes, where it is not run


READINGS = (
    Reading(
        "R0",
        "model.md: T the controller's sample time with the voltage held; h0 = T; the ESO "
        "by Euler; the sweeps unlimited, S4 at ±9 V in controller and driver",
        '"Sampling time/sec T 0.001" (Table 1, line 294); "T=0.001, r=16, h0=0.001" (line 466)',
        options={},
    ),
    Reading(
        "R1",
        "T the step of a continuous-time simulation of controller and plant together: "
        "the law at t_k from the states at t_k, observer and TD advanced by Euler from "
        "t_(k-1)'s measurement and reference (as a fixed-step ode1 has it), the plant in "
        "one RK4 step of T (a solver that re-evaluates the law within the step, "
        "ode3/ode4, not tried)",
        '"Sampling time/sec T 0.001" (line 294) names no discretisation',
        options={"continuous_time": True},
    ),
    Reading(
        "R2",
        "the TD's filter factor h0 free (fhan with h0 > T slows the profile)",
        '"h0 is the filtering factor ... adjusted ... according to the desired speed '
        'and smoothness" (line 172)',
        contradicts="h0 = 0.001, stated for the step scenarios and S4 (line 466)",
        options={"free_h0": True},
    ),
    Reading(
        "R3",
        "the ESO integrated exactly over each sample (zero-order hold: y and u held), "
        "not by one Euler step: 40 Euler steps per sample (eso_substeps)",
        "the paper gives the ESO as differential equations (eqs. 15, 19) and names no "
        "discretisation",
        options={"eso_substeps": 40},
    ),
    Reading(
        "R4 driver",
        "the voltage limited at the driver only, in every scenario: the controller "
        "commands more than 9 V and its observer takes that for the applied voltage, the "
        "motor gets at most 9 V",
        '"the maximum value of driving voltage is about 18.2V, which is difficult to bear '
        'for the rated motor voltage 9V" (line 367)',
        options={"limit": "driver"},
    ),
    Reading(
        "R4 controller",
        "±9 V at the controller in every scenario (its output clipped, and its observer "
        "fed the clipped voltage; the driver's limit then never acts, so this is also the "
        "limit at both)",
        '"Rated motor voltage /V U0 9" (Table 1, line 273)',
        options={"limit": "controller"},
    ),
    Reading(
        "R4 none",
        "no limit anywhere, S4 too",
        "the sweeps' reported voltages exceed 9 V (lines 367, Table 2)",
        options={"limit": "none"},
    ),
    Reading(
        "R2 + R4 driver",
        "h0 free, and the limit at the driver only",
        "lines 172 and 367",
        contradicts="h0 = 0.001 (line 466)",
        options={"free_h0": True, "limit": "driver"},
    ),
    Reading(
        "R5 ke",
        "Table 1's units taken one by one: ke in V/(rad/s) as the table states, acting "
        "on the paper reading's angle in degrees (its back-EMF per °/s is ke·π/180); the "
        "other coefficients as in R0 (J, kv, fc, fs and ωs are fitted, so their units "
        "only rescale the fit)",
        '"Motor EMF coefficient /V/(rad/s) ke 0.7" (Table 1, line 288)',
        contradicts="model.md's paper reading, where ke acts on °/s",
        options={"motor_scale": {"ke": math.pi / 180.0}},
    ),
    Reading(
        "R5 ke+kT",
        "both motor constants in SI on the degree plant: ke per rad/s (ke·π/180 per "
        "°/s) and kT·i a torque in N·m on J in kg·m², which turns the shaft by "
        "180/π °/s² per N·m/kg·m²",
        '"Motor torque coefficient /Nm/A kT 1.2", "System moment of inertia /Kgm2 J" '
        "and the ke above (Table 1, lines 276, 281, 288)",
        contradicts="model.md's paper reading, where kT·i/J is in °/s²",
        options={"motor_scale": {"ke": math.pi / 180.0, "kT": 180.0 / math.pi}},
    ),
)


def pick(ids: str | None) -> tuple[Reading, ...]:
    """The readings named in ``ids`` (comma-separated, e.g. "R0,R4 driver"), all for None."""
    if not ids:
        return READINGS
    known = {r.id: r for r in READINGS}
    names = [i.strip() for i in ids.split(",") if i.strip()]
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        raise ValueError(
            f"unknown reading {', '.join(unknown) or repr(ids)}: choose from {', '.join(known)}"
        )
    return tuple(known[n] for n in names)


def run(
    model_units: str, friction: str, run_fit=pp.fit, readings=READINGS, **search
) -> list[tuple]:
    """(reading, Fit or None) for each of ``readings``, each fitted by ``run_fit`` with
    the search settings ``search`` (paper_plant.fit's keywords) and its own options."""
    out = []
    for r in readings:
        out.append((r, None if r.needs else run_fit(model_units, friction, **search, **r.options)))
    return out


def table(rows: list[tuple]) -> list[str]:
    md = [
        "| reading | what it is | rests on | contradicts | J, kv, fc, fs, ωs (h0) | "
        "misfit Table 1 → fitted | restarts' misfits | optimum | targets within "
        "tolerance | claims reproduced |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r, f in rows:
        head = f"| {r.id} | {r.title} | {r.rests_on} | {r.contradicts or '–'} | "
        if f is None:
            md.append(head + f"not run: needs {r.needs} | | | | | |")
            continue
        v = f.values
        vals = ", ".join(fnum(v[k]) for k in ("J", "kv", "fc", "fs", "omega_s"))
        if "h0" in v:
            vals += f" (h0 {fnum(v['h0'])} s)"
        n_t1, n_fit = sum(pp.hits(f, "table1")), sum(pp.hits(f))
        md.append(
            head
            + f"{vals} | {f.table1_misfit:.3f} → {f.misfit:.3f} | "
            + ", ".join(f"{m:.3f}" for m in f.restarts)
            + f" | {agreement(f)} | {n_t1} → {n_fit} of {len(f.ours)} | "
            + f"{', '.join(pp.claims_reproduced(f)) or 'none'} |"
        )
    return md


#: the claims whose verdict the readings decide (the paper's times and velocities)
VERDICT_CLAIMS = ("S1-2", "S2-3", "S2-5", "S3-1", "S3-2", "S4-4", "S4-7")


def claim_misfit(fit: pp.Fit, claim: str) -> float:
    """The mean |ln(ours/paper)| over one claim's targets, on ``fit``'s plant."""
    both = [(t, o) for t, o in zip(pp.targets(), fit.ours, strict=True) if t.row == claim]
    return sum(t.misfit(o) for t, o in both) / len(both)


def verdicts(rows: list[tuple]) -> list[str]:
    """Per claim of :data:`VERDICT_CLAIMS`: the readings that reproduce it, or that
    none tried does, and the reading closest to it (:func:`claim_misfit`); then the
    best misfit of the readings run."""
    run = [(r, f) for r, f in rows if f is not None]
    if not run:
        return ["No reading was run."]
    best_r, best_f = min(run, key=lambda rf: rf[1].misfit)
    md = [
        "| claim | reproduced under | closest reading: mean misfit of the claim's targets |",
        "|---|---|---|",
    ]
    for cid in VERDICT_CLAIMS:
        by = [r.id for r, f in run if cid in pp.claims_reproduced(f)]
        near_r, near = min(((r, claim_misfit(f, cid)) for r, f in run), key=lambda rm: rm[1])
        md.append(
            f"| {cid} | {', '.join(by) if by else 'no reading tried reproduces it'} | "
            f"{near_r.id}: {near:.3f} (a factor {math.exp(near):.2f}) |"
        )
    n = len(best_f.ours)
    most = max(run, key=lambda rf: sum(pp.hits(rf[1])))
    md += [
        "",
        f"Best misfit: {best_r.id}, {best_f.misfit:.3f} (on average within a factor "
        f"{math.exp(best_f.misfit):.2f} of the paper's numbers; "
        f"{'confirmed' if best_f.confirmed else 'unconfirmed'}). Most targets within "
        f"tolerance: {most[0].id}, {sum(pp.hits(most[1]))} of {n}. "
        + (
            f"A reading reproduces at least 16 of the {n} targets: {most[0].id}."
            if sum(pp.hits(most[1])) >= 16
            else f"None of the readings tried reproduces 16 of the {n} targets."
        ),
        "",
        f"Confirmed best misfit of each reading (the lowest that {pp.AGREE} restarts reach "
        f"within {100 * pp.CONFIRM:.0f} %): " + "; ".join(_confirmed(r, f) for r, f in run) + ".",
    ]
    return md


def _confirmed(r: Reading, f: pp.Fit) -> str:
    level = confirmed_level(f.restarts)
    text = f"{r.id} {'none' if level is None else f'{level:.3f}'}"
    if f.confirmed:
        return text
    alone = ", in a narrow well" if narrow(f) else ""
    found = sum(m <= (1 + pp.CONFIRM) * f.misfit for m in f.restarts)
    return text + f" (its best, {f.misfit:.3f}, reached by {found} of {len(f.restarts)}{alone})"


def page(rows: list[tuple], settings: dict, model_units: str, friction: str) -> str:
    run = [f for _, f in rows if f is not None]
    md = [
        "# What did the paper simulate? Readings of its text",
        "",
        "Generated by `theodolite-paper-plant --readings --out docs/report` (module "
        "`theodolite_report.paper_readings`). Each reading of the paper's text is a "
        "variant of the simulation; under each, Table 1's plant family (J, kv, fc, fs/fc, "
        "ωs; and what the reading frees) is fitted to the paper's numbers as in "
        "[PAPER_PLANT.md](PAPER_PLANT.md): the mean |ln(ours/paper)| over the same "
        f"targets, at least {settings['restarts']} independent restarts of differential "
        f"evolution (seeds {settings['seed']} on, population {settings['popsize']} per "
        f"parameter, {settings['maxiter']} generations, the first restart's population "
        "holding Table 1's plant, the others random), each best point polished by "
        f"Nelder-Mead; an optimum is confirmed when {pp.AGREE} restarts end within "
        f"{100 * pp.CONFIRM:.0f} % of the lowest misfit, and a row whose restarts did not "
        "agree had more (`--max-restarts`, `--resume`), each counted in the row and the "
        "wall time. A best point in a narrow well is marked: the median misfit of "
        f"{confirm.POINTS} plants in random directions {100 * confirm.RADII[0]:g} % of each "
        f"search range away more than {100 * pp.CONFIRM:.0f} % above it (the misfit is "
        "stepwise: times are whole samples, a target never reached counts as a factor of "
        "10). A restart lands in such a well rarely; the confirmed best misfit of a row is "
        "the lowest that three restarts reach within "
        f"{100 * pp.CONFIRM:.0f} %. Model units {model_units}, friction {friction}.",
        "",
        *table(rows),
        "",
        f"Wall time {sum(f.wall_time for f in run):.0f} s for "
        f"{sum(f.evaluations for f in run)} plants simulated on every target scenario"
        + (" (--quick: 3 s episodes, a smoke test, not a result)." if settings["quick"] else "."),
        "",
        "## The claims the readings decide",
        "",
        *verdicts(rows),
        "",
    ]
    return "\n".join(md)
