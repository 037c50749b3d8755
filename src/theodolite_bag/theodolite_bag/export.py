"""CSV export: the aligned episode tables, or any topic's messages flattened.

Episode CSV: one row per sample, columns ``episode, name, plant_episode`` and then
every data column of :mod:`.episodes` (SI; absent values empty).
Topic CSV: ``log_time_ns`` and one column per leaf field of the message, arrays as
``field[i]`` (``data[0]``, ``position[0]``, ...), so any rosbag2 topic can be exported.
"""

from __future__ import annotations

import csv
import math
from dataclasses import fields, is_dataclass

import numpy as np

from theodolite_common.outputs import replacing

FIRST = ("t", "stamp", "y", "ref", "u_cmd", "u", "omega")


def _cell(v) -> str:
    if isinstance(v, float | np.floating):
        return "" if math.isnan(v) else repr(float(v))
    return str(v)


def episodes_csv(episodes, path) -> int:
    """Write every episode's samples; returns the number of rows."""
    names = []
    for ep in episodes:
        for key in ep.data:
            if key not in names:
                names.append(key)
    names = [k for k in FIRST if k in names] + [k for k in names if k not in FIRST]
    rows = 0
    with replacing(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["episode", "name", "plant_episode", *names])
        for ep in episodes:
            cols = [ep.data.get(k) for k in names]
            for i in range(ep.n):
                w.writerow(
                    [
                        ep.index,
                        ep.name,
                        "" if ep.plant_episode is None else ep.plant_episode,
                        *("" if c is None else _cell(c[i]) for c in cols),
                    ]
                )
                rows += 1
    return rows


def flatten(msg, prefix: str = "") -> dict:
    """A decoded message (rosbags dataclass) as ``{"a.b[0]": leaf}``."""
    out = {}
    if is_dataclass(msg):
        for f in fields(msg):
            if f.name.startswith("__"):
                continue
            out.update(flatten(getattr(msg, f.name), f"{prefix}{f.name}."))
        return out
    key = prefix[:-1] if prefix.endswith(".") else prefix
    if isinstance(msg, np.ndarray | list | tuple):
        for i, item in enumerate(msg):
            out.update(flatten(item, f"{key}[{i}]."))
        return out
    out[key] = msg.item() if hasattr(msg, "item") else msg
    return out


def topic_csv(bag, topic: str, path) -> int:
    """Write every message of ``topic``; columns are the union of all messages' leaves."""
    rows = [(log, flatten(msg)) for _t, _type, log, msg in bag.messages([topic])]
    names = []
    seen = set()
    for _log, flat in rows:
        for k in flat:
            if k not in seen:
                seen.add(k)
                names.append(k)
    with replacing(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["log_time_ns", *names])
        for log, flat in rows:
            w.writerow([log, *(_cell(flat[k]) if k in flat else "" for k in names)])
    return len(rows)
