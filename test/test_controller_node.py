"""The controller node with the real plant node, launch-free, in one executor.

Lockstep makes every run exact: the plant waits for the answer to each sample, so
the recorded loop can be compared with the offline Plant + Controller loop bit for
bit, and every recorded controller_state can be replayed: from the state of sample
k-1 and the y, ref of sample k, controller_step with the gains in force must give
exactly the state and voltage the node published for k. That replay is how these
tests see which gains a sample was computed with, without any wall-clock timing.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import rosutil
from rcl_interfaces.srv import DescribeParameters, SetParametersAtomically
from rclpy.clock import ClockType
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from adrc_controller.config import LAW_CODE, SCHEMA, ControllerConfig
from adrc_controller.controller import N_STATE, Controller, controller_step
from adrc_controller.controller_node import FIELDS, ControllerNode
from adrc_controller.reference import reference_at
from theodolite_common import diagnostics, qos
from theodolite_common.units import DEG_PER_RAD as DEG
from theodolite_plant.config import PlantConfig
from theodolite_plant.model import Plant
from theodolite_plant.plant_node import PlantNode

T = 0.001
STEP = math.radians(0.4)  # S4
PSO_ESO = dict(beta1=31.2358, beta2=141.5187, beta3=6579.2368)  # model.md S4
COL = {name: i for i, name in enumerate(FIELDS)}
S0 = COL["v1"]  # the controller state vector starts here, in STATE_FIELDS order
SIM = Parameter("use_sim_time", value=True)


@pytest.fixture
def ctx():
    with rosutil.ros_context() as context:
        yield context


def _overrides(values: dict) -> list[Parameter]:
    return [SIM] + [Parameter(k, value=v) for k, v in values.items()]


class Loop:
    """Plant (lockstep) + controller + a probe recording the loop, spun in one executor."""

    def __init__(self, ctx, controller: dict, plant: dict | None = None):
        self.values = SCHEMA.merged(SCHEMA.defaults(), controller)
        self.plant = PlantNode(
            context=ctx, parameter_overrides=_overrides({"clock_mode": "lockstep", **(plant or {})})
        )
        self.controller = ControllerNode(context=ctx, parameter_overrides=_overrides(controller))
        self.probe = rosutil.Probe("probe", ctx)
        self.state = self.probe.rows("controller_state", qos.DIAGNOSTIC)
        self.voltage = self.probe.log(Float64, "motor_voltage", qos.LOOP)
        self.encoder = self.probe.log(JointState, "encoder", qos.LOOP)
        self.spinner = rosutil.Spinner(
            rosutil.executor(ctx, self.plant, self.controller, self.probe)
        )

    def __enter__(self):
        self.spinner.start()
        return self

    def __exit__(self, *exc):
        # the loop stops here, the probe spins on until what was sent has arrived: its
        # readers of three topics, in one executor, otherwise stop anywhere in between
        # (a row of controller_state taken before the motor_voltage sent ahead of it)
        for node in (self.plant, self.controller):
            self.spinner.executor.remove_node(node)
        rosutil.wait_for(self._drained, 5.0)
        self.spinner.stop()
        for node in (self.plant, self.controller):
            node.destroy_node()

    def _drained(self) -> bool:
        seen = {_stamp(m) for m in list(self.encoder.messages)}
        return len(self.rows()) <= len(self.voltage) <= len(seen)

    def run_until(self, n: int, timeout: float = 30.0):
        assert rosutil.wait_for(lambda: len(self.state) >= n, timeout), (
            f"{len(self.state)} of {n} samples within {timeout} s"
        )

    def rows(self) -> np.ndarray:
        return np.array([list(m.data) for m in list(self.state.messages)])

    def set_atomically(self, values: dict):
        request = SetParametersAtomically.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        )
        return self.probe.call(
            SetParametersAtomically, "controller/set_parameters_atomically", request
        ).result


def _stamp(msg: JointState) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def _gains(values: dict) -> np.ndarray:
    return ControllerConfig.from_values(values).gains()


def _replays(rows: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """For each row k >= 1 of one episode: does controller_step with ``gains`` take the
    published state of k-1 to exactly the published state and voltage of k?"""
    ok = np.zeros(len(rows), dtype=bool)
    for k in range(1, len(rows)):
        if rows[k, COL["t"]] == 0.0:
            continue  # an episode starts here: the state was reset, not stepped
        S = rows[k - 1, S0 : S0 + N_STATE].copy()
        u = controller_step(S, gains, rows[k, COL["y"]], rows[k, COL["ref"]])
        ok[k] = u == rows[k, COL["u"]] and np.array_equal(S, rows[k, S0 : S0 + N_STATE])
    return ok


def _offline(values: dict, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The same episode with the libraries alone: y (rad) and u (V) per sample."""
    config = ControllerConfig.from_values(values)
    plant, ctl = Plant(PlantConfig()), Controller(config)
    ys, us = np.zeros(n), np.zeros(n)
    y0 = None
    for k in range(n):
        y = plant.measure()[0][0]
        if y0 is None:
            y0 = y
            ctl.reset(y0)
        if config.reference_mode == "topic":
            ref = y0
        else:
            ref = reference_at(
                config.reference_mode, k * T, config.reference_target, config.reference_rate, y0
            )
        us[k] = ctl.update(y, ref)[0]
        plant.step(us[k])
        ys[k] = y
    return ys, us


def _assert_each_sample_answered_once(loop: Loop, rows: np.ndarray):
    stamps = np.round(rows[:, COL["stamp"]] * 1e9).astype(np.int64)
    assert np.all(np.diff(stamps) == round(T * 1e9)), "a sample was skipped or answered twice"
    seen = {_stamp(m) for m in loop.encoder.messages}
    assert set(stamps) <= seen
    # every distinct sample but the one in flight was answered, each by one command
    assert len(seen) - len(loop.voltage) in (0, 1)
    # and has its row, but for those of a batch still filling when the loop stopped
    assert 0 <= len(loop.voltage) - len(stamps) < diagnostics.BATCH


@pytest.mark.parametrize("case", ["conventional step", "ntsm step", "ntsm ramp"])
def test_lockstep_loop_holds_the_step_and_equals_the_offline_loop(ctx, case):
    values = {"reference_mode": "step", "reference_target": STEP}
    if case.startswith("ntsm"):
        values |= {"law": "ntsm", **PSO_ESO}
    if case.endswith("ramp"):
        values |= {"reference_mode": "ramp", "reference_rate": math.radians(1.0)}
    n = 2000
    with Loop(ctx, values) as loop:
        loop.run_until(n)
    _assert_each_sample_answered_once(loop, loop.rows())
    rows = loop.rows()[:n]
    # bit for bit the loop of the libraries (the node adds transport, not numbers)
    y, u = _offline(loop.values, n)
    assert np.array_equal(rows[:, COL["y"]], y)
    assert np.array_equal(rows[:, COL["u"]], u)
    assert np.array_equal(rows[:, COL["t"]], np.arange(n) * T)
    # and it holds the 0.4 deg step over the last 0.3 s: conventional ADRC overshoots to
    # 0.430 deg at 0.77 s and sticks there (stiction; model.md: it needs ~26 s); NTSM-ADRC
    # has settled by 1.55 s to 0.40044 deg on the step, and is still hunting after the
    # 1 deg/s ramp (0.028 deg, stick-slip: model.md warns of it with integral observers)
    err = np.degrees(np.abs(rows[-300:, COL["y"]] - STEP))
    tolerance = 1e-3 if case == "ntsm step" else 0.1 * 0.4
    assert np.max(err) < tolerance
    assert np.all(np.abs(rows[:, COL["u"]]) <= 9.0)


def test_refused_parameter_sets_leave_the_gains_untouched(ctx):
    values = {"reference_mode": "step", "reference_target": STEP, "reference_rate": 0.01}
    with Loop(ctx, values) as loop:
        loop.run_until(200)
        before = loop.controller.config
        refused = [
            {"ntsm_p": 4},  # even
            {"ntsm_q": 5},  # q >= p
            {"ntsm_p": 7},  # p >= 2q
            {"b0": -1.7},
            {"omega_o": 0.0},
            {"r": math.nan},
            {"kp": 30.0, "b0": 0.0},  # one good value does not get through with a bad one
            {"reference_mode": "ramp", "reference_rate": 0.0},  # each alone is fine
        ]
        for bad in refused:
            result = loop.set_atomically(bad)
            assert not result.successful, bad
            assert result.reason, bad
        # non-atomic calls are checked value by value, each against the whole set
        results = loop.probe.set_parameters("controller", {"beta1": -40.0, "law": "pid"})
        assert not any(r.successful for r in results)
        ro = loop.probe.set_parameters("controller", {"sample_time": 0.002})
        assert not ro[0].successful  # read-only: the period is the plant's
        n = len(loop.state) + 300
        loop.run_until(n)
        current = loop.probe.get_parameters(
            "controller", ["ntsm_p", "ntsm_q", "b0", "kp", "r", "reference_mode", "beta1"]
        )
        rows = loop.rows()
    assert current == {
        "ntsm_p": 5,
        "ntsm_q": 3,
        "b0": 1.7,
        "kp": 25.0,
        "r": 16.0,
        "reference_mode": "step",
        "beta1": 40.0,
    }
    assert loop.controller.config is before
    ok = _replays(rows, _gains(loop.values))
    assert np.all(ok[1:]), "a sample was computed with other gains than the original ones"


def _switch_mid_run(ctx, values: dict, changes: dict, n_before=400, n_after=400):
    with Loop(ctx, values) as loop:
        loop.run_until(n_before)
        result = loop.set_atomically(changes)
        assert result.successful, result.reason
        loop.run_until(len(loop.state) + n_after)
        rows = loop.rows()
        assert loop.controller.config == ControllerConfig.from_values(loop.values | changes)
    old = _replays(rows, _gains(loop.values))
    new = _replays(rows, _gains(loop.values | changes))
    # exactly one switch: old gains up to some sample, the new ones from it on
    assert not np.all(old[1:]) and not np.all(new[1:])
    k = int(np.argmin(old[1:])) + 1
    assert np.all(old[1:k]) and np.all(new[k:]), "gains changed more than once"
    assert not np.any(new[1:k] & ~old[1:k])
    return loop, rows, k


def test_an_atomic_set_applies_whole_at_one_tick(ctx):
    values = {"reference_mode": "step", "reference_target": STEP}
    changes = {"beta1": 60.0, "beta2": 1500.0, "beta3": 9000.0, "kp": 36.0, "kd": 12.0, "r": 20.0}
    loop, rows, k = _switch_mid_run(ctx, values, changes)
    # never half applied: the switching sample matches no partial set
    S = rows[k - 1, S0 : S0 + N_STATE]
    for name in changes:
        partial = _gains(loop.values | {name: changes[name]})
        u = controller_step(S.copy(), partial, rows[k, COL["y"]], rows[k, COL["ref"]])
        assert u != rows[k, COL["u"]], f"sample {k} looks like only {name} changed"


def test_a_law_switch_mid_run_is_bumpless(ctx):
    values = {"reference_mode": "step", "reference_target": STEP, **PSO_ESO}
    loop, rows, k = _switch_mid_run(ctx, values, {"law": "ntsm"})
    law = rows[:, COL["law"]]
    assert np.all(law[:k] == LAW_CODE["nlsef"]) and np.all(law[k:] == LAW_CODE["ntsm"])
    # the state went on: the first NTSM output is what NTSM computes from the state the
    # ADRC left (that is the replay of row k), not from a reset one
    kept = rows[k - 1, S0 : S0 + N_STATE].copy()
    new_gains = _gains(loop.values | {"law": "ntsm"})
    assert (
        controller_step(kept, new_gains, rows[k, COL["y"]], rows[k, COL["ref"]])
        == rows[k, COL["u"]]
    )
    assert rows[k - 1, COL["z1"]] != 0.0 and rows[k - 1, COL["v1"]] != 0.0
    reset = np.zeros(N_STATE)
    reset[0] = reset[3] = rows[0, COL["y"]] * DEG  # v1, z1 at the start angle
    assert (
        controller_step(reset, new_gains, rows[k, COL["y"]], rows[k, COL["ref"]])
        != rows[k, COL["u"]]
    )


def test_resets_restart_the_episode(ctx):
    values = {"reference_mode": "step", "reference_target": STEP}
    with Loop(ctx, values, plant={"initial_angle": math.radians(0.1)}) as loop:
        loop.run_until(300)
        assert loop.probe.call(Trigger, "plant/reset").success
        loop.run_until(len(loop.state) + 300)
        assert loop.probe.call(Trigger, "controller/reset").success
        loop.run_until(len(loop.state) + 300)
        rows = loop.rows()
    starts = np.nonzero(rows[:, COL["t"]] == 0.0)[0]
    assert len(starts) == 3 and starts[0] == 0
    g = _gains(loop.values)
    for k in starts:
        # TD and ESO restarted at rest at the measured angle, then stepped once
        y = rows[k, COL["y"]]
        S = np.zeros(N_STATE)
        S[0] = S[3] = y * DEG
        assert controller_step(S, g, y, rows[k, COL["ref"]]) == rows[k, COL["u"]]
        assert np.array_equal(S, rows[k, S0 : S0 + N_STATE])
    stepped = _replays(rows, g)
    stepped[starts] = True  # checked above
    assert np.all(stepped)
    # the plant's reset started its episode at rest at initial_angle; the loop from there
    # is the offline one (so no stale command got applied across the reset)
    plant_episode = rows[starts[1] : starts[2]]
    plant = Plant(PlantConfig(), angle=math.radians(0.1))
    ctl = Controller(ControllerConfig.from_values(loop.values))
    for k, row in enumerate(plant_episode):
        y = plant.measure()[0][0]
        if k == 0:
            ctl.reset(y)
        u = ctl.update(y, STEP)[0]
        plant.step(u)
        assert (y, u) == (row[COL["y"]], row[COL["u"]]), k


class _FakeEncoder:
    """Drives the controller's /clock and encoder by hand (no plant): sim time that
    the test controls, so a feedback dropout is exact and needs no wall-clock wait."""

    def __init__(self, probe):
        self.clock = probe.create_publisher(Clock, "/clock", qos.CLOCK)
        self.encoder = probe.create_publisher(JointState, "encoder", qos.LOOP)
        self.ns = 10**9

    def tick(self, y: float | None, w: float = 0.0, joint: str = "vertical_axis"):
        self.ns += 10**6
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(self.ns, 10**9)
        self.clock.publish(clock)
        if y is not None:
            msg = JointState(name=[joint], position=[y], velocity=[w])
            msg.header.stamp = clock.clock
            msg.header.frame_id = "0"
            self.encoder.publish(msg)


def test_feedback_timeout_gives_zero_volts_and_control_resumes(ctx):
    controller = ControllerNode(
        context=ctx,
        # a message per sample: the test counts rows sample by sample
        parameter_overrides=_overrides(
            {"reference_mode": "step", "reference_target": STEP, "diagnostic_batch": 1}
        ),
    )
    probe = rosutil.Probe("probe", ctx)
    voltage = probe.log(Float64, "motor_voltage", qos.LOOP)
    state = probe.rows("controller_state", qos.DIAGNOSTIC)
    fake = _FakeEncoder(probe)
    with rosutil.Spinner(rosutil.executor(ctx, controller, probe)):
        assert rosutil.wait_for(lambda: controller.count_publishers("encoder") > 0, 10)
        assert rosutil.wait_for(lambda: probe.count_subscribers("/clock") > 0, 10)
        for k in range(50):  # a live encoder: one answer per sample
            fake.tick(0.0)
            assert rosutil.wait_for(lambda k=k: len(state) > k, 10)
        assert all(m.data > 0.0 for m in voltage.messages)  # pushing towards the target
        frozen = list(state.last.data)
        n_live = len(voltage)
        # the encoder goes silent while the clock runs on: after 20 ms, 0 V at each tick
        for _ in range(60):
            fake.tick(None)
            time.sleep(0.002)  # lets the executor see each /clock (best effort, depth 1)
        assert rosutil.wait_for(lambda: len(voltage) > n_live, 10)
        silent = [m.data for m in voltage.messages[n_live:]]
        assert silent and all(u == 0.0 for u in silent)
        assert len(state) == 50  # frozen: no controller step during the outage
        assert controller.outages == 1  # entered once (one log line)
        # samples come back: control resumes from the frozen state, z1 and z2 re-seeded
        y_back, w_back = 1e-4, 2e-3
        fake.tick(y_back, w_back)
        assert rosutil.wait_for(lambda: len(state) > 50, 10)
        resumed = list(state.last.data)
    S = np.array(frozen[S0 : S0 + N_STATE])
    k = DEG
    S[COL["z1"] - S0], S[COL["z2"] - S0], S[COL["u"] - S0] = y_back * k, w_back * k, 0.0
    u = controller_step(
        S, ControllerConfig(reference_mode="step", reference_target=STEP).gains(), y_back, STEP
    )
    assert u == resumed[COL["u"]] and u != 0.0
    assert controller.outages == 1


def test_reference_topic_and_unusable_samples(ctx):
    controller = ControllerNode(  # reference_mode topic; a message per sample, as counted here
        context=ctx, parameter_overrides=_overrides({"diagnostic_batch": 1})
    )
    probe = rosutil.Probe("probe", ctx)
    voltage = probe.log(Float64, "motor_voltage", qos.LOOP)
    state = probe.rows("controller_state", qos.DIAGNOSTIC)
    reference = probe.create_publisher(Float64, "reference", qos.LATCHED)
    fake = _FakeEncoder(probe)
    y0, target = 1e-3, 5e-3

    def sample(y, **kw):
        n = len(voltage)
        fake.tick(y, **kw)
        assert rosutil.wait_for(lambda: len(voltage) > n, 10)

    with rosutil.Spinner(rosutil.executor(ctx, controller, probe)):
        assert rosutil.wait_for(lambda: controller.count_publishers("encoder") > 0, 10)
        assert rosutil.wait_for(lambda: probe.count_subscribers("/clock") > 0, 10)
        for _ in range(20):
            sample(y0)
        # no reference yet: hold the angle the episode started at
        assert all(m.data[COL["ref"]] == y0 for m in state.messages)
        reference.publish(Float64(data=target))
        assert rosutil.wait_for(lambda: probe.count_subscribers("reference") > 0, 10)
        for _ in range(200):
            sample(y0)
            if state.last.data[COL["ref"]] == target:
                break
        assert state.last.data[COL["ref"]] == target
        before = list(state.last.data)
        n_state = len(state)
        # samples without a usable angle are answered (0 V) but do not touch the state
        for bad in ({"y": math.nan}, {"y": 0.0, "joint": "horizontal_axis"}):
            sample(**bad)
            assert voltage.last.data == 0.0
        assert len(state) == n_state
        sample(y0)
        after = list(state.last.data)
    S = np.array(before[S0 : S0 + N_STATE])
    S[COL["u"] - S0] = 0.0  # the voltage actually sent last
    assert controller_step(S, ControllerConfig().gains(), y0, target) == after[COL["u"]]


def test_parameters_are_described(ctx):
    controller = ControllerNode(context=ctx)
    probe = rosutil.Probe("probe", ctx)
    with rosutil.Spinner(rosutil.executor(ctx, controller, probe)):
        request = DescribeParameters.Request(names=["beta1", "omega_o", "law", "ntsm_p"])
        d = probe.call(DescribeParameters, "controller/describe_parameters", request).descriptors
    assert "ESO" in d[0].description and "1/s" in d[0].description
    assert d[0].floating_point_range[0].from_value == 0.0
    assert "rad/s" in d[1].additional_constraints
    assert "nlsef" in d[2].additional_constraints and "ntsm" in d[2].additional_constraints
    assert d[3].integer_range[0].from_value == 1


@pytest.mark.realtime
def test_realtime_loop_runs_on_the_wall_clock(ctx):
    # no sim time: both nodes on the system clock, the plant deadline-scheduled. Loose
    # checks only: on 2 loaded cores the shared executor may stall, the plant then skips
    # samples and a few answers come too late (0 V, one log line each time, resumed).
    plant = PlantNode(context=ctx)
    controller = ControllerNode(
        context=ctx,
        parameter_overrides=[
            Parameter("reference_mode", value="step"),
            Parameter("reference_target", value=STEP),
            Parameter("law", value="ntsm"),
            *[Parameter(k, value=v) for k, v in PSO_ESO.items()],
        ],
    )
    probe = rosutil.Probe("probe", ctx)
    state = probe.rows("controller_state", qos.DIAGNOSTIC)
    with rosutil.Spinner(rosutil.executor(ctx, plant, controller, probe)):
        # samples answered with control: the plant's stamps and the controller's clock
        # agree to within feedback_timeout (were they apart, every answer would be 0 V)
        assert rosutil.wait_for(lambda: len(state) >= 500, 60)
    rows = np.array([list(m.data) for m in state.messages])
    assert np.all(np.isfinite(rows))
    assert np.all(np.abs(rows[:, COL["u"]]) <= 9.0)
    assert np.all(np.diff(rows[:, COL["stamp"]]) > 0)  # each sample answered once, in order
    assert rows[-1, COL["y"]] > 0.0  # driven towards the target


def _sample(ns: int, y: float = 0.0) -> JointState:
    msg = JointState(name=["vertical_axis"], position=[y], velocity=[0.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10**9)
    msg.header.frame_id = "0"
    return msg


@pytest.mark.parametrize("sim_time", [False, True])
def test_a_sample_is_answered_on_arrival_on_the_wall_clock_and_on_sim_time(ctx, sim_time):
    """The rule itself, on a real node whose callbacks the test calls (nothing spins, so
    no tick comes by itself): a sample is answered as it arrives, with the tick a whole
    period away, on the wall clock and on /clock alike (in lockstep no timer wakes the
    node per simulated sample)."""
    overrides = [SIM] if sim_time else []
    controller = ControllerNode(context=ctx, parameter_overrides=overrides)
    try:
        if sim_time:
            clock = rosutil.Probe("clock_probe", ctx)
            pub = clock.create_publisher(Clock, "/clock", qos.CLOCK)
            msg = Clock()
            msg.clock.sec = 10
            with rosutil.Spinner(rosutil.executor(ctx, clock, controller), destroy_nodes=False):
                assert rosutil.wait_for(
                    lambda: (pub.publish(msg), controller.get_clock().now().nanoseconds)[1] > 0,
                    10.0,
                )
            clock.destroy_node()
        now = controller.get_clock().now().nanoseconds
        # an episode's first sample: answered on arrival
        controller._on_encoder(serialize_message(_sample(now)))
        assert controller._answered == (now, "0")
        controller._timer.reset()  # the tick now a whole period away
        controller._on_encoder(serialize_message(_sample(now + 10**6)))
        assert controller._answered == (now + 10**6, "0")
        # the watchdog's timer is not on the simulated clock, which stops with the plant
        watchdog = controller._timer.clock
        if sim_time:
            assert watchdog.clock_type == ClockType.STEADY_TIME
        else:
            assert watchdog is controller.get_clock()
    finally:
        controller.destroy_node()
