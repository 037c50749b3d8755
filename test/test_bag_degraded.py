"""A degraded realtime bag reads, scores and plots like the intact one on the samples
both have.

Two bags are written from the same analytic episode in the graph's current layout
(batched plant_truth and controller_state rows, built by the nodes' own RowBatcher and
field lists, each row carrying its sample's stamp): one intact, one as a loaded
machine leaves it, with samples the plant skipped (no encoder sample, no truth row, no
command) and a stretch where controller_state was lost while the encoder, plant_truth
and motor_voltage went on. The tool runs as a user runs it, in a subprocess.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from adrc_controller.controller_node import FIELDS as CS_FIELDS
from theodolite_bag.episodes import episodes, sample_time
from theodolite_bag.plot import summary_text
from theodolite_bag.streams import load
from theodolite_bag.writer import BagWriter
from theodolite_common import metrics, qos
from theodolite_common.diagnostics import RowBatcher
from theodolite_plant.plant_node import ROW_FIELDS as TRUTH_ROW

H = 0.001
N = 600
BASE_NS = 1_797_000_000_000_000_000
SKIPPED = range(200, 230)  # the plant fell behind: these samples never existed
CS_LOST = range(300, 450)  # controller_state lost; encoder, truth and commands went on
DEG = 180.0 / np.pi


def _signals():
    t = np.arange(N) * H
    y = 0.007 * (1.0 - np.exp(-t / 0.05))
    omega = 0.007 / 0.05 * np.exp(-t / 0.05)
    u_cmd = 12.0 * np.exp(-t / 0.03) + 0.5 * np.sin(2 * np.pi * 40 * t)
    u = np.clip(u_cmd, -9.0, 9.0)
    return t, y, omega, u_cmd, u


def write_bag(path: Path, degraded: bool) -> None:
    t, y, omega, u_cmd, u = _signals()
    w = BagWriter(path, background_flush=False)
    enc = w.add_topic("/encoder", "sensor_msgs/msg/JointState", [qos.LOOP])
    cs_ch = w.add_topic("/controller_state", "std_msgs/msg/Float64MultiArray", [qos.DIAGNOSTIC])
    truth_ch = w.add_topic("/plant_truth", "std_msgs/msg/Float64MultiArray", [qos.DIAGNOSTIC])
    motor = w.add_topic("/motor_voltage", "std_msgs/msg/Float64", [qos.LOOP])
    ref = w.add_topic("/reference", "std_msgs/msg/Float64", [qos.LATCHED])
    now = [BASE_NS - 1_000_000]
    w.write(ref, serialize_message(Float64(data=0.007)), now[0])

    def out(channel):
        # a batch goes into the bag when it is published: its log time is the latest
        return lambda msg: w.write(channel, serialize_message(msg), now[0] + 300_000)

    truth = RowBatcher(TRUTH_ROW, out(truth_ch))
    state = RowBatcher(CS_FIELDS, out(cs_ch))
    for k in range(N):
        if degraded and k in SKIPPED:
            continue
        stamp = BASE_NS + k * 1_000_000
        now[0] = stamp + 100_000
        js = JointState(name=["vertical_axis"], position=[y[k]], velocity=[omega[k]])
        js.effort = [0.1]
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        js.header.frame_id = "1"
        w.write(enc, serialize_message(js), now[0])
        row = truth.next_row()
        values = {"t": t[k], "theta": y[k], "omega": omega[k], "u_applied": u[k]}
        values.update(T_motor=0.6 * u[k], T_viscous=0.2 * omega[k], T_friction=0.0)
        values.update(T_ripple=0.1 * np.sin(79 * y[k]), T_load=0.3, stamp=stamp * 1e-9)
        values.update(position=y[k], velocity=omega[k], episode=1)
        row[:] = [values[f] for f in TRUTH_ROW]
        truth.commit()
        if not (degraded and k in CS_LOST):
            row = state.next_row()
            values = {f: 0.001 * k for f in CS_FIELDS}
            values.update(t=t[k], y=y[k], ref=0.007, u_cmd=u_cmd[k], u=u[k], stamp=stamp * 1e-9)
            row[:] = [values[f] for f in CS_FIELDS]
            state.commit()
        w.write(motor, serialize_message(Float64(data=u[k])), now[0] + 250_000)
    truth.flush()
    state.flush()
    w.close()


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("degraded")
    write_bag(root / "intact", degraded=False)
    write_bag(root / "degraded", degraded=True)
    return root / "intact", root / "degraded"


def tool(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "theodolite_bag.bag_tool", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )


def test_every_stream_is_aligned_by_stamp_and_gaps_filled_from_what_exists(bags):
    (intact,) = episodes(load(bags[0]))
    (degraded,) = episodes(load(bags[1]))
    a, b = intact.data, degraded.data
    assert intact.n == N and degraded.n == N - len(SKIPPED)
    common = np.searchsorted(a["stamp"], b["stamp"])
    assert np.array_equal(a["stamp"][common], b["stamp"])
    lost = np.isin(np.rint(b["t"] / H).astype(int), list(CS_LOST))
    assert lost.sum() == len(CS_LOST)
    for key in ("t", "y", "omega", "u_cmd", "u", "ref", "true_omega", "true_u_applied"):
        assert np.array_equal(b[key], a[key][common]), key  # commands and ref in the gap too
    assert "f_true" in b and np.array_equal(b["f_true"], a["f_true"][common])
    # what only controller_state holds is a gap where it is missing, the rest as intact
    assert np.isnan(b["z3"][lost]).all()
    assert np.array_equal(b["z3"][~lost], a["z3"][common][~lost])
    assert not intact.notes
    assert degraded.notes == [
        f"{len(SKIPPED)} of {N} samples missing (gaps in the stamps)",
        f"no controller_state row for {len(CS_LOST)} of {N - len(SKIPPED)} samples",
    ]


def test_metrics_of_a_degraded_bag_are_the_intact_ones_on_the_common_samples(bags):
    (intact,) = episodes(load(bags[0]))
    res_i, res_d = tool("metrics", bags[0], "--json"), tool("metrics", bags[1], "--json")
    assert res_i.returncode == 0 and res_d.returncode == 0, res_d.stderr
    assert res_i.stderr == ""
    assert "30 of 600 samples missing" in res_d.stderr
    assert "no controller_state row for 150 of 570 samples" in res_d.stderr
    (m_d,) = json.loads(res_d.stdout)
    (m_i,) = json.loads(res_i.stdout)
    assert np.isfinite(m_d["itae"]) and m_d["itae"] < m_i["itae"]  # fewer samples summed
    keep = ~np.isin(np.arange(N), list(SKIPPED))
    a = intact.data
    expected = metrics.episode_metrics(
        a["t"][keep], a["ref"][keep], a["y"][keep], a["u_cmd"][keep], a["omega"][keep],
        h=sample_time(intact),
    )  # fmt: skip
    for key, value in expected.items():
        assert m_d[key] == pytest.approx(value, rel=1e-12, abs=1e-15, nan_ok=True), key


def test_a_degraded_bag_plots_with_a_warning(bags, tmp_path):
    res = tool("plot", bags[1], "-o", tmp_path / "d.png")
    assert res.returncode == 0, res.stderr
    assert "warning" in res.stderr and "samples missing" in res.stderr
    assert (tmp_path / "d.png").stat().st_size > 20_000
    assert [p.name for p in tmp_path.iterdir()] == ["d.png"]  # no scratch file left


def test_the_figure_box_names_the_metrics_and_what_is_missing(bags):
    (degraded,) = episodes(load(bags[1]))
    text = summary_text(degraded)
    assert "ITAE" in text and "steady error" in text and "convergence" in text
    assert "warning: 30 of 600 samples missing" in text
    (intact,) = episodes(load(bags[0]))
    assert "warning" not in summary_text(intact)
