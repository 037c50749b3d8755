"""``theodolite-analyze measure --bag`` (its main, here) on a bag recorded elsewhere:
written by another tool (rosbags), with no parameters, an encoder topic and
controller_state rows holding only the angle, the voltage sent and the excitation,
from a loop that is not this project's (a known linear system simulated here). The
period is found in the data and the estimate is that system's."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from adrc_controller import excitation
from pso_tuner import measure_tool

TS = get_typestore(Stores.ROS2_JAZZY)
H = 0.001
BASE_NS = 1_700_000_000_000_000_000
PB, PA = np.array([0.0, 1e-3, 0.9e-3]), np.array([1.0, -1.9, 0.905])
KP = 2.0  # u_fb = -KP y


def _loop(d):
    n = len(d)
    y, u = np.zeros(n), np.zeros(n)
    for k in range(n):
        y[k] = sum(PB[i] * u[k - i] - PA[i] * y[k - i] for i in (1, 2) if k >= i)
        u[k] = -KP * y[k] + d[k]
    return y, u


def _write(path: Path, d, y, u, fields=("t", "y", "u", "excitation", "stamp")):
    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    enc = w.add_connection("/axis/encoder", "sensor_msgs/msg/JointState", typestore=TS)
    cs = w.add_connection("/axis/controller_state", "std_msgs/msg/Float64MultiArray", typestore=TS)
    for k in range(len(d)):
        stamp = BASE_NS + k * 1_000_000
        js = JointState(name=["axis"], position=[float(y[k])], velocity=[0.0], effort=[0.0])
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        js.header.frame_id = "1"
        w.write(enc, stamp + 100_000, serialize_message(js))
        cols = {"t": k * H, "y": y[k], "u": u[k], "excitation": d[k], "stamp": stamp * 1e-9}
        msg = Float64MultiArray(data=[float(cols[f]) for f in fields])
        msg.layout.dim = [
            MultiArrayDimension(label=",".join(fields), size=len(fields), stride=len(fields))
        ]
        w.write(cs, stamp + 300_000, serialize_message(msg))
    w.close()


def test_a_foreign_bag_gives_its_own_system_s_response(tmp_path):
    e = excitation.multisine(3.0, 150.0, 8, 0.5, H)
    d = np.tile(e.table, 3)
    y, u = _loop(d)
    bag = tmp_path / "axis"
    _write(bag, d, y, u)
    out = tmp_path / "fr.json"
    argv = ["--bag", str(bag), "--settle", "2", "--json", str(out)]
    assert measure_tool.main([*argv, "--plot", str(tmp_path / "fr.png")]) == 0
    sm = json.loads(out.read_text())
    assert sm["period_samples"] == e.period and sm["lines"] == 8  # found in the data
    assert "deviation" not in sm  # no controller to predict from: measured only
    # the system's own loop: L = KP P, margins of it
    from pso_tuner import frequency_response as fr

    args = measure_tool.parser().parse_args(["--bag", str(bag), "--settle", "2"])
    (ep,) = measure_tool.excited_episodes(bag, args)
    m = measure_tool.from_episode(ep, args)["measurement"]
    zi = 1 / np.exp(1j * m.P.w * H)
    P = np.polyval(PB[::-1], zi) / np.polyval(PA[::-1], zi)
    np.testing.assert_allclose(m.P.value, P, rtol=1e-6)
    np.testing.assert_allclose(m.L.value, KP * P, rtol=1e-6)
    want = {k: v if np.isfinite(v) else None for k, v in fr.margins(m.L).__dict__.items()}
    assert sm["measured_margins"] == want
    assert (tmp_path / "fr.png").stat().st_size > 30_000


def test_a_bag_without_an_excitation_is_refused_in_one_line(tmp_path, capsys):
    d = np.zeros(3000)
    y, u = _loop(d + 0.0)
    bag = tmp_path / "plain"
    _write(bag, d, y, u)
    assert measure_tool.main(["--bag", str(bag), "--plot", str(tmp_path / "x.png")]) == 1
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and "no episode with an excitation" in err
    assert not (tmp_path / "x.png").exists()
