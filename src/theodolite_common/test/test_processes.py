"""theodolite_common.processes: own process groups, stopped by their group id with
SIGINT, SIGTERM, SIGKILL in turn; every process of a block stopped when it fails."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from theodolite_common.processes import Process, Processes, wait_until

# a child that reports the signals it gets and ignores those listed in argv[1]
STUBBORN = r"""
import signal, sys, time
for name in sys.argv[1].split(",") if sys.argv[1] else ():
    signal.signal(getattr(signal, name), lambda s, f: print("got", s, flush=True))
print("up", flush=True)
while True:
    time.sleep(0.01)
"""

# a child that starts a grandchild in its own group, prints its PID, then sleeps
PARENT = r"""
import subprocess, sys, time
child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
print(child.pid, flush=True)
time.sleep(600)
"""


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # a zombie is gone too (its parent reaps it)
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()[0] == "Z"


def _stubborn(ignored: str, **kw) -> Process:
    proc = Process([sys.executable, "-c", STUBBORN, ignored], **kw)
    assert wait_until(lambda: "up" in proc.output(), 30), proc.output()
    return proc


def test_a_process_gets_a_group_and_a_log_of_its_own(tmp_path):
    proc = Process([sys.executable, "-c", "print('hello')"], log=tmp_path / "x.log")
    assert proc.wait(30) == 0
    assert os.getpgid(os.getpid()) != proc.pid  # its group id is its PID, not ours
    assert proc.output() == "hello\n" and (tmp_path / "x.log").read_text() == "hello\n"


def test_sigint_stops_a_process_that_honours_it():
    proc = _stubborn("")
    t0 = time.monotonic()
    assert proc.stop() == -signal.SIGINT
    assert time.monotonic() - t0 < 5


def test_sigint_stops_a_process_started_where_sigint_is_ignored():
    # as in a shell's background job without job control (`scripts/test.sh &`)
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        proc = _stubborn("")
    finally:
        signal.signal(signal.SIGINT, previous)
    assert proc.stop() == -signal.SIGINT


def test_sigterm_then_sigkill_when_earlier_signals_are_ignored(monkeypatch):
    monkeypatch.setattr("theodolite_common.processes.GRACE", 0.5)
    proc = _stubborn("SIGINT")
    assert proc.stop(timeout=0.5) == -signal.SIGTERM
    assert f"got {int(signal.SIGINT)}" in proc.output()
    proc = _stubborn("SIGINT,SIGTERM")
    assert proc.stop(timeout=0.5) == -signal.SIGKILL
    assert f"got {int(signal.SIGTERM)}" in proc.output()


def test_stop_kills_what_the_leader_left_in_its_group():
    proc = Process([sys.executable, "-c", PARENT])
    assert wait_until(lambda: proc.output().strip().isdigit(), 30), proc.output()
    grandchild = int(proc.output())
    proc.stop()
    assert wait_until(lambda: _gone(grandchild), 10)


def test_a_failing_block_stops_every_process(tmp_path):
    with pytest.raises(RuntimeError, match="the test failed"), Processes(tmp_path) as procs:
        a = procs.start([sys.executable, "-c", STUBBORN, ""], name="a")
        b = procs.start([sys.executable, "-c", STUBBORN, ""], name="a")  # renamed a-2
        assert wait_until(lambda: "up" in a.output() and "up" in b.output(), 30)
        raise RuntimeError("the test failed")
    assert a.returncode == b.returncode == -signal.SIGINT
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-2.log", "a.log"]


def test_check_alive_names_the_process_that_exited(tmp_path):
    with Processes(tmp_path) as procs:
        procs.start([sys.executable, "-c", "print('bye'); raise SystemExit(3)"], name="quitter")
        assert wait_until(lambda: procs["quitter"].poll() is not None, 30)
        with pytest.raises(RuntimeError, match=r"quitter exited \(3\): bye"):
            procs.check_alive()


def test_output_can_go_elsewhere():
    proc = Process([sys.executable, "-c", "print('x')"], stdout=subprocess.PIPE, text=True)
    out, _ = proc.communicate(timeout=30)
    assert out == "x\n" and proc.log is None and proc.output() == ""


def test_wait_until_returns_the_last_answer():
    assert wait_until(lambda: True, 0.0)
    t0 = time.monotonic()
    assert not wait_until(lambda: False, 0.05, period=0.01)
    assert time.monotonic() - t0 >= 0.05
