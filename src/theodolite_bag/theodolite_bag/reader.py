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

import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore


class BagError(RuntimeError):
    """A bag that cannot be read; the message says what to do."""


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    count: int


MCAP_MAGIC = b"\x89MCAP0\r\n"


def check_mcap_file(path: Path) -> None:
    """Raise :class:`BagError` unless ``path`` is a file that starts as MCAP does."""
    try:
        with open(path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError as err:
        raise BagError(f"{path}: {err.strerror}") from None
    if head != MCAP_MAGIC:
        raise BagError(f"{path}: not an MCAP file (it does not start with the MCAP magic)")


def _has_footer(path: Path) -> bool:
    size = path.stat().st_size
    if size < 2 * len(MCAP_MAGIC):
        return False
    with open(path, "rb") as f:
        f.seek(size - len(MCAP_MAGIC))
        return f.read() == MCAP_MAGIC


def find_mcap(path: Path) -> tuple[Path, Path]:
    """(bag directory, its .mcap) for a bag directory or an .mcap inside one: the file
    ``theodolite-bag recover`` rebuilds."""
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if path.is_file():
        return path.parent, path
    candidates = sorted(path.glob("*.mcap"))
    if not candidates:
        raise BagError(f"{path}: no .mcap file to recover")
    preferred = path / f"{path.name}_0.mcap"
    return path, preferred if preferred in candidates else candidates[0]


def recovery_problem(bag_dir: Path, src: Path, in_place: bool = True) -> str | None:
    """Why recovery (:mod:`.recover`) would refuse ``src``, the .mcap of ``bag_dir``, or
    None if it would rebuild a bag from it: an MCAP file of the ROS 2 profile with at
    least one complete message and, ``in_place``, no metadata.yaml beside it that names
    other files. The reader suggests recovery only where this finds nothing, and
    recovery refuses what this finds, so a suggested recovery is one that runs."""
    try:
        check_mcap_file(src)
    except BagError as err:
        return str(err)
    meta = bag_dir / "metadata.yaml"
    if in_place and meta.exists():
        try:
            info = yaml.safe_load(meta.read_text(encoding="utf-8")) or {}
            files = info["rosbag2_bagfile_information"]["relative_file_paths"]
        except (yaml.YAMLError, KeyError, TypeError, UnicodeDecodeError):
            files = None
        if files is not None and src.name not in files:
            return (
                f"{meta} describes {', '.join(files) or 'no file'}, not {src.name}; "
                f"recover into a new bag with -o"
            )
    return _stream_problem(src)


def _stream_problem(src: Path) -> str | None:
    """What a streaming read of ``src`` finds before its first complete message of a
    known channel (None once it has one; it reads no further)."""
    from mcap.records import Channel, Header, Message
    from mcap.stream_reader import StreamReader

    channels = set()
    stopped = ""
    with open(src, "rb") as f:
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                if isinstance(rec, Header) and rec.profile != "ros2":
                    return f"{src}: profile {rec.profile!r}, not a ROS 2 bag"
                if isinstance(rec, Channel):
                    channels.add(rec.id)
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    return None
        except Exception as err:  # noqa: BLE001 (any failure is where the file breaks)
            stopped = f" ({type(err).__name__}: {err})".rstrip()
    return f"{src}: no complete message{stopped}"


def _unclosed(path: Path, what: str) -> BagError:
    """``what`` is wrong with the bag at ``path``: recovery is suggested if it would
    rebuild the bag, else the error says why not."""
    bag_dir, src = find_mcap(path)
    problem = recovery_problem(bag_dir, src)
    if problem is None:
        return BagError(
            f"{what}, the recording was not closed; run `theodolite-bag recover {path}` first"
        )
    if recovery_problem(bag_dir, src, in_place=False) is None:
        return BagError(
            f"{what}, the recording was not closed, and {problem.split('; ')[0]}: "
            f"run `theodolite-bag recover {path} -o NEW_FOLDER`"
        )
    return BagError(f"{what}, and it cannot be rebuilt: {problem}")


def open_reader(path) -> AnyReader:
    """An opened AnyReader for a bag directory or a bare .mcap file.

    Every failure is a :class:`BagError` naming the problem; recovery is suggested
    only for what it can repair, an MCAP file whose writer never closed it.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    files = [path]
    if path.is_dir():
        files = sorted(path.glob("*.mcap"))
        if not (path / "metadata.yaml").exists():
            if files:
                raise _unclosed(path, f"{path}: no metadata.yaml")
            raise BagError(f"{path}: not a bag (no metadata.yaml and no .mcap file)")
    elif path.suffix != ".mcap":
        if _is_mcap(path):
            raise BagError(f"{path}: an MCAP file must be named NAME.mcap to be read as a bag")
        raise BagError(f"{path}: not a bag (neither a bag folder nor an .mcap file)")
    for f in files:
        check_mcap_file(f)
        if not _has_footer(f):
            raise _unclosed(path, f"{f}: the file ends before its MCAP footer")
    # the default typestore serves bags that carry no message definitions
    reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
    try:
        reader.open()
    except Exception as err:  # noqa: BLE001 (rosbags raises several kinds; one line each)
        raise BagError(f"{path}: cannot read the bag: {err}") from None
    return reader


def _is_mcap(path: Path) -> bool:
    try:
        check_mcap_file(path)
    except BagError:
        return False
    return True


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
            try:
                msg = decode(data, conn.msgtype)
            except KeyError as err:  # a nested type with no definition in the bag
                raise BagError(
                    f"{self.path}: cannot decode {conn.topic} ({conn.msgtype}): the bag has "
                    f"no definition of {err.args[0]} and it is not a standard Jazzy type"
                ) from None
            except Exception as err:  # noqa: BLE001 (rosbags raises several kinds)
                raise BagError(
                    f"{self.path}: cannot decode a message on {conn.topic} ({conn.msgtype}): {err}"
                ) from None
            yield conn.topic, conn.msgtype, log_ns, msg
