"""Hybrid Markov chain for observation loss and recovery (dissertation §4.3.1, Fig. 4.2).

The state is (x, tau): a continuous state x on a grid and tau, the time since the last
observation, on the clock points tau_0 = 0 < tau_1 < ... < tau_K = tau_max (step dtau).

* tau = 0 (observed): the observed dynamics with running cost; at rate lambda_12 the
  observation is lost and the state moves to tau_1 (explicit in tau).
* 0 < tau_k < tau_max (unobserved): the unobserved dynamics without cost; tau advances to
  tau_{k+1} at rate 1 / dtau (the implicit treatment of a time-like variable); at rate
  lambda_21 the target is found again and the state jumps to tau = 0 with a distribution
  that depends on (x, tau_k): the value collected is the jump expectation E_k[V_0](x).
* tau = tau_max is reflective: no advance, only recovery.

Each plane is an ordinary chain with exits (:mod:`sdc_guidance.mca.exits`).  Advance only
goes up in tau and every jump lands on tau = 0, so given V_0 the planes are solved exactly
in one backward sweep K, K-1, ..., 1, and V_0 then follows from V_1.  The outer fixed point
V_0 -> E[V_0] -> V_K ... V_1 -> V_0 contracts by at most
lambda_12 / (beta + lambda_12) * lambda_21 / (beta + lambda_21) per sweep (the discounted
probability of a loss followed by a recovery), so a handful of sweeps reach the tolerance.
Each plane solve is a policy iteration warm-started from the previous sweep, which after the
first sweep needs one or two sparse factorisations.

Where this fails to converge (the outer sweep count or a plane's policy iteration runs out)
:class:`~sdc_guidance.mca.solver.ConvergenceError` is raised: the dissertation saw value iteration
diverge at high loss rates, and a table from an unconverged solve must not be written.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from sdc_guidance.mca.exits import attach_exits, set_exit_values
from sdc_guidance.mca.problem import ControlledDiffusion
from sdc_guidance.mca.solver import ConvergenceError, bellman_update, policy_iteration
from sdc_guidance.mca.transitions import MarkovChain, build_chain

#: ``jump_expectation(V_0) -> (K, *grid.shape)``: E[V_0 after a recovery | x, tau_k], k = 1..K.
JumpFn = Callable[[np.ndarray], np.ndarray]
#: ``progress(sweep, change_of_V0)`` after every outer sweep.
HybridProgressFn = Callable[[int, float], None]


@dataclass
class HybridSolution:
    """Optimal value and control on every (x, tau) point.

    Attributes
    ----------
    value, control : ndarray, shape ``grid.shape + (K + 1,)``
        V(x, tau_k) and u(x, tau_k); the last axis is tau.
    residual : float
        ``max |T V - V|`` over every plane after the last sweep, with the jump expectations
        recomputed from the final V_0.
    sweeps : int
        Outer sweeps.
    plane_iterations : int
        Policy improvements summed over every plane solve.
    elapsed_s : float
    converged : bool
    history : list of float
        Change of V_0 (max abs) after each sweep.
    """

    value: np.ndarray
    control: np.ndarray
    residual: float
    sweeps: int
    plane_iterations: int
    elapsed_s: float
    converged: bool
    history: list = field(default_factory=list)

    def report(self) -> dict:
        return {'method': 'hybrid policy iteration (tau sweep)', 'residual': float(self.residual),
                'iterations': int(self.sweeps), 'plane_iterations': int(self.plane_iterations),
                'elapsed_s': float(self.elapsed_s), 'converged': bool(self.converged)}


def _plane_solve(chain: MarkovChain, initial: np.ndarray, tolerance: float,
                 max_iterations: int, label: str) -> tuple[np.ndarray, np.ndarray, int]:
    solution = policy_iteration(chain, tolerance=tolerance, max_iterations=max_iterations,
                                initial_value=initial)
    if not solution.converged:
        raise ConvergenceError(f'{label}: policy iteration stopped after '
                               f'{solution.iterations} improvements with residual '
                               f'{solution.residual:.3g} > {tolerance:.3g}')
    active_value = solution.value.ravel()[chain.active]
    return active_value, solution.control_index, solution.iterations


def _plane_residual(chain: MarkovChain, value: np.ndarray) -> float:
    new, _ = bellman_update(chain, value)
    return float(np.max(np.abs(new - value)))


def solve_loss_and_recovery(observed: ControlledDiffusion, unobserved: ControlledDiffusion,
                            loss_rate: float, recovery_rate: float, tau_step: float,
                            n_tau: int, jump_expectation: JumpFn,
                            initial_value: Optional[np.ndarray] = None,
                            tolerance: float = 1e-6, max_sweeps: int = 50,
                            max_plane_iterations: int = 100,
                            progress: Optional[HybridProgressFn] = None,
                            plane_progress: Optional[Callable[[int], None]] = None
                            ) -> HybridSolution:
    """Solve the observation-loss problem of the dissertation's §4.3.1.

    Parameters
    ----------
    observed : ControlledDiffusion
        Dynamics and running cost while the target is observed (tau = 0).
    unobserved : ControlledDiffusion
        Dynamics while it is not (0 < tau <= tau_max), on the same grid and control set.
        Its running cost is what accrues while unobserved (zero in the seed).
    loss_rate : float
        lambda_12, 1/s (>= 0).
    recovery_rate : float
        lambda_21, 1/s (>= 0).
    tau_step : float
        dtau, s (> 0); the clock points are tau_k = k dtau, k = 0 .. n_tau - 1.
    n_tau : int
        Number of clock points K + 1 (>= 2).
    jump_expectation : callable
        ``V_0 (grid.shape) -> (n_tau - 1, *grid.shape)``: expected V_0 after a recovery
        from x at tau_1 .. tau_K.
    initial_value : ndarray, grid shape, optional
        First guess for V_0 (e.g. the continuous-observation value); zeros by default.
    tolerance : float
        Required Bellman residual on every plane.
    max_sweeps, max_plane_iterations : int
        Limits; exceeding either raises :class:`ConvergenceError`.
    progress : callable, optional
        ``progress(sweep, change_of_V0)`` after every sweep.
    plane_progress : callable, optional
        ``plane_progress(k)`` after every plane solve (for a progress bar over planes).

    Returns
    -------
    HybridSolution

    Raises
    ------
    ConvergenceError
        The sweep or a plane solve did not reach ``tolerance``.
    """
    start = time.perf_counter()
    if observed.grid.shape != unobserved.grid.shape or \
            not np.array_equal(observed.controls, unobserved.controls):
        raise ValueError('observed and unobserved problems need the same grid and controls')
    for name, rate in (('loss_rate', loss_rate), ('recovery_rate', recovery_rate)):
        if not (np.isfinite(rate) and rate >= 0):
            raise ValueError(f'{name} must be finite and >= 0, got {rate}')
    if not (np.isfinite(tau_step) and tau_step > 0):
        raise ValueError(f'tau_step must be > 0, got {tau_step}')
    if int(n_tau) < 2:
        raise ValueError(f'n_tau must be >= 2, got {n_tau}')
    n_tau = int(n_tau)

    seen = attach_exits(build_chain(observed), [loss_rate])
    base = build_chain(unobserved)
    if not np.array_equal(base.active, seen.active):
        raise ValueError('observed and unobserved problems need the same boundary cells')
    unseen = attach_exits(base, [1.0 / tau_step, recovery_rate])
    unseen_last = attach_exits(base, [recovery_rate])        # tau_max reflective: no advance
    active = seen.active
    plane_tolerance = tolerance / 10.0

    value0 = (np.zeros(seen.n_active) if initial_value is None
              else np.asarray(initial_value, dtype=float).ravel()[active])
    planes = [None] * n_tau            # active-cell values per plane, planes[0] = V_0
    policies = [None] * n_tau
    history: list = []
    plane_iterations = 0
    change = np.inf
    for sweep in range(1, max_sweeps + 1):
        expectation = _jump_on_active(jump_expectation, seen, value0, n_tau)
        above = None
        for k in range(n_tau - 1, 0, -1):
            if k == n_tau - 1:
                chain = set_exit_values(unseen_last, [expectation[k - 1]])
            else:
                chain = set_exit_values(unseen, [above, expectation[k - 1]])
            guess = planes[k] if planes[k] is not None else (
                above if above is not None else expectation[k - 1])
            planes[k], policies[k], used = _plane_solve(
                chain, guess, plane_tolerance, max_plane_iterations, f'plane tau_{k}')
            plane_iterations += used
            above = planes[k]
            if plane_progress is not None:
                plane_progress(k)
        chain = set_exit_values(seen, [planes[1]])
        new0, policies[0], used = _plane_solve(chain, value0, plane_tolerance,
                                               max_plane_iterations, 'plane tau_0')
        plane_iterations += used
        if plane_progress is not None:
            plane_progress(0)
        change = float(np.max(np.abs(new0 - value0)))
        value0 = planes[0] = new0
        history.append(change)
        if progress is not None:
            progress(sweep, change)
        if change <= plane_tolerance:
            break
    else:
        raise ConvergenceError(f'observation-loss sweep did not settle in {max_sweeps} sweeps '
                               f'(last change of V_0 {change:.3g} > {plane_tolerance:.3g})')

    residual = _hybrid_residual(seen, unseen, unseen_last, planes, jump_expectation, n_tau)
    value = np.stack([seen.full_value(v) for v in planes], axis=-1)
    control = np.stack([seen.full_field(seen.controls[p]) for p in policies], axis=-1)
    solution = HybridSolution(value=value, control=control, residual=residual, sweeps=sweep,
                              plane_iterations=plane_iterations,
                              elapsed_s=time.perf_counter() - start,
                              converged=bool(residual <= tolerance), history=history)
    if not solution.converged:
        raise ConvergenceError(f'observation-loss solve: residual {residual:.3g} > '
                               f'tolerance {tolerance:.3g} after {sweep} sweeps')
    return solution


def _jump_on_active(jump_expectation: JumpFn, chain: MarkovChain, value0: np.ndarray,
                    n_tau: int) -> np.ndarray:
    expectation = np.asarray(jump_expectation(chain.full_value(value0)), dtype=float)
    expected_shape = (n_tau - 1,) + chain.grid.shape
    if expectation.shape != expected_shape:
        raise ValueError(f'jump_expectation returned shape {expectation.shape}, '
                         f'expected {expected_shape}')
    if not np.all(np.isfinite(expectation)):
        raise ConvergenceError('jump expectation is not finite')
    return expectation.reshape(n_tau - 1, -1)[:, chain.active]


def _hybrid_residual(seen, unseen, unseen_last, planes, jump_expectation, n_tau) -> float:
    """Bellman residual of the whole hybrid chain at the final values."""
    expectation = _jump_on_active(jump_expectation, seen, planes[0], n_tau)
    residuals = [_plane_residual(set_exit_values(seen, [planes[1]]), planes[0]),
                 _plane_residual(set_exit_values(unseen_last, [expectation[-1]]), planes[-1])]
    for k in range(1, n_tau - 1):
        chain = set_exit_values(unseen, [planes[k + 1], expectation[k - 1]])
        residuals.append(_plane_residual(chain, planes[k]))
    return float(max(residuals))
