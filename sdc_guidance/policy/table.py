"""Policy-table files: an offline-computed feedback law and everything needed to trust it.

A table is one ``.npz`` file (NumPy arrays only, no pickles) holding

* ``control`` and ``value`` on the grid, the grid axis points and the finite control set;
* ``metadata``: JSON with the format version, the problem name and every physical parameter,
  the grid axes (bounds, size, boundary kinds, units), the solver report (method, tolerance,
  residual, iterations, time) and the creation time;
* ``checksum``: SHA-256 over the metadata and every array, checked on load.

Nodes look controls up with :meth:`PolicyTable.control_at` (nearest cell or multilinear, angles
wrapping) after :meth:`PolicyTable.check_parameters` has confirmed the table was computed for
their vehicle.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import secrets
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from sdc_guidance.mca.grid import Grid
from sdc_guidance.mca.interpolation import METHODS, inside_domain, interpolate
from sdc_guidance.errors import PolicyTableError  # noqa: F401 (re-exported)

FORMAT_VERSION = 1
_ARRAYS = ('control', 'value', 'control_set')


@dataclass
class PolicyTable:
    """Feedback law u(x) and cost-to-go V(x) on a grid.

    Attributes
    ----------
    grid : Grid
    control : ndarray, ``grid.shape``
        Control on every cell (turning rate in rad/s for the tracker).
    value : ndarray, ``grid.shape``
        Cost-to-go.
    control_set : ndarray (n_controls,)
        The finite control set the solver minimised over.
    problem : str
        Problem identifier, e.g. ``'tracking'``.
    parameters : dict
        Physical parameters of the problem (SI units).
    solver : dict
        Solver report: method, tolerance, residual, iterations, elapsed_s, converged.
    created : str
        ISO-8601 UTC creation time.
    """

    grid: Grid
    control: np.ndarray
    value: np.ndarray
    control_set: np.ndarray
    problem: str
    parameters: dict
    solver: dict
    created: str = field(default_factory=lambda: _dt.datetime.now(_dt.timezone.utc).isoformat())

    def __post_init__(self) -> None:
        self.control = np.asarray(self.control, dtype=float)
        self.value = np.asarray(self.value, dtype=float)
        self.control_set = np.asarray(self.control_set, dtype=float).ravel()
        for name in ('control', 'value'):
            array = getattr(self, name)
            if array.shape != self.grid.shape:
                raise PolicyTableError(f'{name} has shape {array.shape}, grid is {self.grid.shape}')
        # absorbing cells have no control (NaN); every other cell must be finite
        if not np.all(np.isfinite(self.value)):
            raise PolicyTableError('value contains non-finite entries')
        finite = np.isfinite(self.control)
        if not np.any(finite):
            raise PolicyTableError('control has no finite entries')
        lo, hi = self.control_set.min(), self.control_set.max()
        if np.any(self.control[finite] < lo - 1e-12) or np.any(self.control[finite] > hi + 1e-12):
            raise PolicyTableError('control leaves the range of the control set')

    # ---- metadata ---------------------------------------------------------------------------
    def metadata(self) -> dict:
        return {'format_version': FORMAT_VERSION, 'problem': self.problem,
                'parameters': self.parameters, 'axes': self.grid.to_list(),
                'solver': self.solver, 'created': self.created}

    def checksum(self) -> str:
        return _checksum(self.metadata(), {n: getattr(self, n) for n in _ARRAYS}, self.grid)

    # ---- file I/O ---------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> str:
        """Write the table; returns the path written (``.npz`` appended if missing)."""
        path = os.fspath(path)
        if not path.endswith('.npz'):
            path += '.npz'
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        arrays = {n: getattr(self, n) for n in _ARRAYS}
        arrays.update({f'axis_{a.name}': a.points for a in self.grid.axes})
        # a name of this writer's own: two processes saving the same table at once (the
        # table store, a campaign) never write into one temporary file
        tmp = f'{path}.{os.getpid()}-{secrets.token_hex(4)}.tmp.npz'
        try:
            np.savez_compressed(tmp, metadata=np.array(json.dumps(self.metadata(),
                                                                  sort_keys=True)),
                                checksum=np.array(self.checksum()), **arrays)
            os.replace(tmp, path)  # a reader never sees a half-written table
        finally:
            if os.path.exists(tmp):
                os.remove(tmp)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> 'PolicyTable':
        """Read and validate a table file.

        Raises
        ------
        PolicyTableError
            Missing file, unknown format version, missing arrays, axis or checksum mismatch.
        """
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise PolicyTableError(f'policy table {path!r} does not exist')
        try:
            with np.load(path, allow_pickle=False) as data:
                contents = {k: data[k] for k in data.files}
        except Exception as exc:  # zip or npy errors: report as a bad table, not a crash
            raise PolicyTableError(f'policy table {path!r} is not a readable .npz: {exc}') from exc
        for key in ('metadata', 'checksum') + _ARRAYS:
            if key not in contents:
                raise PolicyTableError(f'policy table {path!r} lacks {key!r}')
        try:
            meta = json.loads(str(contents['metadata']))
        except json.JSONDecodeError as exc:
            raise PolicyTableError(f'policy table {path!r}: metadata is not JSON') from exc
        version = meta.get('format_version')
        if version != FORMAT_VERSION:
            raise PolicyTableError(f'policy table {path!r} has format version {version!r}; '
                                   f'this build reads version {FORMAT_VERSION}')
        try:
            grid = Grid.from_list(meta['axes'])
            table = cls(grid=grid, control=contents['control'], value=contents['value'],
                        control_set=contents['control_set'], problem=meta['problem'],
                        parameters=meta['parameters'], solver=meta['solver'],
                        created=meta['created'])
        except (KeyError, TypeError, ValueError) as exc:
            raise PolicyTableError(f'policy table {path!r} is malformed: {exc}') from exc
        for axis in grid.axes:
            stored = contents.get(f'axis_{axis.name}')
            if stored is None or stored.shape != axis.points.shape or \
                    not np.allclose(stored, axis.points, rtol=0, atol=1e-9 * axis.spacing):
                raise PolicyTableError(f'policy table {path!r}: axis {axis.name!r} points do not '
                                       'match its metadata')
        if str(contents['checksum']) != table.checksum():
            raise PolicyTableError(f'policy table {path!r}: checksum mismatch (file corrupted '
                                   'or edited)')
        return table

    # ---- use ----------------------------------------------------------------------------------
    def check_parameters(self, expected: Mapping[str, float], rtol: float = 1e-6) -> None:
        """Refuse a table computed for other physical parameters.

        Parameters
        ----------
        expected : mapping
            Parameter name (as stored in the table) to the user's value.

        Raises
        ------
        PolicyTableError
            Naming the first parameter that is missing from the table or differs.
        """
        for name, want in expected.items():
            if name not in self.parameters:
                raise PolicyTableError(f'policy table has no parameter {name!r} to check')
            have = float(self.parameters[name])
            if not np.isclose(have, float(want), rtol=rtol, atol=0.0):
                raise PolicyTableError(f'policy table was computed for {name} = {have:g}, '
                                       f'but this node is configured with {name} = {want:g}')

    def control_at(self, states: np.ndarray, method: str = 'linear') -> np.ndarray:
        """Control at arbitrary states, shape ``states.shape[1:]``.

        Parameters
        ----------
        states : array_like (ndim, ...)
            Query states in the table's axis order and units.
        method : {'nearest', 'linear'}
            Nearest cell (the dissertation's piecewise-constant law) or multilinear interpolation.
            Periodic axes wrap; others clamp, see :meth:`inside`.
        """
        return interpolate(self.grid, self.control, states, method)

    def value_at(self, states: np.ndarray, method: str = 'linear') -> np.ndarray:
        """Cost-to-go at arbitrary states (same conventions as :meth:`control_at`)."""
        return interpolate(self.grid, self.value, states, method)

    def inside(self, states: np.ndarray) -> np.ndarray:
        """True where the states lie inside the table's domain."""
        return inside_domain(self.grid, states)


def _checksum(metadata: dict, arrays: Mapping[str, np.ndarray], grid: Grid) -> str:
    digest = hashlib.sha256(json.dumps(metadata, sort_keys=True).encode())
    for name in _ARRAYS:
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(arrays[name], dtype='<f8').tobytes())
    for axis in grid.axes:
        digest.update(np.ascontiguousarray(axis.points, dtype='<f8').tobytes())
    return digest.hexdigest()


__all__ = ['FORMAT_VERSION', 'METHODS', 'PolicyTable', 'PolicyTableError']
