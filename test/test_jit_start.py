"""jit_start.skip_blas_probe: a fresh interpreter's loop kernels start without
scipy.linalg and compute what they compute with it; scipy.linalg and numba's BLAS stay
usable afterwards."""

from __future__ import annotations

import json
import subprocess
import sys

PROBE = """
import json, sys
import numpy as np
skip = sys.argv[1] == "skip"
if skip:
    from theodolite_common.jit_start import skip_blas_probe
    assert skip_blas_probe() and not skip_blas_probe()  # once: the second has no work
from theodolite_plant.config import PlantConfig
from theodolite_plant.model import Plant
from adrc_controller.controller import Controller
from adrc_controller.config import ControllerConfig
plant, ctl = Plant(PlantConfig()), Controller(ControllerConfig())
y, u = [], 0.0
for _ in range(300):  # a 0.4 deg step on the default plant and controller
    angle, _ = plant.measure_one()
    u = float(ctl.update(angle, np.radians(0.4))[0])
    plant.step_one(u)
    y.append(angle)
out = {"y": y, "linalg_loaded": "scipy.linalg" in sys.modules}
import scipy.linalg
from numba import njit
out["dot"] = float(njit(lambda a, b: np.dot(a, b))(np.ones(3), np.arange(3.0)))
out["det"] = float(scipy.linalg.det(np.eye(2)))
print(json.dumps(out))
"""


def _run(mode: str) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", PROBE, mode], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


def test_the_loop_kernels_start_without_scipy_linalg_and_compute_the_same():
    plain, skipped = _run("plain"), _run("skip")
    assert plain["linalg_loaded"] and not skipped["linalg_loaded"]
    assert skipped["y"] == plain["y"] and max(map(abs, plain["y"])) > 0  # it moved
    assert skipped["dot"] == plain["dot"] == 3.0 and skipped["det"] == 1.0
