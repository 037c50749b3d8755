"""``theodolite-robust-report``: nominal against robust tuning of S4 on fresh plants,
the report's page on it: ``ROBUST.md``, ``robust.json`` and ``robust.png`` in the
output folder (``docs/report`` for the committed report).

The scenario's tuned candidate (S4: the NTSM-ADRC's ESO gains) is tuned twice with
its [pso] settings: nominally, on its plant alone (:func:`pso.tune`), and robustly,
each candidate scored over the [spread]'s variations (:func:`robust.tune_scenario`).
Both gain sets and the candidate's own gains (the paper's) are then checked on the
spread's fresh set of variations (another seed) and on the nominal plant. Every
verdict on the page is computed from those numbers.

    theodolite-robust-report --out docs/report
    theodolite-robust-report --out /tmp/r --quick   # seconds; the numbers mean nothing
"""

from __future__ import annotations

import json
import math
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pso_tuner import pso, robust, scenario, sim
from pso_tuner.scenario import Scenario, ScenarioError, Spread, SpreadEntry
from theodolite_common.cli import doc_parser, one_line
from theodolite_common.outputs import OutputError, check_dir, replacing
from theodolite_common.units import DEG_PER_RAD, model_per_rad
from theodolite_plant.config import SCHEMA as PLANT_SCHEMA
from theodolite_plant.config import PlantConfig

from .runs import observer_tests
from .study import fnum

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
    if not quick:
        return Budget(sc.pso, sc.spread.samples, sc.spread.check_samples, False)
    s = sc.pso.replace(iterations=QUICK["iterations"], particles=QUICK["particles"])
    return Budget(s, QUICK["samples"], QUICK["check"], True)


def reference(sc: Scenario) -> np.ndarray:
    """The PSO episode's reference (rad): what every ITAE here is taken over."""
    return sc.reference.series(sc.n_samples(sc.pso_duration), sc.sample_time)


def warm_up(sc: Scenario, b: Budget) -> None:
    """A tiny run of both tunings, so the timed ones do not include compiling."""
    tiny = b.settings.replace(iterations=2, particles=2)
    base = sc.candidate(sc.pso_tune).controller
    pso.tune(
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
        lambda: pso.tune(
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


# ---------------------------------------------------------------- units for people


def _spec(field_name: str):
    return PLANT_SCHEMA.specs[field_name]


def shown(field_name: str, value: float, plant) -> tuple[float, str]:
    """A plant value (SI, or the model's angle unit) in the unit people read: angles
    in degrees, angular rates in deg/s."""
    unit = _spec(field_name).unit
    if unit == "rad":
        return value * DEG_PER_RAD, "°"
    if unit == "rad/s":
        return value * DEG_PER_RAD, "°/s"
    if unit.startswith("model angle unit"):  # per second: omega_s
        return value / model_per_rad(plant.model_units) * DEG_PER_RAD, "°/s"
    return value, PRETTY_UNITS.get(unit, unit)


def _unit(unit: str) -> str:
    """A unit after a number: degree signs close up, others take a space."""
    return unit if unit.startswith("°") or not unit else f" {unit}"


def _with_unit(x: float, unit: str) -> str:
    return f"{fnum(x)}{_unit(unit)}"


def draw_text(e: SpreadEntry, plant) -> str:
    """How an entry draws, in words (a factor on the nominal value, or a value)."""
    lo, hi = e.bounds(getattr(plant, e.fields[0]))
    if e.relative:
        if e.dist == "uniform":
            return f"factor uniform in [{fnum(lo)}, {fnum(hi)}]"
        return f"factor normal N(1, {fnum(e.sd)}), clipped to [{fnum(lo)}, {fnum(hi)}]"
    f = e.fields[0]
    (a, unit), (b, _) = shown(f, lo, plant), shown(f, hi, plant)
    if e.dist == "uniform":
        return f"uniform in [{fnum(a)}, {fnum(b)}]{_unit(unit)}"
    mean = e.mean if e.mean is not None else getattr(plant, f)
    m, _ = shown(f, mean, plant)
    sd, _ = shown(f, e.sd, plant)
    return f"normal N({fnum(m)}, {fnum(sd)}){_unit(unit)}, clipped to [{fnum(a)}, {fnum(b)}]"


def spread_rows(sp: Spread, plant) -> list[dict]:
    """One row per varied field: the entry, how it draws, nominal value and range."""
    rows = []
    for e in sp.entries:
        for f in e.fields:
            nom, unit = shown(f, getattr(plant, f), plant)
            lo, hi = (shown(f, v, plant)[0] for v in e.value_range(f, plant))
            rows.append(
                {
                    "entry": e.name,
                    "field": f,
                    "unit": unit,
                    "draw": draw_text(e, plant),
                    "nominal": nom,
                    "low": lo,
                    "high": hi,
                    "description": _spec(f).description,
                }
            )
    return rows


def spread_table(rows: list[dict]) -> list[str]:
    md = ["| parameter | what it is | drawn | nominal | range |", "|---|---|---|---|---|"]
    for r in rows:
        md.append(
            f"| {r['field']} | {r['description']} | {r['draw']} | "
            f"{_with_unit(r['nominal'], r['unit'])} | "
            f"{fnum(r['low'])} … {_with_unit(r['high'], r['unit'])} |"
        )
    return md


def variation_text(plant, nominal, sp: Spread) -> str:
    """A variation's drawn values, each against the nominal one."""
    parts = []
    for e in sp.entries:
        for f in e.fields:
            v, unit = shown(f, getattr(plant, f), nominal)
            n0 = getattr(nominal, f)
            ratio = f" (×{getattr(plant, f) / n0:.2f})" if e.relative and n0 else ""
            parts.append(f"{f} = {_with_unit(v, unit)}{ratio}")
    return ", ".join(parts)


def scoring_text(sc: Scenario) -> str:
    """The [robust] table in words."""
    r = sc.robust
    agg = {"worst": "its worst variation's ITAE", "mean": "the mean of its variations' ITAE"}
    screen = {
        "linear": "a linear ESO failing Routh-Hurwitz scores worst, a nonlinear one failing "
        "the small-signal test runs and is counted (model.md's rule, as the nominal tuning)",
        "constraint": "every ESO failing its stability test scores worst",
        "warning": "no candidate is screened out",
    }
    text = f"A robust candidate scores {agg[r.aggregate]}; screening `{r.screening}`: "
    text += screen[r.screening] + ". "
    if r.voltage_penalty == 0.0:
        return text + "No penalty on commanded voltage beyond the limit."
    above = "the voltage limit" if r.penalty_above is None else f"{fnum(r.penalty_above)} V"
    return text + (
        f"Commanded voltage beyond {above} costs {fnum(r.voltage_penalty * DEG_PER_RAD)} "
        "deg·s² per V·s."
    )


# ---------------------------------------------------------------- the page


def itae(x: float) -> str:
    """An ITAE (deg s^2) for the page: 4 significant digits, as the test reads it."""
    return f"{x:.4g}" if math.isfinite(x) else "∞"


def observer_cell(cfg) -> str:
    """The ESO's stability test: fal's small-signal gains for a nonlinear ESO."""
    t = observer_tests(cfg)
    if cfg.eso == "linear":
        return f"{'pass' if t['linear_pass'] else 'fail'} (β1β2/β3 = {t['linear_margin']:.3f})"
    ok = "pass" if t["small_signal_pass"] else "fail"
    return f"{ok} (β1β2/β3 = {t['small_signal_margin']:.3f})"


def result_table(data: dict) -> list[str]:
    params = data["settings"]["parameters"]
    n, v = data["check_variations"], data["variations"]
    head = [
        "gain set",
        *(GREEK.get(p, p) for p in params),
        "tuning wall time (s)",
        "nominal plant",
        f"worst of {n} fresh",
        "median",
        "mean",
        "90th percentile",
        f"wins of {n}",
        f"worst of the {v} tuning variations",
        "observer small-signal test",
    ]
    md = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key in KEYS:
        g = data["gain_sets"][key]
        f = g["fresh"]
        wall = "—" if g["wall_s"] is None else f"{g['wall_s']:.1f}"
        cells = [
            g["label"],
            *(f"{g['values'][p]:.6g}" for p in params),
            wall,
            itae(g["nominal_plant"]),
            f"**{itae(f['worst'])}**",
            itae(f["median"]),
            itae(f["mean"]),
            itae(f["p90"]),
            str(g["wins"]),
            itae(g["tuning_worst"]),
            g["observer"],
        ]
        md.append("| " + " | ".join(cells) + " |")
    return md


def verdict_line(v: dict) -> str:
    """The goal's verdict, from the numbers."""
    word = "lower" if v["met"] else "not lower"
    return (
        f"**Verdict:** the robust gains' worst ITAE on the {v['fresh']} fresh variations, "
        f"{itae(v['robust_worst'])} deg·s², is {word} than the nominal gains' "
        f"{itae(v['nominal_worst'])} deg·s² ({v['change']:+.0%}); the robust gains score "
        f"better on {v['robust_better_on']} of {v['fresh']}. Goal (robust worst below "
        f"nominal worst): **{'met' if v['met'] else 'not met'}**."
    )


#: A tuned value within this share of its search range from a bound sits on it.
AT_BOUND = 1e-3


def at_bounds(data: dict) -> list[str]:
    """'β3 of the robust PSO at its upper bound 20000' for every tuned value on a bound:
    the optimum may lie beyond the search range."""
    s = data["settings"]
    out = []
    for key in ("nominal", "robust"):
        g = data["gain_sets"][key]
        for p, lo, hi in zip(s["parameters"], s["lower"], s["upper"], strict=True):
            x, tol = g["values"][p], AT_BOUND * (hi - lo)
            for side, b in (("lower", lo), ("upper", hi)):
                if abs(x - b) <= tol:
                    out.append(f"{GREEK.get(p, p)} of the {key} tuning at its {side} bound {b:g}")
    return out


def notes(data: dict) -> str:
    """The tunings' cost against each other, and any tuned gain on its bound."""
    gs = data["gain_sets"]
    nom, rob = gs["nominal"]["wall_s"], gs["robust"]["wall_s"]
    text = (
        f"The robust tuning took {rob / nom:.1f}× the nominal tuning's wall time for "
        f"{data['variations']} variations. "
    )
    bounds = at_bounds(data)
    if bounds:
        text += (
            "On a bound of the search range: "
            + "; ".join(bounds)
            + " (the optimum may lie beyond it). "
        )
    return text.rstrip()


def command(args) -> str:
    parts = [PROG, "--out", str(args.out)]
    if args.scenario != DEFAULT_SCENARIO:
        parts += ["--scenario", args.scenario]
    return " ".join(parts + (["--quick"] if args.quick else []))


def page(data: dict) -> str:
    s, sp, w = data["settings"], data["spread"], data["worst_variation"]
    v = data["verdict"]
    bounds = ", ".join(
        f"{GREEK.get(p, p)} ∈ [{lo:g}, {hi:g}]"
        for p, lo, hi in zip(s["parameters"], s["lower"], s["upper"], strict=True)
    )
    quick = (
        [
            "**QUICK MODE** (a tiny budget: the numbers are meaningless, the page only shows "
            "its shape).",
            "",
        ]
        if data["quick"]
        else []
    )
    md = [
        "# Robust tuning: nominal against robust gains on fresh plants",
        "",
        *quick,
        f"Generated by `{data['command']}` (module `theodolite_report.robust_page`) from "
        f"scenario {data['scenario']} ({data['title']}). The candidate `{data['candidate']}` "
        f"({data['candidate_label']}) has {', '.join(GREEK.get(p, p) for p in s['parameters'])} "
        f"tuned twice by {s['method'].upper()} with the same settings ({s['iterations']} "
        f"iterations × {s['particles']} particles, seed {s['seed']}, {bounds}, "
        f"{fnum(data['episode_s'])} s episodes of the {data['reference']}, "
        f"±{fnum(data['voltage_limit'])} V, {data['friction']} friction, {data['model_units']} "
        f"model units): **nominally**, on the scenario's plant alone, and **robustly**, each "
        f"candidate scored over {data['variations']} variations of the plant (spread seed "
        f"{sp['seed']}). Both gain sets, and the candidate's own gains from the scenario file "
        f"(the paper's PSO result), are then checked on {data['check_variations']} **fresh** "
        f"variations, drawn with another seed ({sp['check_seed']}; none of them a tuning "
        "variation), and on the nominal plant. A variation is the same plant model with other "
        "parameters.",
        "",
        "## The spread",
        "",
        "Each variation draws every entry below (one factor for the fields of a group, "
        "which keeps stiction above Coulomb friction), then its own encoder-noise seed.",
        "",
        *spread_table(sp["rows"]),
        "",
        "## Scoring",
        "",
        data["scoring_text"] + f" ITAE = Σ t·|yr − y|·T over the {fnum(data['episode_s'])} s "
        "episode (y the encoder angle the controller reads, T the sample time), in deg·s² "
        "throughout.",
        "",
        "## Nominal against robust gains",
        "",
        f"ITAE in deg·s²; the fresh-set columns over the {data['check_variations']} fresh "
        "variations; wins: on how many of them a gain set scores lowest of the three. Tuning "
        f"wall times after a warm-up run that compiles the kernels, on a machine shared with "
        f"other jobs ({data['machine']}); the whole command took {data['wall_s']:.0f} s.",
        "",
        *result_table(data),
        "",
        verdict_line(v),
        "",
        notes(data),
        "",
        f"The nominal gains' worst fresh variation (#{w['index']}): {w['text']}.",
        "",
        "![per-variation ITAE of the three gain sets and their steps on the worst "
        "variation](robust.png)",
        "",
        "*Top left: each gain set's ITAE on every fresh variation, sorted (the last point "
        "is the worst). Top right: robust against nominal gains per fresh variation (below "
        "the diagonal the robust gains score lower). Bottom: the three gain sets' step on "
        "the nominal gains' worst fresh variation: true angle θ and its error (the ITAE "
        "integrates the encoder angle's, which adds the encoder noise).*",
        "",
    ]
    return "\n".join(md)


# ---------------------------------------------------------------- the figure


def figure(data: dict, traces: sim.Traces, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    gs = data["gain_sets"]
    fig, ax = plt.subplots(2, 2, figsize=(12, 9))
    _sorted_panel(ax[0, 0], gs, data["check_variations"])
    _scatter_panel(ax[0, 1], gs, data["worst_variation"]["index"])
    _step_panels(ax[1, 0], ax[1, 1], traces, data)
    title = f"{data['scenario']}: nominal vs robust tuning, checked on fresh plant variations"
    fig.suptitle(title + ("  [QUICK MODE]" if data["quick"] else ""))
    fig.tight_layout()
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def _plain_log(axis) -> None:
    """Log-axis ticks as plain numbers at 1, 2, 5 per decade: matplotlib's default
    labels every minor tick as 3x10^-2 on a short axis, and they overlap."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
    axis.set_minor_formatter(NullFormatter())


def _sorted_panel(ax, gs: dict, n: int) -> None:
    for key in KEYS:
        d = np.sort(gs[key]["fresh_scores"])
        ax.plot(
            np.arange(1, d.size + 1),
            d,
            "o-",
            ms=3,
            color=COLORS[key],
            label=f"{gs[key]['label']}: worst {itae(d[-1])}",
        )
    ax.set_yscale("log")
    _plain_log(ax.yaxis)
    ax.set_xlabel(f"fresh variation, sorted by the gain set's ITAE (of {n})")
    ax.set_ylabel("ITAE (deg·s²)")
    ax.set_title("ITAE on each fresh variation")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)


def _scatter_panel(ax, gs: dict, worst: int) -> None:
    x, y = np.array(gs["nominal"]["fresh_scores"]), np.array(gs["robust"]["fresh_scores"])
    ax.scatter(x, y, s=18, color="k", alpha=0.7, label="a fresh variation")
    ax.scatter(
        x[worst],
        y[worst],
        s=90,
        facecolors="none",
        edgecolors=COLORS["nominal"],
        lw=2,
        label="the nominal gains' worst",
    )
    lo, hi = min(x.min(), y.min()) / 1.2, max(x.max(), y.max()) * 1.2
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="equal ITAE")
    ax.text(
        0.97,
        0.04,
        f"robust lower on {int(np.sum(y < x))} of {x.size}",
        transform=ax.transAxes,
        ha="right",
        fontsize=9,
    )
    ax.set_xscale("log")
    ax.set_yscale("log")
    _plain_log(ax.xaxis)
    _plain_log(ax.yaxis)
    ax.set_xlim(lo, hi)
    ax.set_ylim(lo, hi)
    ax.set_aspect("equal")
    ax.set_xlabel("ITAE, nominal gains (deg·s²)")
    ax.set_ylabel("ITAE, robust gains (deg·s²)")
    ax.set_title("Robust against nominal gains, per fresh variation")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")


#: deg: the error panel's floor; the error's zero crossings would dive to 1e-9
ERROR_FLOOR = 1e-4


def _step_panels(ax_a, ax_e, tr: sim.Traces, data: dict) -> None:
    w = data["worst_variation"]
    ax_a.plot(tr.t, tr.v[0] * DEG_PER_RAD, "k:", lw=1, label="reference")
    for i, key in enumerate(KEYS):
        score = itae(data["gain_sets"][key]["fresh_scores"][w["index"]])
        label = f"{tr.labels[i]}: ITAE {score}"
        ax_a.plot(tr.t, tr.theta[i] * DEG_PER_RAD, color=COLORS[key], label=label)
        # the true angle's error: the encoder's (the ITAE's) adds its noise, a fuzz of
        # up to an arcsec that would hide the steady errors told apart here
        err = np.abs(tr.v[i] - tr.theta[i]) * DEG_PER_RAD
        ax_e.plot(tr.t, np.maximum(err, ERROR_FLOOR), color=COLORS[key], lw=1, label=label)
    step_at = w["plant"].get("load_step_time")
    for ax in (ax_a, ax_e):
        if step_at:  # the variation's load step: where a settled error moves again
            torque = w["plant"].get("load_step_torque", 0.0)
            ax.axvline(step_at, color="g", lw=0.8, ls="--", label=f"load step {torque:+.3f} N·m")
        ax.set_xlabel("time (s)")
        ax.grid(True, which="both", alpha=0.3)
    ax_a.set_ylabel("angle θ (°)")
    ax_a.set_title(f"Step on fresh variation #{w['index']} (the nominal gains' worst)")
    ax_a.legend(fontsize=8, loc="lower right")
    ax_e.set_yscale("log")
    ax_e.set_ylim(bottom=ERROR_FLOOR)
    ax_e.set_ylabel("tracking error |yr − θ| (°)")
    ax_e.set_title(f"Tracking error on fresh variation #{w['index']}")
    ax_e.legend(fontsize=8, loc="lower left")


# ---------------------------------------------------------------- the command


def gain_set_data(g: GainSet, params, n_wins: int) -> dict:
    """A gain set's numbers for the JSON and the page (ITAE in deg s^2)."""
    return {
        "label": g.label,
        "values": {p: float(getattr(g.config, p)) for p in params},
        "wall_s": g.wall_s,
        "tuning_fitness": None if g.best_fitness is None else g.best_fitness * DEG_PER_RAD,
        "nominal_plant": g.nominal_plant * DEG_PER_RAD,
        "fresh": summary(g.fresh),
        "tuning_worst": float(g.tuning.max() * DEG_PER_RAD),
        "wins": n_wins,
        "observer": observer_cell(g.config),
        "observer_tests": observer_tests(g.config),
        "fresh_scores": (g.fresh * DEG_PER_RAD).tolist(),
        "tuning_scores": (g.tuning * DEG_PER_RAD).tolist(),
    }


def describe(sc: Scenario, b: Budget, args) -> dict:
    """What the run is, before its numbers: settings, spread, scoring."""
    s, sp, cand = b.settings, sc.spread, sc.candidate(sc.pso_tune)
    ref = sc.reference
    what = (
        f"{fnum(ref.target * DEG_PER_RAD)}° step"
        if ref.mode == "step"
        else f"{fnum(ref.rate * DEG_PER_RAD)}°/s ramp"
    )
    return {
        "command": command(args),
        "quick": b.quick,
        "scenario": sc.id,
        "title": sc.title,
        "candidate": sc.pso_tune,
        "candidate_label": cand.label,
        "reference": what,
        "episode_s": sc.pso_duration,
        "voltage_limit": sc.voltage_limit,
        "friction": sc.friction,
        "model_units": sc.model_units,
        "settings": {
            "iterations": s.iterations,
            "particles": s.particles,
            "seed": s.seed,
            "parameters": list(s.parameters),
            "lower": list(s.lower),
            "upper": list(s.upper),
            "method": getattr(s, "method", "pso"),
        },
        "variations": b.samples,
        "check_variations": b.check,
        "spread": {
            "seed": sp.seed,
            "check_seed": sp.check_seed,
            "rows": spread_rows(sp, sc.plant),
        },
        "scoring": {
            "aggregate": sc.robust.aggregate,
            "screening": sc.robust.screening,
            "voltage_penalty_deg_s2_per_V_s": sc.robust.voltage_penalty * DEG_PER_RAD,
            "penalty_above_V": sc.robust.penalty_above,
        },
        "scoring_text": scoring_text(sc),
        "unit": "deg*s^2",
        "machine": machine(),
    }


def machine() -> str:
    import os
    import platform

    return f"{os.cpu_count()} CPUs, Python {platform.python_version()}"


def run(args) -> int:
    t0 = time.perf_counter()
    out = check_dir(args.out)
    sc = load(args.scenario)
    b = budget(sc, args.quick)
    data = describe(sc, b, args)
    say("compiling the kernels (a tiny run of each tuning)")
    with warnings.catch_warnings():
        # a tuned ESO failing its small-signal test: the table's observer column says so
        warnings.simplefilter("ignore", RuntimeWarning)
        warm_up(sc, b)
        nominal, rob = tune_both(sc, b, not args.no_progress)
    paper = GainSet(
        "paper",
        "the scenario file's gains (paper's PSO)",
        sc.candidate(sc.pso_tune).controller,
        None,
        None,
    )
    sets = [nominal, rob, paper]
    fresh = score(sets, sc, b)
    by = {g.key: g for g in sets}
    n_wins = wins(sets)
    data["gain_sets"] = {
        g.key: gain_set_data(g, b.settings.parameters, n_wins[g.key]) for g in sets
    }
    data["verdict"] = verdict(by)
    worst = int(np.argmax(nominal.fresh))
    data["worst_variation"] = {
        "index": worst,
        "text": variation_text(fresh[worst], sc.plant, sc.spread),
        "plant": {f: float(getattr(fresh[worst], f)) for e in sc.spread.entries for f in e.fields},
    }
    say(f"simulating the step on fresh variation #{worst}; writing the page")
    tr = traces_on(fresh[worst], sets, sc)
    data["wall_s"] = time.perf_counter() - t0
    figure(data, tr, out / "robust.png")
    with replacing(out / "robust.json") as tmp:
        tmp.write_text(json.dumps(data, indent=1, default=float), encoding="utf-8")
    with replacing(out / "ROBUST.md") as tmp:
        tmp.write_text(page(data), encoding="utf-8")
    v = data["verdict"]
    print(
        f"wrote {out}/ROBUST.md, robust.json, robust.png: worst fresh ITAE robust "
        f"{itae(v['robust_worst'])} vs nominal {itae(v['nominal_worst'])} deg·s² "
        f"({'met' if v['met'] else 'not met'})"
    )
    return 0


def main(argv=None) -> int:
    ap = doc_parser(PROG, __doc__)
    ap.add_argument("--out", type=Path, required=True, help="folder to write the page into")
    ap.add_argument(
        "--scenario",
        default=DEFAULT_SCENARIO,
        help="a scenario with [pso] and [spread] (name or path)",
    )
    tiny = f"{QUICK['iterations']} x {QUICK['particles']}, {QUICK['samples']} variations"
    ap.add_argument(
        "--quick",
        action="store_true",
        help=f"a tiny budget ({tiny}, {QUICK['check']} fresh): a smoke test only",
    )
    ap.add_argument("--no-progress", action="store_true", help="no tuning progress bars")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    return one_line(PROG, lambda: run(args), (OutputError, ValueError, KeyError))
