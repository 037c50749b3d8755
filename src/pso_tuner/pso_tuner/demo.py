"""The main job (README): plant, controller and tuner as three processes, as a user
would start them in three terminals; the tuner tunes S4 and the demo prints its
before/after table. Every process is stopped on exit, also on Ctrl-C.

    theodolite-demo [--out bags/demo-NAME] [--iterations 250] [--particles 30] [--realtime]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from datetime import datetime
from pathlib import Path

from theodolite_common.isolation import claim_domain
from theodolite_common.outputs import OutputError, check_new_dir
from theodolite_common.processes import Process, Processes, interrupt_on_sigterm

BIN = Path(sys.executable).parent


def script(name: str) -> str:
    """A console script: beside this Python (a venv), else on PATH (a colcon install
    puts each package's scripts in its own install/<pkg>/bin)."""
    here = BIN / name
    return str(here) if here.exists() else (shutil.which(name) or str(here))


def table(summary: dict) -> str:
    rows = [
        ("ITAE", "itae", "deg*s^2", 1.0),
        ("convergence time", "convergence_time", "s", 1.0),
        ("overshoot", "overshoot", "%", 1.0),
        ("steady error", "steady_error", "deg", 1.0),
        ("peak voltage", "max_control", "V", 1.0),
    ]
    before, after = summary["before"]["metrics"], summary["after"]["metrics"]
    lines = [f"{'':18} {'before':>12} {'after':>12}  unit", "-" * 52]
    for label, key, unit, _ in rows:
        lines.append(f"{label:18} {before[key]:12.5g} {after[key]:12.5g}  {unit}")
    return "\n".join(lines)


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None, help="bag folder (default bags/demo-DATE)")
    ap.add_argument(
        "--iterations",
        type=int,
        default=250,
        help="offline optimiser generations (the portfolio by default; paper: 250)",
    )
    ap.add_argument(
        "--particles", type=int, default=30, help="candidates per generation (paper: 30 particles)"
    )
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--realtime", action="store_true", help="wall clock instead of lockstep")
    args = ap.parse_args(argv)
    if args.iterations < 1 or args.particles < 1:
        ap.error("--iterations and --particles must be at least 1")
    args.out = args.out or Path("bags") / f"demo-{datetime.now():%Y%m%d-%H%M%S}"
    return args


def start_graph(procs: Processes, args) -> Process:
    """Plant, controller and tuner by their console scripts, as three terminals would;
    returns the tuner."""
    mode = "realtime" if args.realtime else "lockstep"
    ros = ["--ros-args", "-p", f"use_sim_time:={'false' if args.realtime else 'true'}"]
    tuner_params = {
        "scenario": "S4",
        "iterations": args.iterations,
        "particles": args.particles,
        "seed": args.seed,
        "bag": args.out,
        "exit_when_done": "true",
    }
    procs.start([script("theodolite-plant"), *ros, "-p", f"clock_mode:={mode}"], name="plant")
    procs.start([script("theodolite-controller"), *ros], name="controller")
    tuner_args = [x for k, v in tuner_params.items() for x in ("-p", f"{k}:={v}")]
    tuner = procs.start([script("theodolite-tuner"), *ros, *tuner_args], name="tuner")
    print(f"plant, controller and tuner running ({mode}); logs in {procs.logdir}/")
    return tuner


def follow(proc: Process) -> int:
    """Copy the process's log to stdout as it grows, until it exits; its exit status."""
    with open(proc.log) as log:
        while proc.poll() is None:
            line = log.readline()
            if line:
                sys.stdout.write(line)
            else:
                time.sleep(0.1)
        sys.stdout.write(log.read())
    return proc.returncode


def main(argv=None) -> int:
    args = parse_args(argv)
    out = args.out
    try:
        check_new_dir(out)
    except OutputError as err:
        print(f"theodolite-demo: {err}", file=sys.stderr)
        return 2
    logs = out.parent / f"{out.name}-logs"
    logs.mkdir(parents=True, exist_ok=True)
    if "ROS_DOMAIN_ID" not in os.environ:
        print(f"ROS_DOMAIN_ID={claim_domain()} (localhost only)")
    interrupt_on_sigterm()  # SIGTERM stops the nodes as Ctrl-C does
    try:
        with Processes(logs) as procs:  # every process stopped when this block ends
            code = follow(start_graph(procs, args))
    except KeyboardInterrupt:
        print("\ninterrupted; the nodes are stopped", file=sys.stderr)
        return 130
    if code != 0:
        print(f"tuner failed (exit {code}); see {logs}/", file=sys.stderr)
        return 1
    print()
    print(table(json.loads((out / "summary.json").read_text())))
    print(f"\nbag: {out}/  plot: {out / 'before_after.png'}  gains: {out / 'tuned.yaml'}")
    return 0
