"""The main job (README): plant, controller and tuner as three processes, as a user
would start them in three terminals; the tuner tunes S4 and the demo prints its
before/after table. Every process is stopped on exit, also on Ctrl-C.

    theodolite-demo [--out bags/demo-NAME] [--iterations 250] [--particles 30] [--realtime]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

from theodolite_common.isolation import claim_domain
from theodolite_common.outputs import OutputError, check_new_dir


def _start(cmd: list[str], log: Path) -> subprocess.Popen:
    out = open(log, "w")  # noqa: SIM115 (closed with the process)
    return subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)


def _stop(proc: subprocess.Popen, timeout: float = 10.0):
    if proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None, help="bag folder (default bags/demo-DATE)")
    ap.add_argument(
        "--iterations", type=int, default=250, help="offline PSO iterations (paper: 250)"
    )
    ap.add_argument("--particles", type=int, default=30, help="PSO swarm size (paper: 30)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--realtime", action="store_true", help="wall clock instead of lockstep")
    args = ap.parse_args(argv)
    if args.iterations < 1 or args.particles < 1:
        ap.error("--iterations and --particles must be at least 1")

    out = args.out or Path("bags") / f"demo-{datetime.now():%Y%m%d-%H%M%S}"
    try:
        check_new_dir(out)
    except OutputError as err:
        print(f"theodolite-demo: {err}", file=sys.stderr)
        return 2
    out.parent.mkdir(parents=True, exist_ok=True)
    logs = out.parent / f"{out.name}-logs"
    logs.mkdir(parents=True, exist_ok=True)
    if "ROS_DOMAIN_ID" not in os.environ:
        print(f"ROS_DOMAIN_ID={claim_domain()} (localhost only)")
    mode = "realtime" if args.realtime else "lockstep"
    sim = ["-p", f"use_sim_time:={'false' if args.realtime else 'true'}"]
    bindir = Path(sys.executable).parent
    procs = []
    try:
        procs.append(
            _start(
                [str(bindir / "theodolite-plant"), "--ros-args", "-p", f"clock_mode:={mode}", *sim],
                logs / "plant.log",
            )
        )
        procs.append(
            _start(
                [str(bindir / "theodolite-controller"), "--ros-args", *sim], logs / "controller.log"
            )
        )
        tuner = _start(
            [
                str(bindir / "theodolite-tuner"),
                "--ros-args",
                *sim,
                "-p",
                "scenario:=S4",
                "-p",
                f"iterations:={args.iterations}",
                "-p",
                f"particles:={args.particles}",
                "-p",
                f"seed:={args.seed}",
                "-p",
                f"bag:={out}",
                "-p",
                "exit_when_done:=true",
            ],
            logs / "tuner.log",
        )
        procs.append(tuner)
        print(f"plant, controller and tuner running ({mode}); logs in {logs}/")
        with open(logs / "tuner.log") as follow:
            while tuner.poll() is None:
                line = follow.readline()
                if line:
                    sys.stdout.write(line)
                else:
                    time.sleep(0.1)
            sys.stdout.write(follow.read())
        if tuner.returncode != 0:
            print(f"tuner failed (exit {tuner.returncode}); see {logs}/", file=sys.stderr)
            return 1
        summary = json.loads((out / "summary.json").read_text())
        print()
        print(table(summary))
        print(f"\nbag: {out}/  plot: {out / 'before_after.png'}  gains: {out / 'tuned.yaml'}")
        return 0
    except KeyboardInterrupt:
        print("\ninterrupted; stopping the nodes", file=sys.stderr)
        return 130
    finally:
        for proc in reversed(procs):
            _stop(proc)
