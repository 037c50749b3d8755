"""The loop on the wall clock, as three processes (plant, controller, and a client in
the role of the tuner), follows the offline simulation closely.

Not exactly: over DDS in Python a command reaches the plant about one sample after the
encoder sample it answers (../shared/notes/ros-platform.md: round trip p50 0.5-0.7 ms,
p99 ~2 ms at 1 kHz), so the loop runs with a transport delay of one sample, sometimes
two, and under load a late sample can be missed. The tolerance below is what such a
delay does to S4 (measured offline by delaying the simulated command by one and two
samples): the step's trajectory moves by well under 0.02 deg, a twentieth of the
0.4 deg step, while a broken loop (no control, wrong sign, wrong units) misses by the
whole step.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rosutil

from pso_tuner import scenario
from pso_tuner.live import EpisodeClient
from pso_tuner.tuner_node import controller_values
from theodolite_common import metrics

BIN = Path(sys.executable).parent
DURATION = 2.0
TOLERANCE_DEG = 0.02


@contextlib.contextmanager
def _loop(processes, sc, cand):
    """Plant and controller as processes on the wall clock, the controller set to
    ``cand``; yields an episode client spinning in this process, and the plant."""
    plant = processes.start([str(BIN / "theodolite-plant")])
    processes.start([str(BIN / "theodolite-controller")])
    with rosutil.ros_context() as ctx:
        node = rosutil.Probe("realtime_client", ctx)
        client = EpisodeClient(node, timeout=60.0)
        with rosutil.Spinner(rosutil.executor(ctx, node)):
            ok, reason = client.set_gains(controller_values(cand.controller, sc.reference))
            assert ok, reason
            yield client, plant


@pytest.mark.realtime
@pytest.mark.timeout(240)
def test_realtime_trajectory_close_to_offline(processes):
    sc = scenario.load("S4")
    cand = sc.candidate("conventional")
    # longer than the episode: after a skipped sample the client's n samples reach
    # past index n (the plant skips ahead after a stall, the stamps tell by how much)
    sim = sc.simulate(duration=DURATION + 1.0, candidates=[cand]).candidate(0)
    with _loop(processes, sc, cand) as (client, _plant):
        # a busy machine may cost a sample or two (skipped, or sat out): 98 % must come
        ep = client.run(sc.n_samples(DURATION), timeout=30.0, min_fraction=0.98)
    # stamps are the plant's deadlines, whole milliseconds apart
    k = np.round(ep.state["t"] / 1e-3).astype(int)
    assert np.allclose(ep.state["t"], k * 1e-3, atol=1e-6) and np.all(np.diff(k) > 0)
    err = np.degrees(np.abs(ep.y - sim["y"][k]))
    assert err.max() < TOLERANCE_DEG, f"max deviation {err.max():.4f} deg"
    live = metrics.itae(ep.state["t"], ep.state["ref"], ep.y, h=1e-3)
    offline = metrics.itae(sim["t"][k], sim["v"][k], sim["y"][k])
    assert live / offline == pytest.approx(1.0, abs=0.25)


@pytest.mark.realtime
@pytest.mark.timeout(240)
def test_an_episode_with_samples_lost_to_a_stall_is_returned_at_its_end(processes):
    """A plant that stalls (SIGSTOP, as a loaded machine does) skips the samples it
    could not produce in time; with ``min_fraction`` the client returns the episode
    as soon as its last sample time has come, without the lost ones, and says how
    many came; it does not wait for samples that will never come."""
    sc = scenario.load("S4")
    cand = sc.candidate("conventional")
    n = sc.n_samples(3.0)
    with _loop(processes, sc, cand) as (client, plant):

        def stall():
            time.sleep(1.0)
            os.killpg(plant.pid, signal.SIGSTOP)
            time.sleep(0.12)  # beyond what the plant catches up on: it skips ahead
            os.killpg(plant.pid, signal.SIGCONT)

        staller = threading.Thread(target=stall)
        t0 = time.monotonic()
        staller.start()
        try:
            ep = client.run(n, timeout=120.0, min_fraction=0.5, sample_time=sc.sample_time)
        finally:
            staller.join()
        elapsed = time.monotonic() - t0
    k = np.round(ep.state["t"] / sc.sample_time).astype(int)
    print(f"{len(k)} of {n} samples in {elapsed:.2f} s; last index {k[-1]}")
    assert len(k) < n, "no sample was lost: the stall did not make the plant skip"
    assert len(k) >= 0.5 * n and k[-1] <= n - 1 and np.all(np.diff(k) > 0)
    assert elapsed < 60.0, "the client waited for samples that were never produced"
