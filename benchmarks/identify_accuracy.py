"""Identification accuracy and fit time on live recordings of random plants.

    .venv/bin/python benchmarks/identify_accuracy.py              # 10 draws, seed 1
    .venv/bin/python benchmarks/identify_accuracy.py --draws 3 --scale 0.3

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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--draws", type=int, default=10)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scale", type=float, default=1.0, help="experiment length factor")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    print(f"machine: {graphproc.machine()}; load {graphproc.load()}")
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
