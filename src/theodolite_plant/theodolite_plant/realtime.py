"""The plant node's ``realtime`` clock mode: samples on the node clock's schedule.

Sample g is due at t0 + g*T on the node clock (system time, or /clock with
use_sim_time). A thread of its own (:class:`~theodolite_common.sampler.Sampler`; on
use_sim_time a 1 ms timer) produces every sample that is due, so a late tick catches
up instead of shifting the schedule; stamps are the due times. More than
``MAX_CATCH_UP`` samples behind (a stall), it skips ahead and says so. The command
watchdog applies 0 V after ``command_timeout`` without a valid command.

:class:`RealtimeClock` is a part of :class:`~.plant_node.PlantNode`, not a node of its
own: it runs on the node's model, messages and held command (``_integrate``,
``_publish_sample``, ``_hold``, ``_decode_command``, ``_u_hold``, ``_settings``).
"""

from __future__ import annotations

from std_msgs.msg import Float64

from theodolite_common import qos
from theodolite_common.intake import Intake
from theodolite_common.joint_cdr import read_float64
from theodolite_common.node_main import STOP
from theodolite_common.sampler import Sampler

MAX_CATCH_UP = 50  # samples one realtime tick may produce before it skips ahead


class RealtimeClock:
    """The realtime schedule, its command intake and its watchdog."""

    def _start_realtime(self):
        # realtime reads the command once per sample, at its tick: an Intake costs no
        # executor wake per command (half the wakes of the node), and its depth of one
        # keeps only the newest, the one a zero-order hold applies: a flood of commands
        # costs the tick one take
        self._cmd_sub = Intake(self, Float64, "motor_voltage", qos.NEWEST, raw=True)
        self._t0: int | None = None
        self._next = 0  # index of the next sample to produce
        self._fresh = True  # the next sample starts an episode: publish, don't integrate
        self._last_cmd_ns: int | None = None
        self._tripped = False
        self._sampler = None
        if self._sim_time:
            self._timer = self.create_timer(self._config.sample_time, self._on_tick)
            return
        # on the system clock a thread of its own wakes at the due times, two thread
        # wakes sooner than a timer's callback (theodolite_common.sampler); it starts
        # once the node is spun, as a timer would
        self._sampler = Sampler(self._period_ns, self._on_tick, self._sampler_failed)
        self._timer = self.create_timer(self._config.sample_time, self._start_sampling)
        # a timer ends with the spin; the thread ends with the context at the latest,
        # should nobody stop the node first (a test that drops it)
        self.context.on_shutdown(self._sampler.stop)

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
