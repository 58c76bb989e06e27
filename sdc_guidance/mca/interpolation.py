"""Evaluate a field stored on a :class:`Grid` at arbitrary states (vectorised).

Periodic axes wrap; other axes clamp to the domain, so callers that care about leaving the
domain must check :func:`inside_domain` themselves.
"""
from __future__ import annotations

import itertools

import numpy as np

from sdc_guidance.mca.grid import Grid

METHODS = ('nearest', 'linear')


def _fractional_index(grid: Grid, states: np.ndarray) -> list[np.ndarray]:
    positions = []
    for axis, x in zip(grid.axes, states):
        s = (np.asarray(x, dtype=float) - axis.lower) / axis.spacing
        if axis.periodic:
            s = np.mod(s, axis.n)
        else:
            s = np.clip(s, 0.0, axis.n - 1)
        positions.append(s)
    return positions


def interpolate(grid: Grid, field: np.ndarray, states: np.ndarray,
                method: str = 'linear') -> np.ndarray:
    """Field values at ``states``.

    Parameters
    ----------
    grid : Grid
    field : ndarray, shape ``grid.shape``
    states : array_like, shape (ndim, ...)
        Query points; any trailing shape.
    method : {'nearest', 'linear'}
        Nearest cell, or multilinear interpolation between the 2^ndim surrounding cells.

    Returns
    -------
    ndarray, shape ``states.shape[1:]``
    """
    if method not in METHODS:
        raise ValueError(f'interpolation must be one of {METHODS}, got {method!r}')
    states = np.asarray(states, dtype=float)
    if states.shape[0] != grid.ndim:
        raise ValueError(f'states must have {grid.ndim} rows, got shape {states.shape}')
    positions = _fractional_index(grid, states)
    if method == 'nearest':
        index = []
        for axis, s in zip(grid.axes, positions):
            i = np.rint(s).astype(np.int64)
            index.append(np.mod(i, axis.n) if axis.periodic else np.clip(i, 0, axis.n - 1))
        return field[tuple(index)]

    lower, weight = [], []
    for axis, s in zip(grid.axes, positions):
        i0 = np.floor(s).astype(np.int64)
        if not axis.periodic:
            i0 = np.clip(i0, 0, axis.n - 2)
        lower.append(i0)
        weight.append(s - i0)
    result = np.zeros(states.shape[1:])
    for corner in itertools.product((0, 1), repeat=grid.ndim):
        index, w = [], 1.0
        for axis, i0, t, c in zip(grid.axes, lower, weight, corner):
            i = i0 + c
            index.append(np.mod(i, axis.n) if axis.periodic else i)
            w = w * (t if c else 1.0 - t)
        result = result + w * field[tuple(index)]
    return result


def inside_domain(grid: Grid, states: np.ndarray) -> np.ndarray:
    """True where every non-periodic coordinate lies within its axis bounds."""
    states = np.asarray(states, dtype=float)
    inside = np.ones(states.shape[1:], dtype=bool)
    for axis, x in zip(grid.axes, states):
        if not axis.periodic:
            inside &= (x >= axis.lower) & (x <= axis.upper)
    return inside
