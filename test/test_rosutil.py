"""The test helpers do what their docstrings promise: a Spinner destroys the nodes it
spun (rclpy's Executor.shutdown forgets them, so a Spinner that asked the executor
afterwards destroyed none), keeps them when told to, and hands a callback's exception
to the test."""

from __future__ import annotations

import pytest
import rosutil
from rclpy.node import Node


@pytest.fixture
def ctx():
    with rosutil.ros_context() as context:
        yield context


def _alive(node: Node) -> bool:
    return len(list(node.publishers)) > 0  # destroy_node() destroys every publisher


def test_spinner_destroys_the_nodes_it_spun_when_stopped(ctx):
    nodes = [rosutil.Probe("probe_a", ctx), rosutil.Probe("probe_b", ctx)]
    assert all(_alive(node) for node in nodes)
    with rosutil.Spinner(rosutil.executor(ctx, *nodes)):
        pass
    assert not any(_alive(node) for node in nodes)


def test_spinner_keeps_the_nodes_when_told_to(ctx):
    node = rosutil.Probe("probe_kept", ctx)
    with rosutil.Spinner(rosutil.executor(ctx, node), destroy_nodes=False):
        pass
    assert _alive(node)
    node.destroy_node()


def test_spinner_raises_a_callbacks_exception_on_stop_and_still_destroys(ctx):
    node = rosutil.Probe("probe_raising", ctx)

    def fail():
        raise ValueError("from the callback")

    node.create_timer(0.001, fail)
    spinner = rosutil.Spinner(rosutil.executor(ctx, node)).start()
    assert rosutil.wait_for(lambda: spinner.error is not None, timeout=10)
    with pytest.raises(ValueError, match="from the callback"):
        spinner.stop()
    assert not _alive(node)
