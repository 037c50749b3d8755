"""``theodolite-robust-report``: nominal against robust tuning of S4 on fresh plants,
the report's page on it: ``ROBUST.md``, ``robust.json`` and ``robust.png`` in the
output folder (``docs/report`` for the committed report).

The scenario's tuned candidate (S4: the NTSM-ADRC's ESO gains) is tuned twice with
its [pso] settings: nominally, on its plant alone (:func:`tuning.tune`), and robustly,
each candidate scored over the [spread]'s variations (:func:`robust.tune_scenario`).
Both gain sets and the candidate's own gains (the paper's) are then checked on the
spread's fresh set of variations (another seed) and on the nominal plant. Every
verdict on the page is computed from those numbers.

    theodolite-robust-report --out docs/report
    theodolite-robust-report --out /tmp/r --quick   # seconds; the numbers mean nothing
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from pso_tuner.scenario import Scenario
from theodolite_common.cli import doc_parser, one_line
from theodolite_common.outputs import OutputError, check_dir, replacing
from theodolite_common.units import DEG_PER_RAD

from .robust_figure import (
    figure,
)
from .robust_runs import (
    DEFAULT_SCENARIO,
    KEYS,  # noqa: F401 (the page's names, importable from here)
    PROG,
    QUICK,
    Budget,
    GainSet,
    budget,
    load,
    say,
    score,
    summary,
    traces_on,
    tune_both,
    verdict,
    warm_up,
    wins,
)
from .robust_sections import (  # noqa: F401
    at_bounds,
    command,
    itae,
    notes,
    observer_cell,
    page,
    scoring_text,
    shown,
    spread_rows,
    variation_text,
    verdict_line,
)
from .runs import observer_tests
from .study import fnum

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
