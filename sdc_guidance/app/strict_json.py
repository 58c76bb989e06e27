"""JSON the package writes (summary.json, metrics.json, rerun.json, printed results): strict JSON.

``json.dumps`` writes ``NaN`` and ``Infinity`` by default, which no JSON parser outside Python
accepts (``jq``, JavaScript, most dashboards).  Every JSON output of the package goes through
:func:`dumps` / :func:`dump`: a value that is not a finite number becomes ``null`` ("no value"),
NumPy scalars and arrays become plain numbers and lists, and ``allow_nan=False`` makes any
non-finite number that slips through an error instead of invalid output.

This module never imports rclpy.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import json

__all__ = ['dump', 'dumps', 'strict']


def strict(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None``, ready for strict JSON.

    Parameters
    ----------
    value : object
        Nested dicts, lists, tuples, numbers (Python or NumPy), strings, ``None``, NumPy
        arrays, paths.

    Returns
    -------
    object
        The same structure of plain Python values: NaN and +-inf are ``None``, NumPy
        scalars are ``int``/``float``/``bool``, arrays and tuples are lists, paths are
        strings.
    """
    if isinstance(value, dict):
        return {str(k): strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict(v) for v in value]
    if isinstance(value, (str, bool)) or value is None:
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    # NumPy without importing it: arrays have tolist(), scalars item()
    if hasattr(value, 'tolist'):
        return strict(value.tolist())
    if hasattr(value, 'item'):
        return strict(value.item())
    raise TypeError(f'{type(value).__name__} is not JSON serialisable: {value!r}')


def dumps(value: Any, indent: int | None = 2) -> str:
    """Strict JSON text of ``value`` (see :func:`strict`).

    See Also
    --------
    dump : the same, into a file.
    """
    return json.dumps(strict(value), indent=indent, allow_nan=False)


def dump(value: Any, path: str | os.PathLike[str], indent: int | None = 2) -> Path:
    """Write ``value`` as strict JSON to ``path``; returns the path.

    See Also
    --------
    dumps : the text.
    """
    path = Path(path)
    path.write_text(dumps(value, indent) + '\n')
    return path
