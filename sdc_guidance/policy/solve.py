"""Turn a controlled-diffusion problem into a validated :class:`PolicyTable`."""
from __future__ import annotations

import time
from typing import Callable, Optional

from sdc_guidance.mca.hybrid import HybridProgressFn, solve_loss_and_recovery
from sdc_guidance.mca.problem import ControlledDiffusion
from sdc_guidance.mca.solver import ProgressFn, solve_problem
from sdc_guidance.models.observation_loss import PROBLEM_NAME as OBSERVATION_LOSS_PROBLEM
from sdc_guidance.models.observation_loss import (ObservationLossParameters,
                                                  observation_loss_grid, observed_problem,
                                                  recovery_jump, unobserved_problem)
from sdc_guidance.policy.table import PolicyTable


def compute_table(problem: ControlledDiffusion, tolerance: float = 1e-6,
                  method: str = 'policy_iteration', coarse_levels: int = 2,
                  progress: Optional[ProgressFn] = None) -> PolicyTable:
    """Solve ``problem`` and package the result.

    Raises
    ------
    sdc_guidance.mca.solver.ConvergenceError
        If the solver does not reach ``tolerance``: no table is produced from a bad solve.
    """
    _, solution = solve_problem(problem, method=method, tolerance=tolerance,
                                coarse_levels=coarse_levels, progress=progress)
    report = solution.report()
    report['tolerance'] = float(tolerance)
    report['discount'] = float(problem.discount)
    return PolicyTable(grid=problem.grid, control=solution.control, value=solution.value,
                       control_set=problem.controls, problem=problem.name,
                       parameters=dict(problem.parameters), solver=report)


def compute_observation_loss_table(params: ObservationLossParameters, tolerance: float = 1e-6,
                                   max_sweeps: int = 50, max_plane_iterations: int = 100,
                                   progress: Optional[HybridProgressFn] = None,
                                   plane_progress: Optional[Callable[[int], None]] = None
                                   ) -> PolicyTable:
    """Solve the (r, phi, tau) observation-loss problem (dissertation §4.3.1) into a table.

    The continuous-observation value seeds V(., ., tau = 0).  The table's axes are
    (r, phi, tau); its solver report adds the sweep count and the plane improvements.

    Raises
    ------
    sdc_guidance.mca.solver.ConvergenceError
        If the hybrid solve does not reach ``tolerance``: no table is produced.
    """
    start = time.perf_counter()
    observed = observed_problem(params)
    _, continuous = solve_problem(observed, tolerance=tolerance)
    jump = recovery_jump(params)
    solution = solve_loss_and_recovery(
        observed, unobserved_problem(params), params.loss_rate, params.recovery_rate,
        params.tau_step, params.n_tau, jump.expectation, initial_value=continuous.value,
        tolerance=tolerance, max_sweeps=max_sweeps, max_plane_iterations=max_plane_iterations,
        progress=progress, plane_progress=plane_progress)
    report = solution.report()
    report.update(tolerance=float(tolerance), discount=float(observed.discount),
                  elapsed_s=time.perf_counter() - start)
    return PolicyTable(grid=observation_loss_grid(params), control=solution.control,
                       value=solution.value, control_set=observed.controls,
                       problem=OBSERVATION_LOSS_PROBLEM, parameters=params.to_dict(),
                       solver=report)
