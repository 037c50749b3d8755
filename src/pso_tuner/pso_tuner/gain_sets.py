"""Controller gain sets as a command line names them: a scenario's candidates (each
sweep value) with ``-p NAME=VALUE`` overrides (theodolite-analyze and its measure)."""

from __future__ import annotations


def gain_sets(sc, overrides: dict) -> list[tuple[str, object]]:
    """(label, ControllerConfig) for each candidate of the scenario (each sweep value)."""
    out = []
    for cand in sc.candidates:
        cfg = cand.controller.replace(**overrides) if overrides else cand.controller
        out.append((cand.label, cfg))
    return out


def overrides(items) -> dict:
    """``NAME=VALUE`` items as a dict of values (numbers where they read as numbers)."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"-p {item!r}: expected NAME=VALUE")
        out[name.strip()] = _value(value.strip())
    return out


def _value(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text
