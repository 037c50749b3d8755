"""The plant node over real rclpy and DDS, launch-free: the node and a test node spin
in one executor in this process (docs/graph.md is the contract checked here).

Exact checks run in lockstep, where the test node plays the controller; wall-clock
checks (realtime rate, watchdog) only assert with generous margins.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import rosutil
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from theodolite_common import qos
from theodolite_plant.config import PlantConfig
from theodolite_plant.model import TRUTH_FIELDS, Plant
from theodolite_plant.plant_node import (
    GIVE_UP_DISCARD,
    LOCKSTEP_EPOCH_NS,
    PlantNode,
)

T_NS = 1_000_000


@pytest.fixture
def ctx():
    with rosutil.ros_context() as context:
        yield context


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def publish_for(pub, seconds: float, msg) -> None:
    """``msg`` (a message or CDR bytes) every 10 ms for ``seconds``, as a controller would."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pub.publish(msg)
        time.sleep(0.01)


def make_plant(ctx, **params) -> PlantNode:
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    return PlantNode(context=ctx, parameter_overrides=overrides)


class Driver(rosutil.Probe):
    """The controller's part in lockstep: answers every new encoder stamp once, with the
    next voltage of ``volts``, and records what the plant publishes."""

    def __init__(self, ctx, volts=(), hook=None):
        super().__init__("driver", ctx)
        self.volts = list(volts)
        self.hook = hook  # called with the sample index before answering it
        self.samples: list[JointState] = []  # one per distinct stamp
        self.duplicates = 0
        self.applied = self.rows("plant_truth", qos.DIAGNOSTIC, "u_applied")
        self.truth = self.rows("plant_truth", qos.DIAGNOSTIC)
        self.clock = self.log(ClockMsg, "/clock", qos.CLOCK)
        self.command = self.create_publisher(Float64, "motor_voltage", qos.LOOP)
        self.create_subscription(JointState, "encoder", self._on_encoder, qos.LOOP)

    def _on_encoder(self, msg):
        if self.samples and ns(msg.header.stamp) == ns(self.samples[-1].header.stamp):
            self.duplicates += 1
            return
        self.samples.append(msg)
        k = len(self.samples) - 1
        if self.hook is not None:
            self.hook(k)
        if k < len(self.volts):
            self.send(self.volts[k])

    def send(self, u: float):
        self.command.publish(Float64(data=float(u)))

    def truth_rows(self) -> dict[int, np.ndarray]:
        """Truth by sample index of the episode (t / T); the first may predate the match."""
        n = len(TRUTH_FIELDS)  # the model's fields; the stamp and the encoder reading follow
        return {round(m.data[0] / 1e-3): np.array(m.data[:n]) for m in list(self.truth.messages)}


def run_lockstep(ctx, volts, hook=None, timeout=30.0, **params):
    """Spin a lockstep plant with a Driver until every voltage is answered."""
    plant = make_plant(ctx, clock_mode="lockstep", **params)
    driver = Driver(ctx, volts, hook)
    spinner = rosutil.Spinner(rosutil.executor(ctx, plant, driver)).start()
    try:
        assert rosutil.wait_for(lambda: len(driver.samples) > len(volts), timeout)
    except BaseException:
        spinner.stop()
        raise
    return plant, driver, spinner


# --- lockstep: exact ---------------------------------------------------------------


def test_lockstep_steps_sample_by_sample_like_the_model(ctx):
    params = dict(encoder_noise=1e-6, noise_seed=3, initial_angle=0.05)
    params.update(load_sine_amplitude=0.4, load_sine_frequency=3.0)
    rng = np.random.default_rng(7)
    volts = np.repeat(rng.uniform(-12.0, 12.0, 12), 50)  # breakaways, sticking, clamping
    change_at = 300
    plant = make_plant(ctx, clock_mode="lockstep", **params)

    def hook(k):
        if k == change_at:  # lands between samples k and k+1, as the model's reconfigure
            assert plant.set_parameters([Parameter("load_torque", value=1.0)])[0].successful

    driver = Driver(ctx, volts, hook)
    with rosutil.Spinner(rosutil.executor(ctx, plant, driver)):
        assert rosutil.wait_for(lambda: len(driver.samples) > len(volts), 30.0)
        assert rosutil.wait_for(lambda: len(driver.truth) >= len(volts), 5.0)
        clock_stamps = {ns(m.clock) for m in list(driver.clock.messages)}

    cfg = PlantConfig(**{k: v for k, v in params.items() if k != "initial_angle"})
    model = Plant(cfg, angle=params["initial_angle"])
    truth = driver.truth_rows()
    applied = [0.0]  # u_applied of sample k: what was integrated into it
    for k, msg in enumerate(driver.samples[: len(volts) + 1]):
        assert ns(msg.header.stamp) == LOCKSTEP_EPOCH_NS + k * T_NS
        if k % 10 == 0:  # /clock every clock_period (10 ms), and with each resend
            assert ns(msg.header.stamp) in clock_stamps
        assert msg.header.frame_id == "0" and list(msg.name) == ["vertical_axis"]
        theta, omega = model.measure()
        ref = model.truth()
        assert msg.position[0] == theta[0] and msg.velocity[0] == omega[0]
        assert msg.effort[0] == ref["T_motor"][0]
        if k in truth:
            np.testing.assert_array_equal(truth[k], [ref[f][0] for f in TRUTH_FIELDS])
        if k == change_at:
            model.reconfigure(cfg.replace(load_torque=1.0))
        if k < len(volts):
            applied.append(model.step(volts[k])[0])
    assert len(truth) >= len(volts)
    assert len(clock_stamps) < len(volts) / 2  # not every sample: the loop nodes read stamps
    # the first messages may predate the subscription matching: compare the tail
    got = [m.data for m in list(driver.applied.messages)]
    assert len(got) >= len(volts) and got == applied[-len(got) :]
    assert max(abs(u) for u in applied) == 9.0  # the clamp was exercised


def test_lockstep_nan_dropped_and_out_of_range_clamped(ctx):
    volts = [2.0, math.nan, math.inf, -math.inf, 20.0, -20.0, 3.0]
    plant, driver, spinner = run_lockstep(ctx, volts)
    with spinner:
        assert rosutil.wait_for(lambda: len(driver.truth) >= len(volts), 5.0)
        truth = driver.truth_rows()
    u_col = TRUTH_FIELDS.index("u_applied")
    # a dropped command still answers its sample; the driver keeps the last valid volts
    assert [truth[k][u_col] for k in range(1, 8)] == [2.0, 2.0, 2.0, 2.0, 9.0, -9.0, 3.0]
    assert plant.dropped_commands == 3 and plant.clamped_commands == 2
    assert all(np.isfinite(row).all() for row in truth.values())


def test_lockstep_commands_in_other_cdr_layouts_apply_and_garbage_answers_nothing(ctx):
    """The lockstep plant takes its commands raw, as the realtime one: a valid
    big-endian Float64 answers its sample as rclpy would read it; bytes that are no
    Float64 are counted and answer nothing (the sample waits for a real command)."""
    import struct

    plant, driver, spinner = run_lockstep(ctx, [1.0])
    with spinner:
        assert plant.samples == 1
        driver.command.publish(b"\x00\x01\x00")  # truncated: no Float64 at all
        assert rosutil.wait_for(lambda: plant._undecodable.count > 0, 5.0)
        assert plant.samples == 1  # still waiting for sample 1's answer
        driver.command.publish(b"\x00\x00\x00\x00" + struct.pack(">d", 2.5))
        assert rosutil.wait_for(lambda: plant.samples == 2, 5.0)
        assert plant._u_hold == 2.5
        assert rosutil.wait_for(lambda: 2.5 in [m.data for m in list(driver.applied.messages)], 5.0)


def test_lockstep_waits_for_its_command_and_resends_the_sample(ctx):
    plant, driver, spinner = run_lockstep(ctx, [1.0, 1.0])
    with spinner:
        seen = driver.duplicates
        held = plant.samples
        assert rosutil.wait_for(lambda: driver.duplicates >= seen + 3, 5.0)
        assert plant.samples == held and len(driver.samples) == 3
        t_before = driver.clock.last.clock
        assert ns(t_before) == LOCKSTEP_EPOCH_NS + 2 * T_NS  # /clock stands still too


def test_lockstep_reset_discards_the_owed_command(ctx):
    plant, driver, spinner = run_lockstep(ctx, [5.0] * 20 + [9.0] * 30)
    with spinner:
        moved = driver.samples[-1]
        assert moved.velocity[0] > 0 and moved.header.frame_id == "0"
        ok = driver.set_parameters("/plant", {"initial_angle": 0.25})
        assert ok[0].successful
        driver.truth.clear()
        response = driver.call(Trigger, "/plant/reset")
        assert response.success and "episode 1" in response.message
        assert rosutil.wait_for(lambda: len(driver.samples) == 52, 5.0)
        first = driver.samples[-1]
        assert first.header.frame_id == "1"
        assert ns(first.header.stamp) == ns(moved.header.stamp) + T_NS  # a new stamp
        assert first.position[0] == pytest.approx(0.25, abs=1e-6) and first.velocity[0] == 0.0
        assert rosutil.wait_for(lambda: 0 in driver.truth_rows(), 5.0)
        row = driver.truth_rows()[0]
        assert row[0] == 0.0 and row[TRUTH_FIELDS.index("u_applied")] == 0.0
        # the answer to the old sample arrives now: it is discarded, time stands still
        driver.send(7.0)
        assert rosutil.wait_for(lambda: plant.discarded_commands == 1, 5.0)
        time.sleep(0.3)
        assert len(driver.samples) == 52
        driver.truth.clear()
        driver.send(-4.0)  # the answer to the new sample
        assert rosutil.wait_for(lambda: len(driver.samples) == 53, 5.0)
        assert rosutil.wait_for(lambda: 1 in driver.truth_rows(), 5.0)
        assert driver.truth_rows()[1][TRUTH_FIELDS.index("u_applied")] == -4.0


def test_lockstep_reset_without_a_late_answer_does_not_deadlock(ctx):
    """If the owed answer never comes, the one command discarded after the reset was
    the answer to the new sample: after GIVE_UP_DISCARD the plant applies it."""
    plant, driver, spinner = run_lockstep(ctx, [3.0] * 5)
    with spinner:
        assert driver.call(Trigger, "/plant/reset").success
        assert rosutil.wait_for(lambda: driver.samples[-1].header.frame_id == "1", 5.0)
        n = len(driver.samples)
        driver.truth.clear()
        driver.send(-6.0)
        assert rosutil.wait_for(lambda: plant.discarded_commands == 1, 5.0)
        assert rosutil.wait_for(lambda: len(driver.samples) == n + 1, GIVE_UP_DISCARD + 5.0)
        assert rosutil.wait_for(lambda: 1 in driver.truth_rows(), 5.0)
        assert driver.truth_rows()[1][TRUTH_FIELDS.index("u_applied")] == -6.0


# --- parameters ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "name,value,why",
    [("J", -1.0, "J"), ("J", 0.0, "J"), ("ra", math.nan, "ra"), ("fs", 1.0, "fs"),
     ("friction", "bogus", "friction"), ("substeps", 0, "substeps"), ("J", "heavy", "J"),
     ("command_timeout", 0.0, "command_timeout"), ("clock_mode", "realtime", "read-only")],
)  # fmt: skip
def test_invalid_parameters_are_refused_and_the_old_value_kept(ctx, name, value, why):
    plant = make_plant(ctx, clock_mode="lockstep")
    probe = rosutil.Probe("probe", ctx)
    with rosutil.Spinner(rosutil.executor(ctx, plant, probe)):
        before = probe.get_parameters("/plant", [name])[name]
        (res,) = probe.set_parameters("/plant", {name: value})
        assert not res.successful
        assert why in res.reason
        assert probe.get_parameters("/plant", [name])[name] == before


def test_parameters_have_descriptors_and_documented_defaults(ctx):
    plant = make_plant(ctx, clock_mode="lockstep")
    probe = rosutil.Probe("probe", ctx)
    with rosutil.Spinner(rosutil.executor(ctx, plant, probe)):
        values = probe.get_parameters("/plant", ["command_timeout", "substeps", "J", "U0"])
        assert values == {"command_timeout": 0.05, "substeps": 4, "J": 0.2, "U0": 9.0}
        d = plant.describe_parameter("J")
        assert "inertia" in d.description and "kg*m^2" in d.description
        assert "range: (0, inf)" in d.additional_constraints
        assert plant.describe_parameter("clock_mode").read_only


@pytest.mark.realtime
def test_load_changes_while_running(ctx):
    plant, driver, spinner = run_lockstep(ctx, [0.0] * 5)
    with spinner:
        (res,) = driver.set_parameters("/plant", {"load_torque": -3.0})  # > fs: it turns
        assert res.successful
        driver.volts += [0.0] * 5
        driver.send(0.0)  # answer the waiting sample 5
        assert rosutil.wait_for(lambda: len(driver.samples) == 11, 5.0)
        assert rosutil.wait_for(lambda: 10 in driver.truth_rows(), 5.0)
        row = driver.truth_rows()[10]
        assert row[TRUTH_FIELDS.index("T_load")] == -3.0
        assert row[TRUTH_FIELDS.index("omega")] > 0  # (below one encoder count per sample)


# --- realtime -----------------------------------------------------------------------


@pytest.mark.realtime
def test_realtime_rate_and_stamps(ctx):
    plant = make_plant(ctx)
    probe = rosutil.Probe("probe", ctx)
    enc = probe.log(JointState, "encoder", qos.LOOP)  # (the only 1 kHz log: CPU is scarce)
    with rosutil.Spinner(rosutil.executor(ctx, plant, probe)):
        assert rosutil.wait_for(lambda: len(enc) > 10, 10.0)
        w0 = time.monotonic()
        n0, s0 = plant.samples, plant.skipped_samples

        def produced():
            return plant.samples - n0 + plant.skipped_samples - s0

        # drift-free: sample g is due at t0 + g*T, so produced plus skipped samples (after
        # a stall of more than MAX_CATCH_UP) keep pace with the wall clock. A stall, of the
        # sampling thread or of this one between its reads, only puts the count behind
        # for a while (a rerun in CI: 873 a second over 2 s): so the count must catch up
        # with the clock, as it reads at that moment, and never run ahead of it
        time.sleep(2.0)
        assert rosutil.wait_for(
            lambda: produced() >= 0.95 * (time.monotonic() - w0) * 1000.0, 10.0
        ), f"{produced()} samples in {time.monotonic() - w0:.3f} s"
        n1, s1 = plant.samples, plant.skipped_samples
        w1 = time.monotonic()
        msgs = list(enc.messages)
        now = plant.get_clock().now().nanoseconds
    assert n1 - n0 + s1 - s0 <= 1.05 * (w1 - w0) * 1000.0 + 2
    # how many the node produces, and the probe receives (KEEP_LAST 10, one thread
    # spinning both), depends on the CPU it gets: that is judged loosely
    assert (n1 - n0) / (w1 - w0) > 200.0
    assert len(msgs) > 200
    stamps = np.array([ns(m.header.stamp) for m in msgs])
    steps = np.diff(stamps)
    assert np.all(steps > 0) and np.all(steps % T_NS == 0)
    assert np.mean(steps == T_NS) > 0.5
    assert 0 <= now - stamps[-1] < 1_000_000_000  # the stamps are the node clock's time
    assert {m.header.frame_id for m in msgs} == {"0"}


@pytest.mark.realtime
def test_realtime_watchdog_trips_once_and_resumes(ctx):
    timeout = 1.0  # wider than the default so that a loaded machine does not trip it
    plant = make_plant(ctx, command_timeout=timeout)
    probe = rosutil.Probe("probe", ctx)
    applied = probe.rows("plant_truth", qos.DIAGNOSTIC, "u_applied")
    pub = probe.create_publisher(Float64, "motor_voltage", qos.LOOP)

    def command_for(seconds, u):
        publish_for(pub, seconds, Float64(data=u))

    with rosutil.Spinner(rosutil.executor(ctx, plant, probe)):
        assert rosutil.wait_for(lambda: plant.watchdog_trips == 1, 10.0)  # none yet at start
        command_for(0.5, 4.0)
        assert rosutil.wait_for(lambda: applied.last.data == 4.0, 5.0)
        trips = plant.watchdog_trips
        stopped = time.monotonic()
        assert rosutil.wait_for(lambda: applied.last.data == 0.0, 5.0)
        assert time.monotonic() - stopped >= timeout * 0.9
        assert plant.watchdog_trips == trips + 1
        command_for(0.3, math.nan)  # not a command: the driver stays off
        assert applied.last.data == 0.0 and plant.dropped_commands > 0
        command_for(0.3, 4.0)
        assert rosutil.wait_for(lambda: applied.last.data == 4.0, 5.0)
        assert plant.watchdog_trips == trips + 1  # one trip, one warning


def test_realtime_tick_after_a_stall_applies_the_newest_queued_command(ctx):
    """Commands that queued up while the plant did not spin (a stall): the next tick
    applies the newest at once, whatever came before it. Working off a backlog, one
    per executor wake or a few per tick, would apply commands as old as the stall."""
    plant = make_plant(ctx, command_timeout=2.0)
    probe = rosutil.Probe("probe", ctx)
    pub = probe.create_publisher(Float64, "motor_voltage", qos.LOOP)
    volts = [0.01 * i for i in range(1, 301)]
    try:
        # nothing is spun: DDS matches, delivers and acknowledges on its own threads
        assert rosutil.wait_for(lambda: plant._cmd_sub.get_publisher_count() >= 1, 10.0)
        for u in volts:
            pub.publish(Float64(data=u))
        assert pub.wait_for_all_acked(Duration(seconds=10.0)), "not all in the plant's queue"
        plant._on_tick()  # what the plant's sampling thread runs
        assert plant._u_hold == volts[-1]
        assert plant.watchdog_trips == 0
    finally:
        probe.destroy_node()
        plant.destroy_node()


@pytest.mark.realtime
def test_realtime_reset_and_clamp(ctx):
    plant = make_plant(ctx, initial_angle=-0.5, command_timeout=1.0)
    probe = rosutil.Probe("probe", ctx)
    enc = probe.log(JointState, "encoder", qos.LOOP)
    truth = probe.rows("plant_truth", qos.DIAGNOSTIC)
    applied = probe.rows("plant_truth", qos.DIAGNOSTIC, "u_applied")
    pub = probe.create_publisher(Float64, "motor_voltage", qos.LOOP)
    with rosutil.Spinner(rosutil.executor(ctx, plant, probe)):
        assert rosutil.wait_for(lambda: len(enc) > 0, 10.0)
        assert enc.last.position[0] == pytest.approx(-0.5, abs=1e-6)
        for _ in range(30):
            pub.publish(Float64(data=-50.0))
            time.sleep(0.01)
        assert applied.last.data == -9.0 and enc.last.velocity[0] < 0
        assert probe.call(Trigger, "/plant/reset").success
        assert rosutil.wait_for(lambda: enc.last.header.frame_id == "1", 5.0)
        first = next(m for m in list(enc.messages) if m.header.frame_id == "1")
        assert first.position[0] == pytest.approx(-0.5, abs=1e-6) and first.velocity[0] == 0.0
        assert rosutil.wait_for(lambda: truth.last.data[0] > 0.0, 5.0)
        assert truth.last.data[0] < 1.0  # episode time restarted
        assert truth.last.fields == (*TRUTH_FIELDS, "stamp", "position", "velocity", "episode")
        plant.shutdown()  # what node_main.run calls on Ctrl-C/SIGTERM: sampling stops
        stopped = plant.samples
        time.sleep(0.05)
        assert plant.samples == stopped


@pytest.mark.realtime
def test_realtime_follows_sim_time(ctx):
    plant = make_plant(ctx, use_sim_time=True)
    probe = rosutil.Probe("probe", ctx)
    enc = probe.log(JointState, "encoder", qos.LOOP)
    clock = probe.create_publisher(ClockMsg, "/clock", qos.CLOCK)
    start = 100 * 1_000_000_000
    with rosutil.Spinner(rosutil.executor(ctx, plant, probe)):
        for i in range(51):  # /clock in 10 ms jumps, each caught up before the next
            t = start + i * 10 * T_NS
            msg = ClockMsg()
            msg.clock.sec, msg.clock.nanosec = divmod(t, 1_000_000_000)

            def reached(msg=msg, t=t):
                clock.publish(msg)  # again: rclpy's /clock subscription is best effort
                return enc.last is not None and ns(enc.last.header.stamp) == t

            assert rosutil.wait_for(reached, 5.0, period=0.02)
    stamps = np.array([ns(m.header.stamp) for m in list(enc.messages)])
    assert stamps[0] == start and np.all(np.diff(stamps) % T_NS == 0)
    assert plant.samples == 500


@pytest.mark.realtime
def test_realtime_sampling_thread_runs_when_spun_and_ends_with_the_node(ctx):
    """On the system clock the plant samples from a thread of its own
    (theodolite_common.sampler): it starts once the node is spun, as a timer would,
    and no thread of it outlives the node."""
    plant = make_plant(ctx)
    probe = rosutil.Probe("probe", ctx)
    enc = probe.log(JointState, "encoder", qos.LOOP)
    try:
        time.sleep(0.2)
        assert not plant._sampler.running and plant.samples == 0  # not spun yet
        with rosutil.Spinner(rosutil.executor(ctx, plant, probe)):
            assert rosutil.wait_for(lambda: len(enc) > 20, 10.0)
            assert plant._sampler.running
            stamps = [ns(m.header.stamp) for m in list(enc.messages)[-20:]]
            assert all(s % T_NS == 0 for s in stamps)  # due times on the 1 ms grid
    finally:
        probe.destroy_node()
        plant.destroy_node()
    assert not plant._sampler.running


@pytest.mark.realtime
def test_realtime_sampling_that_fails_is_fatal_and_loud_not_silent(ctx):
    """An exception in a sample (here the model's step) must not leave a plant that
    looks alive and samples nothing: the node logs it as fatal, holds 0 V, asks
    node_main.run to stop and exits non-zero."""
    from theodolite_common import node_main

    plant = make_plant(ctx)
    probe = rosutil.Probe("probe", ctx)
    enc = probe.log(JointState, "encoder", qos.LOOP)

    def broken(_u):
        raise FloatingPointError("model state overflowed")

    try:
        with rosutil.Spinner(rosutil.executor(ctx, plant, probe)):
            assert rosutil.wait_for(lambda: len(enc) > 5, 10.0)
            plant.plant.step_one = broken
            assert rosutil.wait_for(lambda: not plant._sampler.running, 10.0)
            assert node_main.STOP.is_set()
            assert getattr(plant, "exit_status", 0) == 1 and plant._u_hold == 0.0
    finally:
        node_main.STOP.clear()
        probe.destroy_node()
        plant.destroy_node()


@pytest.mark.realtime
def test_realtime_commands_in_other_cdr_layouts_apply_and_garbage_is_ignored(ctx):
    """The plant reads its commands from their CDR (joint_cdr.read_float64); a valid
    big-endian Float64 still applies as rclpy would read it, and bytes that are no
    Float64 are counted and ignored, the held command kept."""
    import struct

    plant = make_plant(ctx, command_timeout=2.0)
    probe = rosutil.Probe("probe", ctx)
    applied = probe.rows("plant_truth", qos.DIAGNOSTIC, "u_applied")
    pub = probe.create_publisher(Float64, "motor_voltage", qos.LOOP)

    def send_for(seconds, data):
        publish_for(pub, seconds, data)

    with rosutil.Spinner(rosutil.executor(ctx, plant, probe)):
        assert rosutil.wait_for(lambda: plant._cmd_sub.get_publisher_count() >= 1, 10.0)
        send_for(0.3, b"\x00\x00\x00\x00" + struct.pack(">d", 2.5))
        assert rosutil.wait_for(lambda: applied.last is not None and applied.last.data == 2.5, 5.0)
        send_for(0.3, b"\x00\x01\x00")  # truncated: no Float64 at all
        assert plant._undecodable.count > 0
        assert plant._u_hold == 2.5 and applied.last.data == 2.5
    probe.destroy_node()
    plant.destroy_node()


@pytest.mark.realtime
def test_realtime_context_shut_down_under_a_sampling_plant_is_a_stop_not_a_failure():
    """Whoever owns the context may shut it down before the plant's own shutdown (an
    external shutdown, a test's teardown): the sampling thread's next publish then
    fails, and that must end it quietly, not as a fatal error with exit status 1 and
    node_main's stop flag set for the whole process."""
    from theodolite_common import node_main

    with rosutil.ros_context() as context:
        plant = make_plant(context)
        probe = rosutil.Probe("probe", context)
        enc = probe.log(JointState, "encoder", qos.LOOP)
        ex = rosutil.executor(context, plant, probe)
        deadline = time.monotonic() + 10.0
        while len(enc) < 20 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert len(enc) >= 20 and plant._sampler.running
        context.try_shutdown()
        assert rosutil.wait_for(lambda: not plant._sampler.running, 10.0)
        assert getattr(plant, "exit_status", 0) == 0
        assert not node_main.STOP.is_set()
        ex.shutdown()
        probe.destroy_node()
        plant.destroy_node()
