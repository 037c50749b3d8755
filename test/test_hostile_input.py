"""The nodes under hostile or careless input: absurd angles, a state gone non-finite,
watchdogs switched off by a parameter, a clock switched under a running plant,
integers for doubles, typos at start-up, Ctrl-C at any moment, and a tuner fed a
foreign encoder message or stopped mid-run.

In-process tests drive the controller by hand on simulated time (the test publishes
/clock and each encoder sample), so every sample is answered exactly once and
nothing depends on the wall clock. Start-up and Ctrl-C are tested on the console
scripts as processes, each in a session of its own, stopped by its process group.
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
import time
from pathlib import Path

import numpy as np
import procutil
import pytest
import rosutil
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from adrc_controller.controller_node import FIELDS, ControllerNode
from theodolite_common import qos
from theodolite_common.units import ANGLE_LIMIT
from theodolite_plant.plant_node import PlantNode

BIN = Path(sys.executable).parent
SIM = Parameter("use_sim_time", value=True)
COL = {name: i for i, name in enumerate(FIELDS)}
STATE = slice(COL["v1"], COL["u"] + 1)  # the controller state vector in a row
WAIT = 30.0  # s: service calls and start-ups on a loaded 2-core machine

pytestmark = pytest.mark.timeout(300)


@pytest.fixture
def ctx():
    with rosutil.ros_context() as context:
        yield context


class HandEncoder:
    """Publishes /clock and one encoder sample per call, 1 ms apart in sim time, and
    waits for the controller's answer (one motor_voltage per sample)."""

    def __init__(self, probe):
        self.probe = probe
        self.clock = probe.create_publisher(Clock, "/clock", qos.CLOCK)
        self.encoder = probe.create_publisher(JointState, "encoder", qos.LOOP)
        self.voltage = probe.log(Float64, "motor_voltage", qos.LOOP)
        self.state = probe.rows("controller_state", qos.DIAGNOSTIC)
        self.ns = 10**9

    def sample(self, y: float, frame_id: str = "0", stamp_offset_ns: int = 0) -> float:
        self.ns += 10**6
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(self.ns, 10**9)
        self.clock.publish(clock)
        msg = JointState(name=["vertical_axis"], position=[y], velocity=[0.0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(self.ns + stamp_offset_ns, 10**9)
        msg.header.frame_id = frame_id
        n = len(self.voltage)
        self.encoder.publish(msg)
        assert rosutil.wait_for(lambda: len(self.voltage) > n, WAIT), "no answer"
        return self.voltage.last.data

    def rows(self) -> np.ndarray:
        return np.array([m.data for m in list(self.state.messages)])


def _controller(ctx, **values) -> ControllerNode:
    # a message per sample: the rows are counted sample by sample
    overrides = [Parameter(k, value=v) for k, v in {"diagnostic_batch": 1, **values}.items()]
    return ControllerNode(context=ctx, parameter_overrides=[SIM, *overrides])


def _wait_connected(controller, probe):
    assert rosutil.wait_for(lambda: controller.count_publishers("encoder") > 0, WAIT)
    assert rosutil.wait_for(lambda: probe.count_subscribers("/clock") > 0, WAIT)


# --- absurd angles, a non-finite state --------------------------------------------------------


@contextlib.contextmanager
def _hand_driven(ctx, **values):
    """A controller (``values`` set) driven by hand, ten samples at rest answered."""
    controller = _controller(ctx, **values)
    probe = rosutil.Probe("probe", ctx)
    hand = HandEncoder(probe)
    with rosutil.Spinner(rosutil.executor(ctx, controller, probe)):
        _wait_connected(controller, probe)
        for _ in range(10):
            hand.sample(0.0)
        yield controller, hand


def test_huge_reference_and_encoder_angles_are_ignored_and_control_goes_on(ctx):
    controller = _controller(ctx)
    probe = rosutil.Probe("probe", ctx)
    hand = HandEncoder(probe)
    reference = probe.create_publisher(Float64, "reference", qos.LATCHED)
    y0, target = 1e-3, 5e-3
    with rosutil.Spinner(rosutil.executor(ctx, controller, probe)):
        _wait_connected(controller, probe)
        for _ in range(10):
            hand.sample(y0)
        reference.publish(Float64(data=target))
        assert rosutil.wait_for(lambda: probe.count_subscribers("reference") > 0, WAIT)
        for _ in range(300):
            if hand.sample(y0) and hand.state.last.data[COL["ref"]] == target:
                break
        assert hand.state.last.data[COL["ref"]] == target
        # finite, but far beyond any angle: ignored, the previous reference kept
        # (the reference is read as a sample is answered: drive samples until it is)
        for i, huge in enumerate((1e306, -1e306, ANGLE_LIMIT * 1.5, math.inf)):
            reference.publish(Float64(data=huge))  # one at a time: the topic keeps the last
            assert rosutil.wait_for(
                lambda i=i: hand.sample(y0) is not None and controller.bad_references.count > i,
                WAIT,
            )
        n_rows = len(hand.state)
        # one spoofed encoder sample of that size: 0 V, the state untouched
        assert hand.sample(1e306) == 0.0
        assert hand.sample(-2 * ANGLE_LIMIT) == 0.0
        assert len(hand.state) == n_rows and controller.bad_samples.count == 2
        volts = [hand.sample(y0) for _ in range(50)]
        rows = hand.rows()
    assert np.isfinite(rows).all(), "a huge input reached the controller state"
    assert (rows[-50:, COL["ref"]] == target).all()
    assert all(u > 0.0 for u in volts), "control did not go on towards the target"


def test_reference_topic_is_followed_after_a_switch_from_another_mode(ctx):
    """Outside reference_mode topic the controller does not subscribe ``reference``;
    switched to topic at run time it subscribes and takes the latched target."""
    target = 3e-3
    with _hand_driven(ctx, reference_mode="step", reference_target=0.0) as (controller, hand):
        assert controller._ref_in is None
        reference = hand.probe.create_publisher(Float64, "reference", qos.LATCHED)
        reference.publish(Float64(data=target))
        hand.sample(0.0)
        assert hand.state.last.data[COL["ref"]] != target
        assert hand.probe.set_parameters("controller", {"reference_mode": "topic"})[0].successful
        assert rosutil.wait_for(
            lambda: hand.sample(0.0) is not None and hand.state.last.data[COL["ref"]] == target,
            WAIT,
        )


def test_encoder_stamps_going_backwards_are_reported(ctx, capfd):
    """Two plants on one encoder topic interleave their samples; within an episode a
    stamp before the one before it says so (the source count says how many)."""
    with _hand_driven(ctx) as (controller, hand):
        assert controller.backward_stamps.count == 0
        # the clock goes on; the sample is stamped 4 ms before the one before it
        hand.sample(0.0, stamp_offset_ns=-5 * 10**6)
        assert controller.backward_stamps.count == 1
        hand.sample(0.0, frame_id="1")  # a new episode may start anywhere
        hand.sample(0.0, frame_id="2", stamp_offset_ns=-5 * 10**6)
        assert controller.backward_stamps.count == 1
    assert "4.000 ms before the one before it in episode 0" in capfd.readouterr().err


def test_a_non_finite_state_is_logged_and_reseeded_from_the_measurement(ctx, capfd):
    # every value in range: beta3 * fal(e) overflows as soon as the angle moves
    with _hand_driven(ctx, beta3=1e300) as (controller, hand):
        volts = [hand.sample(0.01) for _ in range(100)]
        rows = hand.rows()
    assert controller.reseeds.count >= 1
    assert np.isfinite(rows).all(), "a non-finite state was published"
    assert all(math.isfinite(u) for u in volts)
    # re-seeded at rest at the measured angle: z1 = v1 = y (model units), no rate
    reseeded = rows[(rows[:, COL["z2"]] == 0.0) & (rows[:, COL["y"]] == 0.01)]
    assert len(reseeded) >= 1
    assert reseeded[0, COL["z1"]] == reseeded[0, COL["v1"]] == pytest.approx(math.degrees(0.01))
    assert "re-seeded" in capfd.readouterr().err


# --- parameters: bounds, the clock, integers for doubles --------------------------------------


def test_watchdog_timeouts_beyond_a_servos_range_are_refused(ctx):
    plant = PlantNode(context=ctx)
    controller = ControllerNode(context=ctx)
    probe = rosutil.Probe("probe", ctx)
    with rosutil.Spinner(rosutil.executor(ctx, plant, controller, probe)):
        for node, name in (("/controller", "feedback_timeout"), ("/plant", "command_timeout")):
            before = probe.get_parameters(node, [name])
            for value in (1e300, 3.0, 0.001, 0.0, -1.0):
                (res,) = probe.set_parameters(node, {name: value})
                assert not res.successful and name in res.reason, (node, value)
            assert probe.get_parameters(node, [name]) == before
            (res,) = probe.set_parameters(node, {name: 0.5})
            assert res.successful, res.reason
        # bounded by the period too: two periods at least
        (res,) = probe.set_parameters("/controller", {"feedback_timeout": 0.002})
        assert res.successful, res.reason
        assert controller._guard.built.feedback_timeout == 0.002  # noqa: SLF001


@pytest.mark.realtime
def test_use_sim_time_on_a_running_realtime_plant_is_refused_and_it_keeps_sampling(ctx):
    plant = PlantNode(context=ctx)
    controller = ControllerNode(context=ctx)
    probe = rosutil.Probe("probe", ctx)
    encoder = probe.log(JointState, "encoder", qos.LOOP)
    with rosutil.Spinner(rosutil.executor(ctx, plant, controller, probe)):
        assert rosutil.wait_for(lambda: len(encoder) > 10, WAIT)
        for node in ("/plant", "/controller"):
            (res,) = probe.set_parameters(node, {"use_sim_time": True})
            assert not res.successful and "use_sim_time" in res.reason, node
            assert probe.get_parameters(node, ["use_sim_time"]) == {"use_sim_time": False}
        # setting the value it has is no change, and accepted
        (res,) = probe.set_parameters("/plant", {"use_sim_time": False})
        assert res.successful
        n = plant.samples
        assert rosutil.wait_for(lambda: plant.samples > n + 200, WAIT), "the plant stopped"
    assert not plant.get_clock().ros_time_is_active


def _remote_types(probe, node: str, names: list[str]) -> dict:
    request = GetParameters.Request(names=names)
    values = probe.call(GetParameters, f"{node}/get_parameters", request).values
    return {n: (v.type, v.double_value) for n, v in zip(names, values, strict=True)}


def test_an_integer_for_a_double_parameter_is_stored_as_a_double(ctx, tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text("controller:\n  ros__parameters:\n    beta2: 900\n")
    controller = ControllerNode(
        context=ctx,
        cli_args=["--ros-args", "--params-file", str(params)],
        parameter_overrides=[Parameter("kp", value=30)],
    )
    probe = rosutil.Probe("probe", ctx)
    double = ParameterType.PARAMETER_DOUBLE
    with rosutil.Spinner(rosutil.executor(ctx, controller, probe)):
        # at start-up, from a params file and from overrides
        got = _remote_types(probe, "/controller", ["beta2", "kp"])
        assert got == {"beta2": (double, 900.0), "kp": (double, 30.0)}
        # `ros2 param set /controller beta1 50` sends an INTEGER
        (res,) = probe.set_parameters("/controller", {"beta1": 50})
        assert res.successful, res.reason
        request = SetParametersAtomically.Request(
            parameters=[
                Parameter("beta3", value=7000).to_parameter_msg(),
                Parameter("ntsm_p", value=7).to_parameter_msg(),
                Parameter("ntsm_q", value=5).to_parameter_msg(),
            ]
        )
        res = probe.call(
            SetParametersAtomically, "/controller/set_parameters_atomically", request
        ).result
        assert res.successful, res.reason
        got = _remote_types(probe, "/controller", ["beta1", "beta3", "ntsm_p"])
    assert got["beta1"] == (double, 50.0) and got["beta3"] == (double, 7000.0)
    assert got["ntsm_p"][0] == ParameterType.PARAMETER_INTEGER  # an integer parameter stays one
    assert type(controller.get_parameter("beta1").value) is float


# --- start-up: typos and bad values, as processes -----------------------------------------------


def _run_to_exit(cmd: list[str], timeout: float = 120.0) -> tuple[int, str]:
    proc = procutil.start(cmd)
    try:
        proc.wait(timeout)
    finally:
        procutil.stop(proc)
    return proc.returncode, procutil.output(proc)


@pytest.mark.parametrize(
    ("exe", "args", "named"),
    [
        ("theodolite-controller", ["-p", "betaa1:=3.0"], "betaa1"),
        ("theodolite-controller", ["-p", "beta1:=-3.0"], "beta1"),
        ("theodolite-controller", ["-p", "ntsm_p:=abc"], "ntsm_p"),
        ("theodolite-plant", ["-p", "command_timeout:=1e300"], "command_timeout"),
        ("theodolite-controller", ["--params-file", "{typo}"], "beta_1"),
    ],
)
def test_start_up_refuses_unknown_and_bad_parameters_in_one_line(exe, args, named, tmp_path):
    typo = tmp_path / "tuned.yaml"
    typo.write_text("controller:\n  ros__parameters:\n    law: ntsm\n    beta_1: 50.0\n")
    args = [a.format(typo=typo) for a in args]
    code, out = _run_to_exit([str(BIN / exe), "--ros-args", *args])
    assert code == 2, out
    lines = out.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and "cannot start" in lines[0], out


# --- Ctrl-C ------------------------------------------------------------------------------------

#: what an unclean stop prints (seen from rclpy 7.1 when its signal handler shuts the
#: context down under running callbacks)
UNCLEAN = ("Traceback", "Exception in", "FATAL", "Failed to publish log message", "Error")


@pytest.mark.realtime
@pytest.mark.parametrize("case", range(5))
def test_ctrl_c_stops_plant_and_controller_cleanly(case, tmp_path):
    """Five stops at different moments after both nodes are up: at once (the loop may
    not have closed yet), while it runs, the controller first or the plant first, and
    one SIGTERM. Each exits 0 and prints nothing of an unclean stop."""
    typo = tmp_path / "typo.yaml"
    typo.write_text("controler:\n  ros__parameters:\n    beta1: 50.0\n")
    delay = (0.0, 0.2, 1.0, 2.0, 0.5)[case]
    sig = signal.SIGTERM if case == 4 else signal.SIGINT
    with procutil.ProcessGroup() as group:
        plant = group.start([str(BIN / "theodolite-plant")])
        controller = group.start(
            [
                str(BIN / "theodolite-controller"),
                "--ros-args",
                "-p",
                "reference_mode:=step",
                "-p",
                "reference_target:=0.005",
                "--params-file",
                str(typo),
            ]
        )
        assert procutil.wait_until(
            lambda: (
                "plant up" in procutil.output(plant)
                and "controller up" in procutil.output(controller)
            ),
            WAIT * 2,
        ), procutil.output(plant) + procutil.output(controller)
        time.sleep(delay)
        first, second = (controller, plant) if case % 2 == 0 else (plant, controller)
        codes = [procutil.stop(first, sig, timeout=WAIT), procutil.stop(second, sig, timeout=WAIT)]
        outs = procutil.output(plant) + procutil.output(controller)
    assert codes == [0, 0], outs
    assert not [line for line in outs.splitlines() if any(u in line for u in UNCLEAN)], outs
    # the misspelt node name of the params file was pointed out
    assert "/controler is close" in outs, outs


# --- the tuner --------------------------------------------------------------------------------

CHANGED = {"reference_mode": "topic", "beta1": 40.0, "law": "nlsef"}  # defaults a run changes
PLANT_CHANGED = {"episode_samples": 0, "initial_angle": 0.0}


def _tuner_overrides(bag: Path, **extra) -> list[Parameter]:
    values = {
        "mode": "online",
        "iterations": 1000,  # never done within the test: it is stopped mid-run
        "particles": 3,
        "episode_duration": 0.2,
        "bag": str(bag),
        "record": False,
        **extra,
    }
    return [SIM, *(Parameter(k, value=v) for k, v in values.items())]


def test_tuner_ignores_a_foreign_encoder_message_and_restores_what_it_changed(ctx, tmp_path):
    from pso_tuner.tuner_node import Tuner

    lockstep = [SIM, Parameter("clock_mode", value="lockstep")]
    plant = PlantNode(context=ctx, parameter_overrides=lockstep)
    controller = ControllerNode(context=ctx, parameter_overrides=[SIM])
    tuner = Tuner(context=ctx, parameter_overrides=_tuner_overrides(tmp_path / "bag"))
    probe = rosutil.Probe("probe", ctx)
    foreign = probe.create_publisher(JointState, "encoder", qos.LOOP)
    spinner = rosutil.Spinner(rosutil.executor(ctx, plant, controller, tuner, probe))
    with spinner:
        # mid-run: S4's NTSM candidate on a step, the plant holding after each episode
        assert rosutil.wait_for(lambda: plant.episode >= 3, 120), tuner.result
        assert controller.get_parameter("law").value == "ntsm"
        assert plant.get_parameter("episode_samples").value == 200
        episode = plant.episode
        msg = JointState(name=["vertical_axis"], position=[0.0], velocity=[0.0])
        msg.header.frame_id = "abc"
        foreign.publish(msg)
        assert rosutil.wait_for(lambda: tuner.client.bad_frame_ids >= 1, WAIT)
        # the controller takes it for a sample too (a second source on a loop topic),
        # which can cost the episode running now one sample: the tuner may fail that
        # run, but it must neither die nor leave its changes behind
        assert rosutil.wait_for(
            lambda: plant.episode > episode + 1 or tuner.result is not None, 120
        ), "tuning hung"
        assert spinner.error is None
        tuner.shutdown()  # what node_main.run calls on Ctrl-C or SIGTERM
        tuner._worker.join(WAIT)  # noqa: SLF001
        assert not tuner._worker.is_alive()  # noqa: SLF001
        law = controller.get_parameter("law").value
        got = {k: controller.get_parameter(k).value for k in CHANGED}
        got_plant = {k: plant.get_parameter(k).value for k in PLANT_CHANGED}
    assert set(tuner.restored) == {"controller", "plant"}
    assert (law, got, got_plant) == ("nlsef", CHANGED, PLANT_CHANGED)
    assert "error" in tuner.result


@pytest.mark.parametrize("scenario", ["S9", "{bad}"])
def test_tuner_with_an_unusable_scenario_fails_in_one_line_before_creating_anything(
    scenario, tmp_path
):
    bad = tmp_path / "bad.toml"
    bad.write_text('id = "X"\nduration = [1, \n')
    bag = tmp_path / "bag"
    code, out = _run_to_exit(
        [
            str(BIN / "theodolite-tuner"),
            "--ros-args",
            "-p",
            f"scenario:={scenario.format(bad=bad)}",
            "-p",
            f"bag:={bag}",
        ]
    )
    assert code == 2, out
    lines = out.strip().splitlines()
    assert len(lines) == 1 and "scenario" in lines[0] and "Traceback" not in out, out
    assert not bag.exists()


def _arg(p: Parameter) -> str:
    value = str(p.value).lower() if isinstance(p.value, bool) else p.value
    return f"{p.name}:={value}"


def test_tuner_stopped_by_ctrl_c_mid_run_restores_controller_and_plant(ctx, tmp_path):
    sim = ["-p", "use_sim_time:=true"]
    with procutil.ProcessGroup() as group:
        plant = group.start(
            [str(BIN / "theodolite-plant"), "--ros-args", *sim, "-p", "clock_mode:=lockstep"]
        )
        controller = group.start([str(BIN / "theodolite-controller"), "--ros-args", *sim])
        tuner = group.start(
            [
                str(BIN / "theodolite-tuner"),
                "--ros-args",
                *(a for p in _tuner_overrides(tmp_path / "bag") for a in ("-p", _arg(p))),
            ]
        )
        logs = lambda: "".join(map(procutil.output, (plant, controller, tuner)))  # noqa: E731
        assert procutil.wait_until(lambda: "before: ITAE" in procutil.output(tuner), 180), logs()
        assert procutil.stop(tuner, signal.SIGINT, timeout=WAIT) == 0, logs()
        out = procutil.output(tuner)
        probe = rosutil.Probe("probe", ctx)
        with rosutil.Spinner(rosutil.executor(ctx, probe)):
            got = probe.get_parameters("/controller", list(CHANGED))
            got_plant = probe.get_parameters("/plant", list(PLANT_CHANGED))
    assert "restored the controller's settings" in out, out
    assert "restored the plant's settings" in out, out
    assert not [line for line in out.splitlines() if any(u in line for u in UNCLEAN)], out
    assert (got, got_plant) == (CHANGED, PLANT_CHANGED)
