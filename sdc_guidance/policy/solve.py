"""Turn a controlled-diffusion problem into a validated :class:`PolicyTable`."""
from __future__ import annotations

from typing import Optional

from sdc_guidance.mca.problem import ControlledDiffusion
from sdc_guidance.mca.solver import ProgressFn, solve_problem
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
