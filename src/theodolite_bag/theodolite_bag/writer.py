"""A rosbag2-compatible MCAP bag writer (storage ``mcap``, metadata version 9).

Pure Python on the ``mcap`` package, no rclpy: messages go in as the CDR bytes a raw
subscription delivered, with the receive time as ``log_time`` and the source time as
``publish_time``, and are never deserialised. The layout is what rosbag2 (Jazzy)
writes, so ``ros2 bag info``, the ``rosbags`` package and mcap-ros2-support read it:

    NAME/
      metadata.yaml     written at close (its absence marks an unfinished bag)
      NAME_0.mcap       profile ros2, ros2msg schemas, cdr channels with
                        offered_qos_profiles + topic_type_hash, "rosbag2" metadata
                        record at open and at close

Durability: the open chunk is finished and handed to the OS at least every
``flush_interval`` seconds (on the next write, or by a small background thread when
no message comes), so a writer killed with SIGKILL loses at most that much; the
complete chunks before it are recovered by :mod:`theodolite_bag.recover`.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.writer import CompressionType, IndexType, Writer

from .qos_yaml import qos_list, qos_yaml
from .schemas import MessageSchema, schema_for

METADATA_VERSION = 9
LIBRARY = "theodolite_bag"
_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
    "": CompressionType.NONE,
}


@dataclass
class TopicRecord:
    """One topic of the bag and what metadata.yaml says about it."""

    channel_id: int
    name: str
    type_name: str
    qos: list = field(default_factory=list)  # rosbag2 v9 dicts, one per publisher
    type_hash: str = ""
    count: int = 0


def mcap_name(bag_dir: Path) -> str:
    return f"{bag_dir.name}_0.mcap"


def bag_metadata(
    topics,
    *,
    relative_path: str,
    start_ns: int,
    end_ns: int,
    custom_data=None,
    ros_distro: str | None = None,
) -> dict:
    """The ``rosbag2_bagfile_information`` mapping (without that root key)."""
    total = sum(t.count for t in topics)
    start = start_ns if total else 0
    duration = max(0, end_ns - start_ns) if total else 0
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": total,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type_name,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": list(t.qos),
                    "type_description_hash": t.type_hash,
                },
                "message_count": t.count,
            }
            for t in topics
        ],
        # chunk compression is an MCAP storage detail, not rosbag2 compression
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [relative_path],
        "files": [
            {
                "path": relative_path,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": total,
            }
        ],
        # empty is null, as rosbag2 writes it (``~``)
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ros_distro or os.environ.get("ROS_DISTRO", "jazzy"),
    }


def _no_empty_groups(mcap: Writer, has_topics: bool) -> None:
    """Keep ``mcap.finish`` from writing records that validators reject.

    mcap's writer drops an open chunk that holds schemas and channels but no message,
    so a topic that never got a message would be in the summary only; and it writes a
    summary offset for every index group, even an empty one. Both are legal for
    readers but flagged by ``pymcap-cli doctor``. This reaches into the writer's
    private state (mcap is pinned; test_bag_tool runs the validator on the result).
    """
    chunk = getattr(mcap, "_Writer__chunk_builder", None)
    if chunk is None:
        return
    if chunk.num_messages == 0 and chunk.count:
        chunk.num_messages = 1  # finalised at finish: a chunk of schemas and channels
    elif chunk.num_messages == 0 and not mcap._Writer__chunk_indices:
        mcap._Writer__index_types &= ~IndexType.CHUNK  # no chunk was ever written
    if not has_topics:
        mcap._Writer__repeat_schemas = False
        mcap._Writer__repeat_channels = False


class _Dumper(yaml.SafeDumper):
    """Writes null as ``~``, like the yaml-cpp emitter rosbag2 uses."""


_Dumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar("tag:yaml.org,2002:null", "~")
)


def dump_yaml(data) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False, width=1 << 16)


def write_metadata_yaml(bag_dir: Path, info: dict) -> None:
    """Write ``metadata.yaml`` atomically: a reader sees the old file or the new one."""
    tmp = bag_dir / "metadata.yaml.tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(dump_yaml({"rosbag2_bagfile_information": info}))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, bag_dir / "metadata.yaml")


class BagWriter:
    """Write one rosbag2 MCAP bag directory. Thread-safe; use as a context manager.

    ``path`` must not exist or be an empty directory. ``compression`` applies to MCAP
    chunks ("zstd", "lz4" or "none"). rosbag2 Jazzy writes uncompressed chunks unless
    a preset such as ``zstd_fast`` asks for zstd; zstd is the default here because
    servo streams of float64 rows compress well. ``flush_interval`` bounds what
    a SIGKILL loses (seconds); ``background_flush`` keeps that bound when no message
    arrives (off for batch writers such as recovery).
    """

    def __init__(
        self,
        path,
        *,
        compression: str = "zstd",
        chunk_size: int = 1 << 20,
        flush_interval: float = 0.5,
        custom_data: dict | None = None,
        background_flush: bool = True,
        mcap_file: str | None = None,
    ):
        self.path = Path(path)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise FileExistsError(f"bag {self.path} already exists")
        self.path.mkdir(parents=True, exist_ok=True)
        # rosbag2 names the file after the directory; recovery keeps an existing name
        self.mcap_path = self.path / (mcap_file or mcap_name(self.path))
        self.custom_data = dict(custom_data or {})
        self.flush_interval = float(flush_interval)
        self.topics: dict[str, TopicRecord] = {}
        self._by_channel: dict[int, TopicRecord] = {}
        self._schemas: dict[str, int] = {}
        self._start = None
        self._end = None
        self._closed = False
        self._lock = threading.Lock()
        self._file = open(self.mcap_path, "wb")
        self._mcap = Writer(
            self._file,
            chunk_size=chunk_size,
            compression=_COMPRESSION[compression.lower()],
            # no attachments are ever written: an empty attachment-index group would
            # leave a summary offset that points at nothing (validators flag it)
            index_types=IndexType.ALL & ~IndexType.ATTACHMENT,
        )
        self._mcap.start(profile="ros2", library=LIBRARY)
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": dump_yaml(self.metadata())})
        self._mcap.flush()
        self._flush_due = time.monotonic() + self.flush_interval
        self._stop = threading.Event()
        self._flusher = None
        if background_flush and self.flush_interval > 0:
            self._flusher = threading.Thread(target=self._flush_loop, name="bag-flush", daemon=True)
            self._flusher.start()

    # -- topics and messages -------------------------------------------------------

    def add_topic(
        self,
        name: str,
        type_name: str,
        offered_qos=(),
        type_hash: str | None = None,
        schema: MessageSchema | None = None,
    ) -> int:
        """Register ``name`` (type ``pkg/msg/Type``); return its channel id.

        ``offered_qos`` lists the publishers' profiles (rclpy QoSProfile or dicts);
        ``type_hash`` defaults to the one in ``share/<pkg>/msg/<Type>.json``.
        Registering a topic again returns the existing channel.
        """
        with self._lock:
            self._check_open()
            if name in self.topics:
                return self.topics[name].channel_id
            schema = schema or schema_for(type_name)
            if type_hash is None or not str(type_hash):
                type_hash = schema.type_hash
            type_hash = str(type_hash)
            schema_id = self._schemas.get(schema.name)
            if schema_id is None:
                schema_id = self._mcap.register_schema(
                    schema.name, schema.encoding, schema.text.encode("utf-8")
                )
                self._schemas[schema.name] = schema_id
            channel_id = self._mcap.register_channel(
                name,
                "cdr",
                schema_id,
                {"offered_qos_profiles": qos_yaml(offered_qos), "topic_type_hash": type_hash},
            )
            rec = TopicRecord(channel_id, name, schema.name, qos_list(offered_qos), type_hash)
            self.topics[name] = rec
            self._by_channel[channel_id] = rec
            return channel_id

    def write(
        self, channel_id: int, data: bytes, log_time: int, publish_time: int | None = None
    ) -> None:
        """Append one CDR message; times in ns since the epoch (publish defaults to log)."""
        with self._lock:
            if self._closed:
                return  # a late callback during shutdown: nowhere to put it
            self._mcap.add_message(
                channel_id, log_time, data, log_time if publish_time is None else publish_time, 0
            )
            self._by_channel[channel_id].count += 1
            if self._start is None or log_time < self._start:
                self._start = log_time
            if self._end is None or log_time > self._end:
                self._end = log_time
            if time.monotonic() >= self._flush_due:
                self._flush_locked()

    def write_many(self, channel_id: int, messages, log_time: int, publish_time: int) -> None:
        """Append several CDR messages of one channel logged at the same time (the
        messages a recorder derives from one received message), under one lock."""
        with self._lock:
            if self._closed:
                return
            add = self._mcap.add_message
            n = 0
            for data in messages:
                add(channel_id, log_time, data, publish_time, 0)
                n += 1
            if not n:
                return
            self._by_channel[channel_id].count += n
            if self._start is None or log_time < self._start:
                self._start = log_time
            if self._end is None or log_time > self._end:
                self._end = log_time
            if time.monotonic() >= self._flush_due:
                self._flush_locked()

    def flush(self) -> None:
        """Finish the open chunk and hand everything written so far to the OS."""
        with self._lock:
            if not self._closed:
                self._flush_locked()

    def _flush_locked(self):
        self._mcap.flush()
        self._flush_due = time.monotonic() + self.flush_interval

    def _flush_loop(self):
        # wakes a few times per interval so a quiet bag is still flushed on time
        while not self._stop.wait(self.flush_interval / 4):
            with self._lock:
                if not self._closed and time.monotonic() >= self._flush_due:
                    self._flush_locked()

    # -- metadata and closing ------------------------------------------------------

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def metadata(self) -> dict:
        return bag_metadata(
            list(self.topics.values()),
            relative_path=self.mcap_path.name,
            start_ns=self._start or 0,
            end_ns=self._end or 0,
            custom_data=self.custom_data,
        )

    def set_custom_data(self, key: str, value: str) -> None:
        with self._lock:
            self.custom_data[str(key)] = str(value)

    def close(self) -> None:
        """Write the closing metadata record, the MCAP summary/footer and metadata.yaml."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._stop.set()
            info = self.metadata()
            self._mcap.add_metadata("rosbag2", {"serialized_metadata": dump_yaml(info)})
            _no_empty_groups(self._mcap, has_topics=bool(self.topics))
            self._mcap.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
        if self._flusher is not None and self._flusher is not threading.current_thread():
            self._flusher.join(timeout=2.0)
        write_metadata_yaml(self.path, info)

    def _check_open(self):
        if self._closed:
            raise ValueError(f"bag {self.path} is closed")

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
