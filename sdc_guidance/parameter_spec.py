"""A node parameter's specification and the checks of its values, without ROS.

The nodes declare their parameters from :class:`Spec` tuples (``PARAMETERS`` in each module of
``sdc_guidance/nodes/``; :mod:`sdc_guidance.nodes.parameters` turns a spec into a ROS
descriptor).  The same specs check values before any node starts
(:mod:`sdc_guidance.app.overrides`), so a bad ``--set`` is refused by the rules the node itself
applies.

See Also
--------
sdc_guidance.nodes.parameters.declare : declares specs on a node.
sdc_guidance.app.overrides.check_overrides : checks ``--set`` values against them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional, Sequence

from sdc_guidance.errors import ParameterError

__all__ = ['UNITS', 'Spec', 'as_declared', 'check_start_value', 'ros_type']

#: The units a parameter may declare (:attr:`Spec.unit`), as summary.json's ``units`` block
#: writes them: SI (REP 103), ``sqrt(s)`` for the diffusions' square-root time.
UNITS = frozenset({'m', 'm^2', 's', 'rad', 'm/s', 'rad/s', '1/s', '1/s^2', 'm/sqrt(s)',
                   'rad/sqrt(s)'})


@dataclass(frozen=True)
class Spec:
    """One parameter: name, default, description and the values it admits.

    ``low``/``high`` bound numbers (inclusive unless ``low_open``); ``choices`` lists the admitted
    strings.  Integers and floats get ROS ranges in their descriptor so tools can show them.
    ``read_only`` parameters are fixed at start-up: rclpy refuses to set them at run time.
    ``default`` may also be a ROS parameter type (``Parameter.Type.STRING_ARRAY``) for an array
    that is empty by default.  ``unit`` is the unit of a physical quantity, one of
    :data:`UNITS` (``None`` for names, flags, counts and plain ratios); run summaries list it
    beside the value.  The description says it too, for readers of ``ros2 param describe``.
    """

    name: str
    default: Any
    description: str
    low: Optional[float] = None
    high: Optional[float] = None
    low_open: bool = False
    choices: Optional[Sequence[str]] = None
    read_only: bool = False
    unit: Optional[str] = None

    def __post_init__(self) -> None:
        if self.unit is not None and self.unit not in UNITS:
            raise ValueError(f"parameter '{self.name}': unit {self.unit!r} is not one of "
                             f'{sorted(UNITS)}')

    def check(self, value: Any) -> Any:
        """``value`` if this parameter admits it (choices, finite number, range), else
        :class:`~sdc_guidance.errors.ParameterError` naming the parameter."""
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


def as_declared(spec: Spec, value: Any) -> Any:
    """``value`` as the node holds it: an int given for a float parameter becomes a float."""
    if isinstance(spec.default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def ros_type(spec: Spec) -> str:
    """The ROS parameter type the node declares ``spec`` with, by its default: ``'bool'``,
    ``'integer'``, ``'double'``, ``'string'`` or ``'<one of these>_array'``."""
    default = spec.default
    name = getattr(default, 'name', None)      # a Parameter.Type member, without rclpy here
    if isinstance(name, str) and name.endswith('_ARRAY'):
        return name.lower()
    if isinstance(default, (list, tuple)):
        return _scalar_type(default[0]) + '_array' if default else 'string_array'
    return _scalar_type(default)


def _scalar_type(value: Any) -> str:
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    raise TypeError(f'no ROS parameter type for {value!r}')


_PYTHON_TYPES = {'bool': bool, 'integer': int, 'double': float, 'string': str}
_TYPE_WORDS = {'bool': 'true or false', 'integer': 'an integer', 'double': 'a finite number',
               'string': 'a string'}


def _scalar_value(spec: Spec, kind: str, value: Any) -> Any:
    """``value`` converted to ``kind`` as rcl would accept it (an int for a double), else
    :class:`ParameterError`."""
    if kind == 'double' and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if kind == 'integer' and isinstance(value, bool):
        pass                        # a bool is an int in Python, not in ROS
    elif isinstance(value, _PYTHON_TYPES[kind]):
        return value
    raise ParameterError(f"parameter '{spec.name}' must be {_TYPE_WORDS[kind]}, got {value!r}")


def check_start_value(spec: Spec, value: Any) -> Any:
    """The value a node started with ``value`` for ``spec`` would hold, checked as the node
    checks it.

    ROS types are static: a parameter keeps the type of its default (rclpy refuses a string
    for a double).  Unlike rclpy, an int is accepted for a double (and in a double array) and
    converted.  Read-only parameters are accepted: they are set at start-up.

    Parameters
    ----------
    spec : Spec
        The parameter, from a node's ``PARAMETERS``.
    value : bool, int, float, str or list of them
        As parsed from YAML.

    Returns
    -------
    value
        Converted to the parameter's type (``float`` for an int given for a double).

    Raises
    ------
    ParameterError
        One line naming the parameter: wrong type, out of range, not one of the choices.
    """
    kind = ros_type(spec)
    if kind.endswith('_array'):
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"parameter '{spec.name}' must be a list, got {value!r}")
        element = kind[:-len('_array')]
        try:
            return [_scalar_value(spec, element, v) for v in value]
        except ParameterError:
            raise ParameterError(f"parameter '{spec.name}' must be a list of "
                                 f"{element}s, got {value!r}") from None
    return spec.check(_scalar_value(spec, kind, value))
