"""One recorded topic: the QoS its subscription adapts to, its counts, and the sink
that writes what its intake holds into the bag (:class:`~.recorder.Recorder`)."""

from __future__ import annotations

import time
from dataclasses import dataclass

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from theodolite_common.intake import Intake

from .writer import BagWriter


def subscription_qos(offered, depth: int) -> QoSProfile:
    """rosbag2's adaptation: match every publisher, lose nothing they would deliver.

    The depth (default 10000) must outlast the recorder's worst stall: at load
    average 12 on 2 cores, 5 topics at 4 kHz lost ~0.5 % with depth 1000 and nothing
    with 10000 (memory goes only to samples actually queued). The publisher's history
    depth also bounds what DDS can re-send to a stalled reader: with the graph's LOOP
    depth of 10, 5 topics at 2 kHz were still loss-free there, 5 at 4 kHz were not.
    """
    offered = list(offered)
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered
    )
    if not offered:
        reliable = True  # nothing to adapt to: this project's streams are all reliable
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


@dataclass
class TopicStats:
    count: int = 0
    gaps: int = 0  # missing publication sequence numbers (meaningful with one publisher)
    last_seq: int = -1


class Sink:
    """One recorded topic: its :class:`~theodolite_common.intake.Intake` and what
    :meth:`drain` writes from it.

    The recorder takes from every topic on a timer (``Recorder.DRAIN_PERIOD``) rather
    than in a callback per message: one executor wake costs tens of microseconds of
    Python, and several 1 kHz topics made the wakes most of the recorder's CPU (and
    capped its intake near 2k msg/s on a busy 2-core machine). Messages wait in the
    DDS reader meanwhile (depth ``Recorder.depth``), and keep their receive and send
    times from DDS, so the bag's log times are when they arrived, not when they were
    taken.
    """

    __slots__ = ("write", "channel", "stats", "intake", "derive")

    def __init__(self, writer: BagWriter, channel: int, stats: TopicStats, intake: Intake):
        self.write = writer.write
        self.channel = channel
        self.stats = stats
        self.intake = intake
        self.derive = None  # writes the messages derived from each one (derived.py)

    def drain(self, limit: int) -> int:
        """Write what is queued, at most ``limit`` messages; return how many."""
        n = 0
        st = self.stats
        for msg, info in self.intake.take(limit):
            received = info["received_timestamp"] or time.time_ns()
            sent = info["source_timestamp"] or received
            self.write(self.channel, msg, received, sent)
            if self.derive is not None:
                self.derive(msg, received, sent)
            n += 1
            seq = info["publication_sequence_number"]
            if seq is not None:
                if st.last_seq >= 0 and seq > st.last_seq + 1:
                    st.gaps += seq - st.last_seq - 1
                st.last_seq = seq
        st.count += n
        return n
