"""Rebuild a valid bag from an MCAP file whose writer died (SIGKILL, power loss).

Such a file has no summary and no footer, so indexed readers (``rosbags``,
``ros2 bag``, mcap's seeking reader) refuse it, and its directory has no
metadata.yaml. A streaming read from the start still finds every record that was
written completely: the header, schemas, channels and every chunk finished before
the end. The writer finishes a chunk at least every flush interval (0.5 s by
default), so only the last chunk, the last fraction of a second, is missing.

The recovered messages are written, unchanged (same bytes, log and publish times,
channel QoS and type hash), to a new MCAP through :class:`BagWriter`, which adds the
summary, footer, closing ``rosbag2`` metadata record and metadata.yaml. In place, the
damaged file is kept beside it as ``<name>.mcap.damaged`` unless ``keep=False``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from .qos_yaml import parse_qos_yaml
from .reader import BagError, find_mcap, recovery_problem
from .schemas import MessageSchema
from .writer import BagWriter


@dataclass
class RecoverReport:
    bag: Path
    messages: int = 0
    reached_footer: bool = True  # False for a file whose writer died (the usual case)
    stopped_by: str = ""  # what ended the stream read before a footer
    last_log_ns: int = 0
    counts: dict = field(default_factory=dict)
    damaged_copy: Path | None = None


def _records(path: Path, report: RecoverReport):
    """Stream the complete records of ``path``; stop quietly at the first broken one."""
    with open(path, "rb") as f:
        try:
            yield from StreamReader(f, validate_crcs=True).records
        except Exception as err:  # noqa: BLE001 (any failure is the truncated tail)
            report.reached_footer = False
            report.stopped_by = f"{type(err).__name__}: {err}".strip()


def _custom_data(record: Metadata) -> dict:
    try:
        info = yaml.safe_load(record.metadata.get("serialized_metadata", "")) or {}
        info = info.get("rosbag2_bagfile_information", info)
        return dict(info.get("custom_data") or {})
    except (yaml.YAMLError, AttributeError):
        return {}


def rewrite(src: Path, out_dir: Path, mcap_file: str | None = None) -> RecoverReport:
    """Copy every complete message of ``src`` into a new bag at ``out_dir``."""
    report = RecoverReport(bag=out_dir)
    schemas: dict[int, Schema] = {}
    channels: dict[int, int] = {}  # source channel id -> new channel id
    writer = None
    custom = {}
    try:
        for rec in _records(src, report):
            if isinstance(rec, Header):
                if rec.profile != "ros2":
                    raise ValueError(f"{src}: profile {rec.profile!r}, not a ROS 2 bag")
            elif isinstance(rec, Metadata) and rec.name == "rosbag2":
                custom = _custom_data(rec)
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                if writer is None:
                    writer = BagWriter(
                        out_dir, custom_data=custom, background_flush=False, mcap_file=mcap_file
                    )
                sch = schemas.get(rec.schema_id)
                schema = MessageSchema(
                    sch.name if sch else "",
                    sch.encoding if sch else "",
                    sch.data.decode("utf-8", "replace") if sch else "",
                    rec.metadata.get("topic_type_hash", ""),
                )
                channels[rec.id] = writer.add_topic(
                    rec.topic,
                    schema.name,
                    parse_qos_yaml(rec.metadata.get("offered_qos_profiles", "")),
                    schema.type_hash,
                    schema=schema,
                )
            elif isinstance(rec, Message):
                new = channels.get(rec.channel_id)
                if new is None:
                    continue  # its channel record was lost with a chunk: undecodable
                writer.write(new, rec.data, rec.log_time, rec.publish_time)
                report.messages += 1
                report.last_log_ns = max(report.last_log_ns, rec.log_time)
        if writer is None:
            writer = BagWriter(
                out_dir, custom_data=custom, background_flush=False, mcap_file=mcap_file
            )
        writer.set_custom_data("recovered_from", src.name)
    finally:
        if writer is not None:
            writer.close()
    report.counts = {t.name: t.count for t in writer.topics.values()}
    return report


def _check_recoverable(bag_dir: Path, src: Path, in_place: bool) -> None:
    """Refuse what recovery would make worse or cannot do (:func:`.reader.recovery_problem`:
    the same test decides whether the reader suggests recovery)."""
    problem = recovery_problem(bag_dir, src, in_place)
    if problem is not None:
        raise BagError(problem)


def recover(path, output=None, keep: bool = True) -> RecoverReport:
    """Recover the bag at ``path`` (directory or its .mcap) in place, or into ``output``.

    In place: the rebuilt file takes the damaged file's name, the damaged file is kept
    as ``.mcap.damaged`` (``keep=False`` deletes it), and metadata.yaml is (re)written.
    Nothing is replaced, and :class:`BagError` is raised, when the input is not an MCAP
    file or when not one message could be recovered from it.
    """
    bag_dir, src = find_mcap(Path(path))
    _check_recoverable(bag_dir, src, in_place=output is None)
    if output is not None:
        output = Path(output)
        if output.exists():
            raise BagError(f"{output}: already exists; recover into a new folder")
        scratch = Path(tempfile.mkdtemp(prefix=".recover-", dir=output.parent))
        try:
            report = _rewrite_or_refuse(src, scratch / output.name)
            os.replace(scratch / output.name, output)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
        report.bag = output
        return report
    # build in a scratch directory on the same file system, then move into place
    scratch = Path(tempfile.mkdtemp(prefix=".recover-", dir=bag_dir))
    try:
        report = _rewrite_or_refuse(src, scratch / bag_dir.name, mcap_file=src.name)
        damaged = src.with_name(src.name + ".damaged")
        if damaged.exists():
            raise BagError(f"{damaged} exists from an earlier recovery; move it away first")
        os.replace(src, damaged)
        os.replace(scratch / bag_dir.name / src.name, src)
        os.replace(scratch / bag_dir.name / "metadata.yaml", bag_dir / "metadata.yaml")
        if keep:
            report.damaged_copy = damaged
        else:
            damaged.unlink()
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    report.bag = bag_dir
    return report


def _rewrite_or_refuse(src: Path, out_dir: Path, mcap_file: str | None = None):
    report = rewrite(src, out_dir, mcap_file)
    if report.messages == 0:
        why = f" ({report.stopped_by})" if report.stopped_by else ""
        raise BagError(f"{src}: no complete message to recover{why}; the file is left as it was")
    return report


def is_complete(path) -> bool:
    """True if the bag has metadata.yaml and its .mcap ends with a valid footer."""
    from mcap.reader import make_reader

    bag_dir, src = find_mcap(Path(path))
    if not (bag_dir / "metadata.yaml").exists():
        return False
    try:
        with open(src, "rb") as f:
            return make_reader(f).get_summary() is not None
    except Exception:  # noqa: BLE001
        return False
