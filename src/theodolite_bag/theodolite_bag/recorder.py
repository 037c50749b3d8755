"""Record topics of a live ROS graph into a rosbag2 MCAP bag, raw.

Each topic gets a raw subscription (``create_subscription(..., raw=True)``) whose
callback takes ``(msg, info)``: rclpy 7.1 then hands over the CDR ``bytes`` and a
dict with ``source_timestamp``, ``received_timestamp`` (ns since the epoch),
``publication_sequence_number`` and ``reception_sequence_number``. The bytes go
straight into the bag (log time = received, publish time = source), never
deserialised, which is what keeps several 1 kHz topics cheap in Python.

Topics are subscribed once the graph shows a publisher, with the QoS the publishers
offer (rosbag2's rule: reliable only if every publisher is, transient-local only if
every publisher is), so a latched ``reference`` is recorded too. ``/parameter_events``
is always recorded.

Episode markers: :meth:`Recorder.mark` writes a ``std_msgs/String`` whose data is a
JSON object (``{"label": ..., "wall_time_ns": ..., **data}``) into the bag on
``/tuner/episode`` and also publishes it there, so other recorders see it. The
recorder does not subscribe to its own marker topic (its marks are already in the bag).
A recording of ``plant_truth`` without ``encoder`` gets an ``encoder`` topic all the
same, written from the rows (:mod:`.derived`).
:meth:`Recorder.snapshot_parameters` writes every node's current parameters as
``rcl_interfaces/ParameterEvent`` messages on ``/recorder/parameter_snapshot``, so a
bag started after the nodes still says which plant and gains it shows.

Markers are serialised here (rclpy's serialize_message is exact for a String); the
snapshot events are published and recorded back from the wire, see
:meth:`Recorder.snapshot_parameters` for why.
"""

from __future__ import annotations

import importlib
import json
import re
import threading
import time
from collections.abc import Iterable
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import serialize_message

from theodolite_common.intake import Intake
from theodolite_common.outputs import finite_json

from . import derived
from .sinks import Sink, TopicStats, subscription_qos
from .writer import BagWriter

__all__ = ["EPISODE_TOPIC", "SNAPSHOT_TOPIC", "Recorder", "TopicStats", "message_class"]

EPISODE_TOPIC = "/tuner/episode"
SNAPSHOT_TOPIC = "/recorder/parameter_snapshot"
PARAMETER_EVENTS = "/parameter_events"
MARKER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the Python message class (needed for the type support)."""
    pkg, sub, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{sub}"), name)


def is_hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/"))


@dataclass
class _Ask:
    """One parameter-snapshot request of one node: sent, or waiting for its service."""

    client: object
    request: object
    deadline: float
    getter: object = None  # a ListParameters ask: the client that gets the values next
    future: object = None
    sent: float = 0.0


class Recorder:
    """Records ``topics`` (or every topic with ``all_topics``) of the graph ``node`` sees.

    ``bag`` is a :class:`BagWriter` or a path for a new bag. Topic names may be
    relative; they are resolved against ``node`` like its own subscriptions.
    ``exclude`` is a regular expression of absolute topic names never recorded.
    Call :meth:`close` (or use as a context manager) to finish the bag.

    The recorder's timers run in a callback group of their own (unless one is given),
    so in a MultiThreadedExecutor they do not wait for the node's other callbacks. Its
    topics are read by timer (see :class:`~.sinks.Sink`), so any executor spins it, rclpy's
    EventsExecutor included.
    """

    DRAIN_PERIOD = 0.02  # s: 20 messages per 1 kHz topic per drain
    DRAIN_LIMIT = 2000  # per topic and drain: a full backlog clears in a few drains

    def __init__(
        self,
        node: Node,
        bag,
        topics: Iterable[str] = (),
        *,
        all_topics: bool = False,
        include_hidden: bool = False,
        exclude: str | None = None,
        marker_topic: str = EPISODE_TOPIC,
        publish_markers: bool = True,
        depth: int = 10000,
        discovery_period: float = 0.25,
        callback_group=None,
        writer_options: dict | None = None,
    ):
        self.node = node
        self.writer = (
            bag if isinstance(bag, BagWriter) else BagWriter(Path(bag), **(writer_options or {}))
        )
        self.all_topics = all_topics
        self.include_hidden = include_hidden
        self._exclude = re.compile(exclude) if exclude else None
        self.depth = depth
        self._cbg = callback_group or MutuallyExclusiveCallbackGroup()
        self.marker_topic = node.resolve_topic_name(marker_topic)
        self.wanted = {node.resolve_topic_name(t) for t in topics} | {PARAMETER_EVENTS}
        self.stats: dict[str, TopicStats] = {}
        self._subs = {}
        self._episode = -1
        self._closed = False
        self._marker_pub = None
        if publish_markers:
            self._marker_pub = node.create_publisher(
                message_class("std_msgs/msg/String"), self.marker_topic, MARKER_QOS
            )
        self._pending_snapshots = []
        self._snapshot_pub = None
        self._snapshot_waiting = {}
        self._snapshot_timer = None
        # the poll runs from the timer (executor thread) and from snapshot_parameters
        # (the caller's thread): both may find the same service ready
        self._snapshot_lock = threading.Lock()
        # drains run from the timer and from settle/close (another thread): one at a
        # time, and none once the bag is closed
        self._drain_lock = threading.Lock()
        self.discover()
        self._timer = node.create_timer(discovery_period, self.discover, callback_group=self._cbg)
        self._drain_timer = node.create_timer(
            self.DRAIN_PERIOD, self.drain, callback_group=self._cbg
        )

    # -- subscriptions -------------------------------------------------------------

    def _want(self, topic: str) -> bool:
        if topic == self.marker_topic:
            return False  # our own marks are written directly
        if self._exclude is not None and self._exclude.search(topic):
            return False
        if topic in self.wanted:
            return True
        return self.all_topics and (self.include_hidden or not is_hidden(topic))

    def discover(self) -> None:
        """Subscribe to every wanted topic that has appeared in the graph."""
        if self._closed:
            return
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self._subs or not self._want(topic):
                continue
            infos = self.node.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # only subscribers so far: wait for a publisher's QoS
            type_name = types[0]
            if len(types) > 1:
                self.node.get_logger().warning(
                    f"{topic} has several types {types}; recording {type_name}"
                )
            self._subscribe(topic, type_name, infos)

    def wait_matched(self, timeout: float) -> list[str]:
        """Wait until every named topic that has a publisher in the graph is subscribed
        and its reader has matched each of those publishers (or ``timeout`` s); the
        topics still short, empty when all are. A run that marks its first episode
        before this loses that episode's first samples from a publisher that came up
        a moment after the recorder: the topic's discovery and matching take a
        discovery period and more, and a volatile writer keeps nothing for a reader
        it has not matched (the demo's "before" episode lost its first 170 rows of
        /controller_state so)."""
        end = time.monotonic() + timeout
        while True:
            short = []
            for topic in sorted(self.wanted - {PARAMETER_EVENTS}):
                publishers = len(self.node.get_publishers_info_by_topic(topic))
                sink = self._subs.get(topic)
                if topic in self._subs and sink is None:
                    continue  # a type this recorder cannot read: it never will
                if publishers and (sink is None or sink.intake.get_publisher_count() < publishers):
                    short.append(topic)
            if not short or time.monotonic() >= end or self._closed:
                return short
            time.sleep(0.02)

    def _subscribe(self, topic: str, type_name: str, infos) -> None:
        try:
            cls = message_class(type_name)
        except (ImportError, AttributeError, ValueError):
            self.node.get_logger().warning(f"cannot record {topic}: type {type_name} unknown here")
            self._subs[topic] = None  # do not retry every period
            return
        offered = [i.qos_profile for i in infos if i.topic_type == type_name]
        hashes = [str(i.topic_type_hash) for i in infos if i.topic_type == type_name]
        type_hash = next((h for h in hashes if h.startswith("RIHS")), None)
        channel = self.writer.add_topic(topic, type_name, offered, type_hash)
        stats = self.stats.setdefault(topic, TopicStats())
        intake = Intake(self.node, cls, topic, subscription_qos(offered, self.depth), raw=True)
        sink = self._subs[topic] = Sink(self.writer, channel, stats, intake)
        target = derived.target_topic(topic)
        excluded = self._exclude is not None and self._exclude.search(target or "")
        if target and not (self._want(target) or excluded or target in self._subs):
            # a recording that leaves the encoder out (not one told to exclude it):
            # written from the rows, with the QoS its publishers offer
            infos = self.node.get_publishers_info_by_topic(target)
            qos = [i.qos_profile for i in infos if i.topic_type == derived.TARGET_TYPE]
            stats = self.stats.setdefault(target, TopicStats())
            sink.derive = derived.EncoderFromRows(self.writer, target, qos or offered, stats)

    def drain(self) -> int:
        """Write what every topic has queued now; return how many messages."""
        with self._drain_lock:
            if self._closed:
                return 0
            # a copy: snapshot_parameters may add a topic from another thread meanwhile
            sinks = list(self._subs.values())
            return sum(sink.drain(self.DRAIN_LIMIT) for sink in sinks if sink is not None)

    def settle(self, quiet: float = 0.1, timeout: float = 2.0) -> None:
        """Drain until nothing has come for ``quiet`` seconds (or ``timeout``): what
        was sent just before, the last batch of an episode's rows, is then in the bag."""
        end = time.monotonic() + timeout
        last = time.monotonic()
        while not self._closed and time.monotonic() < end:
            if self.drain():
                last = time.monotonic()
            elif time.monotonic() - last >= quiet:
                return
            time.sleep(self.DRAIN_PERIOD / 4)

    # -- markers -------------------------------------------------------------------

    def mark(self, label: str, data: dict | None = None) -> dict:
        """Write an episode marker (JSON in a std_msgs/String) into the bag; return it."""
        now = time.time_ns()
        payload = {
            "label": str(label),
            "wall_time_ns": now,
            "ros_time_ns": self.node.get_clock().now().nanoseconds,
        }
        payload.update(data or {})
        if self._closed:
            return payload  # a mark racing the shutdown: the bag is already finished
        text = json.dumps(finite_json(payload), default=_jsonable, allow_nan=False)
        msg = message_class("std_msgs/msg/String")(data=text)
        qos = [MARKER_QOS] if self._marker_pub is not None else []
        channel = self.writer.add_topic(self.marker_topic, "std_msgs/msg/String", qos)
        self.writer.write(channel, serialize_message(msg), now, now)
        if self._marker_pub is not None:
            self._marker_pub.publish(msg)
        return payload

    def start_episode(self, candidate=None, gains: dict | None = None, **extra) -> int:
        """Mark the start of a tuning episode; returns its number (0, 1, ...)."""
        self._episode += 1
        self.mark(
            "episode_start",
            {"episode": self._episode, "candidate": candidate, "gains": dict(gains or {}), **extra},
        )
        return self._episode

    def end_episode(self, **extra) -> None:
        """Mark the end of the current episode (``extra``: e.g. fitness, status)."""
        self.mark("episode_end", {"episode": self._episode, **extra})

    # -- parameter snapshot ----------------------------------------------------------

    SNAPSHOT_TIMEOUT = 10.0  # s: how long a node's parameter services may take to answer
    SNAPSHOT_RETRY = 2.0  # s: a request unanswered this long is sent again

    def snapshot_parameters(self, nodes: Iterable[str] | None = None) -> None:
        """Ask each node (fully qualified names; default: all but this one) for all its
        parameters and write the answers as ParameterEvents. Asynchronous: answers are
        written as they arrive while the executor spins; a node that has not answered
        within ``SNAPSHOT_TIMEOUT`` is skipped."""
        from rcl_interfaces.msg import ParameterEvent
        from rcl_interfaces.srv import GetParameters, ListParameters

        if self._snapshot_pub is None:
            # Published and recorded through our own raw subscription, not serialised
            # here: rclpy's serialize_message pads empty float64[]/int64[] sequences
            # (104 bytes for a ParameterEvent the wire carries in 96), which the rosbags
            # reader refuses as a size mismatch. Wire bytes are what every reader takes.
            self._snapshot_pub = self.node.create_publisher(
                ParameterEvent, SNAPSHOT_TOPIC, MARKER_QOS
            )
            if SNAPSHOT_TOPIC not in self._subs:
                self._subscribe(
                    SNAPSHOT_TOPIC,
                    "rcl_interfaces/msg/ParameterEvent",
                    self.node.get_publishers_info_by_topic(SNAPSHOT_TOPIC),
                )
        me = self.node.get_fully_qualified_name()
        if nodes is None:
            nodes = [
                f"{ns.rstrip('/')}/{name}" for name, ns in self.node.get_node_names_and_namespaces()
            ]
        # a new client's service is ready once discovery has matched it, which a busy
        # process has taken over 3 s to do (seen: a lockstep plant, skipped at 3 s)
        deadline = time.monotonic() + self.SNAPSHOT_TIMEOUT
        with self._snapshot_lock:
            for fqn in sorted(set(nodes) - {me}):
                lister = self.node.create_client(
                    ListParameters, f"{fqn}/list_parameters", callback_group=self._cbg
                )
                getter = self.node.create_client(
                    GetParameters, f"{fqn}/get_parameters", callback_group=self._cbg
                )
                self._pending_snapshots.append((lister, getter))
                self._snapshot_waiting[fqn] = _Ask(
                    lister, ListParameters.Request(), deadline, getter
                )
            # never block the executor (recording goes on meanwhile): poll from a timer
            if self._snapshot_timer is None:
                self._snapshot_timer = self.node.create_timer(
                    0.05, self._poll_snapshots, callback_group=self._cbg
                )
            self._poll_snapshots_locked()

    def _poll_snapshots(self):
        with self._snapshot_lock:
            self._poll_snapshots_locked()

    def _poll_snapshots_locked(self):
        from rcl_interfaces.srv import GetParameters

        now = time.monotonic()
        for fqn, ask in list(self._snapshot_waiting.items()):
            if ask.future is not None and ask.future.done():
                result = ask.future.result()
                if ask.getter is None:  # the values
                    del self._snapshot_waiting[fqn]
                    if result is not None:
                        self._write_snapshot(fqn, list(ask.request.names), result.values)
                    continue
                names = list(result.result.names) if result is not None else []
                if not names:
                    del self._snapshot_waiting[fqn]
                    continue
                ask = self._snapshot_waiting[fqn] = _Ask(
                    ask.getter, GetParameters.Request(names=names), ask.deadline
                )
            if now > ask.deadline:
                del self._snapshot_waiting[fqn]  # no parameter services, or no answer
                if ask.future is not None:
                    ask.client.remove_pending_request(ask.future)
            elif ask.future is None or now - ask.sent > self.SNAPSHOT_RETRY:
                if not ask.client.service_is_ready():
                    continue
                if ask.future is not None:
                    # no answer: a request or response lost while the endpoints were
                    # still matching; ask again
                    ask.client.remove_pending_request(ask.future)
                ask.future, ask.sent = ask.client.call_async(ask.request), now
        if not self._snapshot_waiting and self._snapshot_timer is not None:
            self.node.destroy_timer(self._snapshot_timer)
            self._snapshot_timer = None

    def _write_snapshot(self, fqn, names, values):
        from rcl_interfaces.msg import Parameter, ParameterEvent

        if self._closed:
            return
        event = ParameterEvent(node=fqn)
        event.stamp.sec, event.stamp.nanosec = divmod(time.time_ns(), 1_000_000_000)
        event.new_parameters = [
            Parameter(name=n, value=v) for n, v in zip(names, values, strict=False)
        ]
        self._snapshot_pub.publish(event)

    # -- closing -------------------------------------------------------------------

    def close(self) -> None:
        """Finish the bag first (the part that matters), then drop the ROS entities."""
        with self._drain_lock:
            if self._closed:
                return
            # everything DDS delivered until now goes into the bag (bounded: a publisher
            # still at 1 kHz keeps adding while the backlog is written)
            for sink in self._subs.values():
                if sink is not None:
                    for _ in range(10):
                        if not sink.drain(self.DRAIN_LIMIT):
                            break
            self._closed = True
            self.writer.close()
        for timer in (self._timer, self._drain_timer, self._snapshot_timer):
            if timer is not None:
                with suppress(Exception):
                    self.node.destroy_timer(timer)
        for sink in self._subs.values():
            if sink is not None:
                sink.intake.destroy()
        for clients in self._pending_snapshots:
            for client in clients:
                with suppress(Exception):
                    self.node.destroy_client(client)
        for pub in (self._marker_pub, self._snapshot_pub):
            if pub is not None:
                with suppress(Exception):
                    self.node.destroy_publisher(pub)

    def summary(self) -> dict[str, dict]:
        return {t: {"count": s.count, "gaps": s.gaps} for t, s in sorted(self.stats.items())}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _jsonable(value):
    """numpy scalars/arrays and other odd values in marker payloads."""
    if hasattr(value, "tolist"):
        return finite_json(value.tolist())
    return str(value)
