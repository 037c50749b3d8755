"""The plant node's ``lockstep`` clock mode: the plant is the time source.

It publishes /clock and sample g (sim time ``LOCKSTEP_EPOCH_NS`` + g*T, monotonic
across resets), then integrates sample g+1 only when the next command arrives; while
it waits it publishes /clock and the encoder sample again (same stamp; its plant_truth
row is not repeated) every ``RESEND_PERIOD`` of wall time. A reset publishes the new
episode's first sample at once, with a new stamp, and discards the next command: the
answer to the sample before the reset (not when nothing publishes motor_voltage).
Should nothing follow the discarded command for ``GIVE_UP_DISCARD``, it was the answer
to the new sample after all and is applied, so a reset never deadlocks the loop. There
is no watchdog: time does not pass without commands.

:class:`LockstepClock` is a part of :class:`~.plant_node.PlantNode`, not a node of its
own: it runs on the node's model, messages and held command (``_integrate``,
``_publish_sample``, ``_hold``, ``_decode_command``, ``_u_hold``, ``_truth_rows``).
"""

from __future__ import annotations

import time

from rclpy.clock import Clock, ClockType
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Float64

from theodolite_common import qos
from theodolite_common.joint_cdr import read_float64

RESEND_PERIOD = 0.1  # s wall: a lockstep sample nobody answered goes out again
GIVE_UP_DISCARD = 1.0  # s wall: a command discarded after a reset was the real answer
LOCKSTEP_EPOCH_NS = 1_000_000_000  # sim time of sample 0: time 0 reads as "no clock yet"


class LockstepClock:
    """One sample per command, /clock from the samples, resends while nobody answers."""

    def _start_lockstep(self):
        # lockstep answers each command as it arrives; raw, as the realtime take
        self._cmd_sub = self.create_subscription(
            Float64, "motor_voltage", self._on_lockstep_command, qos.LOOP, raw=True
        )
        self._clock_pub = self.create_publisher(ClockMsg, "/clock", qos.CLOCK)
        # the plant is the clock: on use_sim_time its own /clock subscription would
        # wake it every sample to read back what it has just sent (measured: the loop
        # across processes 2.5-2.9x real time with it, 3.6-4.1x without); its clock is
        # set from each sample instead (a clock of the TimeSource follows it after
        # detach_node, without a subscription)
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

    def _samples_per_clock(self) -> int:
        return max(1, round(self._settings.clock_period / self._config.sample_time))

    def _tick_clock(self, stamp_ns: int):
        """/clock for the sample about to go out, on the samples clock_period asks for."""
        clock = self._clock_msg.clock
        clock.sec, clock.nanosec = divmod(stamp_ns, 1_000_000_000)
        i, last = self._episode_index, self._settings.episode_samples - 1
        if i % self._clock_every == 0 or i == last:
            self._clock_pub.publish(self._clock_msg)

    def _on_lockstep_command(self, data: bytes):
        u = read_float64(data)  # raw: a take as a message cost twice as much (BENCHMARKS.md)
        if u is None:
            u = self._decode_command(data)
        if u is not None:  # bytes that are no command answer nothing: the sample waits
            self._lockstep_command(u)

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

    def _restart_lockstep(self):
        """A reset: the new episode's first sample goes out at once, with a new stamp."""
        # the answer to the sample published last may still be on its way (nothing is
        # owed once an episode has ended on episode_samples)
        self._discard = self._cmd_sub.get_publisher_count() > 0 and not self._held
        self._discarded = None
        self._held = False
        self._episode_index = 0
        self.samples += 1  # a new stamp, so that a controller sees a new sample
        self._publish_sample()
