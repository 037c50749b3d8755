"""Compile the numba kernels once, before the suite starts (scripts/test.sh, set-up).

In a fresh clone no kernel is cached yet, and the first tests start several processes
at once (nodes, tools, colcon's package tests) that each compile the same kernels: a
clean clone's suite took 810 s of CPU where the same suite with the caches took 555 s.
numba caches next to each source file (src/*/*/__pycache__), so one pass over the entry
points the nodes and the batch simulator use leaves every later process a cache to
load. A kernel this misses is compiled where it is first used, as before; a cache that
exists is loaded, so a second run costs the imports.
"""

from __future__ import annotations

import numpy as np

from adrc_controller.config import ControllerConfig
from adrc_controller.controller import Controller
from pso_tuner import scenario, sim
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


if __name__ == "__main__":
    warm()
