"""Fixtures shared by the integration tests (ROS isolation itself is in ../conftest.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

import procutil  # noqa: E402


class Graph:
    """A probe node that looks at the ROS graph of this test run's domain."""

    def __init__(self):
        import rclpy

        self._context = rclpy.Context()
        rclpy.init(context=self._context)
        self.node = rclpy.create_node("graph_probe", context=self._context)

    def node_names(self) -> set[str]:
        return set(self.node.get_node_names())

    def wait_for_node(self, name: str, timeout: float) -> bool:
        return procutil.wait_until(lambda: name in self.node_names(), timeout, period=0.2)

    stop = staticmethod(procutil.stop)

    def close(self):
        import rclpy

        self.node.destroy_node()
        rclpy.shutdown(context=self._context)
        self._context.destroy()  # the DDS participant too (rosutil.ros_context says why)


@pytest.fixture
def ros_graph():
    graph = Graph()
    try:
        yield graph
    finally:
        graph.close()


@pytest.fixture
def processes():
    """Processes a test starts through this are stopped even if the test fails."""
    with procutil.ProcessGroup() as group:
        yield group
