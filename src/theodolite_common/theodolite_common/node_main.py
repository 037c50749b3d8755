"""The few lines every node's ``main()`` shares: init, spin, clean shutdown.

Ctrl-C (SIGINT) and SIGTERM both end the spin; the node's ``shutdown()`` hook (if
any) runs before the node is destroyed, so a plant can apply 0 V and a recorder can
close its bag.

:class:`EventsLoop` is what the 1 kHz loop nodes (plant, controller) spin with:
in realtime rclpy's C++ EventsExecutor takes about half the CPU per sample that
SingleThreadedExecutor takes (which rebuilds its wait set in Python on every wake),
measured in BENCHMARKS.md. Nodes whose callbacks take message info (the recorder's
raw subscriptions) must not use it: rclpy 7.1's EventsExecutor fails on those.
"""

from __future__ import annotations

import gc
import inspect
import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions


class EventsLoop:
    """The loop nodes' executor: rclpy's EventsExecutor on the wall clock, spun by
    ``spin_once`` in a loop; SingleThreadedExecutor for a node on ``use_sim_time``.

    Both limits were checked with rclpy 7.1 on this project's machines:
    ``EventsExecutor.spin()`` never fires a timer, busy-loops a core and does not
    return on shutdown, while ``spin_once`` does all three right; and its timers do
    not follow /clock from another process (a lockstep episode across processes
    stalls), so a node on simulated time keeps the executor that does.
    """

    def __init__(self, context=None):
        self._context = context or rclpy.get_default_context()
        self._executor = None
        self._events = False

    def add_node(self, node):
        if self._executor is None:
            self._events = not node.get_parameter("use_sim_time").value
            if self._events:
                from rclpy.experimental import EventsExecutor

                self._executor = EventsExecutor(context=self._context)
            else:
                self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(node)

    def spin(self):
        if not self._events:
            self._executor.spin()
            return
        while self._context.ok():
            # the timeout bounds how long a shutdown takes to be seen
            self._executor.spin_once(timeout_sec=0.1)

    def spin_once(self, timeout_sec=None):
        self._executor.spin_once(timeout_sec=timeout_sec)

    def shutdown(self, timeout_sec=None):
        return self._executor.shutdown(timeout_sec)


def _warm_logging():
    """rclpy's logger finds each call's source line with ``inspect``, whose first look-up
    maps every loaded module to its file (hundreds of ``realpath`` calls): measured
    160 ms for a node's first log line, a stall in the middle of the 1 kHz loop (the
    controller's first "accepted" line after a parameter change). Done once here, at
    start-up, the later look-ups hit inspect's cache."""
    inspect.getframeinfo(sys._getframe())


def run(node_factory, args=None, executor_factory=SingleThreadedExecutor) -> int:
    # rclpy's own handlers (SIGINT and SIGTERM) shut the context down and wake a
    # blocked wait; a Python-level handler would only run once the wait returns, which
    # on use_sim_time without /clock is never
    rclpy.init(
        args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.ALL
    )
    node = None
    try:
        node = node_factory()
        _warm_logging()
        # what start-up allocated (imports, numba, the node) lives as long as the
        # process: kept out of the cyclic collector, a full collection costs ~2 us
        # instead of ~20 ms, which is a 1 kHz node's whole feedback_timeout
        gc.collect()
        gc.freeze()
        executor = executor_factory()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # a signal can shut the context down between two waits; rclpy then raises
        # an RCLError from the next one: that is a normal stop, anything else is not
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            hook = getattr(node, "shutdown", None)
            if hook is not None:
                hook()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
