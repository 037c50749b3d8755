"""Identification accuracy, honesty of its +- and fit time, on recordings it did not make.

    .venv/bin/python benchmarks/identify_accuracy.py              # corpus of 60, 3 live draws
    .venv/bin/python benchmarks/identify_accuracy.py --corpus 8 --draws 0
    .venv/bin/python benchmarks/identify_accuracy.py --corpus 0 --draws 3 --scale 0.3

The corpus (:func:`pso_tuner.identify_corpus.corpus`, seed 2026): recordings of other
experiment designs (PD position loop, PI velocity loop, open-loop pulses, ADRC
tracking) simulated by an integrator of its own (64 RK4 sub-steps), with encoder noise,
jittered times and saturated commands, written as MCAP bags by rosbags with only
``/encoder`` and one voltage topic, then read and fitted as ``theodolite-identify
fit`` does. Per parameter it prints the median and worst error, the share within 5 %,
the share of estimates whose 2 sigma interval holds the truth and the median 2 sigma
half-width; and the Stribeck speed's error where the true shaft slid below 2 ws for
2 s or more. One ``theodolite-identify fit`` of a 40 s recording is timed as a whole
command, beside a bare ``python -c pass`` start as the anchor.

The project's own experiment:
For each draw a plant with J, kv, fc, fs, the Stribeck speed and the ripple amplitude
each drawn within +-50 % of Table 1 (ripple phase uniform) runs with the default
controller as two processes in lockstep on a ROS domain of their own;
``theodolite-identify run`` records the experiment, ``theodolite-identify fit`` fits
it (its wall time is the fit time: a bag read, the fit and its plot). Prints each
draw's errors and the summary against the goals (every fitted J, kv, fc, fs and ripple
amplitude within 5 % of the truth, median 3 %; a fit within 60 s).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graphproc  # noqa: E402

from pso_tuner.identify import random_plant  # noqa: E402
from theodolite_common.isolation import claim_domain  # noqa: E402
from theodolite_common.processes import Processes  # noqa: E402
from theodolite_plant.config import PlantConfig  # noqa: E402

REQUIRED = ("J", "kv", "fc", "fs", "ripple_amplitude")
GOAL_MAX, GOAL_MEDIAN, GOAL_FIT_S = 0.05, 0.03, 60.0


def one(truth: dict, scale: float, tmp: Path) -> tuple[dict, float, float]:
    env = dict(os.environ)
    claim_domain(env)
    params = [x for k, v in truth.items() for x in ("-p", f"{k}:={v!r}")]
    sim = ["-p", "use_sim_time:=true"]
    bag, out = tmp / "ident", tmp / "plant.yaml"
    with Processes(tmp, env) as procs:
        procs.start(
            [str(graphproc.BIN / "theodolite-plant"), "--ros-args", "-p", "clock_mode:=lockstep"]
            + sim
            + params,
            name="plant",
        )
        procs.start(
            [str(graphproc.BIN / "theodolite-controller"), "--ros-args", *sim], name="controller"
        )
        t0 = time.monotonic()
        res = subprocess.run(
            [str(graphproc.BIN / "theodolite-identify"), "run", "-o", str(bag)]
            + ["--scale", str(scale)],
            env=env,
            capture_output=True,
            text=True,
            timeout=1800,
        )
        if res.returncode != 0:
            raise RuntimeError(f"the experiment failed: {res.stderr.strip()[-500:]}")
        t_run = time.monotonic() - t0
    t0 = time.monotonic()
    subprocess.run(
        [str(graphproc.BIN / "theodolite-identify"), "fit", str(bag), "--params-out", str(out)]
        + ["--plot", str(tmp / "fit.png")],
        check=True,
        capture_output=True,
        timeout=600,
    )
    t_fit = time.monotonic() - t0
    fitted = yaml.safe_load(out.read_text())["plant"]["ros__parameters"]
    return {k: fitted[k] / truth[k] - 1 for k in (*REQUIRED, "omega_s")}, t_run, t_fit


CORPUS_KEYS = ("J", "kv", "fc", "fs", "ripple_amplitude")
GOALS = "within 5 % in >= 90 %, median <= 2 %, 2 sigma coverage 85-99 %, median 2 sigma <= 5 %"


def fit_corpus_case(case, tmp: Path) -> dict:
    """Simulate ``case``, write its bag with rosbags, read and fit it as the command does."""
    from pso_tuner.identify import fit
    from pso_tuner.identify_corpus import simulate, slow_sliding_seconds, write_bag
    from pso_tuner.identify_tool import recording_from_bag

    run = simulate(case)
    bag = tmp / case.name
    write_bag(run, case, bag)
    rec, _params, _ep = recording_from_bag(bag)
    base = PlantConfig(model_units=case.plant.model_units)  # a foreign bag: only the units given
    t0 = time.monotonic()
    f = fit(rec, base)
    keys = (*CORPUS_KEYS, "omega_s")
    return {
        "err": {k: f.values[k] / case.truth[k] - 1 for k in keys},
        "sig": {k: f.sigma[k] / case.truth[k] for k in keys},
        "unidentified": sorted(f.unidentified),
        "slow_s": slow_sliding_seconds(run, case.plant),
        "saturated": float(np.mean(np.abs(run.u_cmd) > case.plant.U0)),
        "fit_s": time.monotonic() - t0,
    }


def corpus_summary(rows: list[dict]) -> list[str]:
    out = [f"{'parameter':17} {'median':>7} {'worst':>7} {'<=5%':>6} {'2s cover':>8} {'2s med':>7}"]
    for k in CORPUS_KEYS:
        e = np.array([abs(r["err"][k]) for r in rows])
        s = np.array([r["sig"][k] for r in rows])
        cover = np.mean(e <= 2 * s)  # NaN sigma (not identified) never covers
        out.append(
            f"{k:17} {100 * np.median(e):6.2f}% {100 * e.max():6.2f}% "
            f"{100 * np.mean(e <= 0.05):5.0f}% {100 * cover:7.0f}% "
            f"{100 * np.nanmedian(2 * s):6.2f}%"
        )
    slow = [r for r in rows if r["slow_s"] >= 2.0]
    ws = np.array([abs(r["err"]["omega_s"]) for r in slow])
    if slow:
        out.append(
            f"omega_s on the {len(slow)} recordings with >= 2 s of slow sliding: within 15 % "
            f"in {int(np.sum(ws <= 0.15))}, median {100 * np.median(ws):.1f} %, "
            f"worst {100 * ws.max():.1f} %"
        )
    out.append(f"goals per parameter: {GOALS}; omega_s within 15 % where slow sliding")
    return out


def run_corpus(n: int, seed: int) -> None:
    from pso_tuner.identify_corpus import corpus

    cases = corpus(n, seed)
    rows = []
    with tempfile.TemporaryDirectory(prefix="identify-corpus-") as tmp:
        for case in cases:
            r = fit_corpus_case(case, Path(tmp))
            rows.append(r)
            print(
                f"{case.name:18} noise {case.noise_counts:.0f}c "
                f"{'jitter' if case.jitter else '      '} {case.voltage_topic:15} "
                f"sat {100 * r['saturated']:4.1f}% slow {r['slow_s']:4.1f}s "
                + " ".join(
                    f"{k[:6]} {100 * r['err'][k]:+.2f}±{100 * r['sig'][k]:.2f}"
                    for k in (*CORPUS_KEYS, "omega_s")
                )
                + (f" not identified: {','.join(r['unidentified'])}" if r["unidentified"] else "")
                + f"  fit {r['fit_s']:.1f} s",
                flush=True,
            )
    for line in corpus_summary(rows):
        print(line)


def time_fit_command(seed: int) -> None:
    """One ``theodolite-identify fit`` of a 40 s foreign bag, whole command, beside
    a bare Python start (the anchor) in the same invocation."""
    from pso_tuner.identify_corpus import corpus, simulate, write_bag

    case = corpus(1, seed)[0]
    with tempfile.TemporaryDirectory(prefix="identify-time-") as tmp:
        bag = Path(tmp) / "bag"
        write_bag(simulate(case), case, bag)
        t0 = time.monotonic()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        anchor = time.monotonic() - t0
        t0 = time.monotonic()
        subprocess.run(
            [str(graphproc.BIN / "theodolite-identify"), "fit", str(bag)]
            + ["--model-units", case.plant.model_units, "--params-out", f"{tmp}/p.yaml"]
            + ["--plot", f"{tmp}/fit.png"],
            check=True,
            capture_output=True,
            timeout=600,
        )
        took = time.monotonic() - t0
    print(
        f"fit command on a {case.duration:g} s recording: {took:.1f} s (goal <= 30: "
        f"{'MET' if took <= 30 else 'MISSED'}); bare python start {anchor:.2f} s, "
        f"ratio {took / anchor:.0f}x"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--corpus",
        type=int,
        default=60,
        help="recordings of other designs (0: none); 60 tell a 2 sigma coverage of 95 %% "
        "from 100 %% (all 24 of 24 has a chance of 29 %% at 95 %%)",
    )
    ap.add_argument("--corpus-seed", type=int, default=2026)
    ap.add_argument("--draws", type=int, default=3, help="live runs of the project's experiment")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scale", type=float, default=1.0, help="experiment length factor")
    args = ap.parse_args(argv)
    print(f"machine: {graphproc.machine()}; load {graphproc.load()}")
    if args.corpus:
        print(f"corpus: {args.corpus} recordings, seed {args.corpus_seed}")
        run_corpus(args.corpus, args.corpus_seed)
        time_fit_command(args.corpus_seed)
    if not args.draws:
        return 0
    rng = np.random.default_rng(args.seed)
    print(f"{args.draws} draws, seed {args.seed}, experiment scale {args.scale:g}")
    errs, fits = [], []
    for i in range(args.draws):
        truth = random_plant(rng, PlantConfig())
        with tempfile.TemporaryDirectory(prefix="identify-") as tmp:
            e, t_run, t_fit = one(truth, args.scale, Path(tmp))
        errs.append([e[k] for k in REQUIRED])
        fits.append(t_fit)
        print(
            f"[{i}] "
            + "  ".join(f"{k} {100 * v:+.2f}%" for k, v in e.items())
            + f"   run {t_run:.0f} s, fit {t_fit:.1f} s",
            flush=True,
        )
    a = np.abs(np.array(errs))
    worst, median = a.max(), float(np.median(a))
    print(
        "worst per parameter: "
        + ", ".join(f"{k} {100 * v:.2f} %" for k, v in zip(REQUIRED, a.max(axis=0), strict=True))
    )

    def verdict(ok: bool) -> str:
        return "MET" if ok else "MISSED"

    print(
        f"worst {100 * worst:.2f} % (goal < {100 * GOAL_MAX:g}: {verdict(worst < GOAL_MAX)}), "
        f"median {100 * median:.2f} % (goal < {100 * GOAL_MEDIAN:g}: "
        f"{verdict(median < GOAL_MEDIAN)}), fit time max {max(fits):.1f} s "
        f"(goal <= {GOAL_FIT_S:g}: {verdict(max(fits) <= GOAL_FIT_S)})"
    )
    print(f"load after {graphproc.load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
