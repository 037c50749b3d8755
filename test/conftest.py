"""Fixtures shared by the integration tests. ../conftest.py gives the run a ROS domain
of its own; here every test gets one of its own on top (``own_ros_domain``)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from theodolite_common import isolation
from theodolite_common.processes import Processes

sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture(autouse=True)
def own_ros_domain(monkeypatch):
    """Each test in a ROS domain of its own, claimed (and locked) as the run's is and
    given back when the test ends, after its processes and contexts are gone.

    What one test leaves in its domain stays there: the participants of processes it
    SIGKILLed stay in the graph until their DDS lease runs out (and their shared-memory
    ports in /dev/shm), a participant of this process lives until it is destroyed. In
    the run's one domain a later test saw those stale nodes, and a realtime loop of
    processes then lost up to half its samples; no test can meet another's now, in
    whatever order they run."""
    scratch: dict = {}
    domain = isolation.claim_domain(scratch)  # not one an earlier test of this run had
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, scratch[key])
    monkeypatch.delenv("ROS_STATIC_PEERS", raising=False)
    try:
        yield domain
    finally:
        isolation.release_domain(domain)


@pytest.fixture
def ros_graph():
    from rosutil import Graph  # rclpy: not imported by runs that start no node

    graph = Graph()
    try:
        yield graph
    finally:
        graph.close()


@pytest.fixture
def processes():
    """Processes a test starts through this are stopped even if the test fails."""
    with Processes() as group:
        yield group
