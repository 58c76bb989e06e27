"""Dynamic programming on a Markov chain approximation.

``V(x) = min_u { exp(-beta dt(x,u)) sum_y p(y|x,u) V(y) + k(x,u) dt(x,u) }``

Two solvers share one Bellman operator:

* :func:`value_iteration` -- plain synchronous (Jacobi) iteration as in the dissertation; the
baseline.
* :func:`policy_iteration` -- Howard's policy iteration: each evaluation is one sparse direct
  solve, and convergence takes a handful of improvements instead of thousands of sweeps.

Both report the same residual ``max |T V - V|`` so they can be compared directly.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from sdc_guidance.mca.interpolation import interpolate
from sdc_guidance.mca.problem import ControlledDiffusion
from sdc_guidance.mca.transitions import MarkovChain, build_chain
from sdc_guidance.errors import ConvergenceError  # noqa: F401 (re-exported)

ProgressFn = Callable[[int, float], None]


@dataclass
class Solution:
    """Result of a dynamic programming solve.

    Attributes
    ----------
    value : ndarray, grid shape
        Optimal cost-to-go on every grid cell.
    control : ndarray, grid shape
        Optimal control on every grid cell (NaN on absorbing cells).
    control_index : ndarray of int, (n_active,)
        Index into the control set on the active cells.
    residual : float
        ``max |T V - V|`` over active cells after the last iteration.
    iterations : int
        Sweeps (value iteration) or policy improvements (policy iteration).
    elapsed_s : float
        Wall time of the solve.
    method : str
    converged : bool
    history : list of float
        Residual after each iteration.
    """

    value: np.ndarray
    control: np.ndarray
    control_index: np.ndarray
    residual: float
    iterations: int
    elapsed_s: float
    method: str
    converged: bool
    history: list = field(default_factory=list)

    def report(self) -> dict:
        return {'method': self.method, 'residual': float(self.residual),
                'iterations': int(self.iterations), 'elapsed_s': float(self.elapsed_s),
                'converged': bool(self.converged)}


def bellman_update(chain: MarkovChain, active_value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One application of the Bellman operator: (new value, argmin control index)."""
    q = chain.q_values(chain.extend(active_value))
    best = np.argmin(q, axis=0)
    return np.take_along_axis(q, best[None], axis=0)[0], best


def policy_improvement(chain: MarkovChain, value: np.ndarray, policy: np.ndarray
                       ) -> tuple[np.ndarray, float, np.ndarray]:
    """Howard's improvement step of ``policy`` against its value.

    Returns
    -------
    best : ndarray of int, shape (n_active,)
        Greedy control index per active cell.
    residual : float
        Bellman residual max |T V - V|.
    improves : ndarray of bool, shape (n_active,)
        Cells where ``best`` beats the incumbent by more than round-off; ties keep the
        incumbent so that bang-bang policies do not cycle between equal actions.
    """
    q = chain.q_values(chain.extend(value))
    best = np.argmin(q, axis=0)
    rows = np.arange(chain.n_active)
    q_best = q[best, rows]
    residual = float(np.max(np.abs(q_best - value)))
    improves = q_best < q[policy, rows] - 1e-12 * (1.0 + np.abs(value))
    return best, residual, improves


def solution_from(chain: MarkovChain, value: np.ndarray, best: np.ndarray, residual: float,
                  iterations: int, start: float, method: str, tolerance: float,
                  history: list) -> Solution:
    """The :class:`Solution` of a solver that ran since ``start`` (``time.perf_counter``)."""
    return Solution(
        value=chain.full_value(value), control=chain.full_field(chain.controls[best]),
        control_index=best, residual=residual, iterations=iterations,
        elapsed_s=time.perf_counter() - start, method=method,
        converged=bool(residual <= tolerance), history=history)


def value_iteration(chain: MarkovChain, tolerance: float = 1e-6, max_iterations: int = 200_000,
                    initial_value: Optional[np.ndarray] = None,
                    progress: Optional[ProgressFn] = None) -> Solution:
    """Synchronous value iteration until ``max |T V - V| <= tolerance``."""
    start = time.perf_counter()
    value = np.zeros(chain.n_active) if initial_value is None else np.array(initial_value, float)
    history: list = []
    residual = np.inf
    best = np.zeros(chain.n_active, dtype=int)
    for iteration in range(1, max_iterations + 1):
        new_value, best = bellman_update(chain, value)
        residual = float(np.max(np.abs(new_value - value)))
        value = new_value
        history.append(residual)
        if progress is not None:
            progress(iteration, residual)
        if residual <= tolerance:
            break
    return solution_from(chain, value, best, residual, iteration, start, 'value_iteration',
                     tolerance, history)


def evaluate_policy(chain: MarkovChain, control_index: np.ndarray) -> np.ndarray:
    """Exact value of a fixed stationary policy on the active cells (one sparse solve).

    Raises
    ------
    ConvergenceError
        If the policy's linear system is singular (e.g. a first-exit problem whose policy never
        reaches the absorbing set).
    """
    n = chain.n_active
    rows = np.arange(n)
    prob = chain.probability[control_index, rows]           # (n_active, moves)
    disc = chain.discount_factor[control_index, rows]       # (n_active,)
    cost = chain.step_cost[control_index, rows]
    weights = disc[:, None] * prob
    targets = chain.targets
    internal = targets < n
    matrix = sp.csr_matrix(
        (-weights[internal], (np.broadcast_to(rows[:, None], targets.shape)[internal],
                              targets[internal])), shape=(n, n))
    matrix = matrix + sp.identity(n, format='csr')
    rhs = cost.copy()
    if chain.absorbing_value.size:
        outside = ~internal
        fixed = np.zeros_like(weights)
        fixed[outside] = chain.absorbing_value[targets[outside] - n]
        rhs += (weights * fixed).sum(axis=1)
    try:
        value = spla.spsolve(matrix.tocsc(), rhs)
    except RuntimeError as exc:  # SuperLU reports an exactly singular matrix this way
        raise ConvergenceError(f'policy evaluation failed: {exc}') from exc
    if not np.all(np.isfinite(value)):
        raise ConvergenceError('policy evaluation produced non-finite values '
                               '(improper policy or singular chain)')
    return value


def policy_iteration(chain: MarkovChain, tolerance: float = 1e-6, max_iterations: int = 200,
                     initial_value: Optional[np.ndarray] = None,
                     progress: Optional[ProgressFn] = None) -> Solution:
    """Howard policy iteration; stops when the Bellman residual is below ``tolerance``.

    The first policy is greedy with respect to ``initial_value`` (zeros by default).  Ties keep
    the incumbent control so that bang-bang policies do not cycle between equal actions.
    """
    start = time.perf_counter()
    value = np.zeros(chain.n_active) if initial_value is None else np.array(initial_value, float)
    _, policy = bellman_update(chain, value)
    history: list = []
    residual = np.inf
    for iteration in range(1, max_iterations + 1):
        value = evaluate_policy(chain, policy)
        best, residual, improves = policy_improvement(chain, value, policy)
        history.append(residual)
        if progress is not None:
            progress(iteration, residual)
        if residual <= tolerance or not np.any(improves):
            break
        policy = np.where(improves, best, policy)
    return solution_from(chain, value, policy, residual, iteration, start, 'policy_iteration',
                     tolerance, history)


SOLVERS = {'policy_iteration': policy_iteration, 'value_iteration': value_iteration}


def solve(chain: MarkovChain, method: str = 'policy_iteration', tolerance: float = 1e-6,
          require_convergence: bool = True, **kwargs) -> Solution:
    """Solve with the named method; raise :class:`ConvergenceError` if it did not converge."""
    if method not in SOLVERS:
        raise ValueError(f'unknown solver {method!r}; choose one of {sorted(SOLVERS)}')
    solution = SOLVERS[method](chain, tolerance=tolerance, **kwargs)
    if require_convergence and not solution.converged:
        raise ConvergenceError(
            f'{method} stopped after {solution.iterations} iterations with residual '
            f'{solution.residual:.3g} > tolerance {tolerance:.3g}')
    return solution


def solve_problem(problem: ControlledDiffusion, method: str = 'policy_iteration',
                  tolerance: float = 1e-6, coarse_levels: int = 2, min_cells: int = 2000,
                  require_convergence: bool = True,
                  progress: Optional[ProgressFn] = None) -> tuple[MarkovChain, Solution]:
    """Build the chain of ``problem`` and solve it, warm-started coarse to fine.

    Policy iteration on the full grid needs as many sparse factorisations as policy
    improvements; solving on grids coarsened by two first and interpolating the value up gives
    the fine solve a nearly optimal first policy, so it needs only a few.  ``coarse_levels = 0``
    solves on the given grid only.  The coarse solves use a looser tolerance: they only give the
    start values.

    Returns
    -------
    chain : MarkovChain
        The fine-grid chain (reused for residual checks and self-triggering).
    solution : Solution
        Fine-grid solution; ``elapsed_s`` includes building every chain and the coarse solves.
    """
    start = time.perf_counter()
    grids = [problem.grid]
    while len(grids) <= coarse_levels and grids[-1].coarsened().size >= min_cells:
        grids.append(grids[-1].coarsened())
    initial = None
    for level, grid in enumerate(reversed(grids)):
        level_problem = replace(problem, grid=grid)
        chain = build_chain(level_problem)
        if initial is not None:
            initial_value = interpolate(initial[0], initial[1], grid.states()[:, chain.active])
        else:
            initial_value = None
        fine = level == len(grids) - 1
        solution = SOLVERS[method](
            chain, tolerance=tolerance if fine else max(tolerance, 1e-3),
            initial_value=initial_value, progress=progress if fine else None)
        initial = (grid, solution.value)
    solution.elapsed_s = time.perf_counter() - start
    solution.method = method if len(grids) == 1 else f'{method} (coarse-to-fine x{len(grids)})'
    if require_convergence and not solution.converged:
        raise ConvergenceError(
            f'{problem.name}: {method} stopped after {solution.iterations} iterations with '
            f'residual {solution.residual:.3g} > tolerance {tolerance:.3g}')
    return chain, solution
