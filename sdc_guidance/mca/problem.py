"""Definition of a controlled diffusion for the Markov chain approximation.

A problem is ``dx = f(x, u) dt + g(x) dw`` with diagonal ``g g^T`` on a rectangular :class:`Grid`,
a finite control set, a running cost ``k(x, u)`` and a discount rate ``beta`` (``beta = 0`` with
absorbing boundaries is a first-exit / stochastic-shortest-path problem).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from sdc_guidance.mca.grid import Grid

#: ``drift(states, controls) -> (ndim, n_controls, n_cells)``; ``states`` is (ndim, n_cells) and
#: ``controls`` is (n_controls, 1), so plain broadcasting NumPy expressions work.
DriftFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
#: ``diffusion(states, controls) -> (ndim, n_controls or 1, n_cells)``: diagonal of g g^T.
DiffusionFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
#: ``running_cost(states, controls) -> (n_controls, n_cells)``.
CostFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
#: ``terminal_value(states) -> (n_cells,)``: V on absorbing cells.
TerminalFn = Callable[[np.ndarray], np.ndarray]


@dataclass
class ControlledDiffusion:
    """A controlled diffusion problem on a grid.

    Parameters
    ----------
    grid : Grid
        State-space grid with per-axis boundary kinds.
    controls : ndarray, shape (n_controls,)
        Finite admissible control set.
    drift, diffusion, running_cost : callable
        See the module-level type aliases for shapes.
    discount : float
        Discount rate beta >= 0 in 1/s.
    terminal_value : callable, optional
        Value on absorbing boundary cells (default 0).
    absorbing : callable, optional
        Extra absorbing cells inside the grid: ``absorbing(states) -> bool (n_cells,)``.
    max_interval : float
        Upper bound on the interpolation interval; where the chain would otherwise stand still
        (zero drift and noise) it takes a self-transition of this length instead of an
        infinite one.
    name : str
        Identifier stored in policy tables.
    parameters : dict
        Physical parameters of the problem, stored in policy tables.
    """

    grid: Grid
    controls: np.ndarray
    drift: DriftFn
    diffusion: DiffusionFn
    running_cost: CostFn
    discount: float
    terminal_value: Optional[TerminalFn] = None
    absorbing: Optional[Callable[[np.ndarray], np.ndarray]] = None
    max_interval: float = 1.0
    name: str = 'controlled_diffusion'
    parameters: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.controls = np.asarray(self.controls, dtype=float).ravel()
        if self.controls.size == 0 or not np.all(np.isfinite(self.controls)):
            raise ValueError('controls must be a non-empty finite set')
        if not (np.isfinite(self.discount) and self.discount >= 0.0):
            raise ValueError(f'discount must be finite and >= 0, got {self.discount}')
        if not (self.max_interval > 0.0):
            raise ValueError(f'max_interval must be > 0, got {self.max_interval}')
