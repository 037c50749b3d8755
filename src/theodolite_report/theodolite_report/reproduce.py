"""``theodolite-reproduce``: the paper's whole simulation study, as a Markdown report.

Runs S1-S3 (sweeps, paper Figs. 4-6 and Table 2) and S4 (PSO, Figs. 9-10) in both
model units and both friction models, the sweeps with and without the 9 V limit
(model.md "Scenarios"), and writes ``README.md``, ``results.json`` and PNG figures to
``--out``. Every claim of the paper is listed as reproduced or not, with the cause
where not. ``--quick`` shortens every episode and the PSO so that the whole chain runs
in seconds (the test suite uses it; its numbers mean nothing).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING

from theodolite_common.outputs import OutputError, check_dir

from .study import ALL_SCENARIOS, FULL, QUICK, SWEEPS, Mode

if TYPE_CHECKING:
    from .claims import Study

# The study's own modules (scenario, runs, figures, claims, writer) are imported where
# they are used: through numba, scipy and control they take seconds to import, and a
# refused command (unknown scenario, unusable --out) answers before any of that.

__all__ = ["FULL", "QUICK", "main"]


def parse(argv) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="theodolite-reproduce", description=__doc__.split("\n")[0])
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="folder for README.md, results.json and the figures (default: a new "
        "report-DATE folder here; the committed report is docs/report)",
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="shortened episodes and PSO (seconds; numbers meaningless)",
    )
    ap.add_argument(
        "--scenarios",
        nargs="+",
        default=list(ALL_SCENARIOS),
        type=str.upper,
        choices=ALL_SCENARIOS,
        help="which of the paper's scenarios to run (default all)",
    )
    ap.add_argument("--no-progress", action="store_true", help="no PSO progress bar")
    return ap.parse_args(argv)


def run_all(names, mode: Mode, progress: bool, wall: dict) -> Study:
    """Every scenario asked for, timed into ``wall``."""
    from pso_tuner import scenario

    from .claims import Study
    from .runs import run_noise_free, run_s4, run_sweep

    sweeps, s4, noise_free = {}, {}, {}
    for name in names:
        if name in SWEEPS:
            t = time.perf_counter()
            sweeps[name] = run_sweep(scenario.load(name), mode)
            wall[name] = time.perf_counter() - t
            print(f"{name}: {wall[name]:.1f} s", file=sys.stderr)
    if "S4" in names:
        t = time.perf_counter()
        s4 = run_s4(scenario.load("S4"), mode, progress=progress)
        wall["S4 (4 PSO runs + checks)"] = time.perf_counter() - t
        print(f"S4: {time.perf_counter() - t:.1f} s", file=sys.stderr)
    if "S1" in sweeps and scenario.load("S1").plant.encoder_noise > 0:
        noise_free = run_noise_free(scenario.load("S1"), mode)
    return Study(sweeps, s4, noise_free)


def main(argv=None) -> int:
    args = parse(argv)
    try:
        args.out = check_dir(args.out or Path(f"report-{datetime.now():%Y%m%d-%H%M%S}"))
    except OutputError as err:
        print(f"theodolite-reproduce: {err}", file=sys.stderr)
        return 2
    from pso_tuner import scenario

    from . import figures as plots
    from .evidence import assess
    from .writer import results_json, write_report

    try:
        for name in args.scenarios:
            scenario.load(name)  # a broken packaged file fails here, before any work
    except scenario.ScenarioError as err:
        print(f"theodolite-reproduce: {err}", file=sys.stderr)
        return 2
    mode = QUICK if args.quick else FULL
    plots.draft(mode.quick)
    args.out.mkdir(parents=True, exist_ok=True)
    wall, t0 = {}, time.perf_counter()
    study = run_all(args.scenarios, mode, not args.no_progress, wall)
    claims = assess(study)
    t = time.perf_counter()
    path = write_report(args.out, study.sweeps, study.s4, claims, mode, wall)
    (args.out / "results.json").write_text(
        json.dumps(results_json(study.sweeps, study.s4, claims), indent=1), encoding="utf-8"
    )
    print(
        f"report: {path} (figures and results.json beside it; "
        f"{time.perf_counter() - t:.1f} s writing, {time.perf_counter() - t0:.1f} s total)",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
