"""Processes started by tests: each in its own session (process group), always
stopped by its own PID/group, never by name, also when the test fails."""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import tempfile
import time

_PR_SET_PDEATHSIG = 1


def _die_with_parent():
    # a safety net under the fixtures: if the test process itself dies (a hard
    # timeout, SIGKILL), the kernel sends the child SIGTERM
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def start(cmd: list[str], **kw) -> subprocess.Popen:
    """Start ``cmd`` in a new session so that its whole group can be signalled.

    Its output goes to a file (``proc.log``), never to a pipe nobody reads: a node
    blocked on a full pipe would stall the loop. ``output(proc)`` reads it.
    """
    if "stdout" not in kw and "stderr" not in kw:
        log = tempfile.NamedTemporaryFile(prefix="node-", suffix=".log", delete=False)
        kw["stdout"], kw["stderr"] = log, subprocess.STDOUT
    proc = subprocess.Popen(cmd, start_new_session=True, preexec_fn=_die_with_parent, **kw)
    proc.log = kw["stdout"].name if hasattr(kw.get("stdout"), "name") else None
    return proc


def output(proc: subprocess.Popen) -> str:
    """What the process printed so far (for assertion messages)."""
    if getattr(proc, "log", None) is None:
        return ""
    with open(proc.log, errors="replace") as f:
        return f.read()[-4000:]


def stop(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 10.0) -> int:
    """Signal the process group (Ctrl-C by default), then SIGKILL it if it lingers."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5.0)
    else:
        # the leader is gone; make sure nothing it started survives it
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return proc.returncode


class ProcessGroup:
    """Context manager owning several processes; exit stops every one of them."""

    def __init__(self):
        self.procs: list[subprocess.Popen] = []

    def start(self, cmd: list[str], **kw) -> subprocess.Popen:
        proc = start(cmd, **kw)
        self.procs.append(proc)
        return proc

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        for proc in reversed(self.procs):
            stop(proc)


def wait_until(predicate, timeout: float, period: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return bool(predicate())
