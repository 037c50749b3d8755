"""The ``controller`` node: ADRC / NTSM-ADRC at 1 kHz on the encoder (docs/graph.md).

Timing. Every encoder sample is answered as it arrives: the plant's schedule is the
loop's, and a sample that waited for a tick of ours would wait up to a period
(measured: commands applied in time 78 % when samples that came early waited for a
tick, BENCHMARKS.md). Every distinct sample (stamp, episode) gets exactly one
command: a republished one (the lockstep plant waiting for an answer that was lost)
is answered only if it has not been yet, so the numbers a run produces do not depend
on callback order, which is what makes lockstep (the plant waits for the answer
before integrating on) deterministic. A timer of period ``sample_time`` is the
feedback watchdog: on the system clock in realtime; on the steady clock with
``use_sim_time``, where it reads the node's simulated clock, so that the node stays
on EventsExecutor (whose timers do not follow /clock) and in lockstep no timer wakes
it per simulated sample.

Episodes. An episode starts at ``~/reset`` (at the next sample), when the encoder's
episode number (header.frame_id) changes, or when ``reference_mode`` changes (a profile
starts at its beginning, from where the axis is). At its first sample the TD and ESO restart
at rest at the measured angle, and the profile clock starts: the reference at a sample
is evaluated at t = k*T, k = (stamp - stamp of the episode's first sample)/T rounded:
the sample index on the time base of the encoder stamps (the controller's /clock in
lockstep, the shared system clock in realtime), so the profile is exactly reproducible
and equals the offline simulator's. ``ramp`` starts from the angle
measured at that first sample, and ``identify`` (the plant identification experiment,
``reference_scale`` times its nominal length) is laid on it: no message crosses
processes in time with the samples, so in lockstep the experiment is exactly
repeatable. ``topic`` uses the latest ``reference`` message (reference_source).
The ``excitation`` (adrc_controller.excitation), when on, is played on the same sample
index, from the episode's first sample, and recorded in each row.

Reconfiguration. Parameters come from :data:`config.SCHEMA` through ParameterGuard:
a change (one or an atomic set) is checked as a whole and refused with the reason,
old gains kept. An accepted set is one ControllerConfig object that the next tick
swaps in with Controller.configure (state kept: bumpless), so it is never half
applied. ``sample_time`` is read-only: the period is the plant's and is set at start.

Safety. A sample older than ``feedback_timeout`` (clock now - stamp) makes the output
0 V, with one log line (at most one a second, with the running count), at every tick
until fresh samples return. Before the loop has run (the node started after the
plant: the first sample it gets can be one DDS held from before) that is the start-up
wait, logged as info and not counted as an outage. The controller is frozen meanwhile:
the ESO does not step with stale data and the TD waits with it.
The ESO's input is set to the 0 V actually sent, and on resumption z1 and z2 are
re-seeded from the returning sample (angle, and velocity if the encoder reports it),
because the shaft may have coasted while nobody watched; z3 (the load estimate) is
kept, being the best guess of a disturbance that outlasts a dropout.

Hostile input. An angle beyond ``ANGLE_LIMIT`` (1e6 rad), from the encoder or the
reference topic, is not taken: such a sample is answered with 0 V like one without a
finite position, such a reference is ignored and the previous one kept, each with a
throttled warning. Should the state still become non-finite (gains whose products
overflow on a large error), that is logged as an error and the TD and ESO are
re-seeded at rest at the sample's angle, so the loop revives by itself; the sample
that showed it gets 0 V.
"""

from __future__ import annotations

import math
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from theodolite_common import qos
from theodolite_common.backpressure import WaitingPublisher
from theodolite_common.diagnostics import RowBatcher, batch_spec
from theodolite_common.intake import take_pending
from theodolite_common.joint_cdr import JointReader, float64_cdr
from theodolite_common.node_main import EventsLoop, run
from theodolite_common.ros_params import ParameterGuard
from theodolite_common.scheduling import priority_spec
from theodolite_common.schema import Schema
from theodolite_common.units import ANGLE_LIMIT
from theodolite_common.watch import SourceWatch, Throttle

from . import excitation
from .config import G_MPR, LAW_CODE, SCHEMA, ControllerConfig
from .controller import (
    N_STATE,
    S_EXC,
    S_U,
    S_UCMD,
    S_V1,
    S_V2,
    S_Z1,
    S_Z2,
    S_Z3,
    STATE_FIELDS,
    Controller,
    controller_step_excited,
)
from .reference_source import ReferenceSource

JOINT = "vertical_axis"
#: controller_state row layout (docs/graph.md, theodolite_common.diagnostics): row[i] is FIELDS[i]
FIELDS = ("t", "y", "ref") + STATE_FIELDS + ("law", "stamp")
_F_T, _F_Y, _F_REF = 0, 1, 2
_F_S0 = 3  # the controller state vector, in STATE_FIELDS order
_F_LAW, _F_STAMP = _F_S0 + N_STATE, _F_S0 + N_STATE + 1
NODE_SCHEMA = Schema([batch_spec("controller_state"), priority_spec()])
BACKLOG_LIMIT = 64  # queued samples one encoder callback answers at most: bounded work per wake
FLUSH_PERIOD = 0.02  # s wall: a batch of controller_state rows left unfilled this long goes out


# commands go out as bytes: rclpy converts and serializes a message object on every
# publish (the lockstep loop waits for it), bytes it hands to the rmw as they are
_ZERO_V = float64_cdr(0.0)


def _stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class ControllerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("controller", **kwargs)
        self._guard = ParameterGuard(self, SCHEMA, ControllerConfig.from_values, self._accepted)
        # the node's own settings, read-only: beside the control schema, not in it
        own = ParameterGuard(self, NODE_SCHEMA, dict, lambda *_: None).built
        self._config: ControllerConfig = self._guard.built
        self._ctl = Controller(self._config)
        self._S = self._ctl.S[0]  # a view: the state controller_step updates in place
        self._gains = self._ctl.G[0]
        # load the JIT-compiled step now (~0.3 s the first time): at the first sample
        # it would be a stall, answered as a feedback outage
        Controller(self._config).update(0.0, 0.0)

        # the newest sample, and what has been answered
        self._y = 0.0
        self._w = math.nan
        self._stamp = -1
        self._episode: str | None = None
        self._answered: tuple[int, str] | None = None

        # episode / profile
        self._run_episode: str | None = None  # episode number the state belongs to
        self._restart = True  # begin an episode at the next sample
        self._t0 = 0
        self._y0 = 0.0
        self._reference = ReferenceSource(self)
        self._excitation = excitation.design(self._config)

        self._outage = False
        self._ran = False  # a sample has been controlled: a stale one now is an outage
        self._outage_since = 0
        self.outages = 0  # how many times the feedback timed out (for tests and status)
        self.bad_samples = Throttle()  # encoder samples without a usable angle
        self.reseeds = Throttle()  # times the state went non-finite and was re-seeded
        self.backward_stamps = Throttle()  # samples stamped before the one before them

        self._sim_time = self.get_parameter("use_sim_time").value
        self._make_outputs(own["diagnostic_batch"])
        # raw: the samples are read from their CDR (joint_cdr.JointReader)
        self._reader = JointReader(JOINT)
        self._enc_sub = self.create_subscription(
            JointState, "encoder", self._on_encoder, qos.LOOP, raw=True
        )
        self._reference.follow(self._config)
        self.sources = SourceWatch(
            self,
            {
                self._enc_sub.topic_name: self._enc_sub.get_publisher_count,
                self._pub_u.topic_name: lambda: self.count_publishers(self._pub_u.topic_name),
            },
        )
        self.create_service(Trigger, "~/reset", self._on_reset)
        self._period_ns = round(self._config.sample_time * 1e9)
        # no timer on simulated time (EventsLoop): in lockstep the node clock stops
        # with the plant, and samples, not ticks, drive the loop
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.ros_time_timers = False
        # for node_main: real-time scheduling where time does not wait for the loop
        self.thread_priority = 0 if self._sim_time else own["thread_priority"]
        self._timer = self.create_timer(
            self._config.sample_time, self._on_tick, clock=steady if self._sim_time else None
        )
        self._flush_timer = self.create_timer(FLUSH_PERIOD, self._flush_idle, clock=steady)

    def _make_outputs(self, batch: int):
        """motor_voltage and controller_state: on the wall clock a reader that falls
        behind is left behind; on simulated time (lockstep) the loop waits for it
        (theodolite_common.backpressure)."""
        loop_qos, diagnostic_qos = (
            (qos.LOCKSTEP, qos.LOCKSTEP) if self._sim_time else (qos.LOOP, qos.DIAGNOSTIC)
        )
        self._pub_u = self.create_publisher(Float64, "motor_voltage", loop_qos)
        self._pub_state = self.create_publisher(
            Float64MultiArray, "controller_state", diagnostic_qos
        )
        if self._sim_time:
            self._u_out = WaitingPublisher(self, self._pub_u)
            state_out = WaitingPublisher(self, self._pub_state)
        else:
            self._u_out, state_out = self._pub_u, self._pub_state
        self._state_rows = RowBatcher(FIELDS, state_out.publish, batch)
        # rows committed, now and when the idle flush last looked
        self._rows_seen = self._last_rows_seen = 0

    def started(self) -> str:
        """node_main.run logs this once the start-up checks have passed."""
        cfg = self._config
        return (
            f"controller up: {cfg.law} law, {cfg.eso} ESO, {cfg.model_units} units, "
            f"reference {cfg.reference_mode}"
        )

    # ---------------------------------------------------------------- parameters

    def _accepted(self, config: ControllerConfig, changes: dict):
        # ParameterGuard holds it as .built; the next tick swaps it in (see _answer)
        self.get_logger().info(f"accepted {changes}; in force from the next tick")

    @property
    def config(self) -> ControllerConfig:
        """The configuration in force (an accepted change becomes it at the next tick)."""
        return self._config

    # ---------------------------------------------------------------- inputs

    @property
    def bad_references(self) -> Throttle:
        """Reference messages ignored."""
        return self._reference.bad

    @property
    def _ref_in(self):
        return self._reference.intake

    def _on_reset(self, request, response):
        self._restart = True
        response.success = True
        response.message = "TD and ESO cleared and the profile clock restarted at the next sample"
        return response

    def _on_encoder(self, data: bytes):
        self._on_sample(data)
        if not self._sim_time and time.time_ns() - self._stamp > self._period_ns:
            # behind (a stall, a burst): samples queued after this one are answered in
            # this wake, in order, so that the newest is answered now; one per wake
            # would keep the loop behind for as long as the backlog lasts. Each still
            # gets its command: the ESO and TD step once per sample period. (Only when
            # behind: an empty take costs a sixth of the callback.)
            for newer, _info in take_pending(self._enc_sub, BACKLOG_LIMIT):
                self._on_sample(newer)

    def _on_sample(self, data: bytes):
        sample = self._reader.read(data)  # the plant's one-joint layout, read in place
        if sample is None:
            sample = self._any_sample(data)
            if sample is None:
                return
        stamp, episode, y, w = sample
        if stamp == self._stamp and episode == self._episode:
            # a republished sample: the lockstep plant is waiting for its answer
            if self._answered != (stamp, episode):
                self._answer()
            return
        if -ANGLE_LIMIT <= y <= ANGLE_LIMIT:  # (NaN compares false)
            self._y, self._w = y, w
        else:
            # still a sample to answer (lockstep waits for it), but with nothing to control
            # on: _answer sends 0 V and leaves the state alone
            self._y = math.nan
        first = episode != self._episode
        if not first and stamp < self._stamp and self.backward_stamps():
            self.get_logger().warning(
                f"encoder sample stamped {(self._stamp - stamp) * 1e-6:.3f} ms before the one "
                f"before it in episode {episode}: more than one plant on encoder? "
                f"{self.backward_stamps.count} so far"
            )
        self._stamp, self._episode = stamp, episode
        self._answer()

    def _any_sample(self, data: bytes) -> tuple[int, str, float, float] | None:
        """A JointState of another layout (more joints, no names, ...), read as rclpy
        reads it: (stamp, episode, position, velocity) of our joint, NaN where absent."""
        try:
            msg = deserialize_message(data, JointState)
        except Exception:  # damaged CDR from a raw publisher (rclpy raises several kinds)
            if self.bad_samples():
                self.get_logger().warning(
                    f"encoder message that is no JointState ({len(data)} bytes) ignored; "
                    f"{self.bad_samples.count} bad samples so far"
                )
            return None
        names = msg.name
        i = 0 if not names or names[0] == JOINT else (names.index(JOINT) if JOINT in names else -1)
        y = msg.position[i] if 0 <= i < len(msg.position) else math.nan
        w = msg.velocity[i] if 0 <= i < len(msg.velocity) else math.nan
        return _stamp_ns(msg.header.stamp), msg.header.frame_id, y, w

    # ---------------------------------------------------------------- the loop

    def _on_tick(self):
        if self._episode is None:
            return  # no sample yet: nothing to answer (a command now would be a stray one)
        if self._stale():
            self._enter_outage()  # and 0 V at every tick while the encoder is silent

    def _stale(self) -> bool:
        age = self.get_clock().now().nanoseconds - self._stamp
        return age > self._config.feedback_timeout * 1e9

    def _answer(self):
        """One sample: swap in accepted gains, then control (or 0 V if stale)."""
        self._answered = (self._stamp, self._episode)
        built = self._guard.built
        if built is not self._config:
            if built.reference_mode != self._config.reference_mode:
                # a profile starts at its beginning, from where the axis is: not at the
                # running episode's k (an identify profile's last level is 1 deg off)
                self._restart = True
            self._ctl.configure(built)
            self._config = built
            self._gains = self._ctl.G[0]
            self._reference.follow(built)
            self._excitation = excitation.design(built)
        if self._stale():
            self._enter_outage()
            return
        if self._y != self._y:  # NaN: an unusable sample
            self._send_zero()
            if self.bad_samples():
                self.get_logger().warning(
                    f"encoder sample without a usable {JOINT} position (finite, "
                    f"|y| <= {ANGLE_LIMIT:g} rad): 0 V; {self.bad_samples.count} so far"
                )
            return
        if self._outage:
            self._leave_outage()
        if self._restart or self._episode != self._run_episode:
            self._begin_episode()
        cfg = self._config
        # episode time k*T, k the sample index from the stamps: formed exactly as the
        # offline batch simulator forms it, so a profile matches it bit for bit
        k = round((self._stamp - self._t0) / self._period_ns)
        t = k * cfg.sample_time
        y = self._y
        ref = self._reference.at(cfg, k, t, self._y0)
        d = 0.0 if self._excitation is None else self._excitation.at(k)
        S = self._S
        u = controller_step_excited(S, self._gains, y, ref, d)
        if not math.isfinite(S[S_V1] + S[S_V2] + S[S_Z1] + S[S_Z2] + S[S_Z3] + S[S_UCMD]):
            # the limiter made it 0 V, and a NaN state stays NaN: start again from here
            self._reseed(y)
            u = 0.0
        self._u_out.publish(float64_cdr(u))
        d = self._state_rows.next_row()
        d[_F_T], d[_F_Y], d[_F_REF] = t, y, ref
        d[_F_S0:_F_LAW] = self._S
        d[_F_LAW] = LAW_CODE[cfg.law]
        d[_F_STAMP] = self._stamp * 1e-9
        self._state_rows.commit()
        self._rows_seen += 1
        self._ran = True

    def _flush_idle(self):
        """Send the rows of a batch that is not filling: an episode or the feedback ended."""
        if self._rows_seen == self._last_rows_seen:
            self._state_rows.flush()
        self._last_rows_seen = self._rows_seen

    def _begin_episode(self):
        self._state_rows.flush()  # the old episode's last rows
        self._restart = False
        self._run_episode = self._episode
        self._t0 = self._stamp
        self._y0 = self._y
        self._ctl.reset(self._y)

    def _reseed(self, y: float):
        if self.reseeds():
            state = ", ".join(f"{k} {v:g}" for k, v in zip(STATE_FIELDS, self._S, strict=True))
            self.get_logger().error(
                f"controller state became non-finite ({state}): TD and ESO re-seeded at "
                f"rest at y = {y:g} rad, 0 V for this sample; {self.reseeds.count} so far"
            )
        self._ctl.reset(y)

    def _send_zero(self):
        self._S[S_U] = self._S[S_EXC] = 0.0  # what the ESO will see as applied on resuming
        self._u_out.publish(_ZERO_V)

    def _enter_outage(self):
        self._send_zero()
        if self._outage:
            return
        self._outage = True
        self._outage_since = self._stamp
        age = (self.get_clock().now().nanoseconds - self._stamp) * 1e-9
        timeout = f"feedback_timeout {self._config.feedback_timeout * 1e3:g} ms"
        if not self._ran:  # the start-up wait: nothing was lost
            self.get_logger().info(
                f"waiting for a fresh encoder sample (the newest is {age * 1e3:.1f} ms old, "
                f"{timeout}): output 0 V until one comes"
            )
            return
        self.outages += 1
        self.get_logger().error(
            f"encoder sample is {age * 1e3:.1f} ms old ({timeout}): output 0 V, controller "
            f"frozen (outage {self.outages})",
            throttle_duration_sec=1.0,
        )

    def _leave_outage(self):
        self._outage = False
        if not self._ran:
            self.get_logger().info("fresh encoder samples: control starts")
            return
        k = self._gains[G_MPR]
        self._S[S_Z1] = self._y * k
        self._S[S_Z2] = self._w * k if math.isfinite(self._w) else 0.0
        gap = (self._stamp - self._outage_since) * 1e-9
        self.get_logger().info(
            f"encoder samples back after {gap:.3f} s: control resumes (outage {self.outages})",
            throttle_duration_sec=1.0,
        )

    def destroy_node(self):
        self._reference.destroy()
        super().destroy_node()

    def shutdown(self):
        """0 V on the way out, so that the motor does not keep the last command. After
        Ctrl-C the context is already shut down and nothing can be sent: then the plant's
        command watchdog (realtime) is what brings the driver to 0 V."""
        self.get_logger().info(f"controller stopped; feedback outages {self.outages}")
        if self.context.ok():
            self._u_out.publish(_ZERO_V)
            self._state_rows.flush()


def main(args=None) -> int:
    return run(ControllerNode, args, executor_factory=EventsLoop)


if __name__ == "__main__":
    raise SystemExit(main())
