"""Helpers for launch-free tests that run real rclpy nodes in the test process.

Import it from a test in this folder as ``import rosutil`` (test/conftest.py puts the
folder on sys.path). The ROS domain of the run is set by ../conftest.py.

Typical use::

    @pytest.fixture
    def ctx():
        with rosutil.ros_context() as context:
            yield context

    def test_something(ctx):
        node = PlantNode(context=ctx)
        probe = rosutil.Probe("probe", ctx)
        log = probe.log(JointState, "encoder", qos.LOOP)
        with rosutil.Spinner(rosutil.executor(ctx, node, probe)):
            assert rosutil.wait_for(lambda: len(log) >= 10, timeout=10)
        # leaving the block stops the spin thread and destroys both nodes

Nothing here sleeps for a fixed time to let things happen: wait for a condition with
a timeout, and prefer lockstep (exact) over wall-clock assertions.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from theodolite_common import diagnostics
from theodolite_common.processes import wait_until as wait_for


@contextmanager
def ros_context(args: list[str] | None = None) -> Iterator[Context]:
    """A fresh rclpy Context, initialised, and shut down on exit (also when the test
    fails). Destroy its nodes first: :class:`Spinner` does so for the nodes it spins."""
    context = Context()
    rclpy.init(args=args, context=context)
    try:
        yield context
    finally:
        context.try_shutdown()
        # shutdown alone leaves the DDS participant alive until the Context is garbage
        # collected; destroyed here, so that nothing of one test lingers into the next
        context.destroy()


def executor(context: Context, *nodes: Node, kind: type[Executor] = SingleThreadedExecutor):
    """An executor of ``kind`` on ``context`` with ``nodes`` added."""
    ex = kind(context=context)
    for node in nodes:
        ex.add_node(node)
    return ex


class Spinner:
    """Spins ``executor`` in a background thread until :meth:`stop` (or the end of a
    ``with`` block), then destroys its nodes (unless ``destroy_nodes=False``).

    An exception raised in a callback ends the spin and is raised again by ``stop()``,
    so a broken callback fails the test instead of hanging it; ``error`` shows it early.

    It spins by ``spin_once`` until a flag is set, and joins the thread before it shuts
    the executor down: rclpy 7.1.6's Executor.shutdown() does not wait for the callback
    in progress (it sets ``_is_shutdown`` and then tests ``if not self._is_shutdown``)
    and destroys the guard condition that callback still triggers, so a plain
    ``spin()`` thread now and then dies with InvalidHandle at the end of a test.
    """

    def __init__(self, executor: Executor, destroy_nodes: bool = True):
        self.executor = executor
        self.destroy_nodes = destroy_nodes
        self.error: BaseException | None = None
        self._halt = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="rosutil-spinner", daemon=True)

    def _spin(self):
        try:
            while not self._halt.is_set():
                self.executor.spin_once(timeout_sec=0.02)
        except BaseException as err:  # handed to the test thread by stop()
            self.error = err

    def start(self) -> Spinner:
        """Start spinning (a no-op if already started, so a started Spinner can enter
        a ``with`` block that stops it)."""
        if not self._thread.is_alive() and self._thread.ident is None:
            self._thread.start()
        return self

    def stop(self, timeout: float = 10.0):
        self._halt.set()
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise RuntimeError("executor did not stop spinning")
        nodes = self.executor.get_nodes()  # before shutdown(), which forgets them
        self.executor.shutdown(timeout_sec=timeout)  # safe now: nothing spins
        if self.destroy_nodes:
            for node in nodes:
                node.destroy_node()
        if self.error is not None:
            raise self.error

    def __enter__(self) -> Spinner:
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def result(future, timeout: float):
    """The result of an rclpy future that a spinning executor completes; TimeoutError
    if it does not within ``timeout`` s."""
    if not wait_for(future.done, timeout):
        raise TimeoutError(f"no result within {timeout} s")
    return future.result()


class MessageLog:
    """Every message received on one topic, with its wall receive time (time.monotonic).

    The lists grow in the executor thread; read them from the test thread (appends are
    atomic), or take a snapshot with ``list(log.messages)``.
    """

    def __init__(self, node: Node, msg_type, topic: str, qos):
        self.messages: list = []
        self.times: list[float] = []
        self.subscription = node.create_subscription(msg_type, topic, self._on_msg, qos)

    def _on_msg(self, msg):
        self.times.append(time.monotonic())
        self.messages.append(msg)

    def __len__(self) -> int:
        return len(self.messages)

    @property
    def last(self):
        return self.messages[-1] if self.messages else None

    def clear(self):
        self.messages.clear()
        self.times.clear()


class Row:
    """One sample of a diagnostic topic: ``data`` is the row, ``fields`` its names."""

    __slots__ = ("data", "fields")

    def __init__(self, data: tuple, fields: tuple[str, ...]):
        self.data, self.fields = data, fields


class RowLog(MessageLog):
    """Every row of a diagnostic topic (plant_truth, controller_state), one entry per
    sample whichever way the node batched them (theodolite_common.diagnostics).

    With ``field``, an entry's ``data`` is that field's value instead of the row, so a
    column reads like a Float64 topic (e.g. plant_truth's ``u_applied``)."""

    def __init__(self, node: Node, topic: str, qos, field: str | None = None):
        self.field = field
        super().__init__(node, Float64MultiArray, topic, qos)

    def _on_msg(self, msg):
        fields, table = diagnostics.rows(msg)
        now = time.monotonic()
        i = fields.index(self.field) if self.field is not None else None
        for row in table.tolist():
            self.times.append(now)
            self.messages.append(Row(tuple(row) if i is None else row[i], fields))


class Probe(Node):
    """A test node: records topics, calls services, gets and sets remote parameters.

    Its service calls block the calling (test) thread, so the probe must be spun by a
    :class:`Spinner` meanwhile.
    """

    def __init__(self, name: str, context: Context, **kwargs):
        super().__init__(name, context=context, **kwargs)
        self._probe_clients: dict = {}

    def log(self, msg_type, topic: str, qos) -> MessageLog:
        return MessageLog(self, msg_type, topic, qos)

    def rows(self, topic: str, qos, field: str | None = None) -> RowLog:
        return RowLog(self, topic, qos, field)

    def call(self, srv_type, name: str, request=None, timeout: float = 30.0):
        """Call service ``name`` and return its response."""
        # clients live as long as the probe: destroying one while the executor thread
        # waits on it is a race in rclpy (InvalidHandle in the spin thread)
        client = self._probe_clients.get((srv_type, name))
        if client is None:
            client = self._probe_clients[srv_type, name] = self.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            known = sorted(n for n, _ in self.get_service_names_and_types())
            raise TimeoutError(f"service {name} not available within {timeout} s; {known}")
        # a request sent just after discovery (or to a server the graph still lists
        # after it stopped) can be lost before the server's reader has matched; asking
        # again is the known remedy (pso_tuner.live does the same)
        request = request if request is not None else srv_type.Request()
        for _ in range(3):
            future = client.call_async(request)
            if wait_for(future.done, timeout / 3):
                return future.result()
            client.remove_pending_request(future)
        raise TimeoutError(f"no answer from {name} within {timeout} s (asked 3 times)")

    def set_parameters(self, node_name: str, values: dict, timeout: float = 30.0) -> list:
        """Set parameters of ``node_name`` in one ``set_parameters`` request; one
        SetParametersResult (``.successful``, ``.reason``) per parameter, in order."""
        request = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        )
        return self.call(SetParameters, f"{node_name}/set_parameters", request, timeout).results

    def get_parameters(self, node_name: str, names: list[str], timeout: float = 30.0) -> dict:
        """Current values of ``names`` on ``node_name``, as Python values."""
        request = GetParameters.Request(names=names)
        values = self.call(GetParameters, f"{node_name}/get_parameters", request, timeout).values
        return {
            name: Parameter.from_parameter_msg(ParameterMsg(name=name, value=value)).value
            for name, value in zip(names, values, strict=True)
        }


def tune_online(
    context: Context, bag, *, particles: int, seed: int, timeout: float = 240.0, **more
):
    """The live graph in one executor on ``context``: plant (lockstep), controller and a
    tuner running an online PSO of 2 iterations x ``particles`` episodes of 0.5 s on
    S4, recorded to ``bag`` (``more``: other tuner parameters, e.g. mode offline).
    Returns the tuner once it has its result and has closed the bag (its shutdown
    hook, as on Ctrl-C); TimeoutError if it has none in time."""
    from adrc_controller.controller_node import ControllerNode
    from pso_tuner.tuner_node import Tuner
    from theodolite_plant.plant_node import PlantNode

    sim = Parameter("use_sim_time", value=True)
    plant = PlantNode(
        context=context, parameter_overrides=[sim, Parameter("clock_mode", value="lockstep")]
    )
    controller = ControllerNode(context=context, parameter_overrides=[sim])
    settings = {
        "mode": "online",
        "iterations": 2,
        "particles": particles,
        "episode_duration": 0.5,
        "bag": str(bag),
        "seed": seed,
        **more,
    }
    tuner = Tuner(
        context=context,
        parameter_overrides=[sim, *(Parameter(k, value=v) for k, v in settings.items())],
    )
    with Spinner(executor(context, plant, controller, tuner)):
        if not wait_for(lambda: tuner.result is not None, timeout, period=0.05):
            raise TimeoutError(f"the tuner has no result within {timeout:g} s")
        tuner.shutdown()
    return tuner


class Graph:
    """A probe node that looks at the ROS graph of this test's domain (or ``domain_id``)."""

    def __init__(self, domain_id: int | None = None):
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=domain_id)  # None: ROS_DOMAIN_ID
        self.node = rclpy.create_node("graph_probe", context=self._context)

    def node_names(self) -> set[str]:
        return set(self.node.get_node_names())

    def wait_for_node(self, name: str, timeout: float) -> bool:
        return wait_for(lambda: name in self.node_names(), timeout, period=0.2)

    @staticmethod
    def stop(proc, *args, **kw):
        return proc.stop(*args, **kw)

    def close(self):
        self.node.destroy_node()
        rclpy.shutdown(context=self._context)
        self._context.destroy()  # the DDS participant too (ros_context says why)
