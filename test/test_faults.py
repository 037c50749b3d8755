"""Bad commands, and nodes that die: the loop must fail safe and come back.

Commands (the plant node in this process, realtime and lockstep): NaN, +-inf, +-1e308,
-0.0, the smallest subnormal and bursts of random voltages far faster than 1 kHz. The
plant must stay up and keep sampling, every plant_truth row must be finite, and the
applied voltage (plant_truth's u_applied) must stay within +-U0,
also right after U0 is lowered under a held command. And a stalled plant must not
drive the motor with commands that waited in its queue longer than command_timeout.

Faults (each node a process started by its console script, realtime, on the system
clock shared by all processes). Times are DDS source timestamps (the publishing
process's system clock at publication) and, for the rows of plant_truth and
controller_state, the stamps of their samples (the same clock).

* controller killed: the plant applies 0 V after command_timeout (0.05 s, the default)
  without a command. Checked: the first sample of the final run of 0 V is stamped more
  than command_timeout after the controller's last command (the watchdog holds the
  last command that long, no less) and at most command_timeout + SLACK after the kill.
  A new controller then takes over. What is reset: its first sample is an episode
  start for it (episode time 0; TD at rest at the measured angle, v1 = y, v2 = fh = 0;
  ESO z1 = y, z2 = z3 = 0; no previous voltage; the ramp restarts from the measured
  angle). Checked by replaying its whole episode from that reset state on the encoder
  samples, bit for bit against every controller_state row (samples it answered in an
  outage: frozen, then ESO re-seeded), with the plant held (SIGSTOP) until this probe
  has matched the new controller, so that no row is lost to discovery; then the axis
  moves along the new ramp.
* plant killed: the controller outputs 0 V when its newest sample is older than
  feedback_timeout (0.1 s here; default 0.02 s, which on a loaded machine trips now and
  then without any fault): the final run of 0 V commands starts more than
  feedback_timeout after the stamp of the last sample and at most feedback_timeout +
  SLACK after the kill, and 0 V goes out at every tick while the plant is away. A new
  plant (episode number "0" again, at rest at its initial angle) is the same episode
  for the controller: it re-seeds ESO z1 = y and z2 = velocity (0 at rest) from the
  returning sample and keeps z3, the TD state and the profile clock (so the ramp
  reference has moved on meanwhile); checked by replaying the first returning sample
  from the last state before the outage; then the new plant turns.

SLACK = 0.25 s: generous for a loaded 2-core machine (timer jitter, a stalled
executor, DDS delivery), and still tight enough that a watchdog that did not trip on
its own (waiting for, say, process exit or a DDS liveliness timeout) would fail.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import procutil
import pytest
import rosutil
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from adrc_controller.config import G_H, G_MPR, SCHEMA, ControllerConfig
from adrc_controller.controller import N_STATE, S_U, S_V1, S_Z1, S_Z2, controller_step
from adrc_controller.controller_node import FIELDS
from adrc_controller.reference import reference_at
from theodolite_common import diagnostics, qos
from theodolite_plant.model import TRUTH_FIELDS
from theodolite_plant.plant_node import PlantNode

BIN = Path(sys.executable).parent
SLACK = 0.25  # s, see the module docstring
COMMAND_TIMEOUT = 0.05  # s, the plant's default, passed explicitly
FEEDBACK_TIMEOUT = 0.1  # s (default 0.02): fewer false outages on a loaded machine
CALM_FEEDBACK_TIMEOUT = 0.5  # s: while the controller is not what is tested
START = 60.0  # s: a node process up and in the loop (numba cache load, discovery)
RAMP = {"reference_mode": "ramp", "reference_rate": 0.5, "reference_target": 1000.0}
COL = {name: i for i, name in enumerate(FIELDS)}
S0 = COL["v1"]
U_COL = TRUTH_FIELDS.index("u_applied")
U0 = 9.0


@pytest.fixture
def ctx():
    with rosutil.ros_context() as context:
        yield context


# --- commands -----------------------------------------------------------------------------

SPECIALS = [2.0, math.nan, math.inf, -math.inf, 1e308, -1e308, -0.0, 5e-324, -3.0]


def _expected_applied(commands, u0=U0, held=0.0):
    """What the driver holds after each command: non-finite ones are dropped."""
    out = []
    for u in commands:
        if math.isfinite(u):
            held = math.copysign(min(abs(u), u0), u)
        out.append(held)
    return out


def _burst(n: int, seed: int) -> np.ndarray:
    """Voltages of every magnitude from subnormal to 1e308, plain ones, and specials."""
    rng = np.random.default_rng(seed)
    volts = 10.0 ** rng.uniform(-320, 308, n) * rng.choice([-1.0, 1.0], n)
    plain = rng.random(n) < 0.3
    volts[plain] = rng.uniform(-20.0, 20.0, plain.sum())
    special = rng.random(n) < 0.2
    values = [math.nan, math.inf, -math.inf, 1e308, -1e308, -0.0, 0.0, 5e-324]
    volts[special] = rng.choice(values, special.sum())
    return volts


def settled(counter, quiet: float = 0.3, timeout: float = 10.0) -> bool:
    """Wait until ``counter()`` has not changed for ``quiet`` seconds."""
    deadline = time.monotonic() + timeout
    last, since = counter(), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.01)
        now = counter()
        if now != last:
            last, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet:
            return True
    return False


def applied_is(probe, u: float) -> bool:
    last = probe.applied.last
    return last is not None and last.data == u


class CommandProbe(rosutil.Probe):
    def __init__(self, ctx):
        super().__init__("command_probe", ctx)
        self.truth = self.rows("plant_truth", qos.DIAGNOSTIC)
        self.applied = self.rows("plant_truth", qos.DIAGNOSTIC, "u_applied")
        self.pub = self.create_publisher(Float64, "motor_voltage", qos.LOOP)

    def send(self, u: float):
        self.pub.publish(Float64(data=float(u)))

    def blast(self, volts, seconds: float) -> tuple[int, float]:
        """Publish ``volts`` round robin, back to back, for ``seconds``; (sent, rate)."""
        sent, t0 = 0, time.monotonic()
        while time.monotonic() - t0 < seconds:
            for u in volts[:500]:
                self.pub.publish(Float64(data=float(u)))
            sent += min(500, len(volts))
            volts = np.roll(volts, -500)
            # let the plant's thread have the GIL between chunks: back to back, this
            # thread took it back after each of its releases inside publish, and on a
            # fast machine the plant ran 0-5 samples/s (GIL convoy, not DDS: a burst
            # from another process costs the plant no GIL at all)
            time.sleep(0.001)
        return sent, sent / (time.monotonic() - t0)

    def check_bounded(self, u0: float = U0):
        rows = np.array([list(m.data) for m in list(self.truth.messages)])
        assert len(rows) > 0
        assert np.isfinite(rows).all(), "plant_truth went non-finite"
        assert np.all(np.abs(rows[:, U_COL]) <= u0), np.abs(rows[:, U_COL]).max()
        applied = np.array([m.data for m in list(self.applied.messages)])
        assert np.isfinite(applied).all() and np.all(np.abs(applied) <= u0)
        return rows


@pytest.mark.realtime
def test_realtime_plant_survives_bad_commands_and_bursts(ctx):
    plant = PlantNode(context=ctx, parameter_overrides=[Parameter("command_timeout", value=2.0)])
    probe = CommandProbe(ctx)
    spinner = rosutil.Spinner(rosutil.executor(ctx, plant, probe))
    with spinner:
        assert rosutil.wait_for(lambda: probe.pub.get_subscription_count() > 0, 10.0)
        assert rosutil.wait_for(lambda: len(probe.truth) > 10, 10.0)
        # one at a time: each held until the next; non-finite ones dropped, huge clamped
        for u, want in zip(SPECIALS, _expected_applied(SPECIALS), strict=True):
            dropped = plant.dropped_commands
            probe.send(u)
            if not math.isfinite(u):
                assert rosutil.wait_for(lambda d=dropped: plant.dropped_commands > d, 5.0)
            n = plant.samples
            assert rosutil.wait_for(lambda n=n: plant.samples > n + 5, 5.0)
            assert rosutil.wait_for(lambda w=want: applied_is(probe, w), 5.0), (
                u,
                want,
                probe.applied.last.data,
            )
        assert math.copysign(1.0, probe.applied.last.data) == -1.0  # -3 V
        assert plant.dropped_commands == 3 and plant.clamped_commands == 2

        # bursts far beyond 1 kHz, with every kind of value
        n0, t0 = plant.samples, time.monotonic()
        sent, rate = probe.blast(_burst(5000, seed=9), 3.0)
        produced = (plant.samples - n0) / (time.monotonic() - t0)
        assert spinner.error is None
        assert produced > 100.0, f"the plant nearly stopped sampling: {produced:.0f}/s"
        # the burst was one: the generator shares this process's GIL with the plant,
        # whose ticks take the queue (25-27k/s alone, 1.8k/s once in a loaded suite run)
        assert rate > 1500.0, f"only {rate:.0f} commands/s: not a burst ({produced:.0f} samples/s)"
        # it is not stuck on anything the burst left behind: a plain command works
        probe.send(4.5)
        assert rosutil.wait_for(lambda: applied_is(probe, 4.5), 5.0)

        # a lower U0 clamps the command already held
        (res,) = probe.set_parameters("/plant", {"U0": 2.0})
        assert res.successful
        assert rosutil.wait_for(lambda: applied_is(probe, 2.0), 5.0)
        n = plant.samples
        assert rosutil.wait_for(lambda: plant.samples > n + 50, 5.0)
        probe.truth.clear()  # (rows of U0 = 9 V may arrive after the first 2 V one)
        probe.applied.clear()
        probe.send(-1e308)
        assert rosutil.wait_for(lambda: applied_is(probe, -2.0), 5.0)
        n = plant.samples
        assert rosutil.wait_for(lambda: plant.samples > n + 50, 5.0)
        probe.check_bounded(2.0)
        probe.set_parameters("/plant", {"U0": U0})
        n = plant.samples
        assert rosutil.wait_for(lambda: plant.samples > n + 50, 5.0)
    rows = probe.check_bounded(U0)
    print(
        f"burst: {sent} commands at {rate:.0f}/s; plant produced {produced:.0f} samples/s "
        f"meanwhile; {plant.dropped_commands} dropped, {plant.clamped_commands} clamped; "
        f"{len(rows)} truth rows finite"
    )


def test_lockstep_plant_survives_bursts(ctx):
    """In lockstep every command integrates one sample: a burst drives the plant as fast
    as it can go, with NaN/inf/huge values mixed in."""
    plant = PlantNode(context=ctx, parameter_overrides=[Parameter("clock_mode", value="lockstep")])
    probe = CommandProbe(ctx)
    with rosutil.Spinner(rosutil.executor(ctx, plant, probe)) as spinner:
        assert rosutil.wait_for(lambda: probe.pub.get_subscription_count() > 0, 10.0)
        sent, rate = probe.blast(_burst(5000, seed=4), 2.0)
        assert rosutil.wait_for(lambda: plant.samples > 500, 10.0)
        assert settled(lambda: plant.samples), "the burst never drained"
        probe.send(1.0)
        n = plant.samples
        assert rosutil.wait_for(lambda: plant.samples == n + 1, 5.0)  # still in step
        assert spinner.error is None
    assert plant.samples <= sent + 1  # one sample per command, never more
    probe.check_bounded(U0)
    print(f"lockstep burst: {sent} commands at {rate:.0f}/s, {plant.samples} samples")


@pytest.mark.realtime
def test_watchdog_after_a_stall_does_not_apply_commands_that_waited_in_the_queue(ctx):
    """A stalled plant (a busy CPU, a GC pause: here its executor is blocked for 0.6 s)
    finds the commands that arrived meanwhile still queued in its subscription (depth
    1000: one second of commands). The controller died 0.1 s into the stall, so when the
    plant runs again its newest command is 0.5 s old, ten times command_timeout: it must
    apply 0 V, not work through the queue and drive the motor with commands that old."""
    plant = PlantNode(context=ctx, parameter_overrides=[Parameter("command_timeout", value=0.05)])
    probe = rosutil.Probe("stall_probe", ctx)
    applied: list[tuple[int, float]] = []  # (sample stamp, u_applied) of each sample

    def on_truth(msg):
        fields, table = diagnostics.rows(msg)
        i_u, i_stamp = fields.index("u_applied"), fields.index("stamp")
        applied.extend((round(r[i_stamp] * 1e9), r[i_u]) for r in table.tolist())

    probe.create_subscription(Float64MultiArray, "plant_truth", on_truth, qos.DIAGNOSTIC)
    stall_now, stalled = threading.Event(), threading.Event()

    def maybe_stall():
        if stall_now.is_set():
            stall_now.clear()
            stalled.set()
            time.sleep(0.6)  # the executor (and so the plant) stands still

    staller = rosutil.Probe("staller", ctx)
    staller.create_timer(0.005, maybe_stall)

    with rosutil.ros_context() as commander_ctx:  # a participant of its own: the controller
        commander = rosutil.Probe("commander", commander_ctx)
        pub = commander.create_publisher(Float64, "motor_voltage", qos.LOOP)
        sent: list[tuple[int, float]] = []
        stop = threading.Event()

        def command():
            i, t0 = 0, time.monotonic()
            while not stop.is_set():
                u = 1.0 + (i % 5000) * 1e-3  # distinct values, all within +-U0
                pub.publish(Float64(data=u))
                sent.append((time.time_ns(), u))
                i += 1
                delay = t0 + i * 0.001 - time.monotonic()
                if delay > 0:
                    time.sleep(delay)

        with rosutil.Spinner(rosutil.executor(ctx, plant, probe, staller)):
            assert rosutil.wait_for(lambda: pub.get_subscription_count() > 0, 10.0)
            thread = threading.Thread(target=command, daemon=True)
            thread.start()
            try:
                sent_values = lambda: {u for _, u in sent}  # noqa: E731
                assert rosutil.wait_for(
                    lambda: len(applied) > 200 and applied[-1][1] in sent_values(), 10.0
                ), "the plant never applied a command"
                stall_now.set()
                assert stalled.wait(5.0)
                time.sleep(0.1)  # commands keep coming for 0.1 s of the stall
            finally:
                stop.set()
                thread.join(5.0)
            last_sent_ns = sent[-1][0]
            n = len(applied)
            assert rosutil.wait_for(lambda: len(applied) > n + 300, 10.0)
            commander.destroy_node()

    late = [(t, u) for t, u in applied if t > last_sent_ns + 0.05e9 + SLACK * 1e9 and u != 0.0]
    if late:
        age = (late[-1][0] - last_sent_ns) * 1e-9
        pytest.fail(
            f"{len(late)} samples after the stall applied queued commands (up to "
            f"{age * 1e3:.0f} ms after the last one was sent; command_timeout 50 ms); "
            f"last {late[-1][1]:.3f} V"
        )


# --- processes killed -----------------------------------------------------------------------


def _ros_args(params: dict) -> list[str]:
    out = ["--ros-args"]
    for k, v in params.items():
        out += ["-p", f"{k}:={v}"]
    return out


def start_plant(processes):
    return processes.start(
        [str(BIN / "theodolite-plant"), *_ros_args({"command_timeout": COMMAND_TIMEOUT})]
    )


def start_controller(processes, feedback_timeout=FEEDBACK_TIMEOUT):
    params = {**RAMP, "feedback_timeout": feedback_timeout}
    return processes.start([str(BIN / "theodolite-controller"), *_ros_args(params)])


GAINS = ControllerConfig.from_values(SCHEMA.merged(SCHEMA.defaults(), RAMP)).gains()


class LoopProbe(rosutil.Probe):
    """Watches a loop of node processes: every message with its source timestamp (the
    publisher's system clock at publication), and for the encoder its stamp too; the
    rows of plant_truth and controller_state (batched) with their sample's stamp, on the
    same system clock."""

    def __init__(self, ctx):
        super().__init__("fault_probe", ctx)
        # (source time, stamp, angle, velocity)
        self.encoder: list[tuple[int, int, float, float]] = []
        self.applied: list[tuple[int, float]] = []
        self.command: list[tuple[int, float]] = []
        self.state: list[tuple[int, list]] = []
        self.create_subscription(JointState, "encoder", self._on_encoder, qos.LOOP)
        self.create_subscription(Float64MultiArray, "plant_truth", self._on_truth, qos.DIAGNOSTIC)
        self.create_subscription(Float64, "motor_voltage", self._on_command, qos.LOOP)
        self.state_sub = self.create_subscription(
            Float64MultiArray, "controller_state", self._on_state, qos.DIAGNOSTIC
        )

    def _on_encoder(self, msg, info):
        stamp = msg.header.stamp
        self.encoder.append(
            (
                info["source_timestamp"],
                stamp.sec * 10**9 + stamp.nanosec,
                msg.position[0],
                msg.velocity[0],
            )
        )

    def _on_truth(self, msg):
        fields, table = diagnostics.rows(msg)
        i_u, i_stamp = fields.index("u_applied"), fields.index("stamp")
        for row in table.tolist():
            self.applied.append((round(row[i_stamp] * 1e9), row[i_u]))

    def _on_command(self, msg, info):
        self.command.append((info["source_timestamp"], msg.data))

    def _on_state(self, msg):
        fields, table = diagnostics.rows(msg)
        i_stamp = fields.index("stamp")
        for row in table.tolist():
            self.state.append((round(row[i_stamp] * 1e9), row))

    def wait_encoder_until(self, stamp_s: float, timeout: float = 10.0):
        """Wait until this probe has the encoder sample of a row it has: rows come in
        batches, so a probe slow on the 1 kHz encoder can hold rows of samples it has
        not taken yet."""
        last = round(stamp_s * 1e9)
        assert rosutil.wait_for(
            lambda: any(s >= last for _, s, _, _ in self.encoder[-2000:]), timeout
        ), "the probe never got the encoder sample of its last controller_state row"

    @staticmethod
    def after(log, t_ns):
        return [(t, v) for t, v in list(log) if t > t_ns]

    def running(self, since_ns: int, n: int = 200) -> bool:
        """The loop runs: ``n`` controller samples and applied voltages since ``since_ns``,
        and the last 20 applied voltages are not 0 V (the ramp needs a few volts)."""
        applied = self.after(self.applied, since_ns)
        return (
            len(self.after(self.state, since_ns)) >= n
            and len(applied) >= n
            and all(v != 0.0 for _, v in applied[-20:])
        )

    def driving(self, window: int = 50) -> bool:
        """The controller's last ``window`` commands and the plant's last applied voltages
        are all non-zero: a moment to kill one of them (on a loaded machine the
        controller now and then sees a sample older than feedback_timeout and sends 0 V
        for a while; killing it then would not test the watchdog)."""
        commands, applied = list(self.command)[-window:], list(self.applied)[-window:]
        return (
            len(commands) == window
            and all(v != 0.0 for _, v in commands)
            and all(v != 0.0 for _, v in applied)
        )


def final_zero_run(log):
    """(source time of the first message of the final run of 0.0, run length, last
    non-zero message before it)."""
    entries = list(log)
    i = len(entries)
    while i > 0 and entries[i - 1][1] == 0.0:
        i -= 1
    assert 0 < i < len(entries), "no 0 V at the end, or never anything else"
    return entries[i][0], len(entries) - i, entries[i - 1]


def replay_ok(state, row) -> bool:
    """Does one controller_step from ``state`` give exactly ``row`` (state and voltage)?"""
    S = np.array(state, dtype=float)
    u = controller_step(S, GAINS, row[COL["y"]], row[COL["ref"]])
    return u == row[COL["u"]] and np.array_equal(S, row[S0 : S0 + N_STATE])


def replay_from_reset(encoder, rows) -> tuple[int, int]:
    """Replay a controller episode from the reset state at its first sample through
    ``rows`` (every controller_state row it published, in order): TD at rest at the
    angle y0 of the first sample, ESO z1 = y0, all else 0, ramp from y0; one
    controller_step per sample it published a row for, on the angle the row says it
    read. Samples are placed on the plant's 1 ms stamp grid, so a sample this busy
    probe missed on the encoder does not shift the others. A sample without a row was
    answered in an outage (older than feedback_timeout): 0 V out, state frozen; at the
    first row after one, ESO z1 and z2 are re-seeded from that sample's angle and
    velocity (from the encoder; should the probe have missed that sample too, the
    replay takes the row's state and goes on). Every other row must come out exactly.
    Returns (samples, samples answered in an outage)."""
    period = round(GAINS[G_H] * 1e9)
    seen = {stamp: (y, w) for _, stamp, y, w in encoder}
    first = rows[0]
    assert first[COL["t"]] == 0.0, "not the episode's first row"
    # the row's stamp travels as float seconds (about 0.24 us resolution)
    t0 = round(first[COL["stamp"]] * 1e9)

    def index_of(row) -> int:
        k = round((row[COL["stamp"]] * 1e9 - t0) / period)
        assert abs(row[COL["stamp"]] * 1e9 - (t0 + k * period)) < 5_000, row
        return k

    by_index = {index_of(row): row for row in rows}
    y0 = first[COL["y"]]
    mpr = GAINS[G_MPR]
    S = np.zeros(N_STATE)
    S[S_V1] = S[S_Z1] = y0 * mpr
    outage = frozen = 0
    for k in range(max(by_index) + 1):
        row = by_index.get(k)
        if row is None:  # answered stale: 0 V, frozen
            S[S_U] = 0.0
            outage = True
            frozen += 1
            continue
        y = row[COL["y"]]
        stamp = t0 + k * period
        assert stamp not in seen or seen[stamp][0] == y, "the row's angle is the encoder's"
        got = np.asarray(row[S0 : S0 + N_STATE])
        if outage:
            outage = False
            if stamp not in seen:
                S[:] = got  # its re-seed velocity was not seen: go on from the row
                continue
            w = seen[stamp][1]
            S[S_Z1], S[S_Z2] = y * mpr, w * mpr
        t = k * GAINS[G_H]
        ref = reference_at("ramp", t, RAMP["reference_target"], RAMP["reference_rate"], y0)
        u = controller_step(S, GAINS, y, ref)
        assert row[COL["t"]] == t and row[COL["ref"]] == ref, (row, t)
        if not (u == row[COL["u"]] and np.array_equal(S, got)):
            which = [f for f, a, b in zip(FIELDS[S0:], S, got, strict=False) if a != b]
            raise AssertionError(
                f"sample {k} of the new controller's episode (t = {t:.3f} s) differs "
                f"from the replay from reset in {which}: {S.tolist()} != {got.tolist()}"
            )
    return max(by_index) + 1, frozen


def check_alive(*procs):
    for proc in procs:
        assert proc.poll() is None, procutil.output(proc)


def start_loop(processes, probe, feedback_timeout):
    plant = start_plant(processes)
    controller = start_controller(processes, feedback_timeout)
    assert rosutil.wait_for(lambda: probe.running(0), START), procutil.output(
        plant
    ) + procutil.output(controller)
    check_alive(plant, controller)
    assert rosutil.wait_for(probe.driving, 30.0, period=0.001), "the loop never drove steadily"
    return plant, controller


def kill_and_wait_for_zero(proc, probe, series, zeros: int, who: str) -> int:
    """SIGKILL ``proc`` (its own session: only that process) and wait until ``series``
    holds ``zeros`` samples of 0 V after the kill; the kill time (ns, wall clock)."""
    kill_ns = time.time_ns()
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(10)
    assert rosutil.wait_for(
        lambda: sum(1 for _, v in probe.after(series, kill_ns) if v == 0.0) >= zeros, 15.0
    ), f"the {who} did not go to 0 V"
    return kill_ns


@pytest.mark.realtime
@pytest.mark.timeout(240)
def test_controller_killed_plant_applies_zero_then_new_controller_takes_over(ctx, processes):
    probe = LoopProbe(ctx)
    with rosutil.Spinner(rosutil.executor(ctx, probe)):
        plant, controller = start_loop(processes, probe, CALM_FEEDBACK_TIMEOUT)
        kill_ns = kill_and_wait_for_zero(controller, probe, probe.applied, 500, "plant")
        zero_stamp, run, (_, last_u) = final_zero_run(probe.applied)
        last_cmd_ns = max(t for t, _ in list(probe.command))
        check_alive(plant)

        # The plant is stopped (SIGSTOP) while the new controller comes up, and continued
        # once this probe has matched its controller_state: so the probe gets every row
        # from its first sample on (without, it may miss the first ones to discovery).
        matched = probe.state_sub.get_publisher_count()
        os.killpg(plant.pid, signal.SIGSTOP)
        try:
            t_new = time.time_ns()
            new_controller = start_controller(processes, CALM_FEEDBACK_TIMEOUT)
            assert rosutil.wait_for(
                lambda: probe.state_sub.get_publisher_count() > matched, START
            ), procutil.output(new_controller)
            time.sleep(0.3)  # the writer's side of the match: a moment after the reader's
        finally:
            os.killpg(plant.pid, signal.SIGCONT)
        assert rosutil.wait_for(lambda: probe.running(t_new), START), procutil.output(
            new_controller
        )
        # the axis follows the new ramp from where it stood
        y0 = probe.after(probe.state, t_new)[0][1][COL["y"]]
        assert rosutil.wait_for(lambda: probe.state[-1][1][COL["y"]] > y0 + 0.01, 30.0)
        rows = [r for t, r in probe.after(probe.state, t_new)]
        probe.wait_encoder_until(rows[-1][COL["stamp"]])
        check_alive(plant, new_controller)

    after_kill = (zero_stamp - kill_ns) * 1e-9
    held = (zero_stamp - last_cmd_ns) * 1e-9
    print(
        f"controller SIGKILL: the plant's first 0 V sample is stamped {after_kill * 1e3:.1f} ms "
        "after the kill, "
        f"{held * 1e3:.1f} ms after the controller's last command (command_timeout "
        f"{COMMAND_TIMEOUT * 1e3:g} ms); {last_u:.3f} V held until then; 0 V for {run} samples"
    )
    assert held > COMMAND_TIMEOUT - 0.001, "the watchdog did not hold the last command"
    assert after_kill <= COMMAND_TIMEOUT + SLACK, (
        f"0 V only {after_kill * 1e3:.0f} ms after the kill: the plant went on applying "
        "commands that had waited in its queue (the watchdog times the last command "
        "from when it was taken from the queue, not from when it arrived); plant log:\n"
        + procutil.output(plant)
    )
    # nothing but 0 V between the trip and the new controller's first command
    assert all(v == 0.0 for t, v in list(probe.applied) if zero_stamp <= t < t_new)

    # the new controller: its first sample was an episode start with everything reset
    # (the probe may miss its first controller_state messages while discovery matches
    # them up; so the episode is replayed from its first sample, on the angles this
    # probe saw on the encoder, up to the first row that arrived)
    assert np.isfinite(np.array(rows)).all()
    samples, frozen = replay_from_reset(probe.encoder, rows)
    print(
        f"new controller: replayed from the reset state over {samples} samples "
        f"({frozen} of them answered in an outage)"
    )


@pytest.mark.realtime
@pytest.mark.timeout(240)
def test_plant_killed_controller_outputs_zero_then_resumes_with_a_new_plant(ctx, processes):
    probe = LoopProbe(ctx)
    with rosutil.Spinner(rosutil.executor(ctx, probe)):
        plant, controller = start_loop(processes, probe, FEEDBACK_TIMEOUT)
        kill_ns = kill_and_wait_for_zero(plant, probe, probe.command, 300, "controller")
        zero_ns, run, (_, last_u) = final_zero_run(probe.command)
        last_state = list(probe.state)[-1][1]
        t_zero_end = time.time_ns()
        zeros = [v for t, v in list(probe.command) if zero_ns <= t < t_zero_end]
        check_alive(controller)

        t_new = time.time_ns()
        new_plant = start_plant(processes)
        assert rosutil.wait_for(lambda: probe.running(t_new), START), procutil.output(new_plant)
        # the new plant is driven: it turns towards the (moved on) reference
        assert rosutil.wait_for(lambda: probe.state[-1][1][COL["y"]] > 0.01, 30.0)
        rows = [r for t, r in probe.after(probe.state, t_new)]
        probe.wait_encoder_until(rows[-1][COL["stamp"]])
        check_alive(new_plant, controller)

    stamp_ns = round(last_state[COL["stamp"]] * 1e9)
    after_kill = (zero_ns - kill_ns) * 1e-9
    age = (zero_ns - stamp_ns) * 1e-9
    print(
        f"plant SIGKILL: controller at 0 V {after_kill * 1e3:.1f} ms after the kill, "
        f"{age * 1e3:.1f} ms after the last sample's stamp (feedback_timeout "
        f"{FEEDBACK_TIMEOUT * 1e3:g} ms); last command {last_u:.3f} V; "
        f"{len(zeros)} commands of 0 V while the plant was away"
    )
    # the stamp travels as float seconds in controller_state: +-1 us
    assert age > FEEDBACK_TIMEOUT - 0.001, "0 V before the sample was feedback_timeout old"
    assert after_kill <= FEEDBACK_TIMEOUT + SLACK
    assert len(zeros) >= 250 and set(zeros) == {0.0}

    # the first returning sample: ESO z1, z2 re-seeded, z3, TD and profile clock kept
    first = rows[0]
    assert first[COL["stamp"]] > last_state[COL["stamp"]]
    assert first[COL["t"]] > last_state[COL["t"]]  # the episode goes on
    assert first[COL["y"]] == 0.0  # the new plant, at rest at its initial angle
    state = np.array(last_state[S0 : S0 + N_STATE])
    state[S_U] = 0.0  # what was sent meanwhile
    state[S_Z1] = first[COL["y"]] * GAINS[G_MPR]
    state[S_Z2] = 0.0  # the returning sample's velocity: at rest
    assert replay_ok(state, first), "resumed from an unexpected state"
    assert np.isfinite(np.array(rows)).all()
