"""This project's topics in a bag, decoded once into numpy columns.

Topics are found by role, from the last part of their name and their type
(docs/graph.md), so remapped or namespaced graphs work: ``/rig1/encoder`` is the
encoder if it is the only one (``prefix`` picks one rig out of several).

- encoder (JointState): ``stamp_ns``, plant ``episode`` (frame_id), ``position``,
  ``velocity``, ``effort`` of the first joint
- controller_state, plant_truth (Float64MultiArray): one column per field, rows as
  :func:`theodolite_common.diagnostics.rows` reads them (batched, or one a message in
  older bags). A bag without an encoder topic whose plant_truth rows carry the encoder reading
  (``position``, ``velocity``, ``episode``; a lockstep recording of the batched
  streams alone, recorded before the recorder wrote the encoder from the rows,
  :mod:`.derived`) gets its encoder stream from those rows (:func:`encoder_from_truth`);
  ``Recording.derived`` names the rows' topic for an encoder read or written from them
- reference, motor_voltage, applied_voltage (Float64; applied_voltage only in bags
  recorded before plant_truth carried it alone): ``value``
- episode markers (String with a JSON object, on ``.../episode``): dicts
- parameter events and snapshots (rcl_interfaces/ParameterEvent): per node, in time order
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from theodolite_common import diagnostics

from .reader import Bag

JOINT_STATE = "sensor_msgs/msg/JointState"
MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
FLOAT64 = "std_msgs/msg/Float64"
STRING = "std_msgs/msg/String"
PARAMETER_EVENT = "rcl_interfaces/msg/ParameterEvent"

ROLES = {
    "encoder": JOINT_STATE,
    "controller_state": MULTI_ARRAY,
    "plant_truth": MULTI_ARRAY,
    "reference": FLOAT64,
    "motor_voltage": FLOAT64,
    "applied_voltage": FLOAT64,
    "episode": STRING,
}


@dataclass
class Stream:
    """One topic as columns; ``log`` is the receive time (ns) of each message."""

    topic: str
    log: np.ndarray
    cols: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self):
        return len(self.log)


@dataclass
class ParamEvent:
    log: int
    node: str
    values: dict


@dataclass
class Recording:
    """What :func:`load` found: streams by role, markers, parameter history."""

    path: str
    topics: list
    start_ns: int
    end_ns: int
    streams: dict[str, Stream] = field(default_factory=dict)
    roles: dict[str, str] = field(default_factory=dict)  # role -> topic
    markers: list[dict] = field(default_factory=list)
    params: list[ParamEvent] = field(default_factory=list)
    derived: dict[str, str] = field(default_factory=dict)  # role -> topic it was read from


def find_roles(topics, prefix: str = "") -> dict[str, str]:
    """role -> topic for the topics of a bag (first match in name order)."""
    out = {}
    for info in topics:
        if prefix and not info.name.startswith(prefix):
            continue
        base = info.name.rsplit("/", 1)[-1]
        if ROLES.get(base) == info.type and base not in out:
            out[base] = info.name
    return out


def parameter_value(v):
    """rcl_interfaces/ParameterValue -> a Python value (None when not set)."""
    t = int(v.type)
    attr = {
        1: "bool_value",
        2: "integer_value",
        3: "double_value",
        4: "string_value",
        5: "byte_array_value",
        6: "bool_array_value",
        7: "integer_array_value",
        8: "double_array_value",
        9: "string_array_value",
    }.get(t)
    if attr is None:
        return None
    value = getattr(v, attr)
    if hasattr(value, "tolist"):
        value = value.tolist()
    if t == 1:
        return bool(value)
    if t == 2:
        return int(value)
    if t == 3:
        return float(value)
    return value


def _marker(text: str, log: int) -> dict:
    try:
        data = json.loads(text)
    except ValueError:
        data = None
    if not isinstance(data, dict):
        data = {"label": text}
    data["log_ns"] = log
    return data


class _ArrayRows:
    """Collects Float64MultiArray rows; labels normally never change on a topic."""

    def __init__(self):
        self.rows, self.labels, self.log = [], [], []

    def add(self, msg, log):
        # a message holds one row or a batch of them; each row gets the message's time
        labels, table = diagnostics.rows(msg)
        for data in table:
            self.rows.append(data)
            self.labels.append(labels)
            self.log.append(log)

    def stream(self, topic) -> Stream:
        log = np.asarray(self.log, dtype=np.int64)
        names = []
        for labels in dict.fromkeys(self.labels):
            names.extend(n for n in labels if n not in names)
        if len(set(self.labels)) == 1:
            table = np.vstack(self.rows) if self.rows else np.empty((0, len(names)))
            return Stream(topic, log, {n: table[:, i].copy() for i, n in enumerate(names)})
        cols = {n: np.full(len(log), np.nan) for n in names}
        for i, (row, labels) in enumerate(zip(self.rows, self.labels, strict=True)):
            for j, n in enumerate(labels):
                cols[n][i] = row[j]
        return Stream(topic, log, cols)


def load(path, prefix: str = "") -> Recording:
    """Decode the project's topics of the bag at ``path``."""
    with Bag(path) as bag:
        topics = bag.topics
        rec = Recording(str(path), topics, bag.start_ns, bag.end_ns)
        rec.roles = find_roles(topics, prefix)
        param_topics = {t.name for t in topics if t.type == PARAMETER_EVENT}
        wanted = set(rec.roles.values()) | param_topics
        by_topic = {v: k for k, v in rec.roles.items()}
        enc = {
            "log": [],
            "stamp_ns": [],
            "episode": [],
            "position": [],
            "velocity": [],
            "effort": [],
        }
        arrays = {"controller_state": _ArrayRows(), "plant_truth": _ArrayRows()}
        scalars = {"reference": ([], []), "motor_voltage": ([], []), "applied_voltage": ([], [])}
        nan = float("nan")
        for topic, _type, log, msg in bag.messages(wanted):
            role = by_topic.get(topic)
            if role == "encoder":
                enc["log"].append(log)
                enc["stamp_ns"].append(
                    msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                )
                try:
                    enc["episode"].append(int(msg.header.frame_id))
                except ValueError:
                    enc["episode"].append(-1)
                for key in ("position", "velocity", "effort"):
                    arr = getattr(msg, key)
                    enc[key].append(float(arr[0]) if len(arr) else nan)
            elif role in arrays:
                arrays[role].add(msg, log)
            elif role in scalars:
                scalars[role][0].append(log)
                scalars[role][1].append(msg.data)
            elif role == "episode":
                rec.markers.append(_marker(msg.data, log))
            elif topic in param_topics:
                values = {
                    p.name: parameter_value(p.value)
                    for p in list(msg.new_parameters) + list(msg.changed_parameters)
                }
                if values:
                    rec.params.append(ParamEvent(log, msg.node, values))
    if enc["log"]:
        log = np.asarray(enc.pop("log"), dtype=np.int64)
        cols = {
            k: np.asarray(v, dtype=np.int64 if k in ("stamp_ns", "episode") else float)
            for k, v in enc.items()
        }
        rec.streams["encoder"] = Stream(rec.roles["encoder"], log, cols)
    for role, rows in arrays.items():
        if rows.log:
            rec.streams[role] = rows.stream(rec.roles[role])
    for role, (log, values) in scalars.items():
        if log:
            rec.streams[role] = Stream(
                rec.roles[role],
                np.asarray(log, dtype=np.int64),
                {"value": np.asarray(values, dtype=float)},
            )
    truth = rec.streams.get("plant_truth")
    if truth is not None:
        enc = rec.streams.get("encoder")
        if enc is None:
            enc = encoder_from_truth(truth)
            if enc is not None:
                rec.streams["encoder"] = enc
                rec.derived["encoder"] = truth.topic
        elif is_derived(enc.log, truth.log):
            rec.derived["encoder"] = truth.topic  # the recorder wrote it from the rows
    return rec


def is_derived(encoder_log: np.ndarray, rows_log: np.ndarray) -> bool:
    """True if every encoder message was logged when a plant_truth message was: the
    recorder wrote it from that message's rows (:mod:`.derived`). Received messages
    have receive times of their own."""
    return len(encoder_log) > 0 and bool(np.isin(encoder_log, rows_log).all())


#: plant_truth columns that repeat the encoder message of their sample
ENCODER_COLUMNS = ("stamp", "position", "velocity", "episode", "T_motor")


def encoder_from_truth(truth: Stream) -> Stream | None:
    """The encoder stream as its samples' plant_truth rows repeat it, or None if the
    rows do not carry it (bags recorded before they did). ``log`` is the receive time
    of the row's message, up to a batch later than the encoder message's."""
    if not all(c in truth.cols for c in ENCODER_COLUMNS):
        return None
    cols = truth.cols
    return Stream(
        truth.topic,
        truth.log.copy(),
        {
            # exact for lockstep's simulated stamps (seconds since 1 s); a wall-clock
            # stamp in float64 seconds is a few hundred ns off its integer
            "stamp_ns": np.rint(cols["stamp"] * 1e9).astype(np.int64),
            "episode": np.rint(cols["episode"]).astype(np.int64),
            "position": cols["position"].copy(),
            "velocity": cols["velocity"].copy(),
            "effort": cols["T_motor"].copy(),
        },
    )


def node_parameters(rec: Recording, has: set[str], at_ns: int, prefix: str = "") -> dict:
    """Merged parameters, as of ``at_ns``, of the node whose parameters include ``has``.

    Snapshots and ``/parameter_events`` are both events here; a later one wins. With
    several such nodes the one under ``prefix`` (or the first seen) is taken.
    """
    nodes = []
    for ev in rec.params:
        if ev.node not in nodes:
            nodes.append(ev.node)
    seen = {n: set() for n in nodes}
    for ev in rec.params:
        seen[ev.node].update(ev.values)
    matching = [n for n in nodes if has <= seen[n]]
    if not matching:
        return {}
    node = next((n for n in matching if prefix and n.startswith(prefix)), matching[0])
    out = {}
    for ev in rec.params:
        if ev.node == node and ev.log <= at_ns:
            out.update(ev.values)
    return out
