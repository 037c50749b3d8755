"""What every table of a scenario file is read with: its error, degrees to SI, and
the checks that name the file and the entry a refusal is about."""

from __future__ import annotations

import math


class ScenarioError(ValueError):
    """A scenario file is malformed; the message names the file and the entry."""


def to_si(table: dict, where: str = "") -> dict:
    """Copy of ``table`` with ``name_deg`` -> ``name`` in rad, ``name_deg_s`` -> rad/s."""
    out = {}
    for key, value in table.items():
        for suffix in ("_deg_s", "_deg"):
            if key.endswith(suffix):
                name = key[: -len(suffix)]
                if name in out or name in table:
                    raise ScenarioError(f"{where}: both {key} and {name} given")
                out[name] = math.radians(value)
                break
        else:
            out[key] = value
    return out


def check_keys(table: dict, allowed, where: str):
    unknown = set(table) - set(allowed)
    if unknown:
        raise ScenarioError(f"{where}: unknown entries {sorted(unknown)}")


def make(cls, values: dict, where: str):
    """``cls(**values)``, its refusal a ScenarioError naming ``where``."""
    try:
        return cls(**values)
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"{where}: {err}") from None
