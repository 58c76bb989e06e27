"""Message classes by type name (``pkg/msg/Type``), for nodes that handle any type.

The recorder subscribes and replay publishes topics whose types are known only as names (from
the graph, or from a bag): the class is imported from the package's Python bindings.
"""
from __future__ import annotations

import importlib
from typing import Any

from sdc_guidance.bag.message_definitions import normalize_type_name

__all__ = ['message_class']


def message_class(type_name: str) -> Any:
    """Import the Python class of ``pkg/msg/Type``.

    Raises
    ------
    ImportError
        If the package's Python bindings are not installed.
    """
    package, namespace, name = normalize_type_name(type_name)
    module = importlib.import_module(f'{package}.{namespace}')
    try:
        return getattr(module, name)
    except AttributeError as err:
        raise ImportError(f'{package}.{namespace} has no message {name!r}') from err
