"""``theodolite-analyze measure`` end to end on the graph, in lockstep (exact, and a
test of logic, not timing): plant and controller as processes, S2's omega_c = 20 gains
on the plant's linear part with an ideal encoder; the command switches the excitation
on, records a short multisine, estimates P, L, S, T and the margins, and switches the
excitation off again. The same bag read again (``--bag``, in this process) gives the
same figures."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import rosutil

from pso_tuner import measure_tool

BIN = Path(sys.executable).parent
S2_WC20 = dict(
    law="nlsef", eso="linear", omega_o=15.0, r=16.0, h0=0.001, alpha1=0.75, alpha2=1.25,
    delta=0.2, b0=1.7, omega_c=20.0, model_units="paper", voltage_limit=9.0,
)  # fmt: skip
LINEAR = dict(fc=0.0, fs=0.0, ripple_amplitude=0.0, encoder_cpr=0)
ARGS = ["--low", "3", "--high", "100", "--lines", "8", "--periods", "2", "--settle", "1"]


def _params(values: dict) -> list[str]:
    return [x for k, v in values.items() for x in ("-p", f"{k}:={v!r}".replace("'", ""))]


def _measure(*args) -> dict:
    res = subprocess.run(
        [str(BIN / "theodolite-analyze"), "measure", *args],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    return res


@pytest.mark.timeout(400)
def test_measure_the_loop_live_in_lockstep_as_the_analysis_predicts(processes, tmp_path):
    sim = ["-p", "use_sim_time:=true"]
    processes.start(
        [str(BIN / "theodolite-plant"), "--ros-args", "-p", "clock_mode:=lockstep", *sim]
        + _params(LINEAR)
    )
    processes.start([str(BIN / "theodolite-controller"), "--ros-args", *sim, *_params(S2_WC20)])
    bag, out, plot = tmp_path / "fr", tmp_path / "fr.json", tmp_path / "fr.png"
    run = _measure("-o", str(bag), *ARGS, "--json", str(out), "--plot", str(plot))
    assert "measured in" in run.stdout
    sm = json.loads(out.read_text())
    assert sm["lines"] == 8 and sm["periods_averaged"] == 2
    for name, (db, deg, coherence) in sm["deviation"]["delay 0"].items():
        assert db < 0.5 and deg < 3.0 and coherence >= 0.99, (name, db, deg, coherence)
    got, want = sm["measured_margins"], sm["predicted_margins"]
    assert abs(got["gain_margin"] / want["gain_margin"] - 1) < 0.05
    assert abs(got["lower_gain_margin"] / want["lower_gain_margin"] - 1) < 0.05
    assert abs(got["phase_margin"] - want["phase_margin"]) < 2.0
    assert sm["late_share"] == 0.0  # lockstep: every command within its sample
    assert plot.stat().st_size > 50_000
    with rosutil.ros_context() as ctx:
        probe = rosutil.Probe("measure_probe", ctx)
        with rosutil.Spinner(rosutil.executor(ctx, probe)):
            now = probe.get_parameters("controller", ["excitation"], timeout=30.0)
    assert now == {"excitation": "none"}  # switched back
    # the bag alone gives the same figures (what a bag from elsewhere goes through)
    again = tmp_path / "again.json"
    argv = ["--bag", str(bag), "--settle", "1", "--json", str(again), "--plot", str(plot)]
    assert measure_tool.main(argv) == 0
    assert json.loads(again.read_text()) == sm
