"""Declaring and validating ROS parameters: a bad value stops start-up naming the parameter."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable, Optional, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node


class ParameterError(ValueError):
    """A node parameter has an invalid value."""


@dataclass(frozen=True)
class Spec:
    """One parameter: name, default, description and the values it admits.

    ``low``/``high`` bound numbers (inclusive unless ``low_open``); ``choices`` lists the admitted
    strings.  Integers and floats get ROS ranges in their descriptor so tools can show them.
    """

    name: str
    default: Any
    description: str
    low: Optional[float] = None
    high: Optional[float] = None
    low_open: bool = False
    choices: Optional[Sequence[str]] = None
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        text = self.description
        if self.choices:
            text += f" (one of: {', '.join(self.choices)})"
        d = ParameterDescriptor(description=text)
        big = 1e300
        if isinstance(self.default, bool) or self.low is None and self.high is None:
            return d
        if isinstance(self.default, int):
            d.integer_range = [IntegerRange(from_value=int(self.low if self.low is not None else -2**62),
                                            to_value=int(self.high if self.high is not None else 2**62),
                                            step=0)]
        elif isinstance(self.default, float):
            d.floating_point_range = [FloatingPointRange(
                from_value=float(self.low if self.low is not None else -big),
                to_value=float(self.high if self.high is not None else big), step=0.0)]
        return d

    def check(self, value: Any) -> Any:
        if self.choices is not None and value not in self.choices:
            raise ParameterError(f"parameter '{self.name}' must be one of {list(self.choices)}, "
                                 f'got {value!r}')
        if isinstance(self.default, (int, float)) and not isinstance(self.default, bool):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value):
                raise ParameterError(f"parameter '{self.name}' must be a finite number, "
                                     f'got {value!r}')
            if self.low is not None and (value <= self.low if self.low_open else value < self.low):
                op = '>' if self.low_open else '>='
                raise ParameterError(f"parameter '{self.name}' must be {op} {self.low}, "
                                     f'got {value!r}')
            if self.high is not None and value > self.high:
                raise ParameterError(f"parameter '{self.name}' must be <= {self.high}, "
                                     f'got {value!r}')
        return value


def declare(node: Node, specs: Iterable[Spec]) -> dict[str, Any]:
    """Declare every parameter on ``node`` and return the validated values.

    Raises
    ------
    ParameterError
        Naming the first invalid parameter (wrong type, out of range, unknown choice).
    """
    values = {}
    for spec in specs:
        try:
            param = node.declare_parameter(spec.name, spec.default, spec.descriptor())
        except Exception as exc:  # rclpy raises several types: wrong type, out of range
            raise ParameterError(f"parameter '{spec.name}': {exc}") from exc
        value = param.value
        if isinstance(spec.default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        values[spec.name] = spec.check(value)
    return values
