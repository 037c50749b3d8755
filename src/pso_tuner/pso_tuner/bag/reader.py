"""Read rosbag2 bags (a directory, or a bare ``.mcap``) with the ``rosbags`` package.

``rosbags`` rather than mcap-ros2-support because it is ~2x faster at decoding,
returns float64[] fields as numpy arrays, builds its types from the definitions stored
in the bag (so any rosbag2 MCAP bag with these types works, not only ours), and is
strict about the format (profile, footer, metadata): a bag it reads is a valid bag.
It is also a different implementation from the one that wrote the bag, which is
the point of reading bags back. It gives no publish time; nothing here needs it.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore


class BagError(RuntimeError):
    """A bag that cannot be read; the message says what to do."""


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    count: int


def open_reader(path) -> AnyReader:
    """An opened AnyReader for a bag directory or a bare .mcap file."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        raise BagError(
            f"{path}: no metadata.yaml, the recording was not closed; "
            f"run `theodolite-bag recover {path}` first"
        )
    # the default typestore serves bags that carry no message definitions
    reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
    try:
        reader.open()
    except Exception as err:
        raise BagError(
            f"{path}: cannot read the bag ({err}); if its recording was "
            f"killed, run `theodolite-bag recover {path}`"
        ) from err
    return reader


class Bag:
    """A read-only bag: topics, time span, and decoded messages in log-time order."""

    def __init__(self, path):
        self.path = Path(path)
        self.reader = open_reader(self.path)

    def close(self):
        self.reader.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def topics(self) -> list[TopicInfo]:
        out = {}
        for c in self.reader.connections:
            prev = out.get(c.topic)
            out[c.topic] = TopicInfo(c.topic, c.msgtype, c.msgcount + (prev.count if prev else 0))
        return [out[k] for k in sorted(out)]

    @property
    def start_ns(self) -> int:
        return self.reader.start_time

    @property
    def end_ns(self) -> int:
        return self.reader.end_time

    def connections(self, topics: Iterable[str] | None = None):
        if topics is None:
            return list(self.reader.connections)
        wanted = set(topics)
        return [c for c in self.reader.connections if c.topic in wanted]

    def raw(self, topics: Iterable[str] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
        """(topic, type, log_time_ns, cdr bytes) of the given topics (default all)."""
        conns = self.connections(topics)
        if not conns:
            return
        for conn, log_ns, data in self.reader.messages(connections=conns):
            yield conn.topic, conn.msgtype, log_ns, data

    def messages(
        self, topics: Iterable[str] | None = None
    ) -> Iterator[tuple[str, str, int, object]]:
        """(topic, type, log_time_ns, decoded message) in log-time order."""
        conns = self.connections(topics)
        if not conns:
            return
        decode = self.reader.deserialize
        for conn, log_ns, data in self.reader.messages(connections=conns):
            yield conn.topic, conn.msgtype, log_ns, decode(data, conn.msgtype)
