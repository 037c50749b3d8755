"""Wall time of one frequency-response measurement in lockstep.

    .venv/bin/python benchmarks/measure_speed.py            # 2..200 rad/s, 20 lines, 3 periods
    .venv/bin/python benchmarks/measure_speed.py -n 2 --lines 12

The graph is ``theodolite-plant`` (lockstep, the linear plant: friction and ripple off,
ideal encoder) and ``theodolite-controller`` (S2's omega_c = 20 gains, linear ESO
omega0 = 15) as processes in a ROS domain of their own, always stopped; the command
timed is ``theodolite-analyze measure -o BAG`` as a user runs it (its start-up, the
live run and recording, the estimate and the plot), ``--runs`` times on the same graph.
Each run prints its whole wall time, the live episode's wall time (the command's own
"measured in") and that episode's speed in x real time, which is put beside the bare
rclpy lockstep pair (``anchor.py``, events executor) run in the same invocation before
and after the graph: the ratio is what the machine's load does not move much. The goal
(the issue's): the whole command at most 120 s. The load average is printed.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import anchor  # noqa: E402
import graphproc  # noqa: E402

from theodolite_common.isolation import claim_domain  # noqa: E402
from theodolite_common.processes import Processes  # noqa: E402

GOAL_S = 120.0
S2_WC20 = dict(
    law="nlsef", eso="linear", omega_o=15.0, r=16.0, h0=0.001, alpha1=0.75, alpha2=1.25,
    delta=0.2, b0=1.7, omega_c=20.0, model_units="paper", voltage_limit=9.0,
)  # fmt: skip
LINEAR = dict(fc=0.0, fs=0.0, ripple_amplitude=0.0, encoder_cpr=0)


def _ros(values: dict) -> list[str]:
    return [x for k, v in values.items() for x in ("-p", f"{k}:={v}")]


def measure_runs(args) -> list[dict]:
    env = dict(os.environ)
    claim_domain(env)
    logs = graphproc.logdir("measure_speed-")
    out = []
    with Processes(logs, env) as procs:
        sim = ["-p", "use_sim_time:=true"]
        procs.start(
            graphproc.node_command("controller", None, sim + _ros(S2_WC20)), name="controller"
        )
        plant = ["-p", "clock_mode:=lockstep", *sim, *_ros(LINEAR)]
        procs.start(graphproc.node_command("plant", None, plant), name="plant")
        for i in range(args.runs):
            bag = Path(tempfile.mkdtemp(prefix="measure-")) / "fr"
            cmd = [str(graphproc.BIN / "theodolite-analyze"), "measure", "-o", str(bag)]
            cmd += ["--low", str(args.low), "--high", str(args.high), "--lines", str(args.lines)]
            cmd += ["--periods", str(args.periods), "--plot", str(bag.parent / "fr.png")]
            t0 = time.monotonic()
            res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
            wall = time.monotonic() - t0
            if res.returncode:
                raise RuntimeError(f"measure failed: {res.stderr[-2000:]}")
            m = re.search(
                r"measured in ([\d.]+) s of wall time \(([\d.]+)x real time\)", res.stdout
            )
            run = {"wall_s": wall, "episode_s": float(m[1]), "speed": float(m[2])}
            out.append(run)
            print(
                f"run {i + 1}: whole command {wall:.1f} s (goal <= {GOAL_S:g} s: "
                f"{'met' if wall <= GOAL_S else 'NOT met'}), live episode {run['episode_s']:.1f} s "
                f"= {run['speed']:.2f}x real time; load {graphproc.load()}",
                flush=True,
            )
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("-n", "--runs", type=int, default=2)
    p.add_argument("--low", type=float, default=2.0)
    p.add_argument("--high", type=float, default=200.0)
    p.add_argument("--lines", type=int, default=20)
    p.add_argument("--periods", type=int, default=3)
    p.add_argument("--anchor-seconds", type=float, default=10.0)
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    print(f"load average before {graphproc.load()}")
    before = anchor.run("lockstep", "events", args.anchor_seconds)
    print(anchor.describe(before), flush=True)
    runs = measure_runs(args)
    after = anchor.run("lockstep", "events", args.anchor_seconds)
    print(anchor.describe(after), flush=True)
    best_anchor = max(before["speed"], after["speed"])
    for i, run in enumerate(runs):
        run["ratio"] = run["speed"] / best_anchor
        print(f"run {i + 1}: live episode {run['ratio']:.2f}x the anchor's lockstep speed")
    worst = max(r["wall_s"] for r in runs)
    verdict = "met" if worst <= GOAL_S else "NOT met"
    print(f"slowest whole command {worst:.1f} s: goal <= {GOAL_S:g} s {verdict}")
    graphproc.finish({"runs": runs, "anchor": [before, after]}, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
