"""The few lines every node's ``main()`` shares: init, spin, clean shutdown.

Ctrl-C (SIGINT) and SIGTERM both end the spin, and the process exits 0; the node's
``shutdown()`` hook (if any) runs before the node is destroyed, with the context still
valid, so a controller can still send its 0 V, a recorder can close its bag, and their
log lines reach /rosout. A signal only sets a flag that the spin loop looks at every
``STOP_POLL`` seconds: rclpy's own handlers would shut the context down under the
running callbacks (a 1 kHz timer then fails inside the executor, and every later log
line cannot be published).

Start-up refuses what rclpy would ignore or raise as a traceback, with one line on
stderr and exit status 2: a parameter value the node's schema refuses, a parameter
given for the node that it does not declare (a typo in a params file or ``-p``). A
params file with no entry for the node's name at all gets a warning.

:class:`EventsLoop` is what the 1 kHz loop nodes (plant, controller) spin with:
in realtime rclpy's C++ EventsExecutor takes about half the CPU per sample that
SingleThreadedExecutor takes (which rebuilds its wait set in Python on every wake),
measured in BENCHMARKS.md. Nodes whose callbacks take message info (the recorder's
raw subscriptions) must not use it: rclpy 7.1's EventsExecutor fails on those.
"""

from __future__ import annotations

import gc
import inspect
import os
import signal
import sys
import threading
import time

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from .dds import use_loop_profile
from .jit_start import skip_blas_probe
from .ros_params import params_file_warnings, unknown_overrides
from .scheduling import set_fifo
from .schema import ParameterError

STOP_POLL = 0.1  # s: the longest a spin waits before it looks at the stop flag
#: set by SIGINT/SIGTERM, or by a node that is done (the tuner's exit_when_done)
STOP = threading.Event()


class EventsLoop:
    """The loop nodes' executor: rclpy's EventsExecutor, spun by ``spin_once`` in a
    loop; SingleThreadedExecutor for a node whose timers run on simulated time.

    Both limits were checked with rclpy 7.1 on this project's machines:
    ``EventsExecutor.spin()`` never fires a timer, busy-loops a core and does not
    return on shutdown, while ``spin_once`` does all three right; and its timers do
    not follow /clock from another process (a lockstep episode across processes
    stalls). A node says which kind it is by ``ros_time_timers`` (default: True when
    it is on ``use_sim_time``): the loop nodes keep their timers on the steady clock
    in lockstep, where time comes with the samples, and so keep the cheap executor.
    """

    def __init__(self, context=None):
        self._context = context or rclpy.get_default_context()
        self._executor = None
        self._events = False

    def add_node(self, node):
        if self._executor is None:
            ros_timers = getattr(node, "ros_time_timers", None)
            if ros_timers is None:
                ros_timers = node.get_parameter("use_sim_time").value
            self._events = not ros_timers
            if self._events:
                from rclpy.experimental import EventsExecutor

                self._executor = EventsExecutor(context=self._context)
            else:
                self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(node)

    def spin(self):
        spin_until_stopped(self._executor, self._context)

    def spin_once(self, timeout_sec=None):
        self._executor.spin_once(timeout_sec=timeout_sec)

    def shutdown(self, timeout_sec=None):
        if self._executor is None:
            return True
        return self._executor.shutdown(timeout_sec)


def _warm_logging():
    """rclpy's logger finds each call's source line with ``inspect``, whose first look-up
    maps every loaded module to its file (hundreds of ``realpath`` calls): measured
    160 ms for a node's first log line, a stall in the middle of the 1 kHz loop (the
    controller's first "accepted" line after a parameter change). Done once here, at
    start-up, the later look-ups hit inspect's cache."""
    inspect.getframeinfo(sys._getframe())


_signalled = False  # set by the signal handler, which must not take a lock (below)


def stopped() -> bool:
    return _signalled or STOP.is_set()


def spin_until_stopped(executor, context):
    """Spin until :data:`STOP` is set, a stop signal came, or the context is shut down."""
    while not stopped() and context.ok():
        executor.spin_once(timeout_sec=STOP_POLL)


class _Spin:
    """Adapts any rclpy executor to the stop flag (its own ``spin()`` ignores it)."""

    def __init__(self, executor):
        self._executor = executor

    def add_node(self, node):
        self._executor.add_node(node)

    def spin(self):
        spin_until_stopped(self._executor, self._executor.context)

    def spin_once(self, timeout_sec=None):
        self._executor.spin_once(timeout_sec=timeout_sec)

    def shutdown(self, timeout_sec=None):
        return self._executor.shutdown(timeout_sec)


def _on_signal(_signum, _frame):
    # Not STOP.set(): Event.set takes a lock, and a second signal that arrives while
    # the first handler holds it (Ctrl-C twice, SIGINT then timeout's SIGTERM) runs
    # this handler again inside it and waits on that lock forever. Seen: a node hung
    # after SIGINT + SIGTERM with four nested handler frames in Event.set.
    global _signalled
    _signalled = True


def _startup_error(args, err) -> int:
    prog = os.path.basename(args[0]) if args else "node"
    print(f"{prog}: cannot start: {err}", file=sys.stderr)
    return 2


def run(node_factory, args=None, executor_factory=SingleThreadedExecutor) -> int:
    args = list(args if args is not None else sys.argv)
    global _signalled
    STOP.clear()
    _signalled = False
    use_loop_profile()  # before the first participant, which reads it
    skip_blas_probe()  # before the node's first kernel call: 0.4 s less start-up
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = executor = None
    try:
        try:
            node = node_factory()
        except (ParameterError, ParameterException) as err:
            return _startup_error(args, err)
        unknown = unknown_overrides(node)
        if unknown:
            name = node.get_fully_qualified_name()
            node.destroy_node()
            node = None  # it never ran: nothing for its shutdown hook to do
            return _startup_error(
                args, f"{name} has no parameter {', '.join(map(repr, unknown))} (misspelt?)"
            )
        for line in params_file_warnings(node, args):
            node.get_logger().warning(line)
        started = getattr(node, "started", None)
        if started is not None:
            node.get_logger().info(started())
        # a node's thread_priority (theodolite_common.scheduling): before the executor,
        # whose threads then inherit it
        refused = set_fifo(getattr(node, "thread_priority", 0))
        if refused:
            node.get_logger().warning(refused)
        _warm_logging()
        # what start-up allocated (imports, numba, the node) lives as long as the
        # process: kept out of the cyclic collector, a full collection costs ~2 us
        # instead of ~20 ms, which is a 1 kHz node's whole feedback_timeout
        gc.collect()
        gc.freeze()
        executor = executor_factory()
        if not isinstance(executor, EventsLoop):
            executor = _Spin(executor)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # the context shut down by someone else between two waits makes rclpy raise an
        # RCLError from the next one: that is a normal stop, anything else is not
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            hook = getattr(node, "shutdown", None)
            if hook is not None:
                _run_hook(hook, executor if getattr(node, "SHUTDOWN_SPINS", False) else None)
        if executor is not None:
            executor.shutdown(timeout_sec=5.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return getattr(node, "exit_status", 0)


def _run_hook(hook, executor, timeout: float = 30.0):
    """Run a node's shutdown hook; with ``executor``, spun meanwhile (a hook that calls
    services, such as the tuner's restore, needs its responses to be taken). Not for
    the loop nodes: their callbacks would send commands after the hook's 0 V."""
    if executor is None:
        hook()
        return
    done = threading.Event()
    failure = []

    def call():
        try:
            hook()
        except BaseException as err:  # raised again in this thread
            failure.append(err)
        finally:
            done.set()

    threading.Thread(target=call, name="shutdown-hook", daemon=True).start()
    deadline = time.monotonic() + timeout
    while not done.is_set() and time.monotonic() < deadline and rclpy.ok():
        executor.spin_once(timeout_sec=STOP_POLL)
    done.wait(max(0.0, deadline - time.monotonic()))
    if failure:
        raise failure[0]
