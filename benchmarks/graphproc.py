"""Shared by the loop benchmarks: node processes, their scheduling, CPU, the machine.

Every node runs in a session (process group) of its own, started here and stopped
here by its group id (SIGINT first, as Ctrl-C would, then SIGKILL if it lingers),
never by name. Output goes to a log file: a node blocked on a full pipe nobody reads
would stall the loop being measured.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent
CLK_TCK = os.sysconf("SC_CLK_TCK")
_PR_SET_PDEATHSIG = 1

#: how a node process is started: the console script, or the same node class spun by
#: node_main.run with another executor (the executor comparison of BENCHMARKS.md)
EXECUTORS = ("single", "multi", "events")
NODES = {
    "plant": ("theodolite-plant", "theodolite_plant.plant_node:PlantNode"),
    "controller": ("theodolite-controller", "adrc_controller.controller_node:ControllerNode"),
}
_LAUNCH = """
import importlib, sys
import rclpy
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from theodolite_common.node_main import run

class EventsLoop:
    # rclpy 7.1's EventsExecutor.spin() never fires a timer and does not return on
    # shutdown (checked); spin_once() in a loop does both
    def __init__(self):
        from rclpy.experimental import EventsExecutor
        self._ex, self._ctx = EventsExecutor(), rclpy.get_default_context()
    def add_node(self, node):
        self._ex.add_node(node)
    def spin(self):
        while self._ctx.ok():
            self._ex.spin_once(timeout_sec=0.1)

mod, name = sys.argv[1].split(":")
node = getattr(importlib.import_module(mod), name)
executor = {"single": SingleThreadedExecutor, "multi": MultiThreadedExecutor,
            "events": EventsLoop}[sys.argv[2]]
sys.exit(run(node, sys.argv, executor))
"""


def _die_with_parent():
    # should this script itself be killed, the kernel stops the nodes (SIGTERM)
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def node_command(node: str, executor: str | None, ros_args: list[str]) -> list[str]:
    script, cls = NODES[node]
    if executor is None:
        return [str(BIN / script), "--ros-args", *ros_args]
    return [sys.executable, "-c", _LAUNCH, cls, executor, "--ros-args", *ros_args]


class Processes:
    """The processes of one measurement; leaving the block stops every one of them."""

    def __init__(self, env: dict, logdir: Path):
        self.env = env
        self.logdir = logdir
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, cmd: list[str]) -> subprocess.Popen:
        log = open(self.logdir / f"{name}.log", "wb")  # noqa: SIM115 (the child owns it)
        proc = subprocess.Popen(
            cmd,
            env=self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            preexec_fn=_die_with_parent,
        )
        log.close()
        self.procs[name] = proc
        return proc

    def check_alive(self):
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                raise RuntimeError(f"{name} exited ({proc.returncode}): {self.tail(name)}")

    def tail(self, name: str, chars: int = 2000) -> str:
        with contextlib.suppress(OSError):
            return (self.logdir / f"{name}.log").read_text(errors="replace")[-chars:]
        return ""

    def stop(self, name: str, timeout: float = 10.0) -> int | None:
        proc = self.procs.get(name)
        if proc is None:
            return None
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5.0)
        else:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)  # whatever the leader left behind
        return proc.returncode

    def stop_all(self, order=None):
        for name in order or reversed(list(self.procs)):
            self.stop(name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop_all()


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


def claim_domain(env: dict) -> int:
    from theodolite_common.isolation import claim_domain as claim

    return claim(env)


def logdir(prefix: str) -> Path:
    return Path(tempfile.mkdtemp(prefix=prefix))


def wait_for(predicate, timeout: float, period: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(period)
    return True
