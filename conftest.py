"""Workspace-wide pytest setup: every run gets its own ROS domain, localhost only."""

from theodolite_common.isolation import claim_domain

DOMAIN = claim_domain()


def pytest_report_header(config):
    return f"ROS_DOMAIN_ID={DOMAIN} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"


def pytest_collection_modifyitems(items):
    """Wall-clock tests get two reruns: their assertions are physical (0 V within the
    command timeout, a trajectory within tolerance), but a 2-core machine shared with
    other jobs can stall a node for longer than any fixed bound; a failure that repeats
    three times is real. Lockstep tests (exact) are never rerun."""
    import pytest

    for item in items:
        if item.get_closest_marker("realtime") is not None:
            item.add_marker(pytest.mark.flaky(reruns=2))


def pytest_terminal_summary(terminalreporter):
    """pytest-rerunfailures names a rerun test but not why it failed; without the why, a
    rare failure cannot be told from a machine stall. Each failed attempt, at the end."""
    reruns = terminalreporter.stats.get("rerun", [])
    if reruns:
        terminalreporter.section("why tests were rerun")
        for report in reruns:
            terminalreporter.line(f"{report.nodeid} ({report.when}):")
            terminalreporter.line(report.longreprtext[-6000:])
