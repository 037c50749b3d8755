"""Parameter schemas: one declaration per parameter (name, default, description,
unit, range) that documents it, validates it and gives the config dataclasses their
fields. Pure Python: the ROS wrapper in :mod:`theodolite_common.ros_params` declares
node parameters from the same schema, and :func:`config_dataclass` makes a frozen
dataclass with one field per parameter, so no default is written twice.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass


class ParameterError(ValueError):
    """A parameter value or set of values was refused; the message says why."""


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: what it is, its unit, and which values it takes.

    ``lo``/``hi`` bound the value; ``lo_open``/``hi_open`` exclude the bound itself
    (``J > 0`` is ``lo=0, lo_open=True``). ``choices`` makes it a string enum.
    """

    name: str
    default: float | int | str | bool
    description: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] | None = None
    integer: bool = False
    read_only: bool = False

    @property
    def kind(self) -> type:
        if self.choices is not None or isinstance(self.default, str):
            return str
        if isinstance(self.default, bool):
            return bool
        return int if self.integer else float

    def range_text(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(self.choices)
        if self.kind is str:
            return "any text"
        if self.kind is bool:
            return "true or false"
        if self.lo is None and self.hi is None:
            return "any finite value"
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        left = "(" if self.lo_open or self.lo is None else "["
        right = ")" if self.hi_open or self.hi is None else "]"
        return f"{left}{lo}, {hi}{right}"

    def check(self, value):
        """Return ``value`` converted to this parameter's type, or raise ParameterError."""
        kind = self.kind
        if kind is str:
            if not isinstance(value, str):
                raise ParameterError(f"{self.name}: expected a string, got {value!r}")
            if self.choices is not None and value not in self.choices:
                raise ParameterError(f"{self.name}: {value!r} is not {self.range_text()}")
            return value
        if kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(f"{self.name}: expected true or false, got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(f"{self.name}: expected a number, got {value!r}")
        if kind is int:
            if isinstance(value, float):
                if not value.is_integer():
                    raise ParameterError(f"{self.name}: expected an integer, got {value!r}")
                value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ParameterError(f"{self.name}: must be finite, got {value}")
        below = self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo)
        above = self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi)
        if below or above:
            unit = f" {self.unit}" if self.unit else ""
            raise ParameterError(
                f"{self.name}: {value:g}{unit} is outside {self.range_text()}{unit}"
            )
        return value


class Schema:
    """An ordered set of ParamSpecs with whole-set validation."""

    def __init__(self, specs: Iterable[ParamSpec]):
        self.specs = {s.name: s for s in specs}

    def __iter__(self):
        return iter(self.specs.values())

    def __contains__(self, name):
        return name in self.specs

    def defaults(self) -> dict:
        return {s.name: s.default for s in self}

    def check(self, values: Mapping) -> dict:
        """Check every value of ``values`` (unknown names are refused)."""
        out = {}
        for name, value in values.items():
            spec = self.specs.get(name)
            if spec is None:
                raise ParameterError(f"unknown parameter {name!r}")
            out[name] = spec.check(value)
        return out

    def merged(self, current: Mapping, changes: Mapping) -> dict:
        """``current`` with ``changes`` applied, all checked: the candidate new set."""
        new = dict(current)
        new.update(self.check(changes))
        return new


def config_dataclass(schema: Schema):
    """Class decorator: a frozen dataclass with one field per parameter of ``schema``.

    The fields come first, in schema order, typed by each parameter's kind, with its
    default and its :class:`ParamSpec` as ``metadata["spec"]``; fields the class
    declares itself (settings that are no parameter) follow. Subclass
    :class:`SchemaConfig` for the checks and helpers every such config shares.
    """

    def make(cls):
        own = dict(cls.__dict__.get("__annotations__", {}))
        clash = sorted(set(own) & set(schema.specs))
        if clash:
            raise TypeError(f"{cls.__name__} declares schema parameters again: {clash}")
        for spec in schema:
            field = dataclasses.field(default=spec.default, metadata={"spec": spec})
            setattr(cls, spec.name, field)
        cls.__annotations__ = {**{s.name: s.kind for s in schema}, **own}
        cls.SCHEMA = schema
        return dataclass(frozen=True)(cls)

    return make


class SchemaConfig:
    """Base of a :func:`config_dataclass`: whole-set construction and the schema check."""

    SCHEMA: Schema

    @classmethod
    def from_values(cls, values: Mapping):
        return cls(**values)

    def replace(self, **changes):
        return dataclasses.replace(self, **changes)

    def check_schema(self, skip: Iterable[str] = ()) -> None:
        """Check every schema parameter but ``skip`` and store it converted (an int
        given for a float becomes the float); for ``__post_init__``."""
        skipped = set(skip)
        names = [name for name in self.SCHEMA.specs if name not in skipped]
        checked = self.SCHEMA.check({name: getattr(self, name) for name in names})
        for name, value in checked.items():
            object.__setattr__(self, name, value)
