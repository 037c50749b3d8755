"""Processes started by tests, by the names the tests use: each in its own session
(process group), always stopped by its own PID/group, never by name, also when the
test fails. The one implementation is theodolite_common.processes."""

from __future__ import annotations

import signal

from theodolite_common.processes import Process, wait_until
from theodolite_common.processes import Processes as ProcessGroup

__all__ = ["ProcessGroup", "output", "start", "stop", "wait_until"]


def start(cmd: list[str], **kw) -> Process:
    """Start ``cmd`` in a new session; its output goes to a log file (``output``)."""
    return Process(cmd, **kw)


def output(proc: Process) -> str:
    """What the process printed so far (for assertion messages)."""
    return proc.output()


def stop(proc: Process, sig=signal.SIGINT, timeout: float = 10.0) -> int | None:
    """Signal the process group (Ctrl-C by default), then SIGTERM, then SIGKILL."""
    return proc.stop(sig, timeout)
