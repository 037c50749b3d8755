"""Random parameter sets thrown at the real plant and controller nodes (hypothesis).

Both nodes run in one executor in this process, the plant in realtime, the
controller closing the loop on its encoder, so both keep publishing at 1 kHz while
their parameters change. Every change goes through the nodes' real parameter
services (``set_parameters``: one or several parameters, each taken on its own;
``set_parameters_atomically``: all or nothing), from a probe node.

The oracle is built from the pure configuration libraries, not from the nodes:
``adrc_controller.config.SCHEMA`` + ``ControllerConfig`` and
``theodolite_plant.config.SCHEMA`` + ``PlantConfig`` (with the plant node's own four
settings, ``plant_node.NODE_SCHEMA``). A change is valid if the merged set passes the
schema and builds the config; on top of that the ROS parameter layer, derived from
the same ParamSpecs, refuses

* read-only parameters (``ParamSpec.read_only``) and undeclared names,
* a value whose ROS type is not the spec's for integer, string and boolean specs (they
  are statically typed; float specs are dynamically typed and left to the schema, so
  ``kp: 25`` is accepted). So ``ntsm_p: 5.0`` is refused although
  ``ControllerConfig(ntsm_p=5.0)`` is accepted,
* a double beyond +-1e300 for a float spec with a bound: FloatingPointRange needs
  finite bounds, and ros_params uses +-1e300 for the open side.

For every request: each result agrees with the oracle, a refusal carries a reason,
the values read back through ``get_parameters`` are the oracle's (old values kept on
refusal), the configuration in force in the node becomes the oracle's, and both nodes
keep publishing. Each example starts from the defaults. A node callback that raises
stops the executor: that example fails (NodeCrashed, with the exception) and the next
one gets fresh nodes, so that hypothesis shrinks to the set that did it.

That whatever the libraries accept (and so the nodes accept) the loop can run needs
no ROS: test_accepted_configs_run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest
import rosutil
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from adrc_controller import config as controller_config
from adrc_controller.config import ControllerConfig
from adrc_controller.controller_node import ControllerNode
from theodolite_common import qos
from theodolite_common.schema import ParameterError, ParamSpec, Schema
from theodolite_plant import config as plant_config
from theodolite_plant.config import PlantConfig
from theodolite_plant.plant_node import NODE_SCHEMA, PlantNode

ROS_FLOAT_LIMIT = 1e300  # the FloatingPointRange bound standing for "unbounded"
UNKNOWN = "no_such_parameter"
WAIT = 10.0  # s: generous for service calls and 1 kHz traffic on a loaded 2-core machine

# a minute of CPU on the 2-core machine (hypothesis on live parameter services): not --quick
pytestmark = [pytest.mark.timeout(240), pytest.mark.slow]

HYPOTHESIS = settings(
    max_examples=40,
    deadline=None,
    database=None,  # no .hypothesis folder in the workspace
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


# --- the oracle: the libraries, plus the ROS parameter layer derived from the specs ------


@dataclass(frozen=True)
class Target:
    """One node under test, described by its library."""

    node_name: str
    schema: Schema  # every parameter the node declares from a schema
    build: object  # full value dict -> config object (raises to refuse)

    @property
    def specs(self) -> dict[str, ParamSpec]:
        return self.schema.specs

    def ros_refusal(self, name: str, value) -> str | None:
        spec = self.specs.get(name)
        if spec is None:
            return "not declared"
        if spec.read_only:
            return "read-only"
        if spec.kind is float:
            if isinstance(value, float) and (spec.lo is not None or spec.hi is not None):
                if abs(value) > ROS_FLOAT_LIMIT:  # (NaN compares false: the schema's)
                    return "beyond the finite range bound"
            return None
        if type(value) is not spec.kind:
            return f"ROS type is not {spec.kind.__name__}"
        return None

    def check(self, current: dict, changes: dict) -> tuple[dict | None, str]:
        """(new values, "") if ``changes`` applied to ``current`` as one set is valid,
        else (None, why)."""
        for name, value in changes.items():
            why = self.ros_refusal(name, value)
            if why is not None:
                return None, f"{name}: {why}"
        try:
            values = self.schema.merged(current, changes)
            self.build(values)
        except (ParameterError, ValueError, TypeError) as err:
            return None, str(err)
        return values, ""

    def defaults(self) -> dict:
        return self.schema.defaults()


def _build_plant(values: dict):
    PlantConfig.from_values({k: v for k, v in values.items() if k in plant_config.SCHEMA})
    NODE_SCHEMA.check({k: v for k, v in values.items() if k in NODE_SCHEMA})


CONTROLLER = Target("/controller", controller_config.SCHEMA, ControllerConfig.from_values)
PLANT = Target("/plant", Schema([*plant_config.SCHEMA, *NODE_SCHEMA]), _build_plant)


# --- strategies -------------------------------------------------------------------------

ASCII = st.characters(min_codepoint=32, max_codepoint=126)
WRONG_TYPES = st.one_of(
    st.text(ASCII, max_size=6),
    st.booleans(),
    st.none(),  # PARAMETER_NOT_SET: would undeclare the parameter
    st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=1, max_size=3),
    st.lists(st.integers(-3, 3), min_size=1, max_size=3),
    st.lists(st.text(ASCII, max_size=3), min_size=1, max_size=2),
)
SPECIAL_FLOATS = st.sampled_from(
    [math.nan, -math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e308, -1e308,
     1.7976931348623157e308, 1e300, 1e301, 5e-324, 1e-300, -1e-300]
)  # fmt: skip
INT64 = st.integers(-(2**63), 2**63 - 1)


def _float_values(spec: ParamSpec):
    lo = spec.lo if spec.lo is not None else -1e3
    hi = spec.hi if spec.hi is not None else max(10.0, 100.0 * abs(float(spec.default)))
    in_range = st.floats(min_value=lo, max_value=hi, allow_nan=False)
    edges = [v for v in (spec.lo, spec.hi) if v is not None]
    return st.one_of(
        in_range,
        in_range,
        st.just(float(spec.default)),
        st.sampled_from(edges or [0.0]),
        SPECIAL_FLOATS,
        st.floats(),  # anything, NaN and inf included
        st.integers(-5, 100),  # ints are fine for a float (dynamic typing)
        INT64,
        WRONG_TYPES,
    )


def _int_values(spec: ParamSpec):
    lo = int(spec.lo) if spec.lo is not None else -100
    hi = int(spec.hi) if spec.hi is not None else 100
    near = st.integers(lo - 2, min(hi, lo + 200) + 2)
    if spec.name in ("ntsm_p", "ntsm_q"):
        near = st.integers(-1, 15)  # odd and even, q < p < 2q and not
    return st.one_of(
        near,
        near,
        st.sampled_from([lo - 1, lo, hi, hi + 1, int(spec.default)]),
        INT64,
        st.sampled_from([float(spec.default), 5.0, 5.5, math.nan, math.inf]),
        WRONG_TYPES,
    )


def _str_values(spec: ParamSpec):
    choices = st.sampled_from(spec.choices or (spec.default,))
    return st.one_of(choices, choices, st.text(ASCII, max_size=8), INT64, st.floats(), WRONG_TYPES)


def _bool_values(spec: ParamSpec):
    return st.one_of(st.booleans(), st.booleans(), st.sampled_from([0, 1, "true", 1.0]))


def values_for(target: Target, name: str):
    spec = target.specs.get(name)
    if spec is None:
        return st.one_of(st.floats(), st.text(ASCII, max_size=4))
    return {float: _float_values, int: _int_values, str: _str_values, bool: _bool_values}[
        spec.kind
    ](spec)


def changes(target: Target, min_size: int, max_size: int):
    """A list of distinct (name, value) pairs: names of the schema (read-only ones too)
    and now and then an undeclared one."""
    names = st.sampled_from([*target.specs, UNKNOWN])
    pair = names.flatmap(lambda n: st.tuples(st.just(n), values_for(target, n)))
    return st.lists(pair, min_size=min_size, max_size=max_size, unique_by=lambda p: p[0])


# --- the nodes --------------------------------------------------------------------------


class Counter:
    """Counts the messages of one topic (no log: 1 kHz for minutes)."""

    def __init__(self, node, msg_type, topic):
        self.count = 0
        self.last = None
        node.create_subscription(msg_type, topic, self._on_msg, qos.LOOP)

    def _on_msg(self, msg):
        self.last = msg
        self.count += 1


class NodeCrashed(AssertionError):
    pass


class Probe(rosutil.Probe):
    """rosutil.Probe whose service calls give up at once when the executor died (a node
    callback raised), instead of waiting out their timeout."""

    spinner: rosutil.Spinner | None = None

    def call(self, srv_type, name: str, request=None, timeout: float = WAIT):
        client = self._probe_clients.get((srv_type, name))
        if client is None:
            client = self._probe_clients[srv_type, name] = self.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            self._check_spinner(name)
            raise TimeoutError(f"service {name} not available within {timeout} s")
        future = client.call_async(request if request is not None else srv_type.Request())
        rosutil.wait_for(lambda: future.done() or self.spinner.error is not None, timeout)
        self._check_spinner(name)
        if not future.done():
            raise TimeoutError(f"no answer from {name} within {timeout} s")
        return future.result()

    def _check_spinner(self, name):
        if self.spinner is not None and self.spinner.error is not None:
            err = self.spinner.error
            raise NodeCrashed(f"a node crashed (seen calling {name}): {err!r}") from err


class Rig:
    """Plant + controller + probe in one executor. A node whose callback raised (the
    executor stops with the exception) fails the example that did it, and the next
    example gets fresh nodes, so that hypothesis can shrink to the culprit."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.crashes: list[str] = []
        self.stats = {"accepted": 0, "refused": 0}
        self._start()

    def _start(self):
        ctx = self.ctx
        self.plant = PlantNode(context=ctx)
        self.controller = ControllerNode(context=ctx)
        self.probe = Probe("param_probe", ctx)
        self.encoder = Counter(self.probe, JointState, "encoder")
        self.voltage = Counter(self.probe, Float64, "motor_voltage")
        self.spinner = rosutil.Spinner(
            rosutil.executor(ctx, self.plant, self.controller, self.probe)
        )
        # what the oracle says each node holds now
        self.current = {CONTROLLER: CONTROLLER.defaults(), PLANT: PLANT.defaults()}
        self.probe.spinner = self.spinner
        self.spinner.start()
        self.check_alive()

    def stop(self):
        try:
            self.spinner.stop()
        except Exception as err:  # noqa: BLE001 (a callback's exception: already reported)
            self.crashes.append(repr(err))

    def ensure_running(self):
        if self.spinner.error is not None:
            self.stop()
            self._start()

    # the request kinds

    def set_each(self, target: Target, pairs) -> list:
        """One set_parameters request; each parameter is taken (or not) on its own."""
        return self.probe.set_parameters(target.node_name, dict(pairs), timeout=WAIT)

    def set_atomically(self, target: Target, pairs):
        request = SetParametersAtomically.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in pairs]
        )
        name = f"{target.node_name}/set_parameters_atomically"
        return self.probe.call(SetParametersAtomically, name, request, timeout=WAIT).result

    def restore(self, target: Target):
        """Fresh nodes if the last example crashed one; back to the defaults (one atomic
        set) if it changed anything."""
        self.ensure_running()
        defaults = target.defaults()
        if self.current[target] != defaults:
            writable = [(k, v) for k, v in defaults.items() if not target.specs[k].read_only]
            res = self.set_atomically(target, writable)
            assert res.successful, res.reason
            self.current[target] = defaults
            if target is PLANT:  # a wild (valid) plant may have run off: start at rest
                assert self.probe.call(Trigger, "/plant/reset", timeout=WAIT).success

    # the checks after every request

    def check_state(self, target: Target, what):
        expected = self.current[target]
        got = self.probe.get_parameters(target.node_name, list(expected), timeout=WAIT)
        for name, value in got.items():
            # a float parameter set as an integer keeps its ROS integer value; the node
            # runs with float(value) (which the oracle holds): 2**53 + 1 reads back as is
            if target.specs[name].kind is float and type(value) is int:
                got[name] = float(value)
        assert got == expected, {k: (got[k], v) for k, v in expected.items() if got[k] != v}
        if target is CONTROLLER:
            config = ControllerConfig.from_values(expected)
            in_force = lambda: self.controller.config == config  # noqa: E731
        else:
            physics = {k: v for k, v in expected.items() if k in plant_config.SCHEMA}
            config = PlantConfig.from_values(physics)
            in_force = lambda: self.plant.plant.config == config  # noqa: E731
        assert rosutil.wait_for(lambda: in_force() or self.spinner.error, WAIT)
        self.check_alive(what)
        assert in_force(), "the accepted configuration is not in force"

    def check_alive(self, what=None):
        enc, cmd = self.encoder.count, self.voltage.count
        publishing = rosutil.wait_for(
            lambda: (
                self.spinner.error is not None
                or (self.encoder.count > enc + 5 and self.voltage.count > cmd + 5)
            ),
            WAIT,
        )
        error = self.spinner.error
        if error is not None:
            raise NodeCrashed(f"a node crashed after {what!r}: {error!r}") from error
        assert publishing, f"a node stopped publishing after {what!r}"


@pytest.fixture(scope="module")
def rig():
    with rosutil.ros_context() as ctx:
        rig = Rig(ctx)
        try:
            yield rig
        finally:
            rig.stop()
            print(f"parameter requests: {rig.stats}; node crashes: {rig.crashes}")


# --- the properties -----------------------------------------------------------------------


def _judge(rig: Rig, target: Target, change: dict, res, what: str):
    """The node's answer to one request must be the library's verdict on ``change``
    against the values left by the requests before it; a refusal names its reason."""
    new, why = target.check(rig.current[target], change)
    ok = new is not None
    assert res.successful == ok, (
        f"{target.node_name} {what}: node says {res.successful} "
        f"({res.reason!r}), library says {ok} ({why})"
    )
    if ok:
        rig.current[target] = new
        rig.stats["accepted"] += 1
    else:
        assert res.reason.strip(), f"{what} refused without a reason"
        rig.stats["refused"] += 1


def _single(rig: Rig, target: Target, pairs):
    """Parameters sent in one set_parameters request, one result each, in order: each
    taken or refused on its own."""
    rig.restore(target)
    results = rig.set_each(target, pairs)
    assert len(results) == len(pairs)
    for (name, value), res in zip(pairs, results, strict=True):
        _judge(rig, target, {name: value}, res, f"{name}={value!r}")
    rig.check_state(target, pairs)


def _atomic(rig: Rig, target: Target, pairs):
    rig.restore(target)
    _judge(rig, target, dict(pairs), rig.set_atomically(target, pairs), repr(pairs))
    rig.check_state(target, pairs)


NAN, INF = math.nan, math.inf


@HYPOTHESIS
@given(pairs=changes(CONTROLLER, 1, 1))
@example(pairs=[("r", NAN)])
@example(pairs=[("beta1", INF)])
@example(pairs=[("b0", -1.0)])
@example(pairs=[("h0", 0.0)])
@example(pairs=[("kp", "fast")])
@example(pairs=[("kp", 25)])  # an integer for a float: accepted
@example(pairs=[("ntsm_p", 6)])  # even p
@example(pairs=[("ntsm_q", 4)])  # even q
@example(pairs=[("ntsm_p", 3)])  # q >= p
@example(pairs=[("ntsm_p", 5.0)])  # a double for an integer
@example(pairs=[("voltage_limit", 1e308)])
@example(pairs=[("reference_target", 1e308)])  # unbounded: accepted
@example(pairs=[("reference_mode", "ramp")])  # with reference_rate 0: refused
@example(pairs=[("sample_time", 0.002)])  # read-only
@example(pairs=[("law", 1)])
@example(pairs=[(UNKNOWN, 1.0)])
@example(pairs=[("h0", 1e-200)])  # valid, but fhan's d = r*h0^2 underflows to 0
@example(pairs=[("omega_c", 1e200)])  # valid, but kp = omega_c^2 overflows
def test_controller_single_parameters(rig, pairs):
    _single(rig, CONTROLLER, pairs)


@HYPOTHESIS
@given(pairs=changes(CONTROLLER, 2, 5))
@example(pairs=[("ntsm_p", 7), ("ntsm_q", 5), ("law", "ntsm")])
def test_controller_several_parameters_in_one_request(rig, pairs):
    _single(rig, CONTROLLER, pairs)


@HYPOTHESIS
@given(pairs=changes(CONTROLLER, 1, 6))
@example(pairs=[("ntsm_p", 7), ("ntsm_q", 5)])  # valid only together
@example(pairs=[("ntsm_p", 9), ("ntsm_q", 3)])  # p >= 2q
@example(pairs=[("ntsm_p", 5), ("ntsm_q", 5)])  # q >= p
@example(pairs=[("reference_mode", "ramp"), ("reference_rate", 0.5)])
@example(pairs=[("kp", 30.0), ("kd", NAN)])  # one bad value spoils the set
@example(pairs=[("kp", 30.0), ("sample_time", 0.001)])
def test_controller_atomic_sets(rig, pairs):
    _atomic(rig, CONTROLLER, pairs)


@HYPOTHESIS
@given(pairs=changes(PLANT, 1, 1))
@example(pairs=[("J", NAN)])
@example(pairs=[("ra", INF)])
@example(pairs=[("kv", -1.0)])
@example(pairs=[("J", 0.0)])
@example(pairs=[("U0", "high")])
@example(pairs=[("fc", 3.0)])  # fs 2.6 < fc
@example(pairs=[("substeps", 0)])
@example(pairs=[("substeps", 16.0)])  # a double for an integer
@example(pairs=[("encoder_cpr", 2**41)])
@example(pairs=[("load_torque", 1e308)])  # unbounded: accepted
@example(pairs=[("U0", 1e308)])
@example(pairs=[("command_timeout", 0.0)])
@example(pairs=[("clock_mode", "lockstep")])  # read-only
@example(pairs=[("publish_truth", 1)])
@example(pairs=[("friction", "slide")])
@example(pairs=[("ra", 5e-324)])  # valid, but ra*J underflows to 0 in PlantConfig.a
def test_plant_single_parameters(rig, pairs):
    _single(rig, PLANT, pairs)


@HYPOTHESIS
@given(pairs=changes(PLANT, 2, 5))
@example(pairs=[("fs", 3.5), ("fc", 3.0)])  # in this order each step is valid
@example(pairs=[("fc", 3.0), ("fs", 3.5)])  # in this one the first is refused
def test_plant_several_parameters_in_one_request(rig, pairs):
    _single(rig, PLANT, pairs)


@HYPOTHESIS
@given(pairs=changes(PLANT, 1, 6))
@example(pairs=[("fc", 3.0), ("fs", 3.5)])  # valid together
@example(pairs=[("fc", 3.0), ("fs", 2.9)])
@example(pairs=[("J", 0.5), ("ra", -2.0)])
@example(pairs=[("J", 0.5), ("clock_mode", "realtime")])
def test_plant_atomic_sets(rig, pairs):
    _atomic(rig, PLANT, pairs)
