"""Processes a job starts (the demo's nodes, the tests', the benchmarks'), and waits.

Every process is started in a session (process group) of its own and stopped by its
own process group id, never by name: SIGINT first (what Ctrl-C sends; a node closes
its bag or sends its 0 V on it), then SIGTERM, then SIGKILL, each after a timeout,
and whatever the leader left in its group is killed with it. Output goes to a log
file, never to a pipe nobody reads: a node blocked on a full pipe would stall the
loop. Should the starting process itself die (SIGKILL, a hard timeout), the kernel
sends each child SIGTERM (``PR_SET_PDEATHSIG``): a safety net under
:class:`Processes`, whose block stops every process it started, also when the code
in it fails or is interrupted.

No rclpy here (nor at import time anywhere below): the demo's launcher, the tests and
the benchmarks import it outside any ROS context.

    with Processes(logdir) as procs:
        plant = procs.start([bin / "theodolite-plant"], name="plant")
        if not wait_until(lambda: "ready" in plant.output(), timeout=30):
            raise RuntimeError(plant.output())
    # every process stopped here
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

#: s to wait after SIGTERM, and after SIGKILL, for a process that ignored the signal before
GRACE = 5.0
_PR_SET_PDEATHSIG = 1
_ESCALATION = (signal.SIGINT, signal.SIGTERM, signal.SIGKILL)


def wait_until(predicate: Callable[[], object], timeout: float, period: float = 0.005) -> bool:
    """Poll ``predicate`` until it is true or ``timeout`` s (wall) have passed; return
    whether it became true (it is asked once more at the deadline)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return bool(predicate())


def _stoppable():
    # runs in the child between fork and exec. Started from a shell's background job
    # (`cmd &` without job control: CI runners, nohup, scripts), a process inherits
    # SIGINT ignored, and Python then installs no KeyboardInterrupt for it: stop()'s
    # SIGINT would do nothing. Seen: a whole clean-clone run started so, every helper
    # process stopped by SIGTERM instead. Back to the default, as a terminal gives it.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _die_with_parent():
    _stoppable()
    # SIGTERM when the parent thread dies
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def _signal_group(pgid: int, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, sig)


class Process(subprocess.Popen):
    """A ``Popen`` in a session of its own, its output in the file ``log``.

    ``log``: the log file's path (default: a new temporary file); pass ``stdout`` or
    ``stderr`` yourself to send the output elsewhere (then ``log`` is None). Other
    keywords go to ``Popen`` (``env``, ``cwd``, ...). stdin is /dev/null unless given.
    """

    def __init__(
        self,
        cmd: list,
        *,
        name: str | None = None,
        log: Path | str | None = None,
        die_with_parent: bool = True,
        **popen_kw,
    ):
        self.name = name or Path(str(cmd[0])).name
        self.log: Path | None = None
        out = None
        if "stdout" not in popen_kw and "stderr" not in popen_kw:
            if log is None:
                fd, log = tempfile.mkstemp(prefix=f"{self.name}-", suffix=".log")
                os.close(fd)
            self.log = Path(log)
            out = open(self.log, "wb")  # noqa: SIM115 (the child keeps its own copy)
            popen_kw.update(stdout=out, stderr=subprocess.STDOUT)
        popen_kw.setdefault("stdin", subprocess.DEVNULL)
        try:
            super().__init__(
                [str(c) for c in cmd],
                start_new_session=True,
                preexec_fn=_die_with_parent if die_with_parent else _stoppable,
                **popen_kw,
            )
        finally:
            if out is not None:
                out.close()

    def alive(self) -> bool:
        return self.poll() is None

    def output(self, chars: int | None = 4000) -> str:
        """The end (the last ``chars`` characters; None: all) of what it printed so far."""
        if self.log is None:
            return ""
        try:
            text = self.log.read_text(errors="replace")
        except OSError:
            return ""
        return text if chars is None else text[-chars:]

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int | None:
        """Signal the process group with ``sig`` and wait ``timeout`` s; then SIGTERM,
        then SIGKILL (those that come after ``sig`` in that order), :data:`GRACE` s
        each. Also kills what the leader left in its group. Returns the exit status."""
        if self.poll() is None:
            later = _ESCALATION[_ESCALATION.index(sig) + 1 :] if sig in _ESCALATION else None
            steps = [(sig, timeout)] + [
                (s, GRACE) for s in (later if later is not None else _ESCALATION[1:])
            ]
            for step, wait in steps:
                _signal_group(self.pid, step)
                try:
                    self.wait(wait)
                    break
                except subprocess.TimeoutExpired:
                    continue
        # the leader is gone (its PID is our group's id): anything it started goes too
        _signal_group(self.pid, signal.SIGKILL)
        return self.returncode


class Processes:
    """The processes of one job, by name; leaving the block stops every one of them
    (in reverse start order), also when the block raises or is interrupted.

    ``logdir``: where ``NAME.log`` files go (default: a temporary file each);
    ``env``: the environment of every process (default: this process's).
    """

    def __init__(self, logdir: Path | str | None = None, env: dict | None = None):
        self.logdir = Path(logdir) if logdir is not None else None
        self.env = env
        self.procs: dict[str, Process] = {}

    def start(self, cmd: list, name: str | None = None, **kw) -> Process:
        name = name or Path(str(cmd[0])).name
        base, i = name, 1
        while name in self.procs:
            i += 1
            name = f"{base}-{i}"
        if self.logdir is not None and "stdout" not in kw and "stderr" not in kw:
            kw.setdefault("log", self.logdir / f"{name}.log")
        if self.env is not None:
            kw.setdefault("env", self.env)
        proc = Process(cmd, name=name, **kw)
        self.procs[name] = proc
        return proc

    def __getitem__(self, name: str) -> Process:
        return self.procs[name]

    def __iter__(self) -> Iterator[Process]:
        return iter(list(self.procs.values()))

    def pids(self) -> dict[str, int]:
        return {name: p.pid for name, p in self.procs.items()}

    def check_alive(self) -> None:
        """RuntimeError naming the first process that has exited, with its output."""
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                raise RuntimeError(f"{name} exited ({proc.returncode}): {proc.output(2000)}")

    def stop(self, name: str, sig: int = signal.SIGINT, timeout: float = 10.0) -> int | None:
        proc = self.procs.get(name)
        return None if proc is None else proc.stop(sig, timeout)

    def stop_all(self, order=None) -> None:
        """Stop every process (``order``: these names first), each as :meth:`Process.stop`
        does. Each one is stopped even if stopping an earlier one failed or was
        interrupted (that one is killed at once); the error is raised after the last."""
        names = list(order or ()) + [n for n in reversed(self.procs) if n not in (order or ())]
        error = None
        for name in names:
            proc = self.procs.get(name)
            if proc is None:
                continue
            try:
                proc.stop()
            except BaseException as err:  # noqa: BLE001 (Ctrl-C mid-stop: kill, go on)
                _signal_group(proc.pid, signal.SIGKILL)
                error = error or err
        if error is not None:
            raise error

    def __enter__(self) -> Processes:
        return self

    def __exit__(self, *exc):
        self.stop_all()


def interrupt_on_sigterm() -> None:
    """Make SIGTERM end this process as Ctrl-C does (KeyboardInterrupt), so that its
    ``with Processes()`` blocks and ``finally`` clauses stop what it started."""

    def _raise(*_):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _raise)
