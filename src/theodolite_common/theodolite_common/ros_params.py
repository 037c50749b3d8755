"""Declare a node's parameters from a :class:`~theodolite_common.schema.Schema` and
guard every change with the same schema plus a whole-set check.

A change (one parameter or an atomic set) is accepted only if the merged set builds;
otherwise it is refused with the reason, and the old values stay. The built object is
handed to ``on_accept`` so that a node can swap it in at its next tick as one unit.

Start-up checks for :func:`theodolite_common.node_main.run`: parameters given for a
node that it does not declare (:func:`unknown_overrides`), and params files with no
entry for the node at all (:func:`params_file_warnings`), both of which rclpy ignores
without a word.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Callable, Sequence
from pathlib import Path

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from .schema import ParameterError, ParamSpec, Schema

_RANGE_LIMIT = 1e300  # FloatingPointRange needs finite bounds
#: parameters rclpy declares itself that are fixed once the node runs: the executor,
#: the timers and a realtime plant's sample schedule are chosen from use_sim_time at
#: start, and a realtime plant switched to /clock would stop sampling
FIXED_AT_START = ("use_sim_time",)


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    unit = f" [{spec.unit}]" if spec.unit else ""
    d = ParameterDescriptor(
        name=spec.name,
        description=f"{spec.description}{unit}",
        additional_constraints=f"unit: {spec.unit or '-'}; range: {spec.range_text()}",
        read_only=spec.read_only,
    )
    if spec.kind is float:
        # numbers typed as integers (`ros2 param set ... kp 25`) are accepted and
        # stored as doubles by ParameterGuard, so the type is not enforced by rclpy
        d.dynamic_typing = True
        d.type = ParameterType.PARAMETER_DOUBLE
        if spec.lo is not None or spec.hi is not None:
            d.floating_point_range = [
                FloatingPointRange(
                    from_value=float(spec.lo if spec.lo is not None else -_RANGE_LIMIT),
                    to_value=float(spec.hi if spec.hi is not None else _RANGE_LIMIT),
                    step=0.0,
                )
            ]
    elif spec.kind is int:
        d.type = ParameterType.PARAMETER_INTEGER
        if spec.lo is not None and spec.hi is not None:
            d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=0)]
    elif spec.kind is bool:
        d.type = ParameterType.PARAMETER_BOOL
    else:
        d.type = ParameterType.PARAMETER_STRING
    return d


class ParameterGuard:
    """Declares ``schema`` on ``node`` and validates every later change.

    ``build(values) -> obj`` turns a full, schema-checked value dict into the object
    the node runs with (a config), raising ParameterError/ValueError to refuse.
    """

    def __init__(
        self,
        node: Node,
        schema: Schema,
        build: Callable[[dict], object],
        on_accept: Callable[[object, dict], None],
    ):
        self._node = node
        self._schema = schema
        self._build = build
        self._on_accept = on_accept
        doubles = _double_names(node)
        overrides = getattr(node, "_parameter_overrides", {})
        for spec in schema:
            if spec.kind is float:
                doubles.add(spec.name)
            given = overrides.get(spec.name)
            if given is not None:
                spec.check(given.value)  # the schema's reason, before rclpy's own
            if spec.kind is float and given is not None and given.type_ == Parameter.Type.INTEGER:
                # `beta1: 50` in a params file: stored as the double it stands for
                node.declare_parameter(spec.name, float(given.value), descriptor(spec), True)
            else:
                node.declare_parameter(spec.name, spec.default, descriptor(spec))
        overrides = {s.name: node.get_parameter(s.name).value for s in schema}
        # values from --ros-args -p or a params file must pass the same checks;
        # a node that cannot start with them fails at once, saying why.
        self.values = schema.merged(schema.defaults(), overrides)
        self.built = build(self.values)
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params) -> SetParametersResult:
        for p in params:
            if p.name in FIXED_AT_START and p.value != self._node.get_parameter(p.name).value:
                reason = f"{p.name} is fixed at start (the node's clock and loop are built on it)"
                self._node.get_logger().warning(f"refused parameter change: {reason}")
                return SetParametersResult(successful=False, reason=reason)
        changes = {p.name: p.value for p in params if p.name in self._schema}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            values = self._schema.merged(self.values, changes)
            built = self._build(values)
        except (ParameterError, ValueError, TypeError) as err:
            self._node.get_logger().warning(f"refused parameter change: {err}")
            return SetParametersResult(successful=False, reason=str(err))
        self.values = values
        self.built = built
        self._on_accept(built, changes)
        return SetParametersResult(successful=True)


def _double_names(node: Node) -> set[str]:
    """The node's parameters that hold doubles; the first call registers the one
    pre-set callback that stores an integer given for them as a double (rclpy would
    store the integer, and `ros2 param dump` then writes `beta1: 50`, an integer to
    C++ clients). One callback a node: rclpy concatenates what each returns."""
    names = getattr(node, "_theodolite_doubles", None)
    if names is None:
        names = node._theodolite_doubles = set()  # noqa: SLF001

        def as_doubles(params: list[Parameter]) -> list[Parameter]:
            return [
                Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
                if p.name in names and p.type_ == Parameter.Type.INTEGER
                else p
                for p in params
            ]

        node.add_pre_set_parameters_callback(as_doubles)
    return names


# --- start-up checks ---------------------------------------------------------------------


def unknown_overrides(node: Node) -> list[str]:
    """Names given for ``node`` (``-p``, a params file) that it does not declare."""
    given = getattr(node, "_parameter_overrides", {})
    return sorted(name for name in given if not node.has_parameter(name))


def params_files(args: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths of a command line's ROS arguments."""
    files, ros = [], False
    it = iter(args)
    for arg in it:
        if arg == "--ros-args":
            ros = True
        elif arg == "--":
            ros = False
        elif ros and arg == "--params-file":
            path = next(it, None)
            if path is not None:
                files.append(path)
    return files


def _entries(tree, prefix: str = "") -> list[str]:
    """The node names a params file has ``ros__parameters`` for, namespaces joined."""
    found = []
    if isinstance(tree, dict):
        for key, sub in tree.items():
            if key == "ros__parameters":
                found.append(prefix or "/")
            elif isinstance(sub, dict):
                name = str(key)
                found += _entries(sub, f"{prefix}/{name.strip('/')}" if name != "/" else prefix)
    return found


def _matches(pattern: str, fqn: str) -> bool:
    """rcl's node-name match: ``*`` is one name token, ``**`` any number of them."""
    tokens = [t for t in pattern.strip("/").split("/") if t]
    regex = ""
    for t in tokens:
        if t == "**":
            regex += "(/[^/]+)*"
        else:
            regex += "/" + re.escape(t).replace(r"\*", "[^/]+")
    return re.fullmatch(regex or "/", fqn) is not None


def params_file_warnings(node: Node, args: Sequence[str]) -> list[str]:
    """A line for each params file on the command line that has no entry for
    ``node`` (a misspelt node name: rclpy then ignores the whole file)."""
    import yaml

    fqn = node.get_fully_qualified_name()
    lines = []
    for path in params_files(args):
        try:
            entries = _entries(yaml.safe_load(Path(path).read_text()))
        except (OSError, yaml.YAMLError):
            continue  # rcl itself refuses a file it cannot read, with its own message
        if entries and not any(_matches(e, fqn) for e in entries):
            near = difflib.get_close_matches(fqn, entries, n=1)
            hint = f" ({near[0]} is close: misspelt?)" if near else ""
            lines.append(
                f"params file {path} has nothing for node {fqn}: it names only "
                f"{', '.join(entries)}{hint}; its values are not used"
            )
    return lines
