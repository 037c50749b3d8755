"""The ``plant`` node: the theodolite's servo hardware, emulated (docs/graph.md).

Publishes ``encoder`` (JointState, joint ``vertical_axis``: position rad, velocity
rad/s, effort = motor torque kT*i in N*m; ``frame_id`` = episode number),
``plant_truth`` (Float64MultiArray, a row of ``ROW_FIELDS`` per sample, among them
``u_applied``, what the driver applied during the sample just integrated; several
rows a message, :mod:`theodolite_common.diagnostics`) and, in lockstep, ``/clock``.
Subscribes ``motor_voltage`` (Float64, V), held until the next one; in realtime it is
read at each tick (an :class:`~theodolite_common.intake.Intake`). Service ``~/reset``.
QoS per topic from :mod:`theodolite_common.qos`.

Clock modes (parameter ``clock_mode``, fixed at start):

* ``realtime``: sample g is due at t0 + g*T on the node clock (system time, or /clock
  with use_sim_time). A thread of its own (:class:`~theodolite_common.sampler.Sampler`;
  on use_sim_time a 1 ms timer) produces every sample that is due, so a late tick
  catches up instead of shifting the schedule; stamps are the due times. More than
  ``MAX_CATCH_UP`` samples behind (a stall), it skips ahead and says so. The command
  watchdog applies 0 V after ``command_timeout`` without a valid command.
* ``lockstep``: the plant is the time source. It publishes /clock and sample g (sim
  time ``LOCKSTEP_EPOCH_NS`` + g*T, monotonic across resets), then integrates sample
  g+1 only when the next command arrives; while it waits it publishes /clock and the
  encoder sample again (same stamp; its plant_truth row is not repeated)
  every ``RESEND_PERIOD`` of wall time. A reset publishes the new episode's first
  sample at once, with a new stamp, and discards the next command: the answer to the
  sample before the reset (not when nothing publishes motor_voltage). Should nothing
  follow the discarded command for ``GIVE_UP_DISCARD``, it was the answer to the new
  sample after all and is applied, so a reset never deadlocks the loop. There is no
  watchdog: time does not pass without commands.

Invalid commands: NaN/inf are dropped with a throttled warning and the held voltage
stays (in lockstep the dropped command still answers its sample); values beyond
+-U0 are clamped.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from theodolite_common import qos
from theodolite_common.backpressure import WaitingPublisher
from theodolite_common.diagnostics import RowBatcher, batch_spec
from theodolite_common.intake import Intake
from theodolite_common.joint_cdr import JointSample, read_float64
from theodolite_common.node_main import STOP, EventsLoop, run
from theodolite_common.ros_params import ParameterGuard
from theodolite_common.sampler import Sampler
from theodolite_common.scheduling import priority_spec
from theodolite_common.schema import ParamSpec, Schema
from theodolite_common.units import ANGLE_LIMIT
from theodolite_common.watch import SourceWatch, Throttle

from .config import SCHEMA, PlantConfig
from .model import TRUTH_FIELDS, Plant

CLOCK_MODES = ("realtime", "lockstep")

NODE_SCHEMA = Schema(
    [
        ParamSpec(
            "clock_mode",
            "realtime",
            "realtime: 1 kHz on the node clock, deadline-scheduled; lockstep: the plant "
            "publishes /clock and advances one sample per motor_voltage command",
            "",
            choices=CLOCK_MODES,
            read_only=True,
        ),
        ParamSpec(
            "command_timeout",
            0.05,
            "realtime: with no valid motor_voltage command for this long the driver "
            "applies 0 V until the next one",
            "s",
            # from two periods (one late command is no outage) to what a servo may run
            # unwatched at full voltage; a bigger value would switch the watchdog off
            lo=0.002,
            hi=2.0,
        ),
        ParamSpec(
            "initial_angle",
            0.0,
            "angle the plant starts at, and returns to at rest on ~/reset",
            "rad",
            lo=-ANGLE_LIMIT,
            hi=ANGLE_LIMIT,
        ),
        ParamSpec("publish_truth", True, "publish plant_truth every sample", ""),
        batch_spec("plant_truth"),
        ParamSpec(
            "clock_period",
            0.01,
            "lockstep: /clock is published for the samples whose episode time is a "
            "multiple of this, for an episode's last sample and with every resend; the "
            "loop nodes take time from the samples' stamps, so /clock need not wake "
            "every node at every sample",
            "s",
            lo=0.0,
            hi=1.0,
        ),
        ParamSpec(
            "episode_samples",
            0,
            "lockstep: after this many samples of an episode the plant holds (time stops, "
            "nothing is published) until the next ~/reset; 0 runs on",
            "",
            lo=0,
            hi=10**9,
            integer=True,
        ),
        priority_spec(),
    ]
)
FULL_SCHEMA = Schema([*SCHEMA, *NODE_SCHEMA])

JOINT = "vertical_axis"
RESEND_PERIOD = 0.1  # s wall: a lockstep sample nobody answered goes out again
GIVE_UP_DISCARD = 1.0  # s wall: a command discarded after a reset was the real answer
MAX_CATCH_UP = 50  # samples one realtime tick may produce before it skips ahead
LOCKSTEP_EPOCH_NS = 1_000_000_000  # sim time of sample 0: time 0 reads as "no clock yet"
_I_MOTOR = TRUTH_FIELDS.index("T_motor")
#: a plant_truth row: the model's truth, then the sample's stamp (s, as controller_state
#: carries it), by which a reader matches rows to encoder samples exactly, then what the
#: encoder message of that sample said (its position and velocity, its frame_id as the
#: episode number; its effort is T_motor): a bag of the rows alone (a lockstep recorder
#: that leaves out the per-sample topics, BENCHMARKS.md) loses nothing of the encoder
ROW_FIELDS = (*TRUTH_FIELDS, "stamp", "position", "velocity", "episode")
_I_STAMP = len(TRUTH_FIELDS)
_I_POSITION, _I_VELOCITY, _I_EPISODE = _I_STAMP + 1, _I_STAMP + 2, _I_STAMP + 3


@dataclass(frozen=True)
class NodeSettings:
    clock_mode: str
    command_timeout: float
    initial_angle: float
    publish_truth: bool
    clock_period: float
    episode_samples: int
    diagnostic_batch: int
    thread_priority: int


def build(values: dict) -> tuple[PlantConfig, NodeSettings]:
    """The plant config and node settings of a full, schema-checked parameter set."""
    plant = {k: v for k, v in values.items() if k in SCHEMA}
    node = {k: v for k, v in values.items() if k in NODE_SCHEMA}
    return PlantConfig.from_values(plant), NodeSettings(**node)


def _warm_up(config: PlantConfig):
    """Load the JIT-compiled functions now: the first call takes ~0.2 s, a stall the
    realtime schedule would then have to skip."""
    scratch = Plant(config)
    scratch.step_one(0.0)
    scratch.measure_one()
    scratch.truth_into(np.empty(len(TRUTH_FIELDS)))


class PlantNode(Node):
    """The plant; keyword arguments go to :class:`rclpy.node.Node` (context, overrides)."""

    def __init__(self, **node_kwargs):
        super().__init__("plant", **node_kwargs)
        self._guard = ParameterGuard(self, FULL_SCHEMA, build, self._on_parameters)
        self._active = self._wanted = self._guard.built
        self._config, self._settings = self._active
        self.plant = Plant(self._config, angle=self._settings.initial_angle)
        _warm_up(self._config)
        self._period_ns = round(self._config.sample_time * 1e9)
        self.lockstep = self._settings.clock_mode == "lockstep"
        self._sim_time = self.get_parameter("use_sim_time").value
        # for EventsLoop: only the realtime schedule runs a timer on the node clock
        self.ros_time_timers = self._sim_time and not self.lockstep
        # for node_main: real-time scheduling where time does not wait for the loop
        realtime = not (self.lockstep or self._sim_time)
        self.thread_priority = self._settings.thread_priority if realtime else 0

        self.episode = 0
        self.samples = 0  # index g of the sample published last, over all episodes
        self.clamped_commands = 0
        self.watchdog_trips = 0
        self.skipped_samples = 0  # realtime samples never produced: the node fell behind
        self.discarded_commands = 0
        self._dropped = Throttle()  # non-finite commands, counted and logged
        self._u_hold = 0.0
        self._published_wall = time.monotonic()
        self._destroyed = False
        self._build_messages()

        # realtime leaves a reader that falls behind behind; lockstep waits for it
        # (theodolite_common.backpressure)
        loop_qos, diagnostic_qos = (
            (qos.LOCKSTEP, qos.LOCKSTEP) if self.lockstep else (qos.LOOP, qos.DIAGNOSTIC)
        )
        self._enc_pub = self.create_publisher(JointState, "encoder", loop_qos)
        self._truth_pub = self.create_publisher(Float64MultiArray, "plant_truth", diagnostic_qos)
        if self.lockstep:
            self._enc_out = WaitingPublisher(self, self._enc_pub)
            truth_out = WaitingPublisher(self, self._truth_pub)
        else:
            self._enc_out, truth_out = self._enc_pub, self._truth_pub
        self._truth_rows = RowBatcher(
            ROW_FIELDS, truth_out.publish, self._settings.diagnostic_batch
        )
        self._undecodable = Throttle()  # commands whose bytes are no Float64
        if self.lockstep:
            # lockstep answers each command as it arrives; raw, as the realtime take
            self._cmd_sub = self.create_subscription(
                Float64, "motor_voltage", self._on_lockstep_command, qos.LOOP, raw=True
            )
        else:
            # realtime reads the command once per sample, at its tick: an Intake costs
            # no executor wake per command (half the wakes of the node), and its depth
            # of one keeps only the newest, the one a zero-order hold applies: a flood
            # of commands costs the tick one take
            self._cmd_sub = Intake(self, Float64, "motor_voltage", qos.NEWEST, raw=True)
        self.sources = SourceWatch(
            self,
            {
                self._cmd_sub.topic: self._cmd_sub.get_publisher_count,
                self._enc_pub.topic_name: lambda: self.count_publishers(self._enc_pub.topic_name),
            },
        )
        self.create_service(Trigger, "~/reset", self._on_reset)

        if self.lockstep:
            self._clock_pub = self.create_publisher(ClockMsg, "/clock", qos.CLOCK)
            # the plant is the clock: on use_sim_time its own /clock subscription would
            # wake it every sample to read back what it has just sent (measured: the
            # loop across processes 2.5-2.9x real time with it, 3.6-4.1x without); its
            # clock is set from each sample instead (a clock of the TimeSource follows
            # it after detach_node, without a subscription)
            self._own_clock = self._sim_time
            if self._own_clock:
                self._time_source.detach_node()
            self._clock_every = self._samples_per_clock()
            self._discard = False
            self._discarded: float | None = None  # the command discarded at the last reset
            self._discarded_at = 0.0
            self._held = False  # episode_samples reached: wait for a reset
            self._episode_index = 0  # index within the episode of the sample published last
            # wall time: the node clock may be the /clock this node itself drives
            wall = Clock(clock_type=ClockType.STEADY_TIME)
            self._timer = self.create_timer(RESEND_PERIOD / 5, self._on_resend, clock=wall)
            self._publish_sample()
        else:
            self._t0: int | None = None
            self._next = 0  # index of the next sample to produce
            self._fresh = True  # the next sample starts an episode: publish, don't integrate
            self._last_cmd_ns: int | None = None
            self._tripped = False
            self._sampler = None
            if self._sim_time:
                self._timer = self.create_timer(self._config.sample_time, self._on_tick)
            else:
                # on the system clock a thread of its own wakes at the due times, two
                # thread wakes sooner than a timer's callback (theodolite_common.sampler);
                # it starts once the node is spun, as a timer would
                self._sampler = Sampler(self._period_ns, self._on_tick, self._sampler_failed)
                self._timer = self.create_timer(self._config.sample_time, self._start_sampling)
                # a timer ends with the spin; the thread ends with the context at the
                # latest, should nobody stop the node first (a test that drops it)
                self.context.on_shutdown(self._sampler.stop)

    def started(self) -> str:
        """node_main.run logs this once the start-up checks have passed."""
        return (
            f"plant up: {self._settings.clock_mode}, {self._config.model_units} units, "
            f"{self._config.friction} friction, {self._config.effective_substeps} sub-steps, "
            f"at {self._settings.initial_angle:g} rad"
        )

    # --- messages, built once; the loop only writes numbers into them -----------------

    def _build_messages(self):
        # published as bytes: rclpy's conversion and serialization of a JointState were
        # most of the publish (joint_cdr)
        self._enc = JointSample(JOINT, str(self.episode))
        self._scratch_truth = np.empty(len(ROW_FIELDS))  # publish_truth off
        self._clock_msg = ClockMsg()

    def _publish_sample(self, stamp_ns: int | None = None):
        """Publish the plant's current sample: encoder now, its truth row in the next batch."""
        if stamp_ns is None:
            stamp_ns = LOCKSTEP_EPOCH_NS + self.samples * self._period_ns
        theta, omega = self.plant.measure_one()
        publish_truth = self._settings.publish_truth
        # the model writes the truth straight into the batch's message buffer
        truth = self._truth_rows.next_row() if publish_truth else self._scratch_truth
        self.plant.truth_into(truth[:_I_STAMP])
        truth[_I_STAMP] = stamp_ns * 1e-9
        truth[_I_POSITION], truth[_I_VELOCITY], truth[_I_EPISODE] = theta, omega, self.episode
        data = self._enc.write(stamp_ns, theta, omega, truth[_I_MOTOR])
        if self.lockstep:
            clock = self._clock_msg.clock
            clock.sec, clock.nanosec = divmod(stamp_ns, 1_000_000_000)
            i, last = self._episode_index, self._settings.episode_samples - 1
            if i % self._clock_every == 0 or i == last:
                self._clock_pub.publish(self._clock_msg)
        self._enc_out.publish(data)
        if self.lockstep and self._own_clock:
            self._time_source.clock_callback(self._clock_msg)  # after: off the loop's path
        if publish_truth:
            self._truth_rows.commit()
        self._published_wall = time.monotonic()

    def _integrate(self, u: float):
        """Integrate one sample with ``u`` held; parameter changes land here, between samples."""
        self._take_parameters()
        self.plant.step_one(u)

    def _take_parameters(self):
        if self._wanted is not self._active:
            self._active = self._wanted
            self._config, self._settings = self._active
            self.plant.reconfigure(self._config)
            if self.lockstep:
                self._clock_every = self._samples_per_clock()

    def _samples_per_clock(self) -> int:
        return max(1, round(self._settings.clock_period / self._config.sample_time))

    # --- commands ---------------------------------------------------------------------

    def _on_lockstep_command(self, data: bytes):
        u = read_float64(data)  # raw: a take as a message cost twice as much (BENCHMARKS.md)
        if u is None:
            u = self._decode_command(data)
        if u is not None:  # bytes that are no command answer nothing: the sample waits
            self._lockstep_command(u)

    def _decode_command(self, data: bytes) -> float | None:
        """A command in a layout other than the little-endian one every rmw here
        sends, as rclpy reads it; None (counted, warned) when it is no Float64."""
        try:
            return deserialize_message(data, Float64).data
        except Exception as err:  # noqa: BLE001 - untrusted bytes: reported, not fatal
            if self._undecodable():
                self.get_logger().warning(
                    f"ignored a motor_voltage that is no Float64 ({err}); "
                    f"{self._undecodable.count} so far"
                )
            return None

    def _on_command(self, u: float, info, now: int):
        if not self._hold(u):
            return
        # the watchdog ages a command from when it was sent, not from when this node
        # got round to it: after a stall of the plant itself, a command that waited in
        # the queue is as old as the dead controller that sent it (``now``: the tick's
        # clock reading, taken once for all the commands it takes)
        if self._sim_time:
            sent = now
        else:
            # without a send time, DDS's receive time: also from before the queue
            sent = info["source_timestamp"] or info["received_timestamp"] or now
        self._last_cmd_ns = min(sent, now)
        if self._tripped:
            self._tripped = False
            self.get_logger().info(
                f"motor_voltage commands are back: driver on (trip {self.watchdog_trips})",
                throttle_duration_sec=1.0,
            )

    def _hold(self, u: float) -> bool:
        """Take ``u`` as the held command; False (and the old one kept) if it is not finite."""
        if not math.isfinite(u):
            if self._dropped():
                self.get_logger().warning(
                    f"dropped motor_voltage {u}: holding {self._u_hold:g} V "
                    f"({self.dropped_commands} dropped so far)"
                )
            return False
        limit = self._config.U0
        if abs(u) > limit:
            self.clamped_commands += 1
            u = math.copysign(limit, u)
        self._u_hold = u
        return True

    # --- realtime -----------------------------------------------------------------------

    def _on_tick(self):
        now = self.get_clock().now().nanoseconds
        if now == 0:
            return  # use_sim_time and no /clock yet
        # the newest command is the one to apply (the intake keeps no other)
        for data, info in self._cmd_sub.take(1):
            u = read_float64(data)  # taken raw: a take as a message cost 10 us of the tick
            if u is None:
                u = self._decode_command(data)
            if u is not None:
                self._on_command(u, info, now)
        if self._t0 is None:
            self._t0 = self._scheduled_call(now)
        elif now < self._t0 + (self._next - 1) * self._period_ns:
            self.get_logger().warning("clock went backwards: restarting the sample schedule")
            self._t0 = now - (self._next - 1) * self._period_ns
        todo = (now - self._t0) // self._period_ns + 1 - self._next
        if todo > MAX_CATCH_UP:
            self.get_logger().warning(
                f"{todo} samples behind the clock: skipping {todo - 1}",
                throttle_duration_sec=1.0,
            )
            self._t0 += (todo - 1) * self._period_ns
            self.skipped_samples += todo - 1
            todo = 1
        for _ in range(todo):
            stamp = self._t0 + self._next * self._period_ns
            if self._fresh:
                self._fresh = False
            else:
                self._integrate(self._driver_voltage(stamp))
            self.samples = self._next
            self._next += 1
            self._publish_sample(stamp)

    def _start_sampling(self):
        self._timer.cancel()
        if not self._sampler.running:
            self._sampler.start()

    def _sampler_failed(self, exc: BaseException):
        try:
            alive = self.context.ok()
        except Exception:  # noqa: BLE001 - the context is destroyed already
            alive = False
        if not alive:
            # the context was shut down under a sampling plant (by whoever owns it, before
            # the node's shutdown): its publish fails, and that is a stop, not a failure
            return
        # the executor would have ended the node's spin with this exception: so does
        # this, and the process exits non-zero (node_main.run reads exit_status)
        self.exit_status = 1
        self.get_logger().fatal(
            f"plant sampling stopped: {type(exc).__name__}: {exc}; driver at 0 V"
        )
        self._u_hold = 0.0
        STOP.set()

    def _scheduled_call(self, now: int) -> int:
        """When the timer call running now was due. The sample schedule starts there,
        not at ``now``: the first call is often late (start-up), and a schedule anchored
        on it would put every later due time up to a period after the timer's own
        phase, each sample then leaving almost a period old (measured: p50 0.95 ms
        after its due time, against 0.2-0.5 ms on the timer's phase)."""
        if self._sampler is not None and self._sampler.first_due is not None:
            return self._sampler.first_due
        until = self._timer.time_until_next_call()
        if until is None or not 0 < until <= self._period_ns:
            return now
        return now + until - self._period_ns

    def _driver_voltage(self, stamp_ns: int) -> float:
        """The held command, or 0 V once it is older than command_timeout (watchdog)."""
        last = self._last_cmd_ns
        if last is not None and stamp_ns - last <= self._settings.command_timeout * 1e9:
            return self._u_hold
        if not self._tripped:
            self._tripped = True
            self.watchdog_trips += 1
            if last is None:
                why = "no motor_voltage command yet"
            else:
                why = f"no motor_voltage command for {self._settings.command_timeout:g} s"
            # throttled: a flapping watchdog must not flood the log (and /rosout) too
            self.get_logger().warning(
                f"{why}: driver applies 0 V until the next one (trip {self.watchdog_trips})",
                throttle_duration_sec=1.0,
            )
        return 0.0

    # --- lockstep -----------------------------------------------------------------------

    def _lockstep_command(self, u: float):
        if self._held:
            return  # the episode is over; nothing is owed
        if self._discard:
            self._discard = False
            self._discarded, self._discarded_at = u, time.monotonic()
            self.discarded_commands += 1
            return
        self._discarded = None
        self._hold(u)  # a dropped command still answers its sample: the old one is held
        self._integrate(self._u_hold)
        self.samples += 1
        self._episode_index += 1
        limit = self._settings.episode_samples
        if limit and self._episode_index >= limit:
            # an episode of exactly `limit` samples: no more load on the machine or
            # the recorder between episodes, and a bag that ends where the episode does
            self._held = True
            self._truth_rows.flush()
            return
        self._publish_sample()

    def _on_resend(self):
        now = time.monotonic()
        if self._discarded is not None and now - self._discarded_at >= GIVE_UP_DISCARD:
            # nothing followed the discarded command: it was the answer to the new sample
            # (the old one was never answered), so apply it rather than wait forever
            self.get_logger().warning("no command followed the one discarded at reset: using it")
            u, self._discarded = self._discarded, None
            self._lockstep_command(u)
            return
        if now - self._published_wall >= RESEND_PERIOD / 5:
            self._truth_rows.flush()  # nobody answers: the rows so far need not wait
        if not self._held and now - self._published_wall >= RESEND_PERIOD:
            self._clock_pub.publish(self._clock_msg)
            self._enc_out.publish(self._enc.data)
            self._published_wall = time.monotonic()

    # --- parameters, reset, shutdown ------------------------------------------------------

    def _on_parameters(self, built, _changes):
        self._wanted = built  # swapped in by the loop before the next sample

    def _on_reset(self, request, response):
        sampler = None if self.lockstep else self._sampler
        if sampler is None:
            return self._reset(request, response)
        with sampler.lock:  # between two samples of the sampling thread
            return self._reset(request, response)

    def _reset(self, _request, response):
        self._truth_rows.flush()  # the old episode's last rows
        self._take_parameters()
        self.plant.reset(self._settings.initial_angle)
        self.episode += 1
        self._enc.set_frame(str(self.episode))
        self._u_hold = 0.0
        if self.lockstep:
            # the answer to the sample published last may still be on its way
            # (nothing is owed once an episode has ended on episode_samples)
            self._discard = self._cmd_sub.get_publisher_count() > 0 and not self._held
            self._discarded = None
            self._held = False
            self._episode_index = 0
            self.samples += 1  # a new stamp, so that a controller sees a new sample
            self._publish_sample()
        else:
            self._fresh = True
        response.success = True
        response.message = (
            f"episode {self.episode}: at rest at {self._settings.initial_angle:g} rad"
        )
        self.get_logger().info(response.message)
        return response

    @property
    def dropped_commands(self) -> int:
        """Commands that were not finite (the one before them held)."""
        return self._dropped.count

    def destroy_node(self):
        # idempotent, as rclpy's own: a test or a caller's finally may destroy it again
        if self._destroyed:
            return
        if not self.lockstep:
            self._stop_sampling()
            self._cmd_sub.destroy()
        self._destroyed = True
        super().destroy_node()

    def _stop_sampling(self):
        if not self._destroyed:  # the timer went with the node
            self._timer.cancel()
        if not self.lockstep and self._sampler is not None:
            self._sampler.stop()

    def shutdown(self):
        """Stop sampling; the driver is left at 0 V (there is no motor to stop)."""
        self._stop_sampling()
        self._u_hold = 0.0
        if self.context.ok() and not self._destroyed:
            self._truth_rows.flush()
        self.get_logger().info(
            f"plant stopped after sample {self.samples} of episode {self.episode}: driver at "
            f"0 V; watchdog trips {self.watchdog_trips}, skipped samples {self.skipped_samples}, "
            f"dropped commands {self.dropped_commands}, clamped {self.clamped_commands}"
        )


def main(args=None) -> int:
    return run(PlantNode, args=args, executor_factory=EventsLoop)


if __name__ == "__main__":
    raise SystemExit(main())
