"""Policy iteration for first-exit (stochastic shortest-path) problems, beta = 0.

With beta = 0 the Bellman operator is not a contraction.  Policy evaluation ``(I - P_mu) V = c``
is nonsingular only for a *proper* policy mu: one whose chain reaches the absorbing set with
probability 1 from every active cell.  In a finite chain that is the same as "every active cell
has a positive-probability path to an absorbing cell", a graph property checked here by one
breadth-first search.  Starting from a proper policy, Howard's improvement step keeps the
policy proper when every step costs > 0 (Bertsekas & Tsitsiklis, stochastic shortest paths).

So :func:`solve_first_exit`

1. starts from an analytic law (e.g. OPP or GPN), mapped to the nearest control;
2. repairs it with :func:`proper_policy` -- cells that cannot reach the target under it get a
   control that moves them one step along a shortest path (in moves) of the union graph;
3. runs policy iteration (repairing again only if an evaluation fails), on grids coarsened by
   two first and warm-started upward.

A policy that is proper but nearly improper (e.g. circling with a tiny leak through noise)
gives a huge, ill-conditioned value, which is why a zero initial value -- greedy on the interval
alone -- is a bad start, and the analytic start is used instead.

Policy evaluation is a sparse direct solve (2-D grids, small 3-D ones) or BiCGSTAB warm-started
from the previous value (large 3-D grids, where LU fill-in makes a direct solve take minutes).
"""
from __future__ import annotations

import time
import warnings
from dataclasses import replace
from typing import Callable, Optional

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import breadth_first_order

from sdc_guidance.mca.interpolation import interpolate
from sdc_guidance.mca.problem import ControlledDiffusion
from sdc_guidance.mca.solver import (ConvergenceError, ProgressFn, Solution, policy_improvement,
                                     solution_from)
from sdc_guidance.mca.transitions import MarkovChain, build_chain
from sdc_guidance.errors import ImproperProblemError  # noqa: F401 (re-exported)

#: ``initial_control(states) -> u``: an analytic law on (ndim, n) states, values in the
#: control range (snapped to the nearest control of the set).
InitialControlFn = Callable[[np.ndarray], np.ndarray]

EVALUATIONS = ('auto', 'direct', 'iterative')


def _reverse_graph(chain: MarkovChain, edge_mask: np.ndarray) -> sp.csr_matrix:
    """Reversed transition graph on [active, absorbing, super-sink]; ``edge_mask`` (n_active,
    moves) says which moves of each active cell have positive probability."""
    n, n_ext = chain.n_active, chain.n_active + chain.absorbing.size
    rows = np.broadcast_to(np.arange(n)[:, None], chain.targets.shape)
    keep = edge_mask & (chain.targets != rows)          # self-loops never help to reach
    sink = n_ext
    src = np.concatenate([chain.targets[keep], np.full(chain.absorbing.size, sink)])
    dst = np.concatenate([rows[keep], n + np.arange(chain.absorbing.size)])
    return sp.csr_matrix((np.ones(src.size, dtype=np.int8), (src, dst)),
                         shape=(n_ext + 1, n_ext + 1))


def reaches_target(chain: MarkovChain, control_index: np.ndarray) -> np.ndarray:
    """Active cells from which the absorbing set is reached with positive probability under
    the policy, bool (n_active,).  The policy is proper iff this is all True."""
    rows = np.arange(chain.n_active)
    graph = _reverse_graph(chain, chain.probability[control_index, rows] > 0.0)
    order = breadth_first_order(graph, graph.shape[0] - 1, directed=True,
                                return_predecessors=False)
    reached = np.zeros(graph.shape[0], dtype=bool)
    reached[order] = True
    return reached[:chain.n_active]


def proper_policy(chain: MarkovChain, control_index: np.ndarray) -> tuple[np.ndarray, int]:
    """A proper policy equal to ``control_index`` wherever that already reaches the target.

    Cells that do not reach the target get the control with the largest probability of
    stepping to their successor on a breadth-first tree of the union graph (an edge wherever
    *some* control moves there), rooted at the absorbing set.  Cells that keep their control
    reach the target along paths of kept cells, and every changed cell steps toward the root,
    so the result is proper.

    Returns
    -------
    policy : ndarray of int (n_active,)
    repaired : int
        Number of cells whose control was changed.

    Raises
    ------
    ImproperProblemError
        If some cells cannot reach the absorbing set under any control.
    """
    policy = np.asarray(control_index, dtype=np.int64).copy()
    good = reaches_target(chain, policy)
    if good.all():
        return policy, 0
    union = _reverse_graph(chain, np.any(chain.probability > 0.0, axis=0))
    order, predecessor = breadth_first_order(union, union.shape[0] - 1, directed=True,
                                             return_predecessors=True)
    reachable = np.zeros(union.shape[0], dtype=bool)
    reachable[order] = True
    if not reachable[:chain.n_active].all():
        missing = int(np.sum(~reachable[:chain.n_active]))
        raise ImproperProblemError(f'{missing} cells cannot reach the target under any control')
    bad = np.flatnonzero(~good)
    successor = predecessor[bad]                        # next cell toward the target
    to_successor = chain.targets[bad] == successor[:, None]            # (n_bad, moves)
    weight = np.einsum('ubm,bm->ub', chain.probability[:, bad], to_successor)
    policy[bad] = np.argmax(weight, axis=0)
    return policy, int(bad.size)


def _policy_system(chain: MarkovChain, control_index: np.ndarray):
    """Sparse ``I - P_mu`` on the active cells and right-hand side (beta = 0 or not)."""
    n = chain.n_active
    rows = np.arange(n)
    weights = chain.discount_factor[control_index, rows][:, None] * \
        chain.probability[control_index, rows]
    rhs = chain.step_cost[control_index, rows].copy()
    internal = chain.targets < n
    matrix = sp.csr_matrix(
        (-weights[internal], (np.broadcast_to(rows[:, None], chain.targets.shape)[internal],
                              chain.targets[internal])), shape=(n, n))
    matrix = (matrix + sp.identity(n, format='csr')).tocsr()
    if chain.absorbing.size:
        fixed = np.zeros_like(weights)
        fixed[~internal] = chain.absorbing_value[chain.targets[~internal] - n]
        rhs += (weights * fixed).sum(axis=1)
    return matrix, rhs


#: Relative pivot below which the policy-evaluation matrix counts as singular.
SINGULAR_PIVOT_RATIO = 1e-12


def evaluate(chain: MarkovChain, control_index: np.ndarray, method: str = 'direct',
             initial: Optional[np.ndarray] = None, rtol: float = 1e-12) -> np.ndarray:
    """Value of a (proper) stationary policy on the active cells.

    Parameters
    ----------
    method : {'direct', 'iterative'}
        SuperLU, or LGMRES from ``initial`` to relative residual ``rtol``.

    Raises
    ------
    ConvergenceError
        Singular system, non-finite values, or LGMRES not converging.
    """
    matrix, rhs = _policy_system(chain, control_index)
    if method == 'direct':
        try:
            with warnings.catch_warnings():
                # SuperLU reports an exactly singular matrix (an improper policy) this way
                warnings.simplefilter('error', spla.MatrixRankWarning)
                lu = spla.splu(matrix.tocsc())
        except (RuntimeError, spla.MatrixRankWarning) as exc:
            raise ConvergenceError(f'policy evaluation failed: {exc}') from exc
        # An improper policy's matrix is singular, but rounding leaves a pivot of ~1e-17
        # that some SuperLU builds accept (seen with SciPy 1.17.1) and solve into values of ~1e16;
        # proper policies of the shipped problems keep pivots above ~1e-5 of the largest.
        pivots = np.abs(lu.U.diagonal())
        if pivots.min() <= SINGULAR_PIVOT_RATIO * pivots.max():
            raise ConvergenceError('policy evaluation failed: matrix is singular (a pivot of '
                                   f'{pivots.min() / pivots.max():.1e} of the largest: some '
                                   'states never reach the target under this policy)')
        value = lu.solve(rhs)
    else:
        value = _iterative_solve(matrix, rhs, initial, rtol)
    if not np.all(np.isfinite(value)):
        raise ConvergenceError('policy evaluation produced non-finite values')
    return value


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """Inner product without BLAS: numpy's dot calls multithreaded OpenBLAS, whose threads
    spin against each other on a loaded two-core machine (measured: a W2 solve took 21 s
    instead of 6.5 s); einsum's own loop is single-threaded and as fast here."""
    return float(np.einsum('i,i->', a, b))


def bicgstab(matrix, rhs: np.ndarray, x0: Optional[np.ndarray] = None, rtol: float = 1e-10,
             maxiter: int = 10_000) -> tuple[np.ndarray, int]:
    """Unpreconditioned BiCGSTAB (van der Vorst 1992) for ``matrix x = rhs``.

    The same iteration as :func:`scipy.sparse.linalg.bicgstab` without a preconditioner, with
    BLAS-free inner products (see :func:`_dot`).  Stops when ``|rhs - matrix x|_2 <=
    rtol |rhs|_2``.

    Returns
    -------
    x : ndarray
    info : int
        0 converged, > 0 iterations exhausted, -1 breakdown.
    """
    x = np.zeros_like(rhs) if x0 is None else np.array(x0, dtype=float)
    r = rhs - matrix @ x if x0 is not None else rhs.copy()
    goal = rtol * np.sqrt(_dot(rhs, rhs))
    if np.sqrt(_dot(r, r)) <= goal:
        return x, 0
    shadow = r.copy()
    rho = alpha = omega = 1.0
    v = np.zeros_like(rhs)
    p = np.zeros_like(rhs)
    for _ in range(maxiter):
        rho_new = _dot(shadow, r)
        if rho_new == 0.0 or omega == 0.0:
            return x, -1
        beta = (rho_new / rho) * (alpha / omega)
        p = r + beta * (p - omega * v)
        v = matrix @ p
        denominator = _dot(shadow, v)
        if denominator == 0.0:
            return x, -1
        alpha = rho_new / denominator
        s = r - alpha * v
        if np.sqrt(_dot(s, s)) <= goal:
            return x + alpha * p, 0
        t = matrix @ s
        tt = _dot(t, t)
        if tt == 0.0:
            return x, -1
        omega = _dot(t, s) / tt
        x = x + alpha * p + omega * s
        r = s - omega * t
        if np.sqrt(_dot(r, r)) <= goal:
            return x, 0
        rho = rho_new
    return x, maxiter


def _iterative_solve(matrix, rhs, initial, rtol: float) -> np.ndarray:
    """``matrix x = rhs`` to ``|rhs - matrix x|_2 <= rtol |rhs|_2``.

    BiCGSTAB (:func:`bicgstab`) was measured fastest on the W2 chain (about 370 matrix products
    from cold; ILU or value-ordered Gauss-Seidel preconditioners cost more than they save, and
    LU fill-in on 3-D grids takes minutes).  A warm start is used by solving for the
    *correction* from it: started at an almost exact x0, scipy's BiCGSTAB broke down (its inner
    products underflow).  LGMRES is the slower, robust fallback.
    """
    norm_b = np.sqrt(_dot(rhs, rhs))
    base = np.zeros_like(rhs) if initial is None else np.asarray(initial, dtype=float)
    residual = rhs - matrix @ base
    norm_r = np.sqrt(_dot(residual, residual))
    if norm_r <= rtol * norm_b:
        return base
    relative = min(0.5, rtol * norm_b / norm_r)
    maxiter = 20 * int(np.sqrt(matrix.shape[0])) + 1000
    correction, info = bicgstab(matrix, residual, rtol=relative, maxiter=maxiter)
    if info != 0 or not np.all(np.isfinite(correction)):
        correction, info = spla.lgmres(matrix, residual, rtol=relative, atol=0.0, maxiter=2000,
                                       M=sp.diags(1.0 / matrix.diagonal()))
    if info != 0:
        raise ConvergenceError(f'iterative policy evaluation did not converge (info {info})')
    return base + correction


def first_exit_policy_iteration(chain: MarkovChain, initial_policy: np.ndarray,
                                tolerance: float = 1e-6, max_iterations: int = 200,
                                evaluation: str = 'direct', initial_value=None,
                                progress: Optional[ProgressFn] = None) -> Solution:
    """Policy iteration from ``initial_policy``, kept proper (see the module docstring).

    The residual is the Bellman residual ``max |T V - V|`` of the evaluated value, the same
    figure value iteration reports.  ``Solution.history`` holds it per improvement.
    """
    start = time.perf_counter()
    policy = np.asarray(initial_policy, dtype=np.int64)
    value = None if initial_value is None else np.asarray(initial_value, dtype=float)
    history: list = []
    residual = np.inf
    # Iterative evaluations are inexact (optimistic policy iteration).  rtol = 1e-2 x the last
    # Bellman residual was measured to halve the BiCGSTAB work on the W2 chain against 1e-4 x
    # (350 against 693 iterations, one more improvement), and it tightens by itself: at the
    # optimal policy the Bellman residual of an inexact value is its linear residual
    # |(I - P) V - c|_inf <= |c|_2 rtol, so the certificate max |T V - V| <= tolerance is
    # always computed from the value actually returned.
    rtol = 1e-2
    floor = 1e-12
    iteration = 0
    # an improvement step keeps a proper policy proper (positive step costs), so the graph
    # check runs before the first evaluation and again only if an evaluation fails
    policy, _ = proper_policy(chain, policy)
    for iteration in range(1, max_iterations + 1):
        try:
            value = evaluate(chain, policy, evaluation, value, rtol)
        except ConvergenceError:
            policy, repaired = proper_policy(chain, policy)
            if not repaired:
                raise
            value = evaluate(chain, policy, evaluation, None, rtol)
        best, residual, improves = policy_improvement(chain, value, policy)
        history.append(residual)
        if progress is not None:
            progress(iteration, residual)
        if residual <= tolerance:
            break
        if not np.any(improves):
            if evaluation == 'iterative' and rtol > floor:
                rtol = max(floor, rtol * 1e-2)   # the residual may be evaluation error
                continue
            break
        policy = np.where(improves, best, policy)
        rtol = float(np.clip(1e-2 * residual, floor, 1e-2))
    return solution_from(chain, value, policy, residual, iteration, start,
                     f'policy_iteration ({evaluation} evaluation)', tolerance, history)


def snap_to_controls(controls: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Index of the control nearest to each value of ``u``."""
    return np.argmin(np.abs(np.asarray(u, dtype=float)[None, :] - controls[:, None]), axis=0)


def solve_first_exit(problem: ControlledDiffusion, initial_control: InitialControlFn,
                     tolerance: float = 1e-6, coarse_levels: int = 2, min_cells: int = 2000,
                     evaluation: str = 'auto', max_iterations: int = 200,
                     require_convergence: bool = True,
                     progress: Optional[ProgressFn] = None,
                     level_progress: Optional[Callable[[int, int, tuple], None]] = None
                     ) -> tuple[MarkovChain, Solution]:
    """Solve a first-exit problem by proper policy iteration, coarse to fine.

    Parameters
    ----------
    problem : ControlledDiffusion
        beta = 0 with an absorbing set (it works for beta > 0 too).
    initial_control : callable
        Analytic law seeding the coarsest level; finer levels start from the greedy policy of
        the interpolated coarse value (then repaired, see :func:`proper_policy`).
    evaluation : {'auto', 'direct', 'iterative'}
        'auto' uses direct solves on grids of up to two dimensions.
    progress : callable, optional
        ``progress(iteration, residual)`` on the finest level.
    level_progress : callable, optional
        ``level_progress(level, n_levels, grid_shape)`` before each level.

    Returns
    -------
    chain, solution
        As :func:`sdc_guidance.mca.solver.solve_problem`; ``solution.elapsed_s`` includes the
        chain builds and the coarse levels.

    Raises
    ------
    ConvergenceError
        If ``require_convergence`` and the fine residual is above ``tolerance``.
    """
    if evaluation not in EVALUATIONS:
        raise ValueError(f'evaluation must be one of {EVALUATIONS}, got {evaluation!r}')
    start = time.perf_counter()
    grids = [problem.grid]
    while len(grids) <= coarse_levels and grids[-1].coarsened().size >= min_cells:
        grids.append(grids[-1].coarsened())
    previous = None
    for level, grid in enumerate(reversed(grids)):
        if level_progress is not None:
            level_progress(level, len(grids), grid.shape)
        chain = build_chain(replace(problem, grid=grid))
        states = grid.states()[:, chain.active]
        method = evaluation
        if method == 'auto':
            # LU fill-in grows fast on 3-D grids: direct only for 2-D or small 3-D chains
            method = 'direct' if grid.ndim <= 2 or chain.n_active <= 8_000 else 'iterative'
        if previous is None:
            value0 = None
            policy0 = snap_to_controls(chain.controls, initial_control(states))
        else:
            value0 = interpolate(previous[0], previous[1], states)
            policy0 = np.argmin(chain.q_values(chain.extend(value0)), axis=0)
        fine = level == len(grids) - 1
        solution = first_exit_policy_iteration(
            chain, policy0, tolerance=tolerance if fine else max(tolerance, 1e-4),
            max_iterations=max_iterations, evaluation=method, initial_value=value0,
            progress=progress if fine else None)
        previous = (grid, solution.value)
    solution.elapsed_s = time.perf_counter() - start
    if len(grids) > 1:
        solution.method += f', coarse-to-fine x{len(grids)}'
    if require_convergence and not solution.converged:
        raise ConvergenceError(
            f'{problem.name}: policy iteration stopped after {solution.iterations} iterations '
            f'with residual {solution.residual:.3g} > tolerance {tolerance:.3g}')
    return chain, solution


def hitting_time_moments(chain: MarkovChain, control_index: np.ndarray,
                         evaluation: str = 'direct') -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation of the time to absorption under a fixed proper policy.

    The chain's hitting time is T = sum of the intervals dt^h along the path, so with
    V = E[T] (the policy's value for k = 1, beta = 0) the second moment solves
    M(x) = dt^2 + 2 dt sum_y p V(y) + sum_y p M(y), i.e. (I - P) M = 2 dt V - dt^2.

    Returns
    -------
    mean, std : ndarray (n_active,)
        Seconds, on the active cells.
    """
    rows = np.arange(chain.n_active)
    dt = chain.interval[control_index, rows]
    if not np.allclose(chain.step_cost[control_index, rows], dt, rtol=1e-12, atol=0.0) or \
            not np.all(chain.discount_factor == 1.0):
        raise ValueError('hitting-time moments need k = 1 and beta = 0 (a minimum-time problem)')
    policy, _ = proper_policy(chain, control_index)
    mean = evaluate(chain, policy, evaluation, rtol=1e-10)
    matrix, _ = _policy_system(chain, policy)
    rhs = 2.0 * dt * mean - dt * dt          # absorbing cells hold M = 0
    if evaluation == 'direct':
        second = spla.spsolve(matrix.tocsc(), rhs)
    else:
        second = _iterative_solve(matrix, rhs, None, 1e-10)
    return mean, np.sqrt(np.maximum(second - mean * mean, 0.0))
