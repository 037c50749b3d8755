"""Recording a real graph over DDS, and reading the bag back with independent readers.

Publishers in this process (their own rclpy context, so their own DDS participant)
send JointState, Float64 and Float64MultiArray at a high rate; the recorder is either
a Recorder in another context of this process, or a ``theodolite-record`` process.
The bag is read back with ``rosbags`` (directory and bare .mcap) and with
mcap-ros2-support's decoder; values must equal what was published, message for
message, and counts must match. Then the ways a recording ends: SIGINT and SIGTERM
give a complete bag; SIGKILL and ``theodolite-bag recover`` give a valid bag with
everything but (at most) the last second.

Nothing waits a fixed time for the graph: every wait is for a condition, with a
generous timeout (Fast DDS discovery on a loaded machine can take seconds).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager, suppress
from pathlib import Path

import pytest
import rclpy
import yaml
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
from validators import converted_counts, doctor_errors

from theodolite_bag.recorder import EPISODE_TOPIC, SNAPSHOT_TOPIC, Recorder
from theodolite_bag.schemas import msg_definition, type_hash
from theodolite_common.processes import Processes, wait_until

TS = get_typestore(Stores.ROS2_JAZZY)
TOPICS = {
    "/t_joint": "sensor_msgs/msg/JointState",
    "/t_float": "std_msgs/msg/Float64",
    "/t_array": "std_msgs/msg/Float64MultiArray",
}
# deep publisher queues: the test counts every message, and a loaded machine may stall
# the recorder for longer than the graph's 10-deep LOOP queues would cover at this rate
PUB_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=2000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
RATE_HZ = 2000  # per topic
N_MSGS = 3000  # per topic


# -- what is published, and how to check it ------------------------------------------


def joint(i: int) -> JointState:
    m = JointState(name=["vertical_axis"], position=[i * 1e-3], velocity=[-float(i)], effort=[0.5])
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
    m.header.frame_id = str(i % 7)
    return m


def array(i: int) -> Float64MultiArray:
    m = Float64MultiArray(data=[float(i), 2.0 * i, math.sin(i)])
    m.layout.dim = [MultiArrayDimension(label="a,b,c", size=3, stride=3)]
    return m


def check_joint(m, i):
    assert list(m.name) == ["vertical_axis"]
    assert list(m.position) == [i * 1e-3] and list(m.velocity) == [-float(i)]
    assert list(m.effort) == [0.5]
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == divmod(i * 1_000_000, 1_000_000_000)
    assert m.header.frame_id == str(i % 7)


def check_float(m, i):
    assert m.data == i + 0.25


def check_array(m, i):
    assert list(m.data) == [float(i), 2.0 * i, math.sin(i)]
    assert m.layout.dim[0].label == "a,b,c" and m.layout.dim[0].size == 3


CHECKS = {"/t_joint": check_joint, "/t_float": check_float, "/t_array": check_array}


class Publishers(Node):
    def __init__(self, context):
        super().__init__("test_publishers", context=context)
        self.pubs = {
            "/t_joint": self.create_publisher(JointState, "/t_joint", PUB_QOS),
            "/t_float": self.create_publisher(Float64, "/t_float", PUB_QOS),
            "/t_array": self.create_publisher(Float64MultiArray, "/t_array", PUB_QOS),
        }
        self.sent = 0
        self.sent_at: list[int] = []  # wall time (ns) each index was published

    def matched(self, n: int = 1) -> bool:
        return all(p.get_subscription_count() >= n for p in self.pubs.values())

    def publish(self, i: int):
        self.pubs["/t_joint"].publish(joint(i))
        self.pubs["/t_float"].publish(Float64(data=i + 0.25))
        self.pubs["/t_array"].publish(array(i))
        self.sent_at.append(time.time_ns())
        self.sent = i + 1

    def run(self, n: int, rate: float, stop: threading.Event | None = None):
        """Publish indices 0..n-1 at ``rate`` per topic (deadline paced, no drift)."""
        t0 = time.monotonic()
        for i in range(n):
            if stop is not None and stop.is_set():
                return
            self.publish(i)
            delay = t0 + (i + 1) / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)


@contextmanager
def spun(*nodes_with_contexts):
    """Spin each (node, context) in its own executor thread; clean up on exit."""
    threads, executors = [], []
    for node, ctx in nodes_with_contexts:
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        th = threading.Thread(target=ex.spin, daemon=True)
        th.start()
        threads.append(th)
        executors.append(ex)
    try:
        yield
    finally:
        for ex in executors:
            ex.shutdown(timeout_sec=5)
        for th in threads:
            th.join(5)


@pytest.fixture
def contexts():
    made = []

    def make():
        ctx = Context()
        rclpy.init(context=ctx)
        made.append(ctx)
        return ctx

    yield make
    for ctx in made:
        ctx.try_shutdown()
        ctx.destroy()  # the DDS participant too (rosutil.ros_context says why)


# -- reading back ------------------------------------------------------------------------


def check_with_rosbags(path: Path, n: int, extra_topics=()):
    """Every published message, in order and equal, through rosbags' strict reader."""
    with Reader(path) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(TOPICS) | set(extra_topics) <= conns.keys()
        for topic, type_name in TOPICS.items():
            assert conns[topic].msgtype == type_name
            assert conns[topic].msgcount == n
        seen = {t: 0 for t in TOPICS}
        for conn, _log, data in reader.messages([conns[t] for t in TOPICS]):
            msg = TS.deserialize_cdr(data, conn.msgtype)
            CHECKS[conn.topic](msg, seen[conn.topic])
            seen[conn.topic] += 1
        assert seen == {t: n for t in TOPICS}
        return conns


def check_with_mcap_ros2(mcap_path: Path, n: int) -> dict:
    """The same through mcap-ros2-support, which decodes from the schema in the file;
    also the ros2 profile, the schemas, channel metadata and message times."""
    seen = {t: 0 for t in TOPICS}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        for ch in summary.channels.values():
            if ch.topic not in TOPICS:
                continue
            schema = summary.schemas[ch.schema_id]
            assert schema.name == TOPICS[ch.topic] and schema.encoding == "ros2msg"
            assert schema.data.decode() == msg_definition(schema.name)
            assert ch.message_encoding == "cdr"
            assert ch.metadata["topic_type_hash"] == type_hash(schema.name)
            qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert qos[0]["reliability"] == "reliable" and qos[0]["durability"] == "volatile"
        for _schema, ch, msg, decoded in reader.iter_decoded_messages(topics=list(TOPICS)):
            CHECKS[ch.topic](decoded, seen[ch.topic])
            seen[ch.topic] += 1
            # receive time after source time, both wall clock and close together
            assert 0 <= msg.log_time - msg.publish_time < 5_000_000_000
            assert abs(msg.log_time - time.time_ns()) < 600_000_000_000
        records = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        assert len(records) == 2  # at open and at close
    assert seen == {t: n for t in TOPICS}
    return yaml.safe_load(records[-1].metadata["serialized_metadata"])


def check_metadata(bag: Path, n: int):
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == [f"{bag.name}_0.mcap"]
    assert info["files"][0]["path"] == f"{bag.name}_0.mcap"
    for key in (
        "duration",
        "starting_time",
        "message_count",
        "compression_format",
        "compression_mode",
        "custom_data",
        "ros_distro",
    ):
        assert key in info
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    for topic, type_name in TOPICS.items():
        meta = topics[topic]["topic_metadata"]
        assert topics[topic]["message_count"] == n
        assert meta["type"] == type_name and meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"] == type_hash(type_name)
        assert isinstance(meta["offered_qos_profiles"], list)
        assert meta["offered_qos_profiles"][0]["history"] in ("keep_last", "unknown")
    assert info["message_count"] == sum(t["message_count"] for t in topics.values())
    return info


def streamed_counts(mcap_path: Path) -> dict[str, int]:
    """Messages per topic in a file still being written (complete chunks only)."""
    counts, topics = {}, {}
    if not mcap_path.exists():
        return counts
    with open(mcap_path, "rb") as f, suppress(Exception):
        for rec in StreamReader(f).records:
            if type(rec).__name__ == "Channel":
                topics[rec.id] = rec.topic
            elif type(rec).__name__ == "Message":
                t = topics.get(rec.channel_id)
                counts[t] = counts.get(t, 0) + 1
    return counts


# -- the Recorder in this process --------------------------------------------------------


def test_a_node_whose_parameter_services_come_late_is_still_in_the_snapshot(tmp_path, contexts):
    """A node whose parameter services are matched only seconds after the snapshot
    was asked (seen: a busy lockstep plant, past the 3 s the recorder used to wait, and
    identify's bag then held no plant parameters) still gets into the bag."""
    from rclpy.parameter import Parameter

    rec_ctx, late_ctx = contexts(), contexts()
    node = Node("test_recorder_snapshot", context=rec_ctx)
    recorder = Recorder(node, tmp_path / "late", [])
    with spun((node, rec_ctx)):
        recorder.snapshot_parameters(["/late_node"])
        time.sleep(4.0)
        late = Node(
            "late_node",
            context=late_ctx,
            parameter_overrides=[Parameter("gain", value=2.5)],
            automatically_declare_parameters_from_overrides=True,
        )
        with spun((late, late_ctx)):
            stats = recorder.stats
            assert wait_until(lambda: SNAPSHOT_TOPIC in stats and stats[SNAPSHOT_TOPIC].count, 15)
            recorder.close()
        late.destroy_node()
    node.destroy_node()
    with Reader(tmp_path / "late") as reader:
        events = [
            TS.deserialize_cdr(data, conn.msgtype)
            for conn, _log, data in reader.messages()
            if conn.topic == SNAPSHOT_TOPIC
        ]
    assert [e.node for e in events] == ["/late_node"]
    values = {p.name: p.value.double_value for p in events[0].new_parameters}
    assert values["gain"] == 2.5


def test_wait_matched_says_which_publishers_the_recording_would_miss(tmp_path, contexts):
    """Publishers that come up after the recorder: wait_matched names the topics whose
    reader has not matched them yet, and returns none once it has (the tuner waits so
    before its first episode: the demo's "before" lost its first 170 state rows)."""
    rec_ctx, pub_ctx = contexts(), contexts()
    node = Node("test_recorder_wait", context=rec_ctx)
    slow = Recorder(node, tmp_path / "slow", list(TOPICS), discovery_period=3600.0)
    fast = Recorder(node, tmp_path / "fast", list(TOPICS))
    assert slow.wait_matched(0.0) == [] == fast.wait_matched(0.0)  # nothing to miss yet
    pubs = Publishers(pub_ctx)
    with spun((pubs, pub_ctx), (node, rec_ctx)):
        assert wait_until(lambda: all(node.get_publishers_info_by_topic(t) for t in TOPICS), 20)
        # the slow one looks for topics once an hour: it would miss every message
        assert slow.wait_matched(0.5) == sorted(TOPICS)
        assert fast.wait_matched(30.0) == []
        assert all(fast._subs[t].intake.get_publisher_count() >= 1 for t in TOPICS)
        slow.close()
        fast.close()
    node.destroy_node()
    pubs.destroy_node()


def test_recorder_records_a_real_graph_exactly(tmp_path, contexts):
    pub_ctx, rec_ctx = contexts(), contexts()
    pubs = Publishers(pub_ctx)
    node = Node("test_recorder", context=rec_ctx)
    bag = tmp_path / "graph"
    recorder = Recorder(node, bag, list(TOPICS))
    with spun((pubs, pub_ctx), (node, rec_ctx)):
        assert wait_until(pubs.matched, 20), "recorder never subscribed"
        assert wait_until(lambda: len(recorder.stats) >= 4, 10)  # + /parameter_events
        recorder.start_episode(candidate="c7", gains={"b0": 1.7, "alpha1": 0.75})
        pubs.declare_parameter("gain", 2.5)  # a /parameter_events message to record
        t0 = time.perf_counter()
        pubs.run(N_MSGS, RATE_HZ)
        assert wait_until(lambda: all(recorder.stats[t].count >= N_MSGS for t in TOPICS), 20)
        elapsed = time.perf_counter() - t0
        recorder.end_episode(candidate="c7", itae=0.125, samples=N_MSGS)
        recorder.snapshot_parameters()
        assert wait_until(
            lambda: SNAPSHOT_TOPIC in recorder.stats and recorder.stats[SNAPSHOT_TOPIC].count >= 1,
            10,
        )
        summary = recorder.summary()
        reported = {t: str(pubs.get_publishers_info_by_topic(t)[0].topic_type_hash) for t in TOPICS}
        recorder.close()
    node.destroy_node()
    pubs.destroy_node()
    print(f"recorded {3 * N_MSGS / elapsed:.0f} msg/s of a {3 * RATE_HZ} msg/s graph")
    assert all(summary[t] == {"count": N_MSGS, "gaps": 0} for t in TOPICS)
    # the type hash in the bag (from share/<pkg>/msg/<T>.json) is the one rclpy reports
    assert reported == {t: type_hash(type_name) for t, type_name in TOPICS.items()}

    check_metadata(bag, N_MSGS)
    extra = ("/parameter_events", EPISODE_TOPIC, SNAPSHOT_TOPIC)
    check_with_rosbags(bag, N_MSGS, extra)
    check_with_rosbags(bag / "graph_0.mcap", N_MSGS, extra)  # the bare file, too
    closing = check_with_mcap_ros2(bag / "graph_0.mcap", N_MSGS)
    assert closing["message_count"] == sum(
        t["message_count"] for t in closing["topics_with_message_count"]
    )
    assert doctor_errors(bag / "graph_0.mcap") == []
    converted = converted_counts(bag, tmp_path)
    assert all(converted[t] == N_MSGS for t in TOPICS), converted

    with Reader(bag) as reader:
        by_topic = {}
        for conn, _log, data in reader.messages():
            by_topic.setdefault(conn.topic, []).append(TS.deserialize_cdr(data, conn.msgtype))
    import json

    marks = [json.loads(m.data) for m in by_topic[EPISODE_TOPIC]]
    assert [m["label"] for m in marks] == ["episode_start", "episode_end"]
    assert marks[0]["candidate"] == "c7" and marks[0]["gains"] == {"b0": 1.7, "alpha1": 0.75}
    assert marks[1]["samples"] == N_MSGS and marks[0]["episode"] == marks[1]["episode"] == 0
    events = by_topic["/parameter_events"]
    assert any(
        e.node == "/test_publishers" and [p.name for p in e.new_parameters] == ["gain"]
        for e in events
    )
    snap = {e.node: {p.name: p.value for p in e.new_parameters} for e in by_topic[SNAPSHOT_TOPIC]}
    assert snap["/test_publishers"]["gain"].double_value == 2.5


# -- theodolite-record as a process -------------------------------------------------------


@pytest.fixture
def record_process(tmp_path):
    """Start ``theodolite-record`` in a session (process group) of its own; teardown
    always ends it, by its own PID/group, never by name."""
    with Processes(tmp_path) as procs:

        def start(bag: Path, *args):
            cmd = [sys.executable, "-m", "theodolite_bag.record_tool", "-o", str(bag), *args]
            return procs.start(cmd, name="theodolite-record")

        yield start


@pytest.mark.parametrize(
    ("sig", "topics"),
    [(signal.SIGINT, list(TOPICS)), (signal.SIGTERM, [])],
    ids=["SIGINT-topics", "SIGTERM-all"],
)
def test_record_command_closes_the_bag_on_signal(tmp_path, contexts, record_process, sig, topics):
    ctx = contexts()
    pubs = Publishers(ctx)
    bag = tmp_path / "sig"
    proc = record_process(bag, *topics)  # no topics: everything that appears
    n = 1500
    with spun((pubs, ctx)):
        assert wait_until(pubs.matched, 30), "theodolite-record never subscribed"
        pubs.run(n, RATE_HZ)
        # everything is on disk once the recorder flushed it (at least every 0.5 s)
        assert wait_until(
            lambda: all(streamed_counts(bag / "sig_0.mcap").get(t, 0) >= n for t in TOPICS), 20
        )
        os.kill(proc.pid, sig)
        proc.wait(30)
    pubs.destroy_node()
    out = proc.output(None)
    assert proc.returncode == 0, out
    assert "closed" in out
    check_metadata(bag, n)
    check_with_rosbags(bag, n)
    check_with_rosbags(bag / "sig_0.mcap", n)
    check_with_mcap_ros2(bag / "sig_0.mcap", n)


def test_sigkill_then_recover_keeps_all_but_the_last_second(tmp_path, contexts, record_process):
    ctx = contexts()
    pubs = Publishers(ctx)
    bag = tmp_path / "killed"
    proc = record_process(bag, "/t_float")
    stop = threading.Event()
    with spun((pubs, ctx)):
        assert wait_until(lambda: pubs.pubs["/t_float"].get_subscription_count() >= 1, 30)
        runner = threading.Thread(target=pubs.run, args=(100_000, 1000, stop), daemon=True)
        runner.start()
        assert wait_until(
            lambda: streamed_counts(bag / "killed_0.mcap").get("/t_float", 0) >= 1500, 30
        )
        kill_ns = time.time_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        stop.set()
        runner.join(5)
    pubs.destroy_node()
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(Exception):  # noqa: B017 (whichever error: the reader refuses it)
        Reader(bag / "killed_0.mcap").open()

    res = subprocess.run(
        [sys.executable, "-m", "theodolite_bag.bag_tool", "recover", str(bag)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    with Reader(bag) as reader:
        values = [
            TS.deserialize_cdr(d, c.msgtype).data
            for c, _t, d in reader.messages()
            if c.topic == "/t_float"
        ]
    got = [int(v - 0.25) for v in values]
    assert got == list(range(len(got))), "recovered messages must be complete and in order"
    # all but at most the last second before the kill: every index published earlier is in
    before = sum(1 for t in pubs.sent_at if t < kill_ns - 1_000_000_000)
    assert len(got) >= before, (len(got), before)
    with Reader(bag / "killed_0.mcap") as reader:  # the bare recovered file is valid too
        assert reader.message_count >= len(got)
