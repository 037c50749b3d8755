"""Golden closed-loop trajectories: S4 (0.4 deg step), conventional ADRC and NTSM-ADRC,
2 s on the plant model, sample by sample against ``data/golden_s4.npz``.

A change in any block (or in the plant model) that moves these numbers fails here. If
the change is intended, regenerate and commit the file with the change:

    .venv/bin/python src/adrc_controller/test/test_golden.py

The tolerance (rtol 1e-9) allows for libm/LLVM rounding differences between machines;
with the pinned numba the numbers are reproduced bit for bit. Stiction makes the loop
discontinuous, so a rounding difference could in principle flip a stick decision and
then the trajectories part: that would show as a large, not a marginal, failure.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from adrc_controller.config import ControllerConfig
from adrc_controller.controller import STATE_FIELDS, Controller
from theodolite_plant.config import PlantConfig
from theodolite_plant.model import Plant

DATA = Path(__file__).parent / "data" / "golden_s4.npz"
SECONDS = 2.0
TARGET = math.radians(0.4)
# model.md S4. Table 1 (the plant defaults) plus its numerics pinned here, so that a
# change of a numerical default shows as a metadata mismatch, not a mystery
PLANT = dict(friction="stick", substeps=16, encoder_cpr=2**23, encoder_noise=0.0)
LAWS = {
    "conventional": dict(
        law="nlsef",
        eso="nonlinear",
        beta1=40.0,
        beta2=1000.0,
        beta3=8000.0,
        kp=25.0,
        kd=10.0,
        r=16.0,
    ),
    "ntsm": dict(
        law="ntsm",
        eso="nonlinear",
        beta1=31.2358,
        beta2=141.5187,
        beta3=6579.2368,
        ntsm_beta=5.0,
        ntsm_p=5,
        ntsm_q=3,
        ntsm_k=10.0,
        ntsm_lg=0.78,
        ntsm_eta=0.2,
        r=16.0,
    ),
}
FIELDS = ("y",) + STATE_FIELDS


def simulate(law: str) -> dict[str, np.ndarray]:
    """The closed loop of model.md's "Order of operations", from rest at 0."""
    plant = Plant(PlantConfig(**PLANT))
    ctl = Controller(ControllerConfig(**LAWS[law]))
    n = int(round(SECONDS / plant.config.sample_time))
    out = {f: np.zeros(n) for f in FIELDS}
    for k in range(n):
        y, _ = plant.measure()
        u = ctl.update(y[0], TARGET)[0]
        plant.step(u)
        out["y"][k] = y[0]
        for j, f in enumerate(STATE_FIELDS):
            out[f][k] = ctl.S[0, j]
    return out


def regenerate():
    arrays = {f"{law}/{f}": v for law in LAWS for f, v in simulate(law).items()}
    meta = json.dumps({"seconds": SECONDS, "target_rad": TARGET, "plant": PLANT, "laws": LAWS})
    np.savez_compressed(DATA, meta=np.array(meta), **arrays)
    print(f"wrote {DATA}")


@pytest.mark.parametrize("law", list(LAWS))
def test_golden_trajectory(law):
    golden = np.load(DATA)
    meta = json.loads(str(golden["meta"]))
    assert meta["laws"][law] == LAWS[law] and meta["plant"] == PLANT, "regenerate the file"
    run = simulate(law)
    for f in FIELDS:
        if f"{law}/{f}" not in golden and f == "excitation":
            assert not run[f].any()  # none played: the file predates the field
            continue
        ref = golden[f"{law}/{f}"]
        scale = max(np.max(np.abs(ref)), 1e-300)
        np.testing.assert_allclose(run[f], ref, rtol=1e-9, atol=1e-12 * scale, err_msg=f)


def test_golden_shows_the_step_response():
    # the stored file itself still tells the S4 story (so it was not regenerated broken)
    golden = np.load(DATA)
    for law in LAWS:
        y = np.degrees(golden[f"{law}/y"])
        assert 0.35 < y[-1] < 0.45
        assert np.max(np.abs(golden[f"{law}/u"])) <= 9.0


if __name__ == "__main__":
    sys.exit(regenerate())
