"""Topics the recorder writes from the rows of another: ``encoder`` from ``plant_truth``.

A recording of the batched streams alone (lockstep, docs/graph.md) leaves out
``encoder``: recording it gives each loop process one more reader to wake every sample.
Each plant_truth row repeats its sample's encoder message (stamp, position, velocity,
episode number as frame_id, and T_motor as effort), so the recorder writes those
messages itself, as it drains the rows, off the loop's path: the bag then holds an
``encoder`` topic as a realtime recording does, for every tool (the Foxglove layout,
``theodolite-bag export --topic``, any rosbag2 reader). A derived message is logged when
its row's batch arrived (its log time is the batch's, up to a batch after the sample);
:func:`.streams.is_derived` tells such a stream from a received one by exactly that.
"""

from __future__ import annotations

import numpy as np
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray

from theodolite_common.diagnostics import rows
from theodolite_common.joint_cdr import JointSample

SOURCE = "plant_truth"
TARGET = "encoder"
TARGET_TYPE = "sensor_msgs/msg/JointState"
JOINT = "vertical_axis"  # the plant's encoder joint (theodolite_plant.plant_node)
#: the plant_truth columns that hold the encoder message, in JointSample.write's order
COLUMNS = ("stamp", "position", "velocity", "T_motor")


def target_topic(source_topic: str) -> str | None:
    """The encoder topic beside ``source_topic`` (``/rig1/plant_truth`` ->
    ``/rig1/encoder``), or None if it is no plant_truth topic."""
    head, _, base = source_topic.rpartition("/")
    return f"{head}/{TARGET}" if base == SOURCE else None


class EncoderFromRows:
    """Writes the encoder messages of each plant_truth message's rows to ``topic`` of
    ``writer`` (a :class:`~.writer.BagWriter`), counting them in ``stats.count``.

    The topic is registered (with ``qos``, the profiles its publishers offer) at the
    first message whose rows carry the encoder: rows of a plant from before they did
    give no topic. Undecodable messages derive nothing: they are recorded as they
    came, and the bag tool reports them.
    """

    def __init__(self, writer, topic: str, qos, stats):
        self._writer = writer
        self._topic = topic
        self._qos = list(qos)
        self._stats = stats
        self._channel: int | None = None
        self._samples: dict[int, JointSample] = {}  # episode -> its message image

    def __call__(self, data: bytes, log_ns: int, publish_ns: int) -> int:
        """Write the messages of one plant_truth message; return how many."""
        try:
            names, table = rows(deserialize_message(data, Float64MultiArray))
        except Exception:  # noqa: BLE001 - untrusted bytes: recorded, not derived
            return 0
        try:
            at = [names.index(c) for c in (*COLUMNS, "episode")]
        except ValueError:
            return 0
        if self._channel is None:
            self._channel = self._writer.add_topic(self._topic, TARGET_TYPE, self._qos)
        table = table[:, at]
        # no stamp a JointState can carry (NaN included), no episode a frame_id of it
        ok = (table[:, 0] >= 0) & (table[:, 0] < 2**31) & (np.abs(table[:, 4]) < 2**31)
        table = table[ok]
        stamps = np.rint(table[:, 0] * 1e9).astype(np.int64).tolist()
        episodes = table[:, 4].astype(np.int64).tolist()
        messages = [
            self._sample(e).write(s, p, v, f)
            for s, (p, v, f), e in zip(stamps, table[:, 1:4].tolist(), episodes, strict=True)
        ]
        self._writer.write_many(self._channel, messages, log_ns, publish_ns)
        self._stats.count += len(messages)
        return len(messages)

    def _sample(self, episode: int) -> JointSample:
        sample = self._samples.get(episode)
        if sample is None:
            if len(self._samples) > 64:
                self._samples.clear()  # episodes come one after the other
            sample = self._samples[episode] = JointSample(JOINT, str(episode))
        return sample
