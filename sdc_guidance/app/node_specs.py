"""The parameters the nodes declare, as the application layer reads them.

A node's parameter specs (:class:`~sdc_guidance.parameter_spec.Spec`) are its module's
``PARAMETERS`` in ``sdc_guidance/nodes/``, beside the code that uses them, plus ``autostart``
for a lifecycle node (:func:`sdc_guidance.nodes.managed.declared_parameters`).  Importing a node
module imports rclpy, so the app layer imports none at module level: :func:`declared_specs`
is where it reads them, when first asked (a ``--set`` to check, a run's summary).  Here too is
what a run's ``summary.json`` reports of them: the values a node ran with
(:func:`effective_parameters`) and their units (:func:`parameter_units`).
"""
from __future__ import annotations

import enum
import importlib
from functools import lru_cache
from typing import Any, Mapping, Optional

from sdc_guidance.errors import UsageError
from sdc_guidance.parameter_spec import Spec

__all__ = ['declared_specs', 'effective_parameters', 'parameter_units']


@lru_cache(maxsize=None)
def declared_specs(node: str) -> Optional[tuple[Spec, ...]]:
    """The specs the node of ``sdc_guidance/nodes/<node>.py`` declares its parameters from.

    Imports the node module (and so rclpy) when first asked for it.

    Parameters
    ----------
    node : str
        The node's module and executable name, e.g. ``'tracker'``, ``'formation_agent'``.

    Returns
    -------
    tuple of Spec, or None
        Its ``PARAMETERS``, and ``autostart`` if it is a lifecycle node; None if the module
        declares no ``PARAMETERS``.  rclpy's own ``use_sim_time`` is not among them.

    Raises
    ------
    UsageError
        There is no such node module.
    ModuleNotFoundError
        The node module imports one that is not installed (rclpy, say).
    """
    name = f'sdc_guidance.nodes.{node}'
    try:
        module = importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name is None or not (name + '.').startswith(exc.name + '.'):
            raise               # the node exists; a module it imports is not installed
        raise UsageError(f'no node {node!r} in sdc_guidance') from None
    from sdc_guidance.nodes.managed import declared_parameters

    return declared_parameters(module)


def parameter_units(node: str) -> dict[str, str]:
    """Units of the node's parameters (:attr:`~sdc_guidance.parameter_spec.Spec.unit`);
    parameters without one (names, flags, counts) are absent."""
    return {spec.name: spec.unit for spec in declared_specs(node) or () if spec.unit is not None}


def effective_parameters(node: str, given: Mapping[str, Any]) -> dict[str, Any]:
    """What a node runs with: its declared defaults, overridden by what its parameter file
    gave (``use_sim_time`` and any name the node does not declare stay as given)."""
    return {**{spec.name: _plain(spec.default) for spec in declared_specs(node) or ()},
            **given}


def _plain(default: Any) -> Any:
    """A declared default as JSON: a parameter declared by its type alone (an empty list
    whose element type rclpy must be told, ``Parameter.Type.STRING_ARRAY``) is ``[]``."""
    if isinstance(default, enum.Enum):
        return [] if default.name.endswith('ARRAY') else None
    return default
