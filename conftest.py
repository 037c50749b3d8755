"""Workspace-wide pytest setup: every run gets its own ROS domain, localhost only;
``--quick`` runs only the tests that start no process and are not marked slow
(scripts/test.sh --quick)."""

from __future__ import annotations

import functools
import os
import re
from pathlib import Path

import pytest

from theodolite_common.isolation import claim_domain

DOMAIN = claim_domain()

#: what a test module that starts processes names: the helpers that start them, or the
#: process APIs themselves. A module that names none of them yet starts a process (say,
#: through a library) takes ``pytestmark = pytest.mark.process``; --quick fails it
#: loudly otherwise (quick_runs_no_process).
STARTS_PROCESSES = re.compile(
    r"\b(subprocess|procutil|Processes|processes|Popen|multiprocessing|LocalCluster"
    r"|ProcessPool\w*|os\.fork|os\.posix_spawn|sys\.executable)\b"
)


def pytest_addoption(parser):
    parser.addoption(
        "--quick",
        action="store_true",
        help="only the tests that start no process and are not slow (markers `process` "
        "and `slow` deselected): the inner loop; CI runs everything",
    )


def pytest_report_header(config):
    return f"ROS_DOMAIN_ID={DOMAIN} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"


@functools.cache
def _module_starts_processes(path: str) -> bool:
    try:
        return bool(STARTS_PROCESSES.search(Path(path).read_text()))
    except OSError:
        return True  # cannot tell: not quick


def _slow_or_process(item) -> bool:
    return any(item.get_closest_marker(m) is not None for m in ("process", "slow"))


def pytest_collection_modifyitems(config, items):
    """Wall-clock tests get two reruns: their assertions are physical (0 V within the
    command timeout, a trajectory within tolerance), but a 2-core machine shared with
    other jobs can stall a node for longer than any fixed bound; a failure that repeats
    three times is real. Lockstep tests (exact) are never rerun.

    Every test of a module that starts processes is marked ``process`` and runs before
    the others; --quick deselects those and the ``slow`` ones."""
    for item in items:
        if item.get_closest_marker("realtime") is not None:
            item.add_marker(pytest.mark.flaky(reruns=2))
        if item.get_closest_marker("process") is None and _module_starts_processes(str(item.path)):
            item.add_marker(pytest.mark.process)
    # the longest module first, then the tests that start processes, the quick ones
    # last: on two workers (scripts/test.sh) the short tests fill in while the long finish
    items.sort(
        key=lambda item: (
            item.get_closest_marker("long") is None,
            item.get_closest_marker("process") is None,
        )
    )
    if config.getoption("quick"):
        keep = [item for item in items if not _slow_or_process(item)]
        dropped = [item for item in items if _slow_or_process(item)]
        if dropped:
            config.hook.pytest_deselected(items=dropped)
        items[:] = keep


@pytest.fixture(autouse=True)
def quick_runs_no_process(request, monkeypatch):
    """Under --quick a test that starts a process fails at that call, naming the marker
    it lacks: the quick set stays what it claims to be."""
    if not request.config.getoption("quick"):
        yield
        return
    import multiprocessing.process
    import subprocess

    def refuse(*args, **kwargs):
        raise RuntimeError(
            f"{request.node.nodeid} starts a process under --quick: give its module "
            "`pytestmark = pytest.mark.process` (conftest.py)"
        )

    monkeypatch.setattr(subprocess.Popen, "__init__", refuse)
    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start", refuse)
    monkeypatch.setattr(os, "fork", refuse)
    monkeypatch.setattr(os, "posix_spawn", refuse)
    yield


def pytest_terminal_summary(terminalreporter):
    """pytest-rerunfailures names a rerun test but not why it failed; without the why, a
    rare failure cannot be told from a machine stall. Each failed attempt, at the end."""
    reruns = terminalreporter.stats.get("rerun", [])
    if reruns:
        terminalreporter.section("why tests were rerun")
        for report in reruns:
            terminalreporter.line(f"{report.nodeid} ({report.when}):")
            terminalreporter.line(report.longreprtext[-6000:])
