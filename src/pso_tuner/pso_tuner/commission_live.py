"""The commissioning's live confirmation: the fitted plant and the tuned controller as
two processes in lockstep, started by their console scripts with the files the
commissioning wrote (as a user would in two terminals, and as ``theodolite-demo``
starts its graph), one episode of the tuning's reference driven through the episode
protocol (:class:`live.EpisodeClient`, as the tuner drives it), its ITAE against the
simulated one.

The plant takes the fitted parameter file, the controller ``tuned.yaml``; only the
reference profile and the plant's episode settings are set over the services (what the
tuner sets too), so the files themselves are what runs. Both processes run in a ROS
domain of their own (unless one is set) and are stopped, by process group, whatever
happens.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from theodolite_common import metrics
from theodolite_common.isolation import claim_domain, release_domain
from theodolite_common.processes import Processes

from .demo import script
from .live import EpisodeClient, EpisodeError
from .tuner_node import REFERENCE, controller_values

START_TIMEOUT = 120.0  # s for both processes' topics to flow on a busy machine


@dataclass
class LiveResult:
    itae_live: float  # rad s^2
    itae_simulated: float  # rad s^2
    samples: int
    relative_difference: float
    wall_time: float  # s, processes started to stopped

    @property
    def equal(self) -> bool:
        return self.relative_difference <= self.tolerance

    tolerance: float = 1e-6


def _episode(tuned, sc, n: int, timeout: float):
    """One episode driven from a node of this process; (encoder episode, its ITAE)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from theodolite_common.spinner import Spinner

    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=[])
    node = rclpy.create_node(
        "commission", context=ctx, parameter_overrides=[Parameter("use_sim_time", value=True)]
    )
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    spinner = Spinner(executor, node).start()
    try:
        client = EpisodeClient(node, timeout=60.0)
        client.wait_ready(START_TIMEOUT)
        plant = {
            "friction": sc.plant.friction,
            "U0": sc.plant.U0,
            "initial_angle": sc.reference.initial,
            "episode_samples": n,
        }
        ok, why = client.set_values("plant", plant)
        if not ok:
            raise EpisodeError(f"the plant refused {plant}: {why}")
        values = controller_values(tuned, sc.reference)
        ok, why = client.set_gains({k: values[k] for k in REFERENCE if k in values})
        if not ok:
            raise EpisodeError(f"the controller refused the reference: {why}")
        ep = client.run(n, timeout=timeout)
    finally:
        spinner.stop()
        executor.shutdown(2.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return ep, metrics.itae(ep.t, ep.state["ref"], ep.y, h=sc.sample_time)


def confirm(
    plant_file: Path,
    tuned_file: Path,
    sc,
    tuned,
    simulated: float,
    logdir: Path,
    n: int,
    tolerance: float = 1e-6,
    timeout: float = 600.0,
) -> LiveResult:
    """Run the episode live and compare; EpisodeError (or RuntimeError: a process
    exited) if it cannot run. The caller judges :attr:`LiveResult.equal`."""
    import time

    env = dict(os.environ)
    domain = None
    if "ROS_DOMAIN_ID" not in env:
        domain = claim_domain(env)
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ.update({k: env[k] for k in saved if k in env})
    ros = ["--ros-args", "-p", "use_sim_time:=true"]
    t0 = time.monotonic()
    logdir.mkdir(parents=True, exist_ok=True)
    try:
        with Processes(logdir, env) as procs:
            procs.start(
                [script("theodolite-plant"), *ros, "--params-file", str(plant_file)]
                + ["-p", "clock_mode:=lockstep"],
                name="plant",
            )
            procs.start(
                [script("theodolite-controller"), *ros, "--params-file", str(tuned_file)],
                name="controller",
            )
            try:
                ep, itae = _episode(tuned, sc, n, timeout)
            except EpisodeError:
                procs.check_alive()  # a process that died says more than a timeout
                raise
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        if domain is not None:
            release_domain(domain)
    diff = abs(itae - simulated) / max(abs(simulated), 1e-300)
    if not math.isfinite(diff):
        diff = math.inf
    return LiveResult(itae, simulated, len(ep.y), diff, time.monotonic() - t0, tolerance)
