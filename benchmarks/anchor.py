"""The bare rclpy anchor: what two plain rclpy processes do at 1 kHz, nothing else.

    .venv/bin/python benchmarks/anchor.py                 # realtime and lockstep, both executors
    .venv/bin/python benchmarks/anchor.py --mode realtime --executor events -d 20

A *source* process publishes one ``sensor_msgs/JointState`` per sample (one joint,
stamped); an *echo* process answers each with one ``std_msgs/Float64`` (the sample's
index). That is the least a plant/controller pair can do per sample in rclpy, so the
loop benchmarks (``loop_health.py``, ``lockstep_speed.py``) run this in the same
invocation and print their figures beside it and as a ratio to it.

* ``realtime``: the source publishes on a 1 ms timer; figures are the round trip
  (source publish -> reply taken by the source, its monotonic clock) p50/p99, the share
  of replies back before the next sample was due, and CPU of each process.
* ``lockstep``: the source publishes sample k+1 as soon as the reply to k arrives;
  the figure is simulated seconds (1 ms per sample) per wall second.

Both processes are started in process groups of their own, in a ROS domain of their
own, and always stopped (theodolite_common.processes). Executors: ``events`` (rclpy's
EventsExecutor, spun by ``spin_once`` as the project's loop nodes spin it) and
``single`` (SingleThreadedExecutor). Both run on Fast DDS's defaults, as plain rclpy
does; the project's nodes start with ``theodolite_common/fastdds_loop.xml`` (a 50 ms
heartbeat instead of 3 s, a 10 ms NACK suppression instead of 0). To give the anchor
the same, run the benchmark with ``FASTRTPS_DEFAULT_PROFILES_FILE`` set to that file;
set to a copy with Fast DDS's defaults, it runs the nodes on them too.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graphproc  # noqa: E402

from theodolite_common.isolation import claim_domain  # noqa: E402
from theodolite_common.processes import Processes, wait_until  # noqa: E402

T_NS = 1_000_000
MODES = ("realtime", "lockstep")
KINDS = ("events", "single")


# --- the two roles, run as child processes ------------------------------------------------


def _executor(kind: str):
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


def _spin(ex, until):
    while not until():
        ex.spin_once(timeout_sec=0.1)


def role_echo(kind: str, samples: int, out: Path):
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from theodolite_common import qos

    rclpy.init()
    node = rclpy.create_node("anchor_echo")
    pub = node.create_publisher(Float64, "anchor_reply", qos.LOOP)
    reply = Float64()
    seen = {"n": 0, "cpu0": 0.0, "w0": 0.0}

    def on_sample(msg: JointState):
        if seen["n"] == 0:
            seen["cpu0"], seen["w0"] = time.process_time(), time.monotonic()
        seen["n"] += 1
        reply.data = msg.position[0]
        pub.publish(reply)

    node.create_subscription(JointState, "anchor_sample", on_sample, qos.LOOP)
    ex = _executor(kind)
    ex.add_node(node)
    _spin(ex, lambda: seen["n"] >= samples)
    cpu = time.process_time() - seen["cpu0"]
    wall = time.monotonic() - seen["w0"]
    out.write_text(json.dumps({"cpu_pct": 100.0 * cpu / wall}))
    # stay until the source has its last reply (DDS sends from our threads)
    time.sleep(0.5)
    rclpy.try_shutdown()


def role_source(kind: str, mode: str, samples: int, out: Path):
    import numpy as np
    import rclpy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from theodolite_common import qos

    rclpy.init()
    node = rclpy.create_node("anchor_source")
    pub = node.create_publisher(JointState, "anchor_sample", qos.LOOP)
    msg = JointState(name=["vertical_axis"], position=[0.0], velocity=[0.0], effort=[0.0])
    sent = np.zeros(samples, dtype=np.int64)
    back = np.zeros(samples, dtype=np.int64)
    state = {"k": 0, "got": 0}

    def send():
        k = state["k"]
        if k >= samples:
            return
        now = time.monotonic_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
        msg.position[0] = float(k)
        sent[k] = now
        pub.publish(msg)
        state["k"] = k + 1

    def on_reply(r: Float64):
        k = int(r.data)
        if 0 <= k < samples and back[k] == 0:
            back[k] = time.monotonic_ns()
            state["got"] += 1
            if mode == "lockstep":
                send()

    node.create_subscription(Float64, "anchor_reply", on_reply, qos.LOOP)
    ex = _executor(kind)
    ex.add_node(node)
    while node.count_subscribers("anchor_sample") < 1 or node.count_publishers("anchor_reply") < 1:
        ex.spin_once(timeout_sec=0.05)
    time.sleep(0.5)  # matched both ways
    cpu0, w0 = time.process_time(), time.monotonic()
    if mode == "realtime":
        node.create_timer(T_NS * 1e-9, send)
    else:
        send()
    deadline = time.monotonic() + samples * T_NS * 1e-9 * 3 + 30
    _spin(ex, lambda: state["got"] >= samples or time.monotonic() > deadline)
    wall = time.monotonic() - w0
    cpu = time.process_time() - cpu0
    ok = back > 0
    rtt = (back[ok] - sent[ok]) / 1e6
    res = {
        "replies": int(ok.sum()),
        "samples": samples,
        "cpu_pct": 100.0 * cpu / wall,
        "wall_s": wall,
    }
    if mode == "realtime":
        res["rtt_ms"] = {"p50": float(np.percentile(rtt, 50)), "p99": float(np.percentile(rtt, 99))}
        res["in_time_pct"] = 100.0 * float(np.mean(rtt <= T_NS / 1e6))
    else:
        res["speed"] = samples * T_NS * 1e-9 / wall
    out.write_text(json.dumps(res))
    rclpy.try_shutdown()


# --- the parent -----------------------------------------------------------------------------


def run(mode: str, kind: str, seconds: float, env: dict | None = None) -> dict:
    """One anchor measurement; returns its figures (see the module docstring)."""
    if env is None:
        env = dict(os.environ)
        claim_domain(env)
    samples = int(round(seconds * 1e9 / T_NS))
    logs = graphproc.logdir("anchor-")
    me = [sys.executable, str(Path(__file__).resolve())]
    with Processes(logs, env) as procs:
        echo = logs / "echo.json"
        src = logs / "source.json"
        procs.start(
            [*me, "--role", "echo", "--executor", kind, "-n", str(samples), str(echo)], name="echo"
        )
        procs.start(
            [
                *me,
                "--role",
                "source",
                "--executor",
                kind,
                "--mode",
                mode,
                "-n",
                str(samples),
                str(src),
            ],
            name="source",
        )
        limit = time.monotonic() + seconds * 3 + 60
        while procs["source"].poll() is None:
            if time.monotonic() > limit:
                raise RuntimeError(f"anchor source hung: {procs['source'].output(2000)}")
            time.sleep(0.1)
        if not src.exists():
            raise RuntimeError(f"anchor source failed: {procs['source'].output(2000)}")
        wait_until(echo.exists, 5.0)
        res = json.loads(src.read_text())
        res["cpu_pct"] = {"source": res["cpu_pct"]}
        if echo.exists():
            res["cpu_pct"]["echo"] = json.loads(echo.read_text())["cpu_pct"]
    res.update(mode=mode, executor=kind)
    return res


def describe(res: dict) -> str:
    cpu = " + ".join(f"{k} {v:.0f}" for k, v in res["cpu_pct"].items())
    if res["mode"] == "realtime":
        r = res["rtt_ms"]
        return (
            f"anchor realtime/{res['executor']}: round trip p50 {r['p50']:.3f} ms, p99 "
            f"{r['p99']:.3f} ms, in time {res['in_time_pct']:.2f} %, CPU {cpu} % of a core"
        )
    return f"anchor lockstep/{res['executor']}: {res['speed']:.2f}x real time, CPU {cpu} %"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--mode", choices=(*MODES, "both"), default="both")
    p.add_argument("--executor", choices=(*KINDS, "both"), default="both")
    p.add_argument("-d", "--duration", type=float, default=20.0, help="s of samples per run")
    p.add_argument("--json", type=Path, help="also write the figures to this file")
    p.add_argument("--role", choices=("echo", "source"), help=argparse.SUPPRESS)
    p.add_argument("-n", type=int, help=argparse.SUPPRESS)
    p.add_argument("out", nargs="?", type=Path, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.role == "echo":
        role_echo(args.executor, args.n, args.out)
        return 0
    if args.role == "source":
        role_source(args.executor, args.mode, args.n, args.out)
        return 0
    print(f"load average before {graphproc.load()}")
    results = []
    for mode in MODES if args.mode == "both" else (args.mode,):
        for kind in KINDS if args.executor == "both" else (args.executor,):
            res = run(mode, kind, args.duration)
            results.append(res)
            print(describe(res), flush=True)
    graphproc.finish(results, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
