"""Declare a node's parameters from a :class:`~theodolite_common.schema.Schema` and
guard every change with the same schema plus a whole-set check.

A change (one parameter or an atomic set) is accepted only if the merged set builds;
otherwise it is refused with the reason, and the old values stay. The built object is
handed to ``on_accept`` so that a node can swap it in at its next tick as one unit.
"""

from __future__ import annotations

from collections.abc import Callable

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node

from .schema import ParameterError, ParamSpec, Schema

_RANGE_LIMIT = 1e300  # FloatingPointRange needs finite bounds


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
        # converted by the schema, so the type is not enforced by rclpy.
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
        for spec in schema:
            node.declare_parameter(spec.name, spec.default, descriptor(spec))
        overrides = {s.name: node.get_parameter(s.name).value for s in schema}
        # values from --ros-args -p or a params file must pass the same checks;
        # a node that cannot start with them fails at once, saying why.
        self.values = schema.merged(schema.defaults(), overrides)
        self.built = build(self.values)
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params) -> SetParametersResult:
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
