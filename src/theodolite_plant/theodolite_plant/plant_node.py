"""The ``plant`` node: the theodolite's servo hardware, emulated (docs/graph.md).

Publishes ``encoder`` (JointState, joint ``vertical_axis``: position rad, velocity
rad/s, effort = motor torque kT*i in N*m; ``frame_id`` = episode number),
``plant_truth`` (Float64MultiArray, a row of ``ROW_FIELDS`` per sample, among them
``u_applied``, what the driver applied during the sample just integrated; several
rows a message, :mod:`theodolite_common.diagnostics`) and, in lockstep, ``/clock``.
Subscribes ``motor_voltage`` (Float64, V), held until the next one; in realtime it is
read at each tick (an :class:`~theodolite_common.intake.Intake`). Service ``~/reset``.
QoS per topic from :mod:`theodolite_common.qos`.

The node's settings are :mod:`.node_settings`; its clock modes (parameter
``clock_mode``, fixed at start) each have a module: :mod:`.realtime` (the node clock's
schedule, with a command watchdog) and :mod:`.lockstep` (the plant is the time source,
one sample per command). This module holds what both share: the model, the messages,
the held command, parameters and reset.

Invalid commands: NaN/inf are dropped with a throttled warning and the held voltage
stays (in lockstep the dropped command still answers its sample); values beyond
+-U0 are clamped.
"""

from __future__ import annotations

import math
import time

import numpy as np
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from theodolite_common import qos
from theodolite_common.backpressure import WaitingPublisher
from theodolite_common.diagnostics import RowBatcher
from theodolite_common.joint_cdr import JointSample
from theodolite_common.node_main import EventsLoop, run
from theodolite_common.ros_params import ParameterGuard
from theodolite_common.watch import SourceWatch, Throttle

from .config import PlantConfig
from .lockstep import GIVE_UP_DISCARD, LOCKSTEP_EPOCH_NS, RESEND_PERIOD, LockstepClock
from .model import TRUTH_FIELDS, Plant
from .node_settings import CLOCK_MODES, FULL_SCHEMA, NODE_SCHEMA, NodeSettings, build
from .realtime import MAX_CATCH_UP, RealtimeClock

__all__ = [
    "CLOCK_MODES",
    "FULL_SCHEMA",
    "GIVE_UP_DISCARD",
    "LOCKSTEP_EPOCH_NS",
    "MAX_CATCH_UP",
    "NODE_SCHEMA",
    "RESEND_PERIOD",
    "ROW_FIELDS",
    "NodeSettings",
    "PlantNode",
    "build",
    "main",
]

JOINT = "vertical_axis"
_I_MOTOR = TRUTH_FIELDS.index("T_motor")
#: a plant_truth row: the model's truth, then the sample's stamp (s, as controller_state
#: carries it), by which a reader matches rows to encoder samples exactly, then what the
#: encoder message of that sample said (its position and velocity, its frame_id as the
#: episode number; its effort is T_motor): a bag of the rows alone (a lockstep recorder
#: that leaves out the per-sample topics, BENCHMARKS.md) loses nothing of the encoder
ROW_FIELDS = (*TRUTH_FIELDS, "stamp", "position", "velocity", "episode")
_I_STAMP = len(TRUTH_FIELDS)
_I_POSITION, _I_VELOCITY, _I_EPISODE = _I_STAMP + 1, _I_STAMP + 2, _I_STAMP + 3


def _warm_up(config: PlantConfig):
    """Load the JIT-compiled functions now: the first call takes ~0.2 s, a stall the
    realtime schedule would then have to skip."""
    scratch = Plant(config)
    scratch.step_one(0.0)
    scratch.measure_one()
    scratch.truth_into(np.empty(len(TRUTH_FIELDS)))


class PlantNode(RealtimeClock, LockstepClock, Node):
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
        self._undecodable = Throttle()  # commands whose bytes are no Float64
        self._u_hold = 0.0
        self._published_wall = time.monotonic()
        self._destroyed = False
        self._build_messages()
        self._create_outputs()
        if self.lockstep:
            self._start_lockstep()
        else:
            self._start_realtime()
        self.sources = SourceWatch(
            self,
            {
                self._cmd_sub.topic: self._cmd_sub.get_publisher_count,
                self._enc_pub.topic_name: lambda: self.count_publishers(self._enc_pub.topic_name),
            },
        )
        self.create_service(Trigger, "~/reset", self._on_reset)
        if self.lockstep:
            self._publish_sample()  # the first sample: the loop starts by answering it

    def _create_outputs(self):
        """The encoder and plant_truth publishers, and the batcher of the truth rows."""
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
            self._tick_clock(stamp_ns)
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

    # --- commands ---------------------------------------------------------------------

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
            self._restart_lockstep()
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
