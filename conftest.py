"""Workspace-wide pytest setup: every run gets its own ROS domain, localhost only;
``--quick`` runs only the tests that start no process and are not marked slow
(scripts/test.sh --quick); the packages' own tests (src/*/test) run once, inside
`colcon test`, when the run includes test_colcon.py's test of it."""

from __future__ import annotations

import collections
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


#: the test that runs every package's tests through `colcon test` (test/test_colcon.py)
COLCON_TEST = "test/test_colcon.py::test_colcon_test_runs_every_package_tests"
#: how many of the packages' own tests this run left to `colcon test`
IN_COLCON = pytest.StashKey[int]()
#: package -> how many of its own tests (src/<package>/test) this run collected
#: (pytest_itemcollected: before -k, -m or --quick chose)
SRC_TESTS = pytest.StashKey[collections.Counter]()


def _package_of(item) -> str | None:
    parts = item.nodeid.split("/")
    return parts[1] if parts[0] == "src" and len(parts) > 2 else None


def _slow_or_process(item) -> bool:
    if any(item.get_closest_marker(m) is not None for m in ("process", "slow")):
        return True
    # a package's own tests carry no marker of this workspace (`colcon test` runs them
    # without its marker list): a module names its slow tests in SLOW instead
    return getattr(item, "originalname", item.name) in getattr(item.module, "SLOW", ())


@pytest.hookimpl(trylast=True)  # after -k and -m have chosen
def pytest_collection_modifyitems(config, items):
    """Wall-clock tests get two reruns: their assertions are physical (0 V within the
    command timeout, a trajectory within tolerance), but a 2-core machine shared with
    other jobs can stall a node for longer than any fixed bound; a failure that repeats
    three times is real. Lockstep tests (exact) are never rerun.

    Every test of a module that starts processes is marked ``process`` and runs before
    the others; --quick deselects those and the ``slow`` ones. The packages' own tests
    may go to `colcon test` (_leave_src_tests_to_colcon)."""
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
    _leave_src_tests_to_colcon(config, items)


def _leave_src_tests_to_colcon(config, items) -> None:
    """When the colcon test is selected, the packages' own tests run inside it, in the
    colcon install, and not a second time here (85 s of CPU each time). A run without
    it (--quick, -k, a file) keeps them."""
    if not any(item.nodeid == COLCON_TEST for item in items):
        return
    in_colcon = [item for item in items if _package_of(item)]
    if in_colcon:
        config.hook.pytest_deselected(items=in_colcon)
        items[:] = [item for item in items if not _package_of(item)]
        config.stash[IN_COLCON] = len(in_colcon)


def pytest_itemcollected(item):
    if package := _package_of(item):
        item.config.stash.setdefault(SRC_TESTS, collections.Counter())[package] += 1


def _collects_all_of_src(config) -> bool:
    root = config.rootpath
    paths = {(root / arg.split("::")[0]).resolve() for arg in config.args}
    return bool(paths & {root.resolve(), (root / "src").resolve()})


@pytest.fixture
def src_tests(request) -> collections.Counter:
    """package -> how many tests src/<package>/test holds: the count `colcon test` must
    report for it. This run's own collection (before any selection) where it took in
    all of src/, else a collect-only pytest of src/."""
    config = request.config
    if _collects_all_of_src(config):
        return config.stash.get(SRC_TESTS, collections.Counter())
    import subprocess
    import sys

    listed = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:xdist", "src"],
        cwd=config.rootpath,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    ids = [line for line in listed.splitlines() if line.startswith("src/") and "::" in line]
    return collections.Counter(line.split("/")[1] for line in ids)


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


def pytest_sessionfinish(session):
    """A pytest-xdist worker tells the controller how many tests it left to colcon."""
    if (out := getattr(session.config, "workeroutput", None)) is not None:
        out["in_colcon"] = session.config.stash.get(IN_COLCON, 0)


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    """On the pytest-xdist controller: each worker collected the same tests."""
    count = getattr(node, "workeroutput", {}).get("in_colcon", 0)
    node.config.stash[IN_COLCON] = max(count, node.config.stash.get(IN_COLCON, 0))


def pytest_terminal_summary(terminalreporter):
    """Where the packages' own tests ran, when not here. And: pytest-rerunfailures names
    a rerun test but not why it failed; without the why, a rare failure cannot be told
    from a machine stall. Each failed attempt, at the end."""
    if in_colcon := terminalreporter.config.stash.get(IN_COLCON, 0):
        terminalreporter.line(
            f"src/*/test: {in_colcon} tests left to `colcon test` "
            "(test/test_colcon.py::test_colcon_test_runs_every_package_tests), not run here"
        )
    reruns = terminalreporter.stats.get("rerun", [])
    if reruns:
        terminalreporter.section("why tests were rerun")
        for report in reruns:
            terminalreporter.line(f"{report.nodeid} ({report.when}):")
            terminalreporter.line(report.longreprtext[-6000:])
