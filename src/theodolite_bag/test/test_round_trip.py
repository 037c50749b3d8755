"""The bag package on its own: what the writer stores the reader gives back, in
order, with the QoS rosbag2 records, and a file that is no MCAP is refused by name."""

from __future__ import annotations

import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64, String

from theodolite_bag.qos_yaml import parse_qos_yaml, qos_yaml
from theodolite_bag.reader import Bag, BagError
from theodolite_bag.writer import BagWriter

T0 = 1_700_000_000_000_000_000


def test_messages_come_back_as_written_in_log_time_order(tmp_path):
    bag = tmp_path / "b"
    with BagWriter(bag, background_flush=False) as w:
        a = w.add_topic("/a", "std_msgs/msg/Float64")
        s = w.add_topic("/s", "std_msgs/msg/String")
        for k in range(100):
            w.write(a, serialize_message(Float64(data=k * 0.5)), T0 + 2 * k)
            if k % 10 == 0:
                w.write(s, serialize_message(String(data=f"m{k}")), T0 + 2 * k + 1)
    assert (bag / "metadata.yaml").is_file()
    with Bag(bag) as b:
        counts = {t.name: t.count for t in b.topics}
        assert counts == {"/a": 100, "/s": 10}
        got = list(b.messages())
    stamps = [ns for _, _, ns, _ in got]
    assert stamps == sorted(stamps) and stamps[0] == T0
    assert [m.data for topic, _, _, m in got if topic == "/a"] == [k * 0.5 for k in range(100)]
    assert [m.data for topic, _, _, m in got if topic == "/s"] == [
        f"m{k}" for k in range(0, 100, 10)
    ]


def test_offered_qos_round_trips_in_rosbag2s_form():
    latched = QoSProfile(
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    (back,) = parse_qos_yaml(qos_yaml([latched]))
    assert back["reliability"] == "reliable" and back["durability"] == "transient_local"
    assert back["depth"] == 1 and back["history"] == "keep_last"


def test_a_file_that_is_no_mcap_is_refused_by_name(tmp_path):
    junk = tmp_path / "x.mcap"
    junk.write_text("not a bag")
    with pytest.raises(BagError, match="x.mcap"):
        Bag(junk)
