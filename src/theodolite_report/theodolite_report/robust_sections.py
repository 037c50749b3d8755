"""The robust page's text: the spread in units people read, the scoring, the
results table, the verdict and its notes, and the page that holds them."""

from __future__ import annotations

import math

from pso_tuner.scenario import Scenario, Spread, SpreadEntry
from theodolite_common.units import DEG_PER_RAD, model_per_rad
from theodolite_plant.config import SCHEMA as PLANT_SCHEMA

from .robust_runs import (
    DEFAULT_SCENARIO,
    GREEK,
    KEYS,
    PRETTY_UNITS,
    PROG,
)
from .runs import observer_tests
from .study import fnum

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
