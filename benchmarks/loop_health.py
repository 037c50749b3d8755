"""Real-time loop health: plant, controller and recorder as three processes at 1 kHz.

    .venv/bin/python benchmarks/loop_health.py                 # 60 s, the nodes as shipped
    .venv/bin/python benchmarks/loop_health.py -d 20 --executor events --fifo 50

Starts ``theodolite-plant`` (realtime), ``theodolite-controller`` (S4's conventional
ADRC gains and its 0.4 deg step as parameters, ``reference_mode = step``) and
``theodolite-record`` on the loop topics, each in a process group of its own, in a ROS
domain of its own. Once the recorder has subscribed it resets the plant (episode 1:
the controller restarts its TD, ESO and step profile on it), lets the loop run for
``--duration`` s, stops everything (also on Ctrl-C) and reports from the bag:

* encoder period: differences of the encoder messages' publish (source) times, i.e.
  when the plant really sent each sample; the stamps themselves are the due times,
  exactly 1 ms apart by construction.
* fresh ticks: a controller tick (one controller_state row) is fresh when the sample
  it used was at most one period old when it acted: publish time of its motor_voltage
  minus the row's ``stamp`` field <= T (rows come in batches, so the command's time
  is the tick's; each row's command is the next one in publish order with the row's
  ``u``: the 0 V of an outage has no row). Older means a newer sample was already
  due while the controller still worked on this one.
* sample-to-command latency: for each motor_voltage, the stamp of the sample it
  answers (from the controller_state published right after it: same ``u``, source time
  not earlier) to its log time, the time the recorder, a third process like the
  plant, received it. Its source time (controller's send) is given too.
* round trip: the same command's log time minus the source time of the encoder
  message it answers, i.e. sample sent -> command received. The anchor's round trip
  (source publishes -> reply taken) starts when its timer's callback sends, as this
  one does, where the latency from the stamp also holds the plant's own timer
  lateness ("plant publish after due"); but it ends at the reply's take, one executor
  wake after its arrival. The goal is held to the latency (the harsher of the two);
  the round trip is printed beside it.
* commands in time: plant_truth at sample k+1 carries the voltage the plant applied
  from k to k+1; it equals the controller's u for sample k when the command arrived
  before the plant integrated on. This is what decides whether the loop equals the
  offline simulation, which applies u(k) from k to k+1.
* missed / doubled ticks: episode samples without, or with more than one, command;
  samples the plant skipped (gaps in the stamps) or produced late in a catch-up burst.
* CPU per process: utime + stime from /proc/<pid>/stat over the episode, as a share
  of one core.
* ITAE of the episode (true angle from plant_truth against the step) over the ITAE the
  batch simulator computes for the same gains, scenario and duration.

Before the graph, the bare rclpy anchor (``anchor.py``: one JointState out, one
Float64 back per millisecond, both executors) runs in the same invocation, and the
report holds the graph's latency, commands in time and CPU beside it and as ratios.

``--viewer`` runs the graph twice in one invocation, the second time with
``theodolite-live`` serving it and a Foxglove protocol client (theodolite_foxglove.probe,
a process of its own, as the app is) watching every channel, and prints both reports
and their commands-in-time ratio: watching must not disturb the loop.

Scheduling options (priority, affinity, executor kind) exist to compare them; the
defaults are what a user gets from the console scripts. Load average is printed
before and after: the machine is shared. So is the host of a virtual machine: the
hypervisor's steal time is sampled every second during the anchor's runs and the
graph's, and a phase with a second over ``graphproc.QUIET_STEAL_PCT`` is marked NOT
QUIET (the Done-when goals are those of a quiet machine).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import anchor  # noqa: E402
import graphproc  # noqa: E402
from loop_health_figures import LOOP_TOPICS, analyse, read_bag  # noqa: E402

from theodolite_common.isolation import claim_domain  # noqa: E402
from theodolite_common.processes import Processes, interrupt_on_sigterm, wait_until  # noqa: E402

GOAL_FRESH = 99.0  # % of ticks
GOAL_IN_TIME = 99.5  # % of commands applied by the plant at the sample they answer
GOAL_MISSED = 10  # samples without a command, per run
GOAL_LATENCY_RATIO = 1.5  # sample-to-command p99, x the anchor's round-trip p99
GOAL_CPU = 100.0  # % of one core, plant + controller + recorder
GOAL_ITAE_RATIO = 1.05
GOAL_VIEWER = 1.0  # % points: commands in time with a viewer watching, against without


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("-d", "--duration", type=float, default=60.0, help="episode length, s")
    p.add_argument("--executor", choices=graphproc.EXECUTORS, help="plant+controller")
    p.add_argument("--plant-executor", choices=graphproc.EXECUTORS, help="the plant's only")
    p.add_argument("--nice", type=int, help="nice value of plant and controller")
    p.add_argument("--fifo", type=int, help="SCHED_FIFO priority of plant and controller")
    p.add_argument("--recorder-nice", type=int, help="nice value of the recorder")
    p.add_argument("--recorder-fifo", type=int, help="SCHED_FIFO priority of the recorder")
    p.add_argument(
        "--affinity",
        help="CPU sets as plant/controller/recorder, e.g. 0/1/0 or 0,1/0,1/0,1",
    )
    p.add_argument("--bag", type=Path, help="keep the bag here (default: a temporary one)")
    p.add_argument("--json", type=Path, help="also write the figures to this file")
    p.add_argument(
        "--anchor-seconds",
        type=float,
        default=20.0,
        help="length of each bare-rclpy anchor run (anchor.py, both executors); 0: none",
    )
    p.add_argument(
        "--viewer",
        action="store_true",
        help="also run with theodolite-live and a watching client; compare the two",
    )
    p.add_argument("--plant-arg", action="append", default=[], help="extra -p for the plant")
    p.add_argument("--controller-arg", action="append", default=[], help="extra -p, controller")
    return p.parse_args(argv)


# --- the run ------------------------------------------------------------------------


def controller_params():
    from pso_tuner import scenario
    from pso_tuner.tuner_node import controller_values

    sc = scenario.load("S4")
    cand = sc.candidate("conventional")
    return sc, cand, controller_values(cand.controller, sc.reference)


def ros_params(values: dict) -> list[str]:
    out = []
    for k, v in values.items():
        out += ["-p", f"{k}:={v!r}" if isinstance(v, float) else f"{k}:={v}"]
    return out


def wait_graph_and_reset(timeout: float = 30.0) -> None:
    """Wait until the recorder and controller have matched the loop's publishers, then
    start episode 1 by resetting the plant. This process leaves ROS afterwards so that
    it takes no part in the loop."""
    import rclpy
    from std_srvs.srv import Trigger

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("loop_health", context=ctx)
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        want = {
            "encoder": 2,
            "motor_voltage": 2,
            "controller_state": 1,
            "plant_truth": 1,
        }
        deadline = time.monotonic() + timeout
        while any(node.count_subscribers(t) < n for t, n in want.items()):
            if time.monotonic() > deadline:
                raise RuntimeError(
                    "graph not up: " + ", ".join(f"{t} {node.count_subscribers(t)}" for t in want)
                )
            ex.spin_once(timeout_sec=0.05)
        cli = node.create_client(Trigger, "plant/reset")
        if not cli.wait_for_service(timeout_sec=timeout):
            raise RuntimeError("plant/reset not available")
        fut = cli.call_async(Trigger.Request())
        ex.spin_until_future_complete(fut, timeout_sec=timeout)
        if not fut.done() or not fut.result().success:
            raise RuntimeError("plant/reset failed")
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def start_viewer(procs, duration: float) -> None:
    """theodolite-live, and a protocol client watching all it serves for ``duration``."""
    procs.start(
        [str(graphproc.BIN / "theodolite-live"), "--ros-args", "-p", "port:=0"], name="viewer"
    )
    found = []

    def listening():
        found[:] = re.findall(r"ws://127\.0\.0\.1:(\d+)", procs["viewer"].output(4000))
        return bool(found)

    if not wait_until(listening, 30.0):
        raise RuntimeError(f"theodolite-live did not start: {procs['viewer'].output(2000)}")
    procs.start(
        [sys.executable, "-m", "theodolite_foxglove.probe", f"ws://127.0.0.1:{found[0]}"]
        + ["--seconds", f"{duration:g}", "--channels", str(len(LOOP_TOPICS))],
        name="app",
    )


def run_graph(args, bag: Path, logs: Path, viewer: bool = False) -> dict:
    domain = claim_domain()  # for the processes and this process's own context
    env = dict(os.environ)
    sc, cand, values = controller_params()
    cpus = None
    if args.affinity:
        cpus = [{int(c) for c in part.split(",")} for part in args.affinity.split("/")]
    run = {"domain": domain, "load_before": graphproc.load()}
    with Processes(logs, env) as procs:
        procs.start(
            [
                str(graphproc.BIN / "theodolite-record"),
                "-o",
                str(bag),
                "--no-snapshot",
                *LOOP_TOPICS,
            ],
            name="recorder",
        )
        procs.start(
            graphproc.node_command(
                "controller",
                args.executor,
                ros_params(values) + [x for a in args.controller_arg for x in ("-p", a)],
            ),
            name="controller",
        )
        procs.start(
            graphproc.node_command(
                "plant",
                args.plant_executor or args.executor,
                [x for a in args.plant_arg for x in ("-p", a)],
            ),
            name="plant",
        )
        if viewer:
            start_viewer(procs, args.duration + 5.0)
        wait_graph_and_reset()
        time.sleep(0.5)  # the plant and the controller settle into their first episode
        procs.check_alive()
        pids = procs.pids()
        for i, name in enumerate(("plant", "controller", "recorder")):
            graphproc.apply_scheduling(
                pids[name],
                nice=args.recorder_nice if name == "recorder" else args.nice,
                fifo=args.recorder_fifo if name == "recorder" else args.fifo,
                cpus=cpus[i] if cpus else None,
            )
        cpu0 = {n: graphproc.cpu_seconds(p) for n, p in pids.items()}
        w0 = time.monotonic()
        with graphproc.Steal() as steal:
            time.sleep(args.duration + 0.5)
        wall = time.monotonic() - w0
        run["steal"] = steal.figures()
        cpu1 = {n: graphproc.cpu_seconds(p) for n, p in pids.items()}
        procs.check_alive()
        run["load_after"] = graphproc.load()
        # the loop first, the recorder last, so the bag holds everything they sent
        procs.stop_all(order=("plant", "controller", "recorder"))
        run["plant_log"] = procs["plant"].output(600)
        if viewer:
            procs.stop("app")  # it prints what it received when it stops
            run["viewer_counts"] = procs["app"].output(2000).strip().splitlines()[-1:]
    cpu = {n: 100.0 * (cpu1[n] - cpu0[n]) / wall for n in pids}
    run["cpu"] = {n: cpu[n] for n in ("plant", "controller", "recorder")}
    run["viewer_cpu"] = {n: cpu[n] for n in ("viewer", "app") if n in cpu}
    run["scenario"], run["candidate"] = sc, cand
    return run


# --- reading the bag ------------------------------------------------------------------


def report(fig: dict, run: dict, args, anchors: list[dict]) -> str:
    def trio(d, keys=("p50", "p99", "max")):
        return " / ".join(f"{d[k]:.3f}" for k in keys if k in d)

    def verdict(ok):
        return "MET" if ok else "MISSED"

    lat = fig["latency_ms"]
    cpu = sum(fig["cpu_pct"].values())
    # the anchor every figure is held to: the bare pair on the loop nodes' executor
    floor = next((a for a in anchors if a["executor"] == "events"), anchors[0] if anchors else None)
    lines = [
        f"machine: {graphproc.machine()}",
        f"load average before {run['load_before']}, after {run['load_after']}",
        f"run: {args.duration:g} s at 1 kHz, executor {args.executor or 'console script'}, "
        f"nice {args.nice}, fifo {args.fifo}, recorder fifo {args.recorder_fifo}, "
        f"affinity {args.affinity}",
        graphproc.describe_steal("the graph's run", run["steal"]),
        *(anchor.describe(a) for a in anchors),
        f"samples produced {fig['samples']} of {fig['samples_due']} due, "
        f"controller ticks {fig['ticks']}",
        f"encoder period (publish) p50/p99/max ms: {trio(fig['encoder_period_ms'])}",
        f"encoder period (receive) p50/p99/max ms: {trio(fig['encoder_period_recv_ms'])}",
        f"plant publish after due p50/p99 ms: {trio(fig['plant_publish_late_ms'])}",
        f"fresh ticks (sample <= 1 period old): {fig['fresh_pct']:.3f} %   "
        f"goal >= {GOAL_FRESH} %: {verdict(fig['fresh_pct'] >= GOAL_FRESH)}",
        f"  sample age at tick p50/p99 ms: {trio(fig['sample_age_at_tick_ms'])}",
        f"sample-to-command latency (receive) p50/p99/max ms: {trio(lat)}",
        f"  stamp -> controller sends p50/p99 ms: {trio(fig['latency_send_ms'])}",
        f"round trip (encoder sent -> command received) p50/p99/max ms: "
        f"{trio(fig['round_trip_ms'])}",
        f"  controller sends -> received p50/p99 ms: {trio(fig['transport_ms'])}",
        f"  encoder received -> command sent p50/p99 ms: {trio(fig['controller_wait_ms'])}",
        f"commands applied in time by the plant: {fig['commands_in_time_pct']:.3f} %   "
        f"goal >= {GOAL_IN_TIME} %: {verdict(fig['commands_in_time_pct'] >= GOAL_IN_TIME)}",
        f"ITAE over the first {fig['itae_samples']} samples (truth missing in the bag: "
        f"{fig['truth_missing']})",
        f"missed ticks {fig['missed_ticks']} (goal <= {GOAL_MISSED}: "
        f"{verdict(fig['missed_ticks'] <= GOAL_MISSED)}), doubled {fig['doubled_ticks']}, "
        f"plant skipped samples {fig['plant_skipped_samples']} (goal 0: "
        f"{verdict(fig['plant_skipped_samples'] == 0)}), "
        f"plant late by > 1 period {fig['plant_late_over_period']}",
        "CPU (% of one core): "
        + ", ".join(f"{k} {v:.1f}" for k, v in fig["cpu_pct"].items())
        + f"; together {cpu:.1f}   goal <= {GOAL_CPU:g}: {verdict(cpu <= GOAL_CPU)}",
        f"ITAE realtime {fig['itae_realtime']:.6g} / offline {fig['itae_offline']:.6g} = "
        f"{fig['itae_ratio']:.4f}   goal <= {GOAL_ITAE_RATIO}: "
        f"{verdict(fig['itae_ratio'] <= GOAL_ITAE_RATIO)}",
    ]
    if floor is not None:
        rtt, a_cpu = floor["rtt_ms"], sum(floor["cpu_pct"].values())
        trip = fig["round_trip_ms"]
        ratio = lat["p99"] / rtt["p99"]
        lines += [
            f"against the anchor ({floor['executor']}): latency p50 {lat['p50']:.3f} / "
            f"{rtt['p50']:.3f} ms = {lat['p50'] / rtt['p50']:.2f}, p99 {lat['p99']:.3f} / "
            f"{rtt['p99']:.3f} ms = {ratio:.2f}   goal p99 <= {GOAL_LATENCY_RATIO:g} x: "
            f"{verdict(ratio <= GOAL_LATENCY_RATIO)}",
            f"  round trip p99 {trip['p99']:.3f} / {rtt['p99']:.3f} ms = "
            f"{trip['p99'] / rtt['p99']:.2f} (without the plant's timer lateness, as the "
            "anchor's; but to the command's arrival, not to its take)",
            f"  in time {fig['commands_in_time_pct']:.2f} / {floor['in_time_pct']:.2f} % = "
            f"{fig['commands_in_time_pct'] / floor['in_time_pct']:.3f}; CPU {cpu:.0f} / "
            f"{a_cpu:.0f} % = {cpu / a_cpu:.2f} (three processes against two)",
        ]
    return "\n".join(lines)


def main(argv=None) -> int:
    args = parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="loop_health-"))
    bag = args.bag or tmp / "bag"
    # Ctrl-C and SIGTERM unwind through the Processes block, which stops every node
    interrupt_on_sigterm()
    try:
        # the bare rclpy pair first, in the same invocation (anchor.py)
        with graphproc.Steal() as steal:
            anchors = [
                anchor.run("realtime", kind, args.anchor_seconds)
                for kind in (anchor.KINDS if args.anchor_seconds > 0 else ())
            ]
        anchor_steal = steal.figures()
        run = run_graph(args, bag, tmp)
        fig = analyse(read_bag(bag), run, args.duration)
        if args.viewer:
            shutil.rmtree(tmp / "bag", ignore_errors=True)
            vbag = bag.with_name(bag.name + "-viewer")
            (tmp / "viewer").mkdir()
            vrun = run_graph(args, vbag, tmp / "viewer", viewer=True)
            vfig = analyse(read_bag(vbag), vrun, args.duration)
            shutil.rmtree(vbag, ignore_errors=True)
    except KeyboardInterrupt:
        print("interrupted: nodes stopped", file=sys.stderr)
        return 130
    finally:
        if args.bag is None:
            shutil.rmtree(tmp / "bag", ignore_errors=True)
    print(graphproc.describe_steal("the anchor's runs", anchor_steal))
    print(report(fig, run, args, anchors))
    if args.viewer:
        print("\n--- the same, with theodolite-live serving and a client watching ---")
        print(report(vfig, vrun, args, anchors))
        a, b = fig["commands_in_time_pct"], vfig["commands_in_time_pct"]
        print(
            f"viewer: commands in time {b:.2f} % watched / {a:.2f} % unwatched "
            f"(difference {b - a:+.2f} points; goal within {GOAL_VIEWER:g}: "
            f"{'MET' if abs(b - a) <= GOAL_VIEWER else 'MISSED'}); viewer CPU "
            + ", ".join(f"{k} {v:.1f} %" for k, v in vrun["viewer_cpu"].items())
            + f"; messages received by the client {vrun.get('viewer_counts')}"
        )
    if args.json:
        out = {k: v for k, v in fig.items()}
        out.update(
            load_before=run["load_before"],
            load_after=run["load_after"],
            steal=run["steal"],
            anchor_steal=anchor_steal,
            anchor=anchors,
            options={k: str(v) for k, v in vars(args).items()},
        )
        args.json.write_text(json.dumps(out, indent=1))
    print(f"node logs: {tmp}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
