"""Self-trigger rule for a computed policy table (dissertation §3.4, eq. 3.21, Fig. 3.3). ROS-free.

After a sample x̄ the loop holds ū (the command computed from x̄).  §3.4 builds a directed
graph on the grid of the table and closes the loop again after the length of the shortest
path from the cell of x̄ to an added node †:

* every grid cell is a node; a cell x_i has an edge to each adjacent cell, of length
  Δt(x_i, ū), the time the Markov chain spends in x_i under the held control;
* a cell x_i gets a zero-length edge to † where the held control no longer makes the
  (discounted) value decrease in expectation, eq. (3.21)::

      (f(x_i, ū) - f(x_i, u(x_i)))ᵀ ∇V(x_i)  >=  k(x_i, u(x_i))  [+ tolerance]

  and, in a stochastic shortest-path problem (absorbing target set), every terminal cell does;
* Dijkstra from the cell of x̄ gives the time until the loop must next be closed.

Design choices (the seed leaves the rule "for future work"), each documented in the README:

* **Edge lengths.**  §3.4 prints an interval Δt̃ built from the value process and "h"; for a
  grid with axes in different units (m and rad) that expression has no defined units.  Its
  footnote 5 names the time the chain spends in x_i, Δt^h(x_i, ū) = 1 / Σ_i(|f_i|/h_i +
  g_i²/h_i²) (eq. 3.19), and that is used: the upwind chain of
  :mod:`sdc_guidance.mca.transitions` under the held control ū (any real ū, not only the
  table's control set, so linear interpolation works).
* **Adjacency.**  An edge x_i -> x_j exists where the chain can make that move, p(x_j | x_i, ū)
  > 0; with noise on every axis (the tracker) that is every adjacent cell.  Moves into a
  reflective boundary cell land on its inward neighbour, as in the chain.
* **∇V** by central differences of the table's V (periodic axes wrap).
* **Positivity.**  The cell of x̄ never links to †: there the control was just recomputed, and
  the path to † must leave it, which takes Δt^h(x̄, ū) > 0 (the dissertation's argument).  So the
  result is >= Δt^h(x̄, ū) > 0; it is ``inf`` when no cell of (3.21) can be reached (the caller
  caps it) or when x̄ is already in the terminal set.
* **tolerance** (default 0, the dissertation's rule) adds a constant to the right of (3.21): the
held
  control may let the value grow at up to that rate (units of V per s) before the loop must
  close.  It plays the part of d_alpha in Theorem 7.4.1: longer intervals, a looser (practical)
  guarantee.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from sdc_guidance.mca.problem import ControlledDiffusion
from sdc_guidance.mca.transitions import build_chain, upwind_probabilities
from sdc_guidance.policy.table import PolicyTable, PolicyTableError

__all__ = ['TableTrigger', 'TriggerDecision', 'problem_for_table']


@dataclass(frozen=True)
class TriggerDecision:
    """Result of one §3.4 query.

    Attributes
    ----------
    interval : float
        Time until the loop must next be closed, s (> 0; ``inf`` if never).
    start_cell : int
        Flat grid index of the cell x̄ was assigned to.
    first_interval : float
        Δt^h(x̄, ū): the part of ``interval`` spent in that cell, s (> 0).
    sink_cell : int
        Flat grid index of the cell where (3.21) is first met on the shortest path (-1 if none).
    """

    interval: float
    start_cell: int
    first_interval: float
    sink_cell: int


class TableTrigger:
    """The §3.4 rule for one (problem, table) pair.

    Parameters
    ----------
    problem : ControlledDiffusion
        The problem the table was computed for (its grid must be the table's).
    table : PolicyTable
        Value V and control u on the grid.
    tolerance : float
        Added to k in (3.21), units of V per s, >= 0 (0 = the dissertation's rule).
    horizon : float
        Dijkstra stops exploring beyond this time, s; a longer shortest path reports ``inf``.

    Raises
    ------
    PolicyTableError
        If the table's grid differs from the problem's, or an active cell has no control.
    """

    def __init__(self, problem: ControlledDiffusion, table: PolicyTable,
                 tolerance: float = 0.0, horizon: float = np.inf):
        if table.grid.to_list() != problem.grid.to_list():
            raise PolicyTableError(f"table grid {table.grid.names} {table.grid.shape} is not "
                                   f"the grid of problem '{problem.name}'")
        if not (tolerance >= 0 and np.isfinite(tolerance)):
            raise ValueError(f'tolerance must be finite and >= 0, got {tolerance}')
        if not horizon > 0:
            raise ValueError(f'horizon must be > 0, got {horizon}')
        self.problem, self.table = problem, table
        self.tolerance, self.horizon = float(tolerance), float(horizon)
        grid = problem.grid
        self.grid = grid
        chain = build_chain(problem)
        self.active = chain.active
        n_active, n_abs = chain.active.size, chain.absorbing.size
        self.value_source = chain.value_source          # grid cell -> extended index
        self.states = grid.states()[:, self.active]      # (ndim, n_active)
        self.spacing = grid.spacing
        self._lower = np.array([a.lower for a in grid.axes])
        self._n = np.array(grid.shape)
        self._periodic = np.array([a.periodic for a in grid.axes])

        # ∇V at active cells by central differences (periodic axes wrap)
        value = table.value.ravel()
        neighbours = grid.neighbours()[self.active]
        self.grad_value = np.stack([
            (value[neighbours[:, 2 * d]] - value[neighbours[:, 2 * d + 1]]) / (2 * h)
            for d, h in enumerate(self.spacing)])         # (ndim, n_active)

        # f(x, u(x)) and k(x, u(x)) for the table's own control at every active cell
        u_star = table.control.ravel()[self.active]
        if not np.all(np.isfinite(u_star)):
            raise PolicyTableError('the table has no control on some non-terminal cells')
        levels, which = np.unique(u_star, return_inverse=True)
        cells = np.arange(n_active)
        drift = self._drift(levels)                          # (ndim, n_levels, n_active)
        self.drift_star = drift[:, which, cells]             # (ndim, n_active)
        cost = np.broadcast_to(problem.running_cost(self.states, levels[:, None]),
                               (levels.size, n_active))
        self.cost_star = np.asarray(cost)[which, cells]      # (n_active,)
        # Every query needs f(x, ū) and g g^T(x, ū) on all cells.  When the problem is affine
        # in u (checked here on the table's controls, to round-off) and its noise does not
        # depend on u -- the tracker and the wind models -- both come from cached arrays
        # instead of re-evaluating trigonometry over the grid.
        self._affine = None
        probe = np.unique(np.concatenate([levels, table.control_set]))
        if probe.size >= 2:
            f = self._drift(probe)
            slope = (f[:, -1] - f[:, 0]) / (probe[-1] - probe[0])
            model = f[:, :1] + (probe - probe[0])[None, :, None] * slope[:, None, :]
            scale = np.max(np.abs(f)) + 1.0
            if np.max(np.abs(model - f)) <= 1e-12 * scale:
                self._affine = (probe[0], f[:, 0], slope)
                # (f(x, ū) - f(x, u(x)))ᵀ∇V = (ū - u(x)) slopeᵀ∇V: exactly 0 where the held
                # control is the cell's own, so the equality case of (3.21) (k = 0, e.g. the
                # tracker at r = d) does not hinge on round-off
                self._lhs_rate = np.einsum('dn,dn->n', slope, self.grad_value)
                self._u_star = u_star
        diffusion = np.broadcast_to(np.asarray(problem.diffusion(self.states, probe[:, None]),
                                               dtype=float), (grid.ndim, probe.size, n_active))
        self._diffusion = diffusion[:, :1].copy() if np.all(diffusion == diffusion[:, :1]) \
            else None

        # graph skeleton: the chain's moves (reflection applied), self-loops dropped; nodes are
        # the active cells followed by the absorbing (terminal) cells
        moves = chain.targets[:, :-1]                       # (n_active, 2 ndim), extended
        rows = np.repeat(cells, moves.shape[1])
        cols = moves.ravel()
        keep = cols != rows
        self._edge_move = np.flatnonzero(keep)              # index into moves.ravel()
        n_nodes = n_active + n_abs
        skeleton = sp.csr_matrix((np.arange(1, keep.sum() + 1, dtype=float),
                                  (rows[keep], cols[keep])), shape=(n_nodes, n_nodes))
        skeleton.sum_duplicates()
        if skeleton.nnz != keep.sum():   # two moves to one cell: lengths would add up
            raise ValueError('the grid has duplicate moves between two cells (n < 3?)')
        # order of the csr entries -> which move each one is
        self._order = self._edge_move[skeleton.data.astype(np.int64) - 1]
        self._edge_row = rows[self._order]
        self._skeleton = skeleton
        self.n_active = n_active

    # ---- the rule --------------------------------------------------------------------------------
    def cell_of(self, state) -> int:
        """Flat grid index of the cell nearest to ``state`` (ndim,), clamped to the domain."""
        s = (np.asarray(state, dtype=float).ravel() - self._lower) / self.spacing
        i = np.rint(s).astype(np.int64)
        i = np.where(self._periodic, np.mod(i, self._n), np.clip(i, 0, self._n - 1))
        return int(np.ravel_multi_index(tuple(i), tuple(self._n)))

    def sinks(self, control: float) -> np.ndarray:
        """Active cells that satisfy (3.21) under the held ``control``, bool (n_active,)."""
        return self._sinks(control, self._held_drift(control))

    def _sinks(self, control: float, drift: np.ndarray) -> np.ndarray:
        if self._affine is not None:
            lhs = (float(control) - self._u_star) * self._lhs_rate
        else:
            lhs = np.einsum('dn,dn->n', drift - self.drift_star, self.grad_value)
        return lhs >= self.cost_star + self.tolerance

    def decide(self, state, control: float) -> TriggerDecision:
        """Time until the loop must close after sampling ``state`` and holding ``control``.

        Parameters
        ----------
        state : array_like (ndim,)
            Sampled state in the table's axis order and units.
        control : float
            The held command ū (e.g. the table's control read at ``state``).
        """
        if not np.isfinite(control) or not np.all(np.isfinite(state)):
            raise ValueError('state and control must be finite')
        cell = self.cell_of(state)
        start = int(self.value_source[cell])
        if start >= self.n_active:          # already in the terminal set: nothing to hold
            return TriggerDecision(np.inf, cell, np.inf, -1)
        drift = self._held_drift(control)
        diffusion = self._diffusion if self._diffusion is not None else np.asarray(
            self.problem.diffusion(self.states, np.array([[float(control)]])), dtype=float)
        probability, interval = upwind_probabilities(
            drift[:, None, :], diffusion, self.spacing, self.problem.max_interval)
        probability, interval = probability[0], interval[0]
        sink = self._sinks(control, drift)
        sink[start] = False                  # positivity: the path must leave x̄'s cell
        # edge lengths: the tail cell's interval where the chain can make the move, else none
        possible = probability[:, :-1].ravel()[self._order] > 0
        graph = self._skeleton.copy()
        graph.data = np.where(possible, interval[self._edge_row], np.inf)
        # Dijkstra with a growing search radius: the nodes within `limit` are exact, so the
        # first radius that holds a sink gives the shortest path; most intervals are a few
        # tenths of a second while a full search of the grid takes several times longer
        limit, reached = min(64.0 * float(interval[start]), self.horizon), -1
        while True:
            dist = dijkstra(graph, directed=True, indices=start, limit=limit)
            # sinks: (3.21) cells among the active ones, and every terminal cell
            candidates = np.concatenate([np.where(sink, dist[:self.n_active], np.inf),
                                         dist[self.n_active:]])
            best = int(np.argmin(candidates))
            tau = float(candidates[best])
            now_reached = int(np.count_nonzero(np.isfinite(dist)))
            if np.isfinite(tau) or limit >= self.horizon or now_reached == reached:
                break                        # found, out of time, or nothing more to reach
            limit, reached = min(4.0 * limit, self.horizon), now_reached
        if not np.isfinite(tau):
            return TriggerDecision(np.inf, cell, float(interval[start]), -1)
        sink_cell = int(self.active[best]) if best < self.n_active else \
            int(np.flatnonzero(self.value_source == best)[0])
        return TriggerDecision(tau, cell, float(interval[start]), sink_cell)

    def interval(self, state, control: float) -> float:
        """:attr:`TriggerDecision.interval` of :meth:`decide`, s."""
        return self.decide(state, control).interval

    def _drift(self, controls: np.ndarray) -> np.ndarray:
        """f(x, u) on the active cells for each control, (ndim, n_controls, n_active)."""
        drift = np.asarray(self.problem.drift(self.states, np.asarray(controls)[:, None]),
                           dtype=float)
        return np.broadcast_to(drift, (self.grid.ndim, len(controls), self.states.shape[1]))

    def _held_drift(self, control: float) -> np.ndarray:
        """f(x, ū) on the active cells, (ndim, n_active)."""
        if self._affine is not None:
            u0, f0, slope = self._affine
            return f0 + (float(control) - u0) * slope
        return self._drift(np.array([float(control)]))[:, 0, :]


def problem_for_table(table: PolicyTable) -> ControlledDiffusion:
    """Rebuild the problem a table was computed for, from the parameters it stores.

    Known problems: ``'tracking'`` (:func:`~sdc_guidance.models.tracking.tracking_problem`);
    a wind table (``'wind_w1'``, ``'wind_w2'``) if :mod:`sdc_guidance.models.wind` provides
    ``wind_problem``.

    Raises
    ------
    PolicyTableError
        For another problem name, or parameters that do not rebuild the table's grid.
    """
    params = dict(table.parameters)
    if table.problem == 'tracking':
        from sdc_guidance.models.tracking import TrackingParameters, tracking_problem
        params.pop('max_turn_rate', None)    # derived: v / r_min
        try:
            problem = tracking_problem(TrackingParameters(**params))
        except (TypeError, ValueError) as exc:
            raise PolicyTableError(f'tracking table parameters do not rebuild its problem: '
                                   f'{exc}') from exc
    elif table.problem.startswith('wind'):
        try:
            from sdc_guidance.models import wind
            problem = wind.wind_problem(_wind_parameters(wind, table))
        except (ImportError, AttributeError, TypeError, ValueError) as exc:
            raise PolicyTableError(f'cannot rebuild wind problem {table.problem!r}: {exc}') \
                from exc
    else:
        raise PolicyTableError(f"no self-trigger rule for problem '{table.problem}': it needs "
                               'the problem definition (drift, diffusion, cost); pass it to '
                               'TableTrigger directly')
    if problem.grid.to_list() != table.grid.to_list():
        raise PolicyTableError('the rebuilt problem has another grid than the table')
    return problem


def _wind_parameters(wind, table: PolicyTable):
    """Parameter object of a wind table (W1 or W2), from its stored parameters."""
    cls = {'wind_w1': wind.WindW1Parameters, 'wind_w2': wind.WindW2Parameters}[table.problem]
    fields = getattr(cls, '__dataclass_fields__', {})
    return cls(**{k: v for k, v in table.parameters.items() if k in fields})
