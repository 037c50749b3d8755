"""Real-time scheduling of a loop node's process: the ``thread_priority`` parameter.

As ros2_control's ``ros2_control_node`` does (its ``thread_priority``, 50 by default),
a realtime loop node asks for SCHED_FIFO at start-up and, when the operating system
refuses, says why and runs on at normal priority. Measured on this project's 2-core
machines (BENCHMARKS.md, "The lean loop"): at normal priority the realtime loop applied
97.4 % of its commands in time, at SCHED_FIFO 50 99.5 %, the difference being the
moments the scheduler gave the core to something else while a sample was due.
The kernel's RT throttling (``kernel.sched_rt_runtime_us``, 95 % by default) keeps a
runaway RT process from taking a core entirely.
"""

from __future__ import annotations

import os

from .schema import ParamSpec

PRIORITY_MAX = 99


def priority_spec(default: int = 50) -> ParamSpec:
    """The read-only ``thread_priority`` parameter of a realtime loop node."""
    return ParamSpec(
        "thread_priority",
        default,
        "realtime: SCHED_FIFO priority of the node's threads (1-99), as ros2_control_node's; "
        "0 keeps normal scheduling. Needs root, CAP_SYS_NICE or an rtprio limit "
        "(/etc/security/limits.conf); refused, the node warns and runs at normal priority. "
        "Not used in lockstep or on use_sim_time: there time waits for the loop",
        "",
        lo=0,
        hi=PRIORITY_MAX,
        integer=True,
        read_only=True,
    )


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:  # not Linux: the calling thread only
        return [0]


def set_fifo(priority: int) -> str | None:
    """Put every thread of this process on SCHED_FIFO ``priority`` (DDS runs threads
    of its own, and the policy is per thread; threads started later inherit it from
    the thread that starts them). None when done, else why not, in one line."""
    if priority <= 0:
        return None
    if not hasattr(os, "sched_setscheduler"):
        return "this platform has no SCHED_FIFO"
    param = os.sched_param(priority)
    for tid in _threads():
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except ProcessLookupError:
            continue  # a thread that ended meanwhile
        except PermissionError:
            return (
                f"SCHED_FIFO {priority} not permitted (needs root, CAP_SYS_NICE or an rtprio "
                "limit): the loop runs at normal priority and may miss deadlines under "
                "load; thread_priority:=0 asks for none"
            )
        except OSError as err:
            return f"SCHED_FIFO {priority} refused: {err.strerror}"
    return None
