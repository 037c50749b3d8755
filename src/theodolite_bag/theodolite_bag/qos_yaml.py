"""QoS profiles in rosbag2's metadata form (version 9), without rclpy.

rosbag2 stores, per topic, the QoS every publisher offered: in metadata.yaml as a YAML
list, in the MCAP channel metadata as the same list dumped to a YAML string. Version 9
spells the policies as lower-case names and durations as ``{sec, nsec}``; an infinite
duration is RMW_DURATION_INFINITE split into seconds and nanoseconds.

Profiles are taken from anything shaped like ``rclpy.qos.QoSProfile`` (enum policies,
``Duration`` times) or from such dicts, so the writer stays independent of rclpy.
"""

from __future__ import annotations

import yaml

HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
RELIABILITY = {
    0: "system_default",
    1: "reliable",
    2: "best_effort",
    3: "unknown",
    4: "best_available",
}
DURABILITY = {
    0: "system_default",
    1: "transient_local",
    2: "volatile",
    3: "unknown",
    4: "best_available",
}
LIVELINESS = {
    0: "system_default",
    1: "automatic",
    2: "manual_by_node",
    3: "manual_by_topic",
    4: "unknown",
    5: "best_available",
}

DURATION_INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE


def _policy_name(value, names: dict) -> str:
    if isinstance(value, str):
        return value.lower()
    return names.get(int(getattr(value, "value", value)), "unknown")


def _time(value) -> dict:
    if isinstance(value, dict):
        return {"sec": int(value["sec"]), "nsec": int(value["nsec"])}
    ns = getattr(value, "nanoseconds", value)
    ns = DURATION_INFINITE_NS if ns is None else int(ns)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_dict(profile) -> dict:
    """One profile (rclpy QoSProfile or dict) as a rosbag2 v9 mapping."""
    if isinstance(profile, dict):
        get = profile.get
    else:

        def get(key, default=None):
            return getattr(profile, key, default)

    return {
        "history": _policy_name(get("history", 3), HISTORY),
        "depth": int(get("depth", 0) or 0),
        "reliability": _policy_name(get("reliability", 3), RELIABILITY),
        "durability": _policy_name(get("durability", 3), DURABILITY),
        "deadline": _time(get("deadline", 0)),
        "lifespan": _time(get("lifespan", 0)),
        "liveliness": _policy_name(get("liveliness", 1), LIVELINESS),
        "liveliness_lease_duration": _time(get("liveliness_lease_duration", 0)),
        "avoid_ros_namespace_conventions": bool(get("avoid_ros_namespace_conventions", False)),
    }


def qos_list(profiles) -> list[dict]:
    return [qos_dict(p) for p in profiles or ()]


def qos_yaml(profiles) -> str:
    """The channel-metadata string form: the YAML list of :func:`qos_list`."""
    items = qos_list(profiles)
    if not items:
        return ""  # what rosbag2 writes for a topic without known publishers
    return yaml.safe_dump(items, sort_keys=False, default_flow_style=False)


def parse_qos_yaml(text: str) -> list[dict]:
    """Channel metadata string -> list of dicts (tolerates empty and v8 integer forms)."""
    if not text or not text.strip():
        return []
    items = yaml.safe_load(text) or []
    return [dict(item) for item in items if isinstance(item, dict)]
