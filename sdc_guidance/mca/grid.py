"""Rectangular state-space grids for the Markov chain approximation.

A grid is a tuple of :class:`Axis`; every axis has its own spacing ``h_i`` and its own kind of
boundary on each side.  Cells are numbered in C order over ``Grid.shape``.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Sequence

import numpy as np


class Boundary(str, Enum):
    """Boundary condition on one side of an axis (dissertation §3.3.3)."""

    REFLECTIVE = 'reflective'  # V on the boundary equals V of the inward neighbour
    ABSORBING = 'absorbing'    # V on the boundary is the terminal value h(x)
    PERIODIC = 'periodic'      # the axis wraps around (angles)


@dataclass(frozen=True)
class Axis:
    """One grid axis.

    Parameters
    ----------
    name : str
        State variable name in the dissertation's words (``'r'``, ``'phi'``, ``'tau'``, ...).
    lower, upper : float
        Domain bounds.  For a periodic axis ``upper`` is identified with ``lower`` and is not a
        grid point; otherwise both bounds are grid points.
    n : int
        Number of grid points.
    lower_boundary, upper_boundary : Boundary
        Boundary kinds; a periodic axis must be periodic on both sides.
    unit : str
        SI unit of the variable, for files and plots.
    """

    name: str
    lower: float
    upper: float
    n: int
    lower_boundary: Boundary = Boundary.REFLECTIVE
    upper_boundary: Boundary = Boundary.REFLECTIVE
    unit: str = ''

    def __post_init__(self) -> None:
        object.__setattr__(self, 'lower_boundary', Boundary(self.lower_boundary))
        object.__setattr__(self, 'upper_boundary', Boundary(self.upper_boundary))
        if not (np.isfinite(self.lower) and np.isfinite(self.upper) and self.upper > self.lower):
            raise ValueError(f'axis {self.name!r}: need finite lower < upper, '
                             f'got [{self.lower}, {self.upper}]')
        if int(self.n) != self.n or self.n < 3:
            raise ValueError(f'axis {self.name!r}: need at least 3 grid points, got {self.n}')
        if (self.lower_boundary is Boundary.PERIODIC) != (self.upper_boundary is Boundary.PERIODIC):
            raise ValueError(f'axis {self.name!r}: periodic must apply to both sides')

    @property
    def periodic(self) -> bool:
        return self.lower_boundary is Boundary.PERIODIC

    @property
    def spacing(self) -> float:
        """Grid step h of this axis."""
        intervals = self.n if self.periodic else self.n - 1
        return (self.upper - self.lower) / intervals

    @property
    def points(self) -> np.ndarray:
        """Grid coordinates, shape (n,)."""
        return self.lower + self.spacing * np.arange(self.n)

    @classmethod
    def periodic_angle(cls, name: str, n: int, lower: float = -np.pi) -> 'Axis':
        """Angle axis covering one turn, starting at ``lower``, in radians."""
        return cls(name, lower, lower + 2.0 * np.pi, n, Boundary.PERIODIC, Boundary.PERIODIC,
                   'rad')

    def coarsened(self) -> 'Axis':
        """The same axis with (about) half the points, for coarse-to-fine solves."""
        n = self.n // 2 if self.periodic else (self.n - 1) // 2 + 1
        return Axis(self.name, self.lower, self.upper, max(n, 3), self.lower_boundary,
                    self.upper_boundary, self.unit)

    def to_dict(self) -> dict:
        return {'name': self.name, 'lower': float(self.lower), 'upper': float(self.upper),
                'n': int(self.n), 'lower_boundary': self.lower_boundary.value,
                'upper_boundary': self.upper_boundary.value, 'unit': self.unit}

    @classmethod
    def from_dict(cls, data: dict) -> 'Axis':
        return cls(str(data['name']), float(data['lower']), float(data['upper']), int(data['n']),
                   Boundary(data['lower_boundary']), Boundary(data['upper_boundary']),
                   str(data.get('unit', '')))


@dataclass(frozen=True)
class Grid:
    """Tensor-product grid over several axes."""

    axes: tuple[Axis, ...]

    def __init__(self, axes: Sequence[Axis]):
        object.__setattr__(self, 'axes', tuple(axes))
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise ValueError(f'axis names must be unique, got {names}')

    @property
    def ndim(self) -> int:
        return len(self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(a.n for a in self.axes)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def spacing(self) -> np.ndarray:
        """Steps h_i, shape (ndim,)."""
        return np.array([a.spacing for a in self.axes])

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    def states(self) -> np.ndarray:
        """Coordinates of every cell, shape (ndim, size), C order."""
        mesh = np.meshgrid(*[a.points for a in self.axes], indexing='ij')
        return np.stack([m.ravel() for m in mesh])

    def boundary_masks(self) -> tuple[np.ndarray, np.ndarray]:
        """Cells on a reflective and on an absorbing boundary, each a bool array (size,).

        A cell on both kinds (a corner) counts as absorbing: its value is prescribed.
        """
        reflective = np.zeros(self.shape, dtype=bool)
        absorbing = np.zeros(self.shape, dtype=bool)
        for i, axis in enumerate(self.axes):
            for side, kind in ((0, axis.lower_boundary), (axis.n - 1, axis.upper_boundary)):
                index = [slice(None)] * self.ndim
                index[i] = side
                if kind is Boundary.REFLECTIVE:
                    reflective[tuple(index)] = True
                elif kind is Boundary.ABSORBING:
                    absorbing[tuple(index)] = True
        reflective &= ~absorbing
        return reflective.ravel(), absorbing.ravel()

    def neighbours(self) -> np.ndarray:
        """Flat index of each cell's neighbours, shape (size, 2 * ndim).

        Column ``2 i`` is the neighbour at ``+h_i`` and ``2 i + 1`` at ``-h_i``.  Periodic axes
        wrap;
        on other axes the index is clipped to the grid (those entries are only used from
        boundary cells, which the solver never updates).
        """
        multi = np.indices(self.shape).reshape(self.ndim, -1)
        columns = []
        for i, axis in enumerate(self.axes):
            for step in (1, -1):
                shifted = multi.copy()
                if axis.periodic:
                    shifted[i] = (shifted[i] + step) % axis.n
                else:
                    shifted[i] = np.clip(shifted[i] + step, 0, axis.n - 1)
                columns.append(np.ravel_multi_index(shifted, self.shape))
        return np.stack(columns, axis=1)

    def reflection_targets(self) -> np.ndarray:
        """For every cell, the flat index whose value it takes: itself, or for a reflective
        boundary cell its inward neighbour along each reflective axis (dissertation §3.3.3)."""
        multi = np.indices(self.shape).reshape(self.ndim, -1)
        for i, axis in enumerate(self.axes):
            if axis.lower_boundary is Boundary.REFLECTIVE:
                multi[i] = np.where(multi[i] == 0, 1, multi[i])
            if axis.upper_boundary is Boundary.REFLECTIVE:
                multi[i] = np.where(multi[i] == axis.n - 1, axis.n - 2, multi[i])
        return np.ravel_multi_index(multi, self.shape)

    def coarsened(self) -> 'Grid':
        """Grid with every axis coarsened by a factor of about two."""
        return Grid([a.coarsened() for a in self.axes])

    def to_list(self) -> list[dict]:
        return [a.to_dict() for a in self.axes]

    @classmethod
    def from_list(cls, data: Sequence[dict]) -> 'Grid':
        return cls([Axis.from_dict(d) for d in data])
