"""Upwind transition probabilities and interpolation intervals (dissertation eq. 3.19).

For diagonal noise on a grid with steps h_i the chain moves from x to x +- h_i e_i with

    p(x +- h_i e_i | x, u) = (f_i^+- / h_i + g_i^2 / (2 h_i^2)) / Q,
    Q = sum_i (|f_i| / h_i + g_i^2 / h_i^2),     dt = 1 / Q,

so that E[dxi] = f dt and Cov[dxi] = g g^T dt + O(h dt) (local consistency).  The discount over
one step is exp(-beta dt).  Where Q < 1 / max_interval the chain takes a self-transition with the
remaining probability and dt = max_interval, which keeps the moments consistent.

All arrays are computed for every control at once; nothing loops over cells.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdc_guidance.mca.grid import Grid
from sdc_guidance.mca.problem import ControlledDiffusion


@dataclass(frozen=True)
class MarkovChain:
    """Locally consistent Markov chain of a :class:`ControlledDiffusion`.

    Values live in an *extended vector* ``W = [V on active cells, V on absorbing cells]``.
    Reflective boundary cells are not unknowns: they take the value of their inward neighbour.

    Attributes
    ----------
    grid : Grid
    controls : ndarray (n_controls,)
    active : ndarray of int (n_active,)
        Flat grid index of every cell whose value is solved for.
    absorbing : ndarray of int (n_absorbing,)
        Flat grid index of every absorbing cell.
    absorbing_value : ndarray (n_absorbing,)
        Prescribed V on the absorbing cells.
    targets : ndarray of int (n_active, 2 ndim + 1)
        Index into the extended vector reached by each move (+h_0, -h_0, +h_1, ..., stay).
    offsets : ndarray (2 ndim + 1, ndim)
        State displacement of each move before reflection, for consistency checks.
    probability : ndarray (n_controls, n_active, 2 ndim + 1)
    interval : ndarray (n_controls, n_active)
        Interpolation interval dt^h(x, u) in s.
    discount_factor : ndarray (n_controls, n_active)
        exp(-beta dt^h).
    step_cost : ndarray (n_controls, n_active)
        k(x, u) dt^h(x, u).
    value_source : ndarray of int (size,)
        For every grid cell, the extended-vector index holding its value.
    """

    grid: Grid
    controls: np.ndarray
    active: np.ndarray
    absorbing: np.ndarray
    absorbing_value: np.ndarray
    targets: np.ndarray
    offsets: np.ndarray
    probability: np.ndarray
    interval: np.ndarray
    discount_factor: np.ndarray
    step_cost: np.ndarray
    value_source: np.ndarray

    @property
    def n_active(self) -> int:
        return int(self.active.size)

    def extend(self, active_value: np.ndarray) -> np.ndarray:
        """Extended vector from the values on active cells."""
        return np.concatenate([active_value, self.absorbing_value])

    def full_value(self, active_value: np.ndarray) -> np.ndarray:
        """Value on every grid cell, shape ``grid.shape``."""
        return self.extend(active_value)[self.value_source].reshape(self.grid.shape)

    def full_field(self, active_field: np.ndarray, fill: float = np.nan) -> np.ndarray:
        """Spread a per-active-cell quantity (e.g. the control) over the whole grid.

        Reflective boundary cells copy their inward neighbour; absorbing cells get ``fill``.
        """
        extended = np.concatenate([np.asarray(active_field, dtype=float),
                                   np.full(self.absorbing.size, fill)])
        return extended[self.value_source].reshape(self.grid.shape)

    def q_values(self, extended_value: np.ndarray) -> np.ndarray:
        """Right-hand side of the Bellman equation for every control, (n_controls, n_active)."""
        expected = np.einsum('uam,am->ua', self.probability, extended_value[self.targets])
        return self.discount_factor * expected + self.step_cost


def build_chain(problem: ControlledDiffusion) -> MarkovChain:
    """Upwind Markov chain approximation of ``problem`` (dissertation eq. 3.19)."""
    grid = problem.grid
    states = grid.states()
    reflective, absorbing = grid.boundary_masks()
    if problem.absorbing is not None:
        absorbing = absorbing | np.asarray(problem.absorbing(states), dtype=bool)
        reflective &= ~absorbing
    active_mask = ~(reflective | absorbing)
    active = np.flatnonzero(active_mask)
    absorbing_idx = np.flatnonzero(absorbing)
    if active.size == 0:
        raise ValueError('the grid has no interior cells to solve for')

    extended_index = np.full(grid.size, -1, dtype=np.int64)
    extended_index[active] = np.arange(active.size)
    extended_index[absorbing_idx] = active.size + np.arange(absorbing_idx.size)
    value_source = extended_index[grid.reflection_targets()]
    value_source = np.where(extended_index >= 0, extended_index, value_source)
    if np.any(value_source < 0):
        raise ValueError('a reflective boundary cell has no interior or absorbing inward neighbour')

    neighbours = grid.neighbours()[active]
    stay = np.arange(active.size)[:, None]
    targets = np.concatenate([value_source[neighbours], stay], axis=1)

    if absorbing_idx.size and problem.terminal_value is not None:
        absorbing_value = np.asarray(problem.terminal_value(states[:, absorbing_idx]), dtype=float)
        absorbing_value = np.broadcast_to(absorbing_value, absorbing_idx.shape).copy()
    else:
        absorbing_value = np.zeros(absorbing_idx.size)

    x = states[:, active]
    u = problem.controls[:, None]
    probability, interval = upwind_probabilities(
        problem.drift(x, u), problem.diffusion(x, u), grid.spacing, problem.max_interval)
    cost = np.broadcast_to(problem.running_cost(x, u), interval.shape)
    if not (np.all(np.isfinite(probability)) and np.all(np.isfinite(cost))):
        raise ValueError(f'{problem.name}: drift, diffusion or cost is not finite on the grid')

    h = grid.spacing
    offsets = np.zeros((2 * grid.ndim + 1, grid.ndim))
    for i in range(grid.ndim):
        offsets[2 * i, i] = h[i]
        offsets[2 * i + 1, i] = -h[i]

    return MarkovChain(
        grid=grid, controls=problem.controls, active=active, absorbing=absorbing_idx,
        absorbing_value=absorbing_value, targets=targets, offsets=offsets,
        probability=probability, interval=interval,
        discount_factor=np.exp(-problem.discount * interval), step_cost=cost * interval,
        value_source=value_source)


def upwind_probabilities(drift: np.ndarray, diffusion: np.ndarray, spacing: np.ndarray,
                         max_interval: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """Transition probabilities and interpolation interval of the upwind chain.

    Parameters
    ----------
    drift : ndarray (ndim, n_controls, n_cells)
        f(x, u).
    diffusion : ndarray (ndim, n_controls or 1, n_cells)
        Diagonal of g g^T.
    spacing : ndarray (ndim,)
        Grid steps h_i.
    max_interval : float
        Cap on dt; the missing probability mass becomes a self-transition.

    Returns
    -------
    probability : ndarray (n_controls, n_cells, 2 ndim + 1)
        Moves ordered +h_0, -h_0, +h_1, -h_1, ..., stay.
    interval : ndarray (n_controls, n_cells)
        dt^h in the time unit of the drift.
    """
    drift = np.asarray(drift, dtype=float)
    diffusion = np.broadcast_to(np.asarray(diffusion, dtype=float), drift.shape)
    h = np.asarray(spacing, dtype=float).reshape(-1, 1, 1)
    if np.any(diffusion < 0):
        raise ValueError('diffusion (diagonal of g g^T) must be >= 0')
    up = np.maximum(drift, 0.0) / h + diffusion / (2.0 * h ** 2)
    down = np.maximum(-drift, 0.0) / h + diffusion / (2.0 * h ** 2)
    rate = (up + down).sum(axis=0)
    interval = 1.0 / np.maximum(rate, 1.0 / max_interval)
    moves = np.empty((drift.shape[0] * 2 + 1,) + rate.shape)
    moves[0:-1:2] = up * interval
    moves[1:-1:2] = down * interval
    moves[-1] = 1.0 - rate * interval
    return np.moveaxis(moves, 0, -1), interval


def local_moments(chain: MarkovChain) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of one chain step before reflection, per control and active cell.

    Returns
    -------
    mean : ndarray (n_controls, n_active, ndim)
    covariance : ndarray (n_controls, n_active, ndim, ndim)
    """
    mean = np.einsum('uam,md->uad', chain.probability, chain.offsets)
    second = np.einsum('uam,md,me->uade', chain.probability, chain.offsets, chain.offsets)
    return mean, second - mean[..., :, None] * mean[..., None, :]
