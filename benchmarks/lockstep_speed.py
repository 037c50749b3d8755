"""Lockstep speed: simulated seconds per wall second of the closed loop.

    .venv/bin/python benchmarks/lockstep_speed.py                # both layouts, 10 s episodes
    .venv/bin/python benchmarks/lockstep_speed.py --layout processes --record -s 20

The loop is S4's conventional ADRC on its 0.4 deg step, plant in lockstep
(``clock_mode = lockstep``, ``episode_samples`` = the episode, so the plant holds at
its end), everything on ``use_sim_time``.

* ``processes``: ``theodolite-plant`` and ``theodolite-controller`` as two processes
  (optionally ``theodolite-record`` as a third: ``--record`` records controller_state
  and plant_truth, as a lockstep recording should, and writes the encoder topic from
  the rows, ``--record full`` every loop topic; the bag's topics are printed),
  in a ROS domain of their own, each in its own process group, always stopped. This
  script waits for the plant to hold, resets it and watches ``/clock`` (best effort,
  raw, never deserialised) until the stamp of the episode's last sample; wall time
  runs from the reset request to that sample.
* ``one``: both nodes in one executor in this process; the episode is done when the
  plant has published its last sample (``PlantNode.samples``).

Each layout runs ``--episodes`` episodes (across processes after one warm-up episode
that is not counted) and prints each and the best. The bare rclpy anchor
(``anchor.py``: a JointState out, a Float64 back, in lockstep) runs in the same
invocation, on both executors before the graph and on EventsExecutor again after
it; the best anchor run is the floor. Across processes the goal is >= 0.8 x that
floor (>= 0.85 with the lean recorder), in one process >= 3x real time. Load
average is printed: the machine is shared.
"""

from __future__ import annotations

import argparse
import os
import statistics
import struct
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import anchor  # noqa: E402
import graphproc  # noqa: E402
from loop_health import controller_params  # noqa: E402
from loop_health_figures import LOOP_TOPICS  # noqa: E402

from theodolite_common.isolation import claim_domain  # noqa: E402
from theodolite_common.processes import Processes, interrupt_on_sigterm  # noqa: E402

GOAL_RATIO = 0.8  # across processes: x the bare rclpy pair's lockstep speed (anchor.py)
#: with the lean recorder (which also writes the encoder topic from the rows): x anchor
GOAL_LEAN = 0.85
GOAL_ONE = 3.0  # x real time, both nodes in one process
#: what the recorder records: in lockstep the batched rows hold every value of the
#: per-sample topics (docs/graph.md), and recording those too costs each loop process
#: a reader to wake every sample (BENCHMARKS.md); full is the A/B's other arm
RECORDED = {"lean": ("controller_state", "plant_truth"), "full": LOOP_TOPICS}
T = 0.001


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("-s", "--seconds", type=float, default=10.0, help="simulated s per episode")
    p.add_argument("-e", "--episodes", type=int, default=3)
    p.add_argument("--layout", choices=("processes", "one", "both"), default="both")
    p.add_argument("--executor", choices=graphproc.EXECUTORS, help="default: the nodes' own")
    p.add_argument(
        "--record",
        nargs="?",
        const="lean",
        choices=("lean", "full"),
        help="processes: a recorder too, of the batched streams (lean, what a lockstep "
        "recording holds) or of every loop topic (full)",
    )
    p.add_argument("--nice", type=int, help="processes: nice value of plant and controller")
    p.add_argument("--affinity", help="processes: CPU sets plant/controller, e.g. 0/1")
    p.add_argument(
        "--paired",
        action="store_true",
        help="processes: an anchor run after each episode too, and the median of the "
        "episode/anchor ratios (a machine whose load drifts within the invocation)",
    )
    p.add_argument("--json", type=Path, help="also write the figures and the anchor's here")
    args = p.parse_args(argv)
    args.pairs = []
    return args


def _executor(kind: str | None, context):
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

    from theodolite_common.node_main import EventsLoop

    if kind in (None, "events"):
        return EventsLoop(context=context)
    cls = {"single": SingleThreadedExecutor, "multi": MultiThreadedExecutor}[kind]
    return cls(context=context)


def _ros_params(values: dict) -> list[str]:
    """``-p name:=value`` for each; strings quoted, as YAML reads ``off`` as false."""
    out = []
    for k, v in values.items():
        text = repr(v) if isinstance(v, float | str) else str(v).lower()
        out += ["-p", f"{k}:={text}"]
    return out


def _start_graph(procs, args, n: int, logs: Path) -> None:
    """Recorder (with --record), controller and plant, each a process of its own."""
    _, _, values = controller_params()
    if args.record:
        procs.start(
            [
                str(graphproc.BIN / "theodolite-record"),
                "-o",
                str(logs / "bag"),
                "--no-snapshot",
                *RECORDED[args.record],
            ],
            name="recorder",
        )
    procs.start(
        graphproc.node_command(
            "controller", args.executor, ["-p", "use_sim_time:=true", *_ros_params(values)]
        ),
        name="controller",
    )
    plant = {
        "use_sim_time": os.environ.get("PLANT_SIM", "true"),
        "clock_mode": "lockstep",
        "episode_samples": n,
        "clock_period": os.environ.get("CLOCK_PERIOD", "0.01"),
    }
    ros = [x for k, v in plant.items() for x in ("-p", f"{k}:={v}")]
    procs.start(graphproc.node_command("plant", args.executor, ros), name="plant")


class _Observer:
    """This process's view of the graph: the plant's /clock (best effort, raw, never
    deserialised) and its reset service."""

    def __init__(self, ctx):
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_srvs.srv import Trigger

        self.node = node = rclpy.create_node("lockstep_speed", context=ctx)
        # (EventsExecutor delivered no raw /clock message here: the observer spins
        # the executor that does)
        self.ex = _executor("single", ctx)
        self.ex.add_node(node)
        self.stamp, self.wall = 0, 0.0
        # best effort: a reliable reader here (as first written) slowed the loop ten
        # times over, the plant's /clock writer waiting on its acknowledgements
        watch = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        node.create_subscription(Clock, "/clock", self._on_clock, watch, raw=True)
        self.reset = node.create_client(Trigger, "plant/reset")

    def _on_clock(self, data: bytes):
        sec, nsec = struct.unpack_from("<iI", data, 4)
        self.stamp, self.wall = sec * 1_000_000_000 + nsec, time.monotonic()

    def wait_ready(self, readers: dict, timeout: float = 30.0):
        deadline = time.monotonic() + timeout
        while not self.reset.service_is_ready() or any(
            self.node.count_subscribers(t) < k for t, k in readers.items()
        ):
            if time.monotonic() > deadline:
                raise RuntimeError("graph not up")
            self.ex.spin_once(timeout_sec=0.05)

    def idle(self, since: float, quiet=0.3, timeout=300.0):
        """Until the plant holds (publishes nothing once an episode has its samples)."""
        end = time.monotonic() + timeout
        while time.monotonic() - max(self.wall, since) < quiet:
            self.ex.spin_once(timeout_sec=0.05)
            if time.monotonic() > end:
                raise RuntimeError("the plant never went idle")

    def episode(self, n: int) -> float:
        """Reset the plant; wall seconds until the stamp of the episode's last sample."""
        from std_srvs.srv import Trigger

        # the reset publishes the episode's sample 0 one period after the last
        target = self.stamp + n * round(T * 1e9)
        t0 = time.monotonic()
        fut = self.reset.call_async(Trigger.Request())
        while self.stamp < target:
            self.ex.spin_once(timeout_sec=0.1)
            if time.monotonic() - t0 > 30 + n * T * 10:
                raise RuntimeError(
                    f"episode stuck {(target - self.stamp) / 1e6:g} ms of sim time before its end"
                )
        wall = self.wall - t0
        end = time.monotonic() + 10
        while not fut.done() and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.05)  # the reset's response, if still queued
        assert fut.done(), "the plant never answered its reset"
        return wall


def across_processes(args, n: int) -> list[float]:
    import rclpy

    claim_domain()  # for the processes and this process's own context
    logs = graphproc.logdir("lockstep_speed-")
    speeds = []
    with Processes(logs, dict(os.environ)) as procs:
        _start_graph(procs, args, n, logs)
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        try:
            obs = _Observer(ctx)
            readers = {"encoder": 1 + ("encoder" in RECORDED.get(args.record, ()))}
            if args.record:
                readers["plant_truth"] = 1
            obs.wait_ready(readers)
            time.sleep(1.0)  # the recorder subscribes to every topic
            pids = procs.pids()
            cpus = (
                [{int(c) for c in part.split(",")} for part in args.affinity.split("/")]
                if args.affinity
                else None
            )
            for i, name in enumerate(("plant", "controller")):
                graphproc.apply_scheduling(
                    pids[name], nice=args.nice, cpus=cpus[i] if cpus else None
                )
            # episode 0 warms up and is not counted: the one the plant began at
            # start-up may have ended before this observer matched its /clock writer,
            # or still be running unseen, so the first reset may find it anywhere
            for episode in range(args.episodes + 1):
                obs.idle(time.monotonic())
                procs.check_alive()
                cpu0 = {k: graphproc.cpu_seconds(p) for k, p in pids.items()}
                wall = obs.episode(n)
                if episode == 0:
                    continue
                cpu = {
                    k: 100 * (graphproc.cpu_seconds(p) - cpu0[k]) / wall for k, p in pids.items()
                }
                speeds.append(n * T / wall)
                print(
                    f"  processes: {n * T:g} s simulated in {wall:.2f} s wall = "
                    f"{n * T / wall:.2f}x real time; CPU % "
                    + ", ".join(f"{k} {v:.0f}" for k, v in cpu.items())
                    + f"; load {graphproc.load()}",
                    flush=True,
                )
                if args.paired:  # the anchor right after, the graph idle meanwhile
                    pair = anchor.run("lockstep", "events", args.seconds)
                    args.pairs.append((speeds[-1], pair["speed"]))
                    print(f"  {anchor.describe(pair)}: ratio {speeds[-1] / pair['speed']:.2f}")
            obs.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)
    if args.record:
        _describe_bag(logs / "bag")
    return speeds


def _describe_bag(bag: Path) -> None:
    """What the recorder wrote: every tool reads a lean recording's encoder topic."""
    from theodolite_bag.reader import Bag, BagError

    try:
        with Bag(bag) as b:
            counts = ", ".join(f"{t.name} {t.count}" for t in b.topics)
    except BagError as err:
        print(f"  recording: {err}")
        return
    print(f"  recording {bag}: {counts}")


def one_process(args, n: int) -> list[float]:
    import rclpy
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    from adrc_controller.controller_node import ControllerNode
    from theodolite_plant.plant_node import PlantNode

    claim_domain()  # a domain of its own for this process's context
    _, _, values = controller_params()
    sim = Parameter("use_sim_time", value=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    speeds = []
    try:
        plant = PlantNode(
            context=ctx,
            parameter_overrides=[
                sim,
                Parameter("clock_mode", value="lockstep"),
                Parameter("episode_samples", value=n),
            ],
        )
        controller = ControllerNode(
            context=ctx,
            parameter_overrides=[sim, *(Parameter(k, value=v) for k, v in values.items())],
        )
        ex = _executor(args.executor, ctx)
        ex.add_node(plant)
        ex.add_node(controller)
        # the episode the plant began at start-up (its sample 0 went out before the
        # controller existed, and is answered once resent): a reset in the middle of it
        # would discard an answer that is not owed, and wait GIVE_UP_DISCARD for nothing
        t0 = time.monotonic()
        while not plant._held:
            ex.spin_once(timeout_sec=0.1)
            if time.monotonic() - t0 > 30 + n * T * 10:
                raise RuntimeError("the start-up episode never ended")
        for _ in range(args.episodes):
            t0 = time.monotonic()
            plant._on_reset(Trigger.Request(), Trigger.Response())  # as the service would
            last = plant.samples + n - 1
            while plant.samples < last:
                ex.spin_once(timeout_sec=0.1)
                if time.monotonic() - t0 > 30 + n * T * 10:
                    raise RuntimeError("episode stuck")
            wall = time.monotonic() - t0
            speeds.append(n * T / wall)
            print(
                f"  one process: {n * T:g} s simulated in {wall:.2f} s wall = "
                f"{n * T / wall:.2f}x real time; load {graphproc.load()}",
                flush=True,
            )
        plant.destroy_node()
        controller.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    return speeds


def _paired_verdict(args, out: dict) -> None:
    ratios = sorted(g / a for g, a in args.pairs)
    median = statistics.median(ratios)
    goal = GOAL_LEAN if args.record == "lean" else GOAL_RATIO
    verdict = "MET" if median >= goal else "MISSED"
    print(
        f"paired: episode / the anchor run right after it: median {median:.2f} "
        f"(range {ratios[0]:.2f}-{ratios[-1]:.2f})   goal >= {goal:g}: {verdict}"
    )
    out["paired"] = {"pairs": args.pairs, "median_ratio": median}


def main(argv=None) -> int:
    args = parse_args(argv)
    n = int(round(args.seconds / T))
    interrupt_on_sigterm()
    print(f"machine: {graphproc.machine()}; load average {graphproc.load()}")
    print(
        f"executor {args.executor or 'the nodes own'}, {args.seconds:g} s episodes, "
        f"recorder {' '.join(RECORDED[args.record]) if args.record else 'off'}"
    )
    out = {"load_before": graphproc.load(), "seconds": args.seconds}
    try:
        # the bare rclpy pair in lockstep, same invocation: the floor this graph is held
        # to. It runs before and (on EventsExecutor) again after the graph, and the best
        # run is the floor: this machine's speed drifts by half within minutes (anchor
        # 3.0-5.9x in one hour), and a floor from one moment would flatter or wrong it
        anchors = [anchor.run("lockstep", kind, args.seconds) for kind in anchor.KINDS]
        for a in anchors:
            print(anchor.describe(a))
        results = {}
        if args.layout in ("processes", "both"):
            results["processes"] = across_processes(args, n)
        if args.layout in ("one", "both"):
            results["one_process"] = one_process(args, n)
        anchors.append(anchor.run("lockstep", "events", args.seconds))
        print(anchor.describe(anchors[-1]), "(after)")
        floor = max(a["speed"] for a in anchors)
        out["anchor"] = anchors
        for layout, speeds in results.items():
            best = max(speeds)
            ratio = best / floor
            if layout == "processes":
                goal = GOAL_LEAN if args.record == "lean" else GOAL_RATIO
                verdict = "MET" if ratio >= goal else "MISSED"
                print(
                    f"across processes: best {best:.2f}x real time = {ratio:.2f} x the "
                    f"anchor's best {floor:.2f}x   goal >= {goal:g} x anchor: {verdict}"
                )
            else:
                verdict = "MET" if best >= GOAL_ONE else "MISSED"
                print(
                    f"one process: best {best:.2f}x real time = {ratio:.2f} x the anchor   "
                    f"goal >= {GOAL_ONE:g}x real time: {verdict}"
                )
            out[layout] = {"speeds": speeds, "best": best, "ratio_to_anchor": ratio}
        if args.pairs:
            _paired_verdict(args, out)
    except KeyboardInterrupt:
        print("interrupted: nodes stopped", file=sys.stderr)
        return 130
    out["load_after"] = graphproc.finish(out, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
