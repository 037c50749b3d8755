"""``theodolite-commission``: from a recording of your axis to gains that hold on it.

    theodolite-commission bags/ident -o commission/axis1              # NTSM, the defaults
    theodolite-commission axis.mcap --law nlsef --budget 3000 --vary load_torque=-0.1:0.1

Steps, each named in the one line a failure prints (exit status 1):

  identify  fit the plant to the recording (theodolite-identify fit's fit, 1 sigma and
            identifiability); J, kv, fc and fs must be identified
  spread    each identified parameter drawn from a normal with its 1 sigma (x
            --sigma-scale), truncated at 3 sigma; a Stribeck speed or ripple the
            recording does not identify uniform within +---unidentified-spread of the
            value the fit stands in with (ripple phase anywhere); plus the scenario's
            [spread], --spread-file's [spread] and --vary entries, which replace a
            fitted entry of the same parameter
  tune      the law's gains over the variations, worst ITAE, with the scenario's tuning
            (default the portfolio; --method pso: the paper's PSO):
              ntsm:  beta1 1..200, beta2 1..5000, beta3 1..20000 (S4's bounds)
              nlsef: kp 1..500, kd 0.1..100 (model angle unit), beta1..3 as above,
                     with the margins required on the fitted plant's linearised loop
  check     margins on the fitted plant (nlsef; NTSM's sign term has no linear model),
            worst and median ITAE over fresh draws against the start gains
  live      the plant process with the fitted parameter file and the controller with
            tuned.yaml, in lockstep, one episode: live ITAE = simulated (--live-tolerance)
  write     OUT/plant.yaml, tuned.yaml, commission.json, COMMISSION.md and its figures

OUT is written only when every step passed (the live processes' logs go to OUT-logs/).
"""

from __future__ import annotations

import argparse
import contextlib
import shutil
import sys
import time
import tomllib
import warnings
from pathlib import Path

import yaml

from theodolite_common.cli import doc_parser

from . import commission as cm
from . import commission_report as report
from .settings import METHOD_NAMES

PROG = "theodolite-commission"


@contextlib.contextmanager
def step(name: str, number: int, what: str):
    """Print the step, time it; a ValueError or OSError inside becomes the step's
    CommissionError."""
    print(f"[{number}/6] {name}: {what}", flush=True)
    t0 = time.monotonic()
    try:
        yield
    except cm.CommissionError:
        raise
    except (ValueError, OSError) as err:  # a bad input, a scheduler out of reach
        raise cm.CommissionError(name, str(err)) from None
    print(f"      {name} done in {time.monotonic() - t0:.1f} s", flush=True)


def _user_entries(args, sc, plant) -> tuple:
    """The user's spread entries: the scenario's [spread], --spread-file's, --vary."""
    from .spread import spread_table

    entries = list(sc.spread.entries) if sc.spread is not None else []
    if args.spread_file:
        table = tomllib.loads(Path(args.spread_file).read_text(encoding="utf-8"))
        table = table.get("spread", table)
        entries += spread_table(table, plant, str(args.spread_file)).entries
    if args.vary:
        table = {}
        for item in args.vary:
            name, _, spec = item.partition("=")
            lo, colon, hi = spec.partition(":")
            try:
                entry = {"low": float(lo), "high": float(hi)} if colon else {"relative": float(lo)}
            except ValueError:
                raise ValueError(f"--vary {item!r}: give NAME=RELATIVE or NAME=LOW:HIGH") from None
            table[name] = entry
        entries += spread_table(table, plant, "--vary").entries
    return tuple(entries)


def identify_step(args):
    from .identify import fit
    from .identify_tool import _base_config, recording_from_bag, report

    rec, params, _ep = recording_from_bag(args.bag, args.episode)
    base = _base_config(params, args)
    span = len(rec.t) * base.sample_time
    print(f"      {len(rec.t)} samples ({span:.1f} s), bootstrap {args.bootstrap}")
    result = fit(rec, base, bootstrap=args.bootstrap, seed=0)
    lines = report(result, base).splitlines()
    print("\n".join("      " + line for line in lines))
    cm.check_fit(result, len(rec.t) * base.sample_time)  # n samples cover n intervals
    how = lines[1].removeprefix("+- is 1 sigma: ")  # the fit's own words on its 1 sigma
    return rec, base, result, how


def _options(args, extra) -> cm.Options:
    return cm.Options(
        law=args.law,
        method=args.method,
        budget=args.budget,
        seed=args.seed,
        seeds=args.seeds,
        samples=args.samples,
        check_samples=args.check_samples,
        spread_seed=args.spread_seed,
        sigma_scale=args.sigma_scale,
        unidentified_spread=args.unidentified_spread,
        min_gain_margin_db=args.min_gain_margin,
        min_phase_margin_deg=args.min_phase_margin,
        margin_delay=args.margin_delay,
        extra=extra,
        live_tolerance=args.live_tolerance,
    )


def plant_yaml(result, base, plant) -> str:
    """The fitted plant's parameter file (theodolite-identify fit's), with the friction
    model and driver limit it was commissioned with."""
    from .identify_tool import params_yaml

    doc = yaml.safe_load(params_yaml("plant", result, base))
    doc["plant"]["ros__parameters"].update(friction=plant.friction, U0=float(plant.U0))
    head = "# the plant fitted by theodolite-commission (theodolite-plant --params-file)\n"
    return head + yaml.safe_dump(doc, sort_keys=False)


def tuned_file_text(p: cm.Problem, tuned) -> str:
    from .tuner_node import tuned_settings, tuned_yaml

    r = p.scenario.reference
    comment = (
        f"commissioned: scenario {p.scenario.id}, candidate {p.key}: tuned "
        f"{', '.join(p.settings.parameters)} over {p.spread.samples} variations of the "
        "fitted plant\n"
        f"its episodes ran reference_mode {r.mode}, reference_target {r.target!r} rad, "
        f"reference_rate {r.rate!r} rad/s (not set here: the default takes `reference`)"
    )
    return tuned_yaml("controller", tuned_settings(tuned), comment)


def live_step(args, p: cm.Problem, tuned, stage: Path, simulated: float):
    from .commission_live import confirm
    from .live import EpisodeError

    logs = args.out.parent / f"{args.out.name}-logs"
    n = len(p.reference)
    print(f"      plant and controller in lockstep, {n} samples; logs in {logs}/", flush=True)
    try:
        res = confirm(
            stage / "plant.yaml", stage / "tuned.yaml", p.scenario, tuned, simulated, logs, n,
            args.live_tolerance,
        )  # fmt: skip
    except (EpisodeError, RuntimeError) as err:
        raise cm.CommissionError("live", f"{err} (logs in {logs}/)") from None
    print(
        f"      live ITAE {res.itae_live:.6g} rad*s^2, simulated {res.itae_simulated:.6g} "
        f"(relative difference {res.relative_difference:.2g})"
    )
    if not res.equal:
        raise cm.CommissionError(
            "live",
            f"live ITAE {res.itae_live:.6g} differs from the simulated {res.itae_simulated:.6g} "
            f"rad*s^2 (relative {res.relative_difference:.2g} > {args.live_tolerance:g}); "
            f"logs in {logs}/",
        )
    return res


def tune_step(args, p: cm.Problem):
    from . import distribute, portfolio

    s = p.settings
    print(
        f"      {s.method}: {s.iterations} x {s.particles} candidates over {p.spread.samples} "
        f"variations, seed {s.seed}"
        + (f" and the next {p.seeds - 1} (the best run wins)" if p.seeds > 1 else "")
        + (f", on {args.dask}" if args.dask else ""),
        flush=True,
    )
    with warnings.catch_warnings(record=True) as caught, distribute.backend(args.dask) as where:
        warnings.simplefilter("always", RuntimeWarning)
        res = cm.tune(p, progress=not args.quiet, backend=where)
    for w in dict.fromkeys(str(w.message) for w in caught if w.category is RuntimeWarning):
        print(f"      warning: {w}")
    agreed = portfolio.agreement(res.info)
    if agreed:
        print(f"      {'warning: ' if agreed[0] else ''}{agreed[1]}")
    if p.seeds > 1:
        worst = ", ".join(f"{f:.4g}" for f in res.info["seed_scores"])
        n = res.info["seeds_agreed"]
        text = f"{n} of {p.seeds} seeds within 10 % of the best (worst ITAE per seed: {worst})"
        print(f"      {'warning: ' if n < 2 else ''}{text}")
        agreed = (n < 2, f"{agreed[1]}; {text}" if agreed else text)
    gains = ", ".join(f"{k}={v:.5g}" for k, v in res.best_values().items())
    print(f"      tuned {gains}: worst ITAE {res.best_fitness:.6g} rad*s^2")
    return res, agreed[1] if agreed else ""


def check_step(p: cm.Problem, tuned) -> dict:
    checked = cm.check(p, tuned)
    m = checked["margins"]
    if m:
        a, b = m["after"], m["before"]
        print(
            f"      margins on the fitted plant: gain {a['gain_margin_db']:.2f} dB, phase "
            f"{a['phase_margin_deg']:.2f} deg (start gains {b['gain_margin_db']:.2f} dB, "
            f"{b['phase_margin_deg']:.2f} deg); required {m['required']}: met"
        )
    else:
        print(f"      margins: the {p.settings.parameters and p.base.law} law has no linear model")
    f = checked["fresh"]
    for label in ("before", "after"):
        c = checked[label]
        print(
            f"      {label:6}: fitted plant {c['itae_fitted']:.6g}, {f['samples']} fresh draws: "
            f"worst {c['itae_fresh_worst']:.6g}, median {c['itae_fresh_median']:.6g} rad*s^2"
        )
    return checked


def summary_of(args, p, fit, how, res, agreement, tuned, checked, live) -> dict:
    s = p.settings
    return {
        "recording": str(args.bag),
        "scenario": p.scenario.id,
        "law": args.law,
        "candidate": p.key,
        "model_units": p.plant.model_units,
        "identify": {
            "values": dict(fit.values),
            "sigma": dict(fit.sigma),
            "unidentified": dict(fit.unidentified),
            "how_sigma": how,
            "windows": fit.windows,
            "residual_rms": fit.residual_rms,
        },
        "spread": {
            "notes": p.notes,
            "samples": p.spread.samples,
            "seed": p.spread.seed,
            "check_samples": p.spread.check_samples,
            "check_seed": p.spread.check_seed,
            "entries": [
                {
                    "name": e.name,
                    "fields": list(e.fields),
                    "dist": e.dist,
                    "relative": e.relative,
                    "low": e.low,
                    "high": e.high,
                    "mean": e.mean,
                    "sd": e.sd,
                }
                for e in p.spread.entries
            ],  # fmt: skip
        },
        "tune": {
            "method": s.method,
            "candidates": s.budget * p.seeds,
            "seed": s.seed,
            "seeds": p.seeds,
            "seed_scores": res.info.get("seed_scores"),
            "box": {k: (lo, hi) for k, lo, hi in zip(s.parameters, s.lower, s.upper, strict=True)},
            "start": {k: float(getattr(p.base, k)) for k in s.parameters},
            "tuned": {k: float(getattr(tuned, k)) for k in s.parameters},
            "best_worst_itae": res.best_fitness,
            "wall_time": res.wall_time,
            "agreement": agreement,
            "history": [float(h) for h in res.history],
        },
        "check": checked,
        "live": None
        if live is None
        else {
            "itae_live": live.itae_live,
            "itae_simulated": live.itae_simulated,
            "samples": live.samples,
            "relative_difference": live.relative_difference,
            "tolerance": live.tolerance,
            "wall_time": live.wall_time,
        },  # fmt: skip
        "files": {"plant": "plant.yaml", "controller": "tuned.yaml"},
    }


def write_step(args, stage: Path, p, rec, base, fit, tuned, summary) -> None:
    from .identify_tool import plot_fit

    figures = {"fit": "fit.png", "spread": "spread.png", "step": "step.png", "itae": "itae.png"}
    plot_fit(rec, base, p.plant, stage / figures["fit"])
    report.spread_figure(p, stage / figures["spread"])
    report.step_figure(p, cm.traces(p, tuned), stage / figures["step"])
    report.itae_figure(summary["check"], stage / figures["itae"])
    if p.margins is not None:
        figures["margins"] = "margins.png"
        report.margin_figure(p, tuned, stage / figures["margins"])
    summary["figures"] = figures
    report.write_json(summary, stage / "commission.json")
    (stage / "COMMISSION.md").write_text(report.markdown(summary, figures), encoding="utf-8")


def run(args) -> int:
    from theodolite_common.outputs import check_new_dir

    from . import scenario

    check_new_dir(args.out)
    stage = args.out.parent / f".{args.out.name}.partial"
    shutil.rmtree(stage, ignore_errors=True)
    stage.mkdir(parents=True)
    try:
        with step("identify", 1, f"fitting the plant to {args.bag}"):
            rec, base, fit, how = identify_step(args)
        with step("spread", 2, "the robust scenario from the fit's 1 sigma"):
            sc = scenario.load(args.scenario)
            plant = cm.fitted_plant(fit, base, sc)
            p = cm.problem(sc, fit, plant, _options(args, _user_entries(args, sc, plant)))
            print("\n".join("      " + n for n in p.notes))
            (stage / "plant.yaml").write_text(plant_yaml(fit, base, p.plant), encoding="utf-8")
        with step("tune", 3, f"{args.law} gains over the spread"):
            res, agreement = tune_step(args, p)
            tuned = cm.tuned_config(p, res)
            (stage / "tuned.yaml").write_text(tuned_file_text(p, tuned), encoding="utf-8")
        with step("check", 4, "margins and fresh draws"):
            checked = check_step(p, tuned)
        live = None
        if not args.no_live:
            with step("live", 5, "confirming in lockstep through real processes"):
                live = live_step(args, p, tuned, stage, checked["after"]["itae_fitted"])
        with step("write", 6, f"{args.out}/"):
            summary = summary_of(args, p, fit, how, res, agreement, tuned, checked, live)
            write_step(args, stage, p, rec, base, fit, tuned, summary)
            stage.rename(args.out) if not args.out.exists() else _move_into(stage, args.out)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    print(f"commissioned: {args.out}/COMMISSION.md, gains {args.out}/tuned.yaml "
          f"(theodolite-controller --ros-args --params-file {args.out}/tuned.yaml)")  # fmt: skip
    return 0


def _move_into(stage: Path, out: Path) -> None:
    """``out`` exists and is empty (check_new_dir): the staged files moved into it."""
    for f in stage.iterdir():
        f.rename(out / f.name)


def parser() -> argparse.ArgumentParser:
    p = doc_parser(PROG, __doc__)
    p.add_argument("bag", type=Path, help="the recording (a bag folder or .mcap)")
    p.add_argument("-o", "--out", type=Path, help="folder to create (default BAG-commission)")
    p.add_argument("-e", "--episode", help="episode index or name (default: the longest)")
    p.add_argument("--scenario", default="S4", help="episode, laws and tuning (default S4)")
    p.add_argument("--law", choices=cm.LAWS, default="ntsm", help="law to tune (default ntsm)")
    p.add_argument(
        "--method", choices=METHOD_NAMES, help="optimiser (default: the scenario's, portfolio)"
    )
    p.add_argument(
        "--budget",
        type=int,
        help="candidates the tuning may start (default: the scenario's 250 x 30)",
    )
    p.add_argument("--seed", type=int, help="optimiser seed (default: the scenario's)")
    p.add_argument(
        "--seeds",
        type=int,
        default=1,
        help="independent runs (seed, seed+1, ...) sharing the budget, the best kept (1)",
    )
    p.add_argument("--samples", type=int, default=16, help="variations tuned over (default 16)")
    p.add_argument("--check-samples", type=int, default=64, help="fresh variations checked (64)")
    p.add_argument("--spread-seed", type=int, default=0, help="seed of the variations (fresh: +1)")
    p.add_argument("--sigma-scale", type=float, default=1.0, help="factor on every fitted 1 sigma")
    p.add_argument("--unidentified-spread", type=float, default=0.5,
                   help="relative half-range of a Stribeck speed or ripple not "
                   "identified (0.5)")  # fmt: skip
    p.add_argument("--vary", action="append", metavar="NAME=R|NAME=LO:HI",
                   help="a plant parameter uniform within +-R (relative) or "
                   "LO..HI (SI)")  # fmt: skip
    p.add_argument("--spread-file", type=Path, help="a TOML file whose [spread] is added")
    p.add_argument("--min-gain-margin", type=float, default=6.0, help="dB (nlsef; default 6)")
    p.add_argument("--min-phase-margin", type=float, default=30.0, help="deg (nlsef; default 30)")
    p.add_argument("--margin-delay", type=int, default=1, choices=(0, 1),
                   help="samples of computation delay the margins are judged "
                   "at (default 1)")  # fmt: skip
    p.add_argument("--dask", metavar="ADDRESS", help="Dask scheduler for the tuning's batches")
    p.add_argument("--no-live", action="store_true", help="skip the live confirmation")
    p.add_argument(
        "--live-tolerance", type=float, default=1e-6, help="relative ITAE difference allowed"
    )
    p.add_argument("--bootstrap", type=int, default=100, help="the fit's bootstrap draws")
    p.add_argument("--kT", type=float, help="torque coefficient (default: the bag's)")
    p.add_argument("--ra", type=float, help="armature resistance (default: the bag's)")
    p.add_argument("--ke", type=float, help="back-EMF coefficient (default: the bag's)")
    p.add_argument("--model-units", choices=("paper", "si"), help="default: the bag's")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _bad_numbers(args) -> str:
    """What is wrong with the numbers given, '' if nothing."""
    for name in ("budget", "seeds", "samples", "check_samples", "bootstrap"):
        v = getattr(args, name)
        if v is not None and v < 1:
            return f"--{name.replace('_', '-')} must be at least 1, got {v}"
    if not args.sigma_scale > 0:
        return f"--sigma-scale must be > 0, got {args.sigma_scale:g}"
    if not 0 < args.unidentified_spread < 1:
        return f"--unidentified-spread must be within (0, 1), got {args.unidentified_spread:g}"
    if not (args.min_gain_margin >= 0 and args.min_phase_margin >= 0):
        return "--min-gain-margin and --min-phase-margin must be >= 0"
    if not args.live_tolerance >= 0:
        return f"--live-tolerance must be >= 0, got {args.live_tolerance:g}"
    return ""


def main(argv=None) -> int:
    from theodolite_bag.reader import BagError
    from theodolite_common.cli import one_line
    from theodolite_common.outputs import OutputError

    args = parser().parse_args(argv)
    args.out = args.out or Path(f"{args.bag.name}-commission")
    bad = _bad_numbers(args)
    if bad:
        print(f"{PROG}: {bad}", file=sys.stderr)
        return 2
    errors = (cm.CommissionError, BagError, OutputError, ValueError)
    try:
        return one_line(PROG, lambda: run(args), errors)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; nothing written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
