"""Parameter descriptors shared by the nodes: the ranges and units ``ros2 param`` shows."""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor


def _described(description: str, unit: str) -> str:
    return f'{description} [{unit}]' if unit else description


def float_range(description: str, lo: float, hi: float, read_only: bool = True,
                unit: str = '') -> ParameterDescriptor:
    """Describe a floating-point parameter bounded to [lo, hi] (any step)."""
    return ParameterDescriptor(description=_described(description, unit), read_only=read_only,
                               floating_point_range=[FloatingPointRange(
                                   from_value=float(lo), to_value=float(hi), step=0.0)])


def int_range(description: str, lo: int, hi: int, unit: str = '') -> ParameterDescriptor:
    """Describe a read-only integer parameter bounded to [lo, hi]."""
    return ParameterDescriptor(description=_described(description, unit), read_only=True,
                               integer_range=[IntegerRange(from_value=lo, to_value=hi, step=1)])


def text(description: str) -> ParameterDescriptor:
    """Describe a read-only parameter without a range (strings, booleans, NaN defaults)."""
    return ParameterDescriptor(description=description, read_only=True)
