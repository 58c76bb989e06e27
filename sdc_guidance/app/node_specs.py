"""The parameters a node declares, as a run's summary reports them: defaults and units.

Read from the node modules' own ``PARAMETERS`` specs, so ``summary.json``'s ``parameters``
and ``units`` blocks say what the node itself declares.
"""
from __future__ import annotations

import enum
import importlib
from typing import Any, Mapping

__all__ = ['effective_parameters', 'parameter_units']


def _node_specs(node: str) -> tuple:
    """The declared parameters (``Spec``) of the node module ``node``, the lifecycle ones
    included (imports the node module, hence rclpy)."""
    from sdc_guidance.nodes.managed import AUTOSTART, ManagedNode

    module = importlib.import_module(f'sdc_guidance.nodes.{node}')
    specs = tuple(getattr(module, 'PARAMETERS', ()))
    if any(isinstance(v, type) and issubclass(v, ManagedNode) and v is not ManagedNode
           for v in vars(module).values()):
        specs += (AUTOSTART,)      # ManagedNode declares it besides the node's own
    return specs


def parameter_units(node: str) -> dict[str, str]:
    """Units of the node's parameters (:attr:`~sdc_guidance.parameter_spec.Spec.unit`);
    parameters without one (names, flags, counts) are absent."""
    return {spec.name: spec.unit for spec in _node_specs(node) if spec.unit is not None}


def effective_parameters(node: str, given: Mapping[str, Any]) -> dict[str, Any]:
    """What a node runs with: its declared defaults, overridden by what its parameter file
    gave (``use_sim_time`` and any name the node does not declare stay as given)."""
    return {**{spec.name: _plain(spec.default) for spec in _node_specs(node)}, **given}


def _plain(default: Any) -> Any:
    """A declared default as JSON: a parameter declared by its type alone (an empty list
    whose element type rclpy must be told, ``Parameter.Type.STRING_ARRAY``) is ``[]``."""
    if isinstance(default, enum.Enum):
        return [] if default.name.endswith('ARRAY') else None
    return default

