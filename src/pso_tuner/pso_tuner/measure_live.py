"""The live half of ``theodolite-analyze measure``: switch the controller's excitation on,
reset the plant, record the episode, switch the excitation back (pso_tuner.measure_tool).

What it reads of the loop is controller_state, a message per ``diagnostic_batch``
samples, and only each batch's last ``t``: a client that took every sample (encoder at
1 kHz, in Python) would cost the lockstep loop CPU it runs on, and in realtime on a
busy machine it falls behind and loses them (seen: 5551 of 37720 at load 12) while the
recorder, which drains its queues in bulk, has them all.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from pathlib import Path

from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from theodolite_common import diagnostics, qos

from .live import EpisodeError, call, parameter, value_of

EXCITATION = (
    "excitation",
    "excitation_amplitude",
    "excitation_low",
    "excitation_high",
    "excitation_lines",
    "excitation_period",
)


PROGRESS_PERIOD = 5.0  # s of wall time between progress lines


class _Progress:
    """The episode time of the newest controller_state row, and whether the episode
    that began after :meth:`arm` has started (``t`` went back)."""

    def __init__(self, node):
        self.lock = threading.Condition()
        self.t = -1.0
        self.rows = 0
        self.armed = False
        self.started = False
        node.create_subscription(
            Float64MultiArray, "controller_state", self._on_rows, qos.DIAGNOSTIC
        )

    def _on_rows(self, msg):
        fields, table = diagnostics.rows(msg)
        if "t" not in fields or not len(table):
            return
        t = float(table[-1, fields.index("t")])
        with self.lock:
            if self.armed and t < self.t:
                self.started = True
            self.t = t
            self.rows += len(table)
            self.lock.notify_all()

    def arm(self):
        with self.lock:
            self.armed, self.started = True, False

    def wait(self, predicate, timeout: float) -> bool:
        with self.lock:
            return self.lock.wait_for(predicate, timeout)


class Loop:
    """The controller's and plant's services this command uses, with ``timeout``."""

    def __init__(self, node, controller: str, plant: str, timeout: float = 30.0):
        self.timeout = timeout
        self.ok = node.context.ok  # false once Ctrl-C has shut the context down
        self._get = node.create_client(GetParameters, f"{controller}/get_parameters")
        self._set = node.create_client(
            SetParametersAtomically, f"{controller}/set_parameters_atomically"
        )
        self._reset = node.create_client(Trigger, f"{plant}/reset")
        self.progress = _Progress(node)

    def _call(self, client, request, took_effect=None):
        return call(client, request, self.timeout, took_effect)

    def get(self, names) -> dict:
        names = list(names)
        res = self._call(self._get, GetParameters.Request(names=names))
        return {n: value_of(v) for n, v in zip(names, res.values, strict=True)}

    def set(self, values: dict) -> None:
        req = SetParametersAtomically.Request(
            parameters=[parameter(k, v) for k, v in values.items()]
        )
        if not self.ok():
            # after Ctrl-C nothing spins to take the answer: the request still goes out
            self._set.call_async(req)
            raise EpisodeError("interrupted: the excitation was asked off, unconfirmed")
        result = self._call(self._set, req).result
        if not result.successful:
            raise EpisodeError(f"the controller refused {sorted(values)}: {result.reason}")

    def wait_ready(self, timeout: float) -> None:
        if not self.progress.wait(lambda: self.progress.rows > 0, timeout):
            raise EpisodeError(f"no controller_state from the controller within {timeout:g} s")

    def episode(self, n: int, sample_time: float, timeout: float) -> float:
        """Reset the plant and wait until the controller has answered the episode's
        sample ``n - 1``; the wall time it took (s)."""
        p = self.progress
        p.arm()
        start = time.monotonic()
        # the episode has begun once the controller's t goes back: no second reset then
        res = self._call(self._reset, Trigger.Request(), took_effect=lambda: p.started)
        if res is not None and not res.success:
            raise EpisodeError(f"plant reset refused: {res.message}")
        end = (n - 1) * sample_time - 1e-9
        deadline = start + timeout
        while not p.wait(lambda: p.started and p.t >= end, PROGRESS_PERIOD):
            reached = max(p.t, 0.0) if p.started else 0.0
            if not self.ok() or time.monotonic() > deadline:
                why = "interrupted" if not self.ok() else f"{timeout:g} s of wall time"
                raise EpisodeError(f"the episode reached {reached:.2f} of {end:.2f} s: {why}")
            print(f"  {reached:.1f} of {end:.1f} s", flush=True)
        return time.monotonic() - start


def _wait_until(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not predicate():
        time.sleep(0.05)
    return bool(predicate())


class _NONE:
    count = 0


def _wait_recording(node, recorder, topics) -> None:
    """Until the loop's parameters and a message of each topic are in the bag: the
    prediction needs the former, and the episode's first samples the recorder's
    subscriptions (found on a timer)."""
    from theodolite_bag.recorder import SNAPSHOT_TOPIC

    loop = [node.resolve_topic_name(t) for t in topics]
    if not _wait_until(lambda: all(recorder.stats.get(t, _NONE).count for t in loop), 30.0):
        missing = [t for t in loop if not recorder.stats.get(t, _NONE).count]
        raise EpisodeError(f"the recorder got nothing on {', '.join(missing)} in 30 s")
    wait = recorder.SNAPSHOT_TIMEOUT + 2.0
    for _attempt in range(2):
        # again once: a snapshot sent before the recorder's own reader of it had
        # matched is lost (seen on a graph started a moment before, at load 12)
        recorder.snapshot_parameters()
        if _wait_until(lambda: recorder.stats.get(SNAPSHOT_TOPIC, _NONE).count >= 2, wait):
            return
    raise EpisodeError(f"the loop's parameters did not reach the bag in {2 * wait:g} s")


def excitation_values(args, amplitude: float) -> dict:
    return {
        "excitation": args.kind,
        "excitation_amplitude": float(amplitude),
        "excitation_low": float(args.low),
        "excitation_high": float(args.high),
        "excitation_lines": int(args.lines),
        "excitation_period": float(args.period_s),
    }


def samples_needed(values: dict, sample_time: float, periods: int) -> int:
    from adrc_controller import excitation
    from adrc_controller.config import ControllerConfig

    cfg = ControllerConfig(sample_time=sample_time, voltage_limit=math.inf, **values)
    return excitation.design(cfg).period * periods


def _measure(loop, node, out, args) -> None:
    from theodolite_bag.recorder import Recorder

    values = excitation_values(args, args.amplitude[0])

    own = loop.get([*EXCITATION, "sample_time", "use_sim_time"])
    if own["excitation"] is None:
        raise EpisodeError("the controller has no excitation parameter (not this project's)")
    lockstep = bool(own.pop("use_sim_time"))
    h = float(own.pop("sample_time"))
    # and a few more: a period with the episode's last sample missing is not whole
    n = samples_needed(values, h, args.periods) + round(args.settle / h) + 20
    # lockstep: the batched rows hold every per-sample value (docs/graph.md), and a
    # reader of the per-sample topics would cost the loop a wake per sample
    topics = ["controller_state", "plant_truth"]
    if not lockstep:
        topics += ["encoder", "motor_voltage"]
    mode = "lockstep" if lockstep else "realtime"
    with Recorder(node, out, topics) as recorder:
        loop.set(values)
        try:
            _wait_recording(node, recorder, topics)
            for amplitude in args.amplitude:
                values = excitation_values(args, amplitude)
                loop.set(values)
                label = f"frequency response, {amplitude:g} V"
                print(f"measuring: {n} samples ({n * h:.1f} s of loop time, {mode}), "
                      f"excitation {amplitude:g} V", flush=True)  # fmt: skip
                recorder.start_episode(candidate=label, gains=values)
                wall = loop.episode(n, h, args.timeout)
                # the rows of the last batches: in the recorder's queue a moment after
                time.sleep(0.5)
                recorder.end_episode(candidate=label, samples=n)
                print(f"measured in {wall:.1f} s of wall time ({n * h / wall:.2f}x real time)")
        except BaseException:
            try:
                loop.set(own)  # the excitation off again (as it was), also on failure
            except Exception as err:  # noqa: BLE001 (rclpy raises several kinds after Ctrl-C)
                print(f"theodolite-analyze: {err}", file=sys.stderr)
            raise
        loop.set(own)


def run_live(args) -> Path:
    """Run the excitation on the live graph and record it into ``args.output``."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from theodolite_common.outputs import check_new_dir
    from theodolite_common.spinner import Spinner

    out = check_new_dir(args.output)
    rclpy.init(args=args.ros_args)
    node = rclpy.create_node("measure")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spin = Spinner(executor, node)
    loop = Loop(node, args.controller, args.plant)
    spin.start()
    try:
        loop.wait_ready(60.0)
        _measure(loop, node, out, args)
    except KeyboardInterrupt:
        raise EpisodeError("interrupted") from None
    finally:
        spin.stop()
        executor.shutdown(2.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return out
