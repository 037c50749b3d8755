"""Compile the numba kernels once, before the suite starts (scripts/test.sh, set-up).

In a fresh clone no kernel is cached yet, and the first tests start several processes
at once (nodes, tools, colcon's package tests) that each compile the same kernels: a
clean clone's suite took 810 s of CPU where the same suite with the caches took 555 s.
numba caches next to each source file (src/*/*/__pycache__), so one pass over the entry
points the nodes, the batch simulator, identification (its stiction fit and the test
corpus's integrator) and robust tuning use leaves every later process a cache to load.
A kernel this misses is compiled where it is first used, as before; a cache that
exists is loaded, so a second run costs the imports. The arguments below have the
types of the kernels' call sites (a signature of other types would compile again).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from adrc_controller.config import ControllerConfig
from adrc_controller.controller import N_STATE, Controller, controller_step_batch
from pso_tuner import scenario, sim
from pso_tuner.identify_corpus import fine_sample, plant_vector
from pso_tuner.robust import _itae_and_excess
from pso_tuner.stiction import _shooting_sse
from theodolite_plant.config import PlantConfig
from theodolite_plant.model import TRUTH_FIELDS, Plant


def warm() -> None:
    # the nodes: one controller sample, one plant sample of each kind
    Controller(ControllerConfig()).update(0.0, 0.0)
    plant = Plant(PlantConfig())
    plant.step_one(0.0)
    plant.measure_one()
    plant.truth_into(np.empty(len(TRUTH_FIELDS)))
    plant.step(np.zeros(1))
    plant.measure()
    plant.truth()
    # the batch simulator: traces and ITAE of every law the scenarios hold
    for name in ("S1", "S4"):
        sc = scenario.load(name)
        sc.simulate(duration=0.01)
        for delay in (0, 1):
            sim.run_itae(sc.batch(0.01, input_delay=delay))
    # a reference of one's own is writable where a scenario's is read-only: another
    # signature (robust tuning's variations, the tuner's episodes)
    own = dataclasses.replace(scenario.load("S4").batch(0.01), V=np.zeros((1, 10)))
    sim.run_itae(own)
    sim.run_traces(own)
    # a batch of controllers on writable inputs (the controller's batch test)
    S, out = np.zeros((1, N_STATE)), np.zeros(1)
    controller_step_batch(S, ControllerConfig().gains()[None, :], np.zeros(1), np.zeros(1), out)
    # robust tuning's ITAE with the voltage excess (robust.score_rows)
    tr = sim.run_traces(scenario.load("S4").batch(0.01))
    w, e = np.empty(tr.y.shape[0]), np.empty(tr.y.shape[0])
    _itae_and_excess(tr.y, tr.v, tr.u_cmd, 1e-3, 9.0, w, e)
    # identification: the stiction fit's shooting (stiction.shoot_stiction) and the
    # corpus's own integrator (identify_corpus.simulate)
    config = PlantConfig()
    n = 8
    ends = np.array([n - 1], dtype=np.int64)
    signal = np.zeros(n)
    _shooting_sse(ends - ends, ends, signal, signal, np.arange(n) * 1e-3, config.coeffs())
    fine_sample(np.zeros(2), np.float64(0.0), plant_vector(config))


if __name__ == "__main__":
    warm()
