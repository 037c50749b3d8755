"""Message definitions and type hashes, as rosbag2 (Jazzy) stores them, without rclpy.

The schema of a channel is the type's ``.msg`` text from ``share/<pkg>/msg/`` followed by
every dependency, depth first and de-duplicated, each after a line of 80 ``=`` and a
line ``MSG: pkg/Type``. The dependency scan mirrors rosbag2's
``LocalMessageDefinitionSource`` (same field regex, same sorted order per level), so the
text is byte-for-byte what ``ros2 bag record`` would write for the same share/ files.
The type hash (``RIHS01_...``) is the one the build put into ``share/<pkg>/msg/<T>.json``.
"""

from __future__ import annotations

import functools
import json
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

DELIMITER = "=" * 80 + "\n"

# rosbag2's MSG_FIELD_TYPE_REGEX: the first word of a line, with an optional array suffix
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 "
    "string".split()
)
_MAX_DEPTH = 50  # rosbag2's recursion limit; only a cyclic definition reaches it


class DefinitionNotFound(LookupError):
    """No ``.msg`` (or ``.idl``) file for a type under any known prefix."""


@dataclass(frozen=True)
class MessageSchema:
    name: str  # "sensor_msgs/msg/JointState"
    encoding: str  # "ros2msg", "ros2idl", or "" when no definition was found
    text: str
    type_hash: str  # "RIHS01_..." or "" when unknown


def split_type(type_name: str) -> tuple[str, str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, "msg", Type)."""
    parts = type_name.split("/")
    if len(parts) == 2:
        return parts[0], "msg", parts[1]
    if len(parts) == 3:
        return parts[0], parts[1], parts[2]
    raise ValueError(f"not a ROS interface type name: {type_name!r}")


def _prefixes() -> list[Path]:
    """Install prefixes to search for ``share/<pkg>``, in ROS order.

    The PyPI wheels do not set AMENT_PREFIX_PATH; with a venv the prefix is the venv
    itself, so sys.prefix is always searched as well.
    """
    out = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    for p in (sys.prefix, sys.base_prefix):
        if Path(p) not in out:
            out.append(Path(p))
    return out


def find_interface_file(pkg: str, sub: str, name: str, ext: str) -> Path:
    for prefix in _prefixes():
        path = prefix / "share" / pkg / sub / f"{name}{ext}"
        if path.is_file():
            return path
    raise DefinitionNotFound(f"{pkg}/{sub}/{name}{ext}")


def _dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for match in _FIELD_TYPE.finditer(text):
        word = match.group(1)
        if word in _PRIMITIVES:
            continue
        deps.add(word if "/" in word else f"{package}/{word}")
    return sorted(deps)  # rosbag2 keeps them in a std::set


@functools.cache
def _msg_text(type_name: str) -> tuple[str, str]:
    pkg, sub, name = split_type(type_name)
    return find_interface_file(pkg, sub, name, ".msg").read_text(encoding="utf-8"), pkg


def msg_definition(type_name: str) -> str:
    """The complete ``ros2msg`` definition of ``type_name`` with its dependencies."""
    seen: set[str] = set()

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f"message definition of {type_name} is too deep")
        text, pkg = _msg_text(name)
        out = text
        for dep in _dependencies(text, pkg):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + DELIMITER + "MSG: " + dep + "\n" + append(dep, depth - 1)
        return out

    return append(type_name, _MAX_DEPTH)


@functools.cache
def type_hash(type_name: str) -> str:
    """``RIHS01_...`` of ``pkg/msg/Type`` from its type description JSON ("" if absent)."""
    pkg, sub, name = split_type(type_name)
    try:
        path = find_interface_file(pkg, sub, name, ".json")
    except DefinitionNotFound:
        return ""
    full = f"{pkg}/{sub}/{name}"
    for entry in json.loads(path.read_text(encoding="utf-8")).get("type_hashes", []):
        if entry.get("type_name") == full:
            return entry.get("hash_string", "")
    return ""


@functools.cache
def schema_for(type_name: str) -> MessageSchema:
    """The schema record rosbag2 would write for ``type_name`` (``pkg/msg/Type``).

    Falls back like rosbag2: to the ``.idl`` file when there is no ``.msg``, and to an
    empty definition (encoding "") when there is neither, so recording never fails
    for want of a definition; readers then need the type from elsewhere.
    """
    pkg, sub, name = split_type(type_name)
    full = f"{pkg}/{sub}/{name}"
    try:
        return MessageSchema(full, "ros2msg", msg_definition(full), type_hash(full))
    except DefinitionNotFound:
        pass
    try:
        idl = find_interface_file(pkg, sub, name, ".idl").read_text(encoding="utf-8")
    except DefinitionNotFound:
        return MessageSchema(full, "", "", type_hash(full))
    text = DELIMITER + f"IDL: {full}\n" + idl
    return MessageSchema(full, "ros2idl", text, type_hash(full))
