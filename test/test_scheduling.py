"""Real-time priority of the loop nodes (``thread_priority``, theodolite_common.scheduling):
in realtime every thread of a plant or controller process runs on SCHED_FIFO at its
priority (or, where the OS refuses, the node says so and runs on); in lockstep and on
use_sim_time, where time waits for the loop, none asks for it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import procutil
import pytest
import rosutil

BIN = Path(sys.executable).parent
CASES = [
    ("plant", [], 50),
    ("plant", ["thread_priority:=20"], 20),
    ("plant", ["thread_priority:=0"], 0),
    ("plant", ["clock_mode:=lockstep", "use_sim_time:=true"], 0),
    ("controller", [], 50),
    ("controller", ["use_sim_time:=true"], 0),
]


@pytest.fixture
def ctx():
    with rosutil.ros_context() as context:
        yield context


def _fifo_permitted() -> bool:
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


def _policies(pid: int) -> dict[int, tuple[int, int]]:
    """(policy, priority) of each thread of ``pid``."""
    out = {}
    for tid in map(int, os.listdir(f"/proc/{pid}/task")):
        try:
            out[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
        except ProcessLookupError:
            continue  # a thread that ended meanwhile
    return out


@pytest.mark.parametrize(
    ("node", "params", "expected"), CASES, ids=[f"{n} {' '.join(p)}" for n, p, _ in CASES]
)
def test_a_realtime_loop_node_runs_every_thread_at_its_fifo_priority(ctx, node, params, expected):
    args = [x for p in params for x in ("-p", p)]
    with procutil.ProcessGroup() as group:
        proc = group.start([str(BIN / f"theodolite-{node}"), "--ros-args", *args])
        probe = rosutil.Probe("probe", ctx)
        with rosutil.Spinner(rosutil.executor(ctx, probe)):
            # the node answers only once it spins, which is after its scheduling is set
            declared = probe.get_parameters(node, ["thread_priority"])["thread_priority"]
        policies = _policies(proc.pid)
        log = proc.output()
    given = [int(p.split(":=")[1]) for p in params if p.startswith("thread_priority")]
    assert declared == (given[0] if given else 50)
    assert len(policies) > 3, "DDS runs threads of its own"
    if expected and not _fifo_permitted():
        assert "not permitted" in log, log
        expected = 0
    if expected:
        assert set(policies.values()) == {(os.SCHED_FIFO, expected)}, policies
    else:
        assert {p for p, _ in policies.values()} == {os.SCHED_OTHER}, policies
        assert "SCHED_FIFO" not in log, log
