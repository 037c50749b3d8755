"""theodolite-bag info/metrics/plot/export/recover on bags in the graph's layouts.

The bag here is synthesised with the project's BagWriter: two tuning episodes as the
tuner records them (markers, parameter events, a plant reset per episode, lockstep
republished duplicates, wall-clock stamps that lose precision as float64 seconds),
with analytic signals whose metrics are known. The checks compare the tool's output
with the metric functions applied to exactly those signals, so they test the
segmentation and the joins, not the metrics. Once bags/sample/ exists, the tests
marked ``sample`` run on it too.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, String

from theodolite_bag import bag_tool
from theodolite_bag.episodes import episodes
from theodolite_bag.streams import load
from theodolite_bag.writer import BagWriter
from theodolite_common import metrics, qos
from theodolite_plant.config import PlantConfig
from theodolite_plant.model import TRUTH_FIELDS, total_disturbance

REPO = Path(__file__).resolve().parents[1]
TS = get_typestore(Stores.ROS2_JAZZY)
SAMPLE = REPO / "bags" / "sample"
CS_FIELDS = (
    "t",
    "y",
    "ref",
    "v1",
    "v2",
    "fh",
    "z1",
    "z2",
    "z3",
    "u0",
    "s",
    "u_cmd",
    "u",
    "law",
    "stamp",
)
H = 0.001
DEG = 180.0 / math.pi
BASE_NS = 1_797_000_000_123_456_789  # wall clock: float64 seconds lose ~100 ns here
PLANT_PARAMS = {
    "model_units": "paper",
    "kT": 1.2,
    "ra": 2.76,
    "J": 0.2,
    "kv": 0.2,
    "ke": 0.7,
    "fc": 2.0,
    "fs": 2.6,
    "load_torque": 0.3,
}
B0 = (1.7, 2.5)  # the controller's b0 in the two episodes (set between them)
N_SAMPLES = (500, 400)


def _event(node: str, values: dict, new: bool) -> bytes:
    """A ParameterEvent as the wire carries it. Serialised with rosbags, not rclpy:
    rclpy's serialize_message pads the empty float64[]/int64[] sequences of each
    ParameterValue (104 bytes instead of 96), which rosbags refuses as a size mismatch."""
    t = TS.types
    empty = {
        "byte_array_value": np.array([], dtype=np.uint8),
        "bool_array_value": np.array([], dtype=bool),
        "integer_array_value": np.array([], dtype=np.int64),
        "double_array_value": np.array([], dtype=np.float64),
        "string_array_value": [],
    }

    def value(v):
        if isinstance(v, str):
            return t["rcl_interfaces/msg/ParameterValue"](4, False, 0, 0.0, v, **empty)
        return t["rcl_interfaces/msg/ParameterValue"](3, False, 0, float(v), "", **empty)

    params = [t["rcl_interfaces/msg/Parameter"](k, value(v)) for k, v in values.items()]
    ev = t["rcl_interfaces/msg/ParameterEvent"](
        t["builtin_interfaces/msg/Time"](0, 0),
        node,
        params if new else [],
        [] if new else params,
        [],
    )
    return bytes(TS.serialize_cdr(ev, "rcl_interfaces/msg/ParameterEvent"))


def signals(n: int, b0: float, seed: int) -> dict[str, np.ndarray]:
    """One episode's samples: a step answered by a first-order rise (SI)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * H
    ref = np.full(n, 0.5)
    y = 0.5 * (1.0 - np.exp(-t / 0.05)) + 1e-5 * rng.standard_normal(n)
    omega = 10.0 * np.exp(-t / 0.05)
    u_cmd = 12.0 * np.exp(-t / 0.03) + 0.4 * np.sin(2 * np.pi * 50 * t)
    u = np.clip(u_cmd, -9.0, 9.0)
    truth = {
        "t": t,
        "theta": y,
        "omega": omega,
        "u_applied": u,
        "T_motor": 0.5 * u,
        "T_viscous": 0.2 * omega,
        "T_friction": 2.0 * np.sign(omega),
        "T_ripple": 0.154 * np.sin(79 * y),
        "T_load": np.full(n, 0.3),
    }
    cfg = PlantConfig(**PLANT_PARAMS)
    f_model = total_disturbance(truth, cfg, b0)  # deg/s^2 (paper units)
    z3 = np.concatenate(([0.0] * 5, f_model[:-5]))  # an estimate that lags 5 samples
    state = {
        "t": t,
        "y": y,
        "ref": ref,
        "v1": y * DEG,
        "v2": omega * DEG,
        "fh": 0 * t,
        "z1": y * DEG,
        "z2": omega * DEG,
        "z3": z3,
        "u0": 0 * t,
        "s": 0 * t,
        "u_cmd": u_cmd,
        "u": u,
        "law": 0 * t,
    }
    return {
        "t": t,
        "ref": ref,
        "y": y,
        "omega": omega,
        "u_cmd": u_cmd,
        "u": u,
        "truth": truth,
        "state": state,
        "f_true": f_model / DEG,
        "z3": z3 / DEG,
    }


class RosbagsWriter:
    """The BagWriter calls on rosbags' own rosbag2 writer: a bag this project did not
    write, standing for one from ``ros2 bag record``."""

    def __init__(self, path: Path):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.w.open()

    def add_topic(self, name, type_name, _qos):
        return self.w.add_connection(name, type_name, typestore=TS)

    def write(self, conn, data, log_ns, _publish_ns):
        self.w.write(conn, log_ns, data)

    def close(self):
        self.w.close()


class Synth:
    """Writes graph-layout messages on one log-time line, into a BagWriter (or
    ``foreign``: rosbags' writer), topics under namespace ``ns``."""

    def __init__(self, path: Path, markers: bool = True, foreign: bool = False, ns: str = ""):
        self.w = RosbagsWriter(path) if foreign else BagWriter(path)
        self.markers = markers
        self.now = BASE_NS
        self.k = 0  # plant sample counter (stamps), never reset
        self.plant_episode = 0
        add = self.w.add_topic
        self.enc = add(f"{ns}/encoder", "sensor_msgs/msg/JointState", [qos.LOOP])
        self.cs = add(f"{ns}/controller_state", "std_msgs/msg/Float64MultiArray", [qos.DIAGNOSTIC])
        self.truth = add(f"{ns}/plant_truth", "std_msgs/msg/Float64MultiArray", [qos.DIAGNOSTIC])
        self.applied = add(f"{ns}/applied_voltage", "std_msgs/msg/Float64", [qos.LOOP])
        self.motor = add(f"{ns}/motor_voltage", "std_msgs/msg/Float64", [qos.LOOP])
        self.ref = add(f"{ns}/reference", "std_msgs/msg/Float64", [qos.LATCHED])
        self.params = add("/parameter_events", "rcl_interfaces/msg/ParameterEvent", [])
        self.mark = add("/tuner/episode", "std_msgs/msg/String", [])
        self.encoder_count = 0

    def at(self, channel, data: bytes, dt_ns: int = 0):
        self.w.write(channel, data, self.now + dt_ns, self.now + dt_ns - 5_000)

    def marker(self, payload: dict):
        if self.markers:
            self.at(self.mark, serialize_message(String(data=json.dumps(payload))))
        self.now += 50_000

    def sample(self, k_ep: int, sig: dict | None, i: int | None, repeat: bool = False):
        # a repeat is what lockstep does while it waits: the last sample again
        stamp = BASE_NS + (self.k - repeat) * 1_000_000
        js = JointState(name=["vertical_axis"])
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        js.header.frame_id = str(self.plant_episode)
        if sig is None:  # idle between episodes
            js.position, js.velocity, js.effort = [0.0], [0.0], [0.0]
        else:
            js.position, js.velocity, js.effort = (
                [float(sig["y"][i])],
                [float(sig["omega"][i])],
                [0.1],
            )
        self.at(self.enc, serialize_message(js))
        self.encoder_count += 1
        if repeat:
            self.now += 100_000
            return
        if sig is not None:
            truth = Float64MultiArray(data=[float(sig["truth"][f][i]) for f in TRUTH_FIELDS])
            truth.layout.dim = [
                MultiArrayDimension(
                    label=",".join(TRUTH_FIELDS), size=len(TRUTH_FIELDS), stride=len(TRUTH_FIELDS)
                )
            ]
            self.at(self.truth, serialize_message(truth), 30_000)
            self.at(self.applied, serialize_message(Float64(data=float(sig["u"][i]))), 20_000)
            row = [float(sig["state"][f][i]) for f in CS_FIELDS[:-1]] + [stamp * 1e-9]
            cs = Float64MultiArray(data=row)
            cs.layout.dim = [
                MultiArrayDimension(label=",".join(CS_FIELDS), size=len(row), stride=len(row))
            ]
            self.at(self.cs, serialize_message(cs), 200_000)
            self.at(self.motor, serialize_message(Float64(data=float(sig["u"][i]))), 250_000)
        self.k += 1
        self.now += 1_000_000


def synthesise(path: Path, markers: bool = True, **kw) -> dict:
    """The two-episode bag; returns the signals each episode should be read back as."""
    s = Synth(path, markers, **kw)
    s.at(s.params, _event("/plant", PLANT_PARAMS, new=True))
    s.at(s.params, _event("/controller", {"model_units": "paper", "b0": B0[0]}, new=True), 1000)
    s.at(s.ref, serialize_message(Float64(data=0.5)), 2000)
    for _ in range(50):
        s.sample(0, None, None)
    expected = []
    for ep, (n, b0) in enumerate(zip(N_SAMPLES, B0, strict=True)):
        if ep == 1:
            s.at(s.params, _event("/controller", {"b0": b0}, new=False))
            s.now += 100_000
        sig = signals(n, b0, seed=ep)
        gains = {"b0": b0, "alpha1": 0.75}
        s.marker(
            {"label": "episode_start", "episode": ep, "candidate": f"cand{ep}", "gains": gains}
        )
        for _ in range(3):  # samples of the old plant episode before the reset lands
            s.sample(0, None, None)
        s.plant_episode += 1
        for i in range(n):
            s.sample(i, sig, i)
            if i == 10:
                s.sample(i, sig, i, repeat=True)
        extra = 4 if ep == 0 else 0  # samples after the last one the tuner wanted
        for i in range(extra):
            s.sample(n + i, signals(n + extra, b0, seed=ep), n + i)
        end = {
            "label": "episode_end",
            "episode": ep,
            "candidate": f"cand{ep}",
            "itae": metrics.itae(sig["t"], sig["ref"], sig["y"]),
            "plant_episode": s.plant_episode,
        }
        if ep == 0:
            end["samples"] = n
        s.marker(end)
        expected.append(sig)
    s.w.close()
    return {"signals": expected, "encoder_count": s.encoder_count}


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "synth"
    info = synthesise(path)
    return path, info


def run_tool(*args) -> tuple[int, str]:
    """bag_tool.main in this process, its stdout captured."""
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = bag_tool.main([str(a) for a in args])
    return rc, out.getvalue()


# -- episodes and joins ------------------------------------------------------------


def test_episodes_from_markers_align_every_stream(synth):
    path, info = synth
    eps = episodes(load(path))
    assert [ep.name for ep in eps] == ["cand0", "cand1"]
    assert [ep.plant_episode for ep in eps] == [1, 2]
    assert [ep.n for ep in eps] == list(N_SAMPLES)  # duplicate dropped, extras cut
    for ep, sig, b0 in zip(eps, info["signals"], B0, strict=True):
        d = ep.data
        np.testing.assert_allclose(d["t"], sig["t"], atol=1e-12)
        for key in ("y", "omega", "ref", "u_cmd", "u"):
            np.testing.assert_array_equal(d[key], sig[key])
        # truth joined by sample number, controller state by (float) stamp
        np.testing.assert_array_equal(d["true_theta"], sig["truth"]["theta"])
        np.testing.assert_allclose(d["z3"], sig["z3"], rtol=1e-12)
        np.testing.assert_allclose(d["f_true"], sig["f_true"], rtol=1e-9, atol=1e-9)
        assert ep.controller_params["b0"] == b0
        np.testing.assert_array_equal(d["applied_voltage"], sig["u"])


def test_without_markers_episodes_are_plant_episodes(tmp_path):
    synthesise(tmp_path / "nomark", markers=False)
    eps = episodes(load(tmp_path / "nomark"))
    assert [ep.plant_episode for ep in eps] == [0, 1, 2]
    # no marker says where the tuner stopped: the plant episode runs on to the next
    # reset (4 more samples, then 3 idle ones while the next gains are set)
    assert eps[1].n == N_SAMPLES[0] + 4 + 3
    assert eps[2].n == N_SAMPLES[1]


def test_a_foreign_bag_with_namespaced_topics(tmp_path):
    # written by rosbags (as by ros2 bag record), one rig under /rig1: same episodes
    info = synthesise(tmp_path / "foreign", markers=False, foreign=True, ns="/rig1")
    eps = episodes(load(tmp_path / "foreign", prefix="/rig1"), prefix="/rig1")
    assert [ep.plant_episode for ep in eps] == [0, 1, 2]
    sig = info["signals"][1]
    np.testing.assert_array_equal(eps[2].data["y"], sig["y"])
    np.testing.assert_allclose(eps[2].data["z3"], sig["z3"], rtol=1e-12)
    rc, out = run_tool("metrics", tmp_path / "foreign", "--prefix", "/rig1", "--json")
    assert rc == 0
    want = metrics.itae(sig["t"], sig["ref"], sig["y"])
    assert json.loads(out)[2]["itae"] == pytest.approx(want, rel=1e-9)


# -- the command line ---------------------------------------------------------------


def test_info(synth):
    path, info = synth
    rc, out = run_tool("info", path, "--json")
    assert rc == 0
    rep = json.loads(out)
    topics = {t["name"]: t for t in rep["topics"]}
    assert topics["/encoder"]["count"] == info["encoder_count"]
    assert topics["/encoder"]["type"] == "sensor_msgs/msg/JointState"
    assert topics["/controller_state"]["count"] == sum(N_SAMPLES) + 4
    assert 900 < topics["/encoder"]["rate_hz"] < 1100
    assert [(e["name"], e["samples"]) for e in rep["episodes"]] == [
        ("cand0", N_SAMPLES[0]),
        ("cand1", N_SAMPLES[1]),
    ]
    assert rep["episodes"][1]["gains"]["b0"] == B0[1]
    rc, text = run_tool("info", path)
    assert rc == 0 and "/plant_truth" in text and "cand1" in text


def test_metrics_match_the_metric_functions(synth):
    path, info = synth
    rc, out = run_tool("metrics", path, "--json")
    assert rc == 0
    rows = json.loads(out)
    assert len(rows) == 2
    for row, sig in zip(rows, info["signals"], strict=True):
        want = metrics.episode_metrics(sig["t"], sig["ref"], sig["y"], sig["u_cmd"], sig["omega"])
        for key, value in want.items():
            assert row[key] == pytest.approx(value, rel=1e-9, abs=1e-12, nan_ok=True), key
        assert row["marker_itae"] == pytest.approx(want["itae"], rel=1e-12)
    rc, out = run_tool("metrics", path, "--deg", "-e", "cand1")
    assert rc == 0 and "cand1" in out and "cand0" not in out and "deg" in out


def test_plot_per_episode_and_overlaid(synth, tmp_path):
    path, _ = synth
    rc, out = run_tool("plot", path, "-o", tmp_path / "ep.png")
    assert rc == 0
    files = [Path(line) for line in out.split()]
    assert [f.name for f in files] == ["ep_0.png", "ep_1.png"]
    rc, out = run_tool("plot", path, "-o", tmp_path / "all.png", "--overlay")
    assert rc == 0
    files.append(tmp_path / "all.png")
    for f in files:
        data = f.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_export_episode_table_and_raw_topic(synth, tmp_path):
    path, info = synth
    rc, _ = run_tool("export", path, "-o", tmp_path / "eps.csv")
    assert rc == 0
    with open(tmp_path / "eps.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == sum(N_SAMPLES)
    second = [r for r in rows if r["name"] == "cand1"]
    sig = info["signals"][1]
    assert float(second[7]["y"]) == sig["y"][7]
    assert float(second[7]["f_true"]) == pytest.approx(sig["f_true"][7], rel=1e-9)
    rc, _ = run_tool("export", path, "--topic", "/encoder", "-o", tmp_path / "enc.csv")
    assert rc == 0
    with open(tmp_path / "enc.csv") as f:
        enc = list(csv.DictReader(f))
    assert len(enc) == info["encoder_count"]
    assert {"log_time_ns", "header.frame_id", "position[0]", "name[0]"} <= enc[0].keys()


def test_bare_mcap_and_console_entry(synth):
    path, info = synth
    # a separate process, as a user runs it; the bare .mcap instead of the directory
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "theodolite_bag.bag_tool",
            "info",
            str(path / "synth_0.mcap"),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    rep = json.loads(out)
    assert {t["name"]: t["count"] for t in rep["topics"]}["/encoder"] == info["encoder_count"]
    assert len(rep["episodes"]) == 2


def test_unfinished_bag_points_to_recover(tmp_path, capsys):
    w = BagWriter(tmp_path / "open", background_flush=False)
    ch = w.add_topic("/x", "std_msgs/msg/Float64", [])
    w.write(ch, serialize_message(Float64(data=1.0)), BASE_NS)
    w.flush()  # on disk, but never closed (as if killed): no metadata.yaml, no footer
    assert bag_tool.main(["info", str(tmp_path / "open")]) == 1
    assert "recover" in capsys.readouterr().err
    assert bag_tool.main(["recover", str(tmp_path / "open")]) == 0
    rc, out = run_tool("info", tmp_path / "open", "--json")
    assert rc == 0 and json.loads(out)["messages"] == 1


# -- the project's sample bag ---------------------------------------------------------


@pytest.mark.skipif(not (SAMPLE / "metadata.yaml").exists(), reason="bags/sample/ not recorded yet")
def test_sample_bag(tmp_path):
    rc, out = run_tool("info", SAMPLE, "--json")
    assert rc == 0
    rep = json.loads(out)
    assert rep["episodes"] and all(e["samples"] > 1 for e in rep["episodes"])
    rc, out = run_tool("metrics", SAMPLE, "--json")
    assert rc == 0
    assert all(math.isfinite(row["itae"]) for row in json.loads(out))
    # the box of a tuning episode's figure: its law and tuned gains, its metrics
    from theodolite_bag.plot import summary_text

    box = summary_text(episodes(load(SAMPLE))[-1])
    assert box.startswith("law ") and "beta1" in box and "ITAE" in box
    rc, out = run_tool("plot", SAMPLE, "-o", tmp_path / "s.png", "--overlay")
    assert rc == 0 and (tmp_path / "s.png").stat().st_size > 20_000
    rc, _ = run_tool("export", SAMPLE, "-o", tmp_path / "s.csv")
    with open(tmp_path / "s.csv") as f:
        assert sum(1 for _ in f) - 1 == sum(e["samples"] for e in rep["episodes"])
