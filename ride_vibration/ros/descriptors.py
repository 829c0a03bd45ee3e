"""Parameter descriptors shared by the nodes: the ranges and units ``ros2 param`` shows."""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from ride_vibration.live.node_parameters import NodeParameter


def _described(description: str, unit: str) -> str:
    return f'{description} [{unit}]' if unit else description


def float_range(description: str, lo: float, hi: float, read_only: bool = True,
                unit: str = '') -> ParameterDescriptor:
    """Describe a floating-point parameter bounded to [lo, hi] (any step)."""
    return ParameterDescriptor(description=_described(description, unit), read_only=read_only,
                               floating_point_range=[FloatingPointRange(
                                   from_value=float(lo), to_value=float(hi), step=0.0)])


def describe(parameter: NodeParameter) -> ParameterDescriptor:
    """Describe a row of the node's table: read-only unless it may change at run time."""
    description = _described(parameter.description, parameter.unit)
    descriptor = ParameterDescriptor(description=description, read_only=not parameter.runtime)
    lo, hi = parameter.minimum, parameter.maximum
    if lo is None:  # strings and booleans
        return descriptor
    if parameter.integer:
        descriptor.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    else:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(lo), to_value=float(hi), step=0.0)]
    return descriptor
