"""Declare a node's parameters from its config dataclass: described, ranged, read once."""

from __future__ import annotations

from dataclasses import fields, MISSING
from typing import Any, TypeVar

from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.node import Node

from greenhouse_ros.errors import ConfigError

Config = TypeVar('Config')


def declare_config(node: Node, cls: type[Config]) -> Config:
    """Declare one read-only parameter per field of `cls` and build `cls` from their values."""
    values: dict[str, Any] = {}
    for f in fields(cls):  # type: ignore[arg-type]
        default = f.default if f.default is not MISSING else f.default_factory()  # type: ignore
        descriptor = ParameterDescriptor(description=f.metadata.get('description', ''),
                                         read_only=True)
        bounds = f.metadata.get('range')
        if isinstance(default, float):
            # `-p days:=7` arrives as an integer: accept it, the dataclass checks the range.
            descriptor.dynamic_typing = True
            if bounds is not None:
                descriptor.additional_constraints = f'in [{bounds[0]}, {bounds[1]}]'
        elif isinstance(default, int) and not isinstance(default, bool) and bounds is not None:
            descriptor.integer_range = [IntegerRange(
                from_value=int(bounds[0]), to_value=int(bounds[1]), step=1)]
        value = node.declare_parameter(f.name, default, descriptor).value
        if isinstance(default, float):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f'{f.name}={value!r}: expected a number')
            value = float(value)
        values[f.name] = list(value) if isinstance(default, list) else value
    return cls(**values)
