"""Shared by the loop benchmarks: node commands, their scheduling, CPU, the machine.

The node processes themselves are started and stopped by
``theodolite_common.processes.Processes`` (a session each, stopped by its group id:
SIGINT, then SIGTERM, then SIGKILL; output to a log file, since a node blocked on a
full pipe nobody reads would stall the loop being measured).
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import tempfile
import threading
from pathlib import Path

BIN = Path(sys.executable).parent
CLK_TCK = os.sysconf("SC_CLK_TCK")

#: how a node process is started: the console script, or the same node class spun by
#: node_main.run with another executor (the executor comparison of BENCHMARKS.md);
#: ``events`` is the loop nodes' own EventsLoop
EXECUTORS = ("single", "multi", "events")
NODES = {
    "plant": ("theodolite-plant", "theodolite_plant.plant_node:PlantNode"),
    "controller": ("theodolite-controller", "adrc_controller.controller_node:ControllerNode"),
}
_LAUNCH = """
import importlib, sys
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from theodolite_common.node_main import EventsLoop, run

mod, name = sys.argv[1].split(":")
node = getattr(importlib.import_module(mod), name)
executor = {"single": SingleThreadedExecutor, "multi": MultiThreadedExecutor,
            "events": EventsLoop}[sys.argv[2]]
sys.exit(run(node, sys.argv, executor))
"""


def node_command(node: str, executor: str | None, ros_args: list[str]) -> list[str]:
    script, cls = NODES[node]
    if executor is None:
        return [str(BIN / script), "--ros-args", *ros_args]
    return [sys.executable, "-c", _LAUNCH, cls, executor, "--ros-args", *ros_args]


# --- scheduling ---------------------------------------------------------------------


def threads(pid: int) -> list[int]:
    try:
        return [int(t) for t in os.listdir(f"/proc/{pid}/task")]
    except OSError:
        return []


def apply_scheduling(pid: int, nice: int | None = None, fifo: int | None = None, cpus=None):
    """Priority and affinity for every thread of ``pid`` (DDS runs threads of its own,
    and sched_setscheduler/setaffinity act on one thread only). Call it once the node
    is spinning, so that its threads exist."""
    for tid in threads(pid):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            if cpus is not None:
                os.sched_setaffinity(tid, cpus)
            if fifo is not None:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(fifo))
            elif nice is not None:
                os.setpriority(os.PRIO_PROCESS, tid, nice)


# --- CPU and the machine ---------------------------------------------------------------


def cpu_seconds(pid: int) -> float:
    """utime + stime of the process (all its threads), s; NaN once it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # fields 14, 15 of stat(5)


#: a second in which the hypervisor took more than this share of the machine's CPU time
#: makes the figures of its phase those of a busy machine, not of a quiet one
QUIET_STEAL_PCT = 2.0


class Steal:
    """The time the hypervisor took from this virtual machine (the ``steal`` column of
    /proc/stat), sampled every second in a thread while the block runs: a loop that
    misses its deadlines while the host runs someone else is not the loop's fault, and
    the load average does not show it (measured on a 2 vCPU VM: 20-36 % steal for half
    a minute, the bare anchor then applying 78 % of its replies in time, 99.4 % at 0 %)."""

    def __init__(self, period: float = 1.0):
        self.period = period
        self.seconds: list[float] = []  # steal, % of the machine's CPU time, per period
        self._stop = threading.Event()

    @staticmethod
    def _sample() -> tuple[int, int]:
        with open("/proc/stat") as f:
            ticks = [int(x) for x in f.readline().split()[1:]]
        # user nice system idle iowait irq softirq steal (guest time is inside user)
        return ticks[7] if len(ticks) > 7 else 0, sum(ticks[:8])

    def _watch(self):
        last = self._sample()
        while not self._stop.wait(self.period):
            now = self._sample()
            total = now[1] - last[1]
            if total > 0:
                self.seconds.append(100.0 * (now[0] - last[0]) / total)
            last = now

    def __enter__(self):
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()

    def figures(self) -> dict:
        s = self.seconds
        return {
            "mean_pct": sum(s) / len(s) if s else 0.0,
            "worst_second_pct": max(s, default=0.0),
            "seconds_over": sum(x > QUIET_STEAL_PCT for x in s),
            "seconds": len(s),
            "per_second_pct": [round(x, 2) for x in s],
        }


def describe_steal(name: str, fig: dict) -> str:
    quiet = fig["seconds_over"] == 0
    return (
        f"hypervisor steal during {name}: mean {fig['mean_pct']:.1f} %, worst second "
        f"{fig['worst_second_pct']:.1f} %, {fig['seconds_over']} of {fig['seconds']} s over "
        f"{QUIET_STEAL_PCT:g} %: {'quiet' if quiet else 'NOT QUIET (figures of a busy host)'}"
    )


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def machine() -> dict:
    info = {"cpus": os.cpu_count()}
    with contextlib.suppress(OSError), open("/proc/cpuinfo") as f:
        names = [ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")]
        info["cpu"] = names[0] if names else "?"
    with contextlib.suppress(OSError), open("/proc/meminfo") as f:
        kb = int(f.readline().split()[1])
        info["memory_gib"] = round(kb / 2**20, 1)
    return info


def finish(figures, json_path: Path | None) -> str:
    """The end of a benchmark's run: the load average after it, printed and returned;
    ``figures`` written to ``json_path`` (with that load) if one is given."""
    after = load()
    print(f"load average after {after}")
    if json_path is not None:
        json_path.write_text(json.dumps(figures, indent=1))
    return after


def logdir(prefix: str) -> Path:
    return Path(tempfile.mkdtemp(prefix=prefix))
