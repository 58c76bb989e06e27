#!/usr/bin/env python3
"""Benchmark the tracking MCA solve: coarse-to-fine policy iteration against value iteration.

Builds the shipped-resolution tracking chain (dissertation §4.3.2, epsilon = 0; 161 x 128 cells,
21 controls) and times

(a) the fast solver, ``solve_problem(problem, coarse_levels=2)`` (best of ``--repeats``), and
(b) the baseline the seed used, plain synchronous ``value_iteration(chain, tolerance)`` on the
    same fine grid, with a tqdm progress bar.

Prints grid size, wall times, iterations, final residuals, ``max |V_fast - V_baseline|`` and the
speed-up.  Exits with status 1 if the fast solve takes more than ``--max-fast-seconds``, if the
speed-up is below ``--min-speedup``, or if either residual exceeds the tolerance.

Usage::

    python bench/mca_solve.py [--json results.json]
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from _report import finish, host, value_iteration_progress
from sdc_guidance.mca.solver import solve_problem, value_iteration
from sdc_guidance.mca.transitions import build_chain
from sdc_guidance.models.tracking import TrackingParameters, tracking_problem


def parse_args(argv=None) -> argparse.Namespace:
    """Command-line options.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.

    Returns
    -------
    argparse.Namespace
    """
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--tolerance', type=float, default=1e-6,
                        help='Bellman residual max|TV - V| both solvers must reach (default 1e-6)')
    parser.add_argument('--repeats', type=int, default=3,
                        help='fast-solver repetitions; the best time counts (default 3)')
    parser.add_argument('--max-fast-seconds', type=float, default=1.0,
                        help='fail if the best fast solve is slower than this (default 1 s)')
    parser.add_argument('--min-speedup', type=float, default=10.0,
                        help='fail if baseline time / fast time is below this (default 10)')
    parser.add_argument('--max-iterations', type=int, default=200_000,
                        help='value-iteration sweep limit (default 200000)')
    parser.add_argument('--epsilon', type=float, default=0.0,
                        help='control penalty epsilon of the tracking cost (default 0)')
    parser.add_argument('--json', metavar='PATH', help='also write the numbers to this JSON file')
    parser.add_argument('--no-progress', action='store_true', help='hide the progress bar')
    return parser.parse_args(argv)


def time_fast(problem, tolerance: float, repeats: int):
    """Best-of-``repeats`` wall time of the coarse-to-fine policy-iteration solve.

    Parameters
    ----------
    problem : ControlledDiffusion
    tolerance : float
        Residual target.
    repeats : int

    Returns
    -------
    best_s : float
        Smallest wall time (includes building every chain), s.
    times : list of float
        All wall times, s.
    solution : Solution
        Result of the last repetition.
    """
    times, solution = [], None
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        _, solution = solve_problem(problem, method='policy_iteration', tolerance=tolerance,
                                    coarse_levels=2, require_convergence=False)
        times.append(time.perf_counter() - start)
    return min(times), times, solution


def time_baseline(problem, tolerance: float, max_iterations: int, show_progress: bool = True):
    """Wall time of plain synchronous value iteration on the fine grid.

    Parameters
    ----------
    problem : ControlledDiffusion
    tolerance : float
    max_iterations : int
    show_progress : bool
        Draw a tqdm bar whose position is -log10(residual) on the way to -log10(tolerance).

    Returns
    -------
    elapsed_s : float
        Wall time of building the chain plus the iteration, s.
    build_s : float
        Of which building the chain, s.
    chain : MarkovChain
    solution : Solution
    """
    start = time.perf_counter()
    chain = build_chain(problem)
    build_s = time.perf_counter() - start
    with value_iteration_progress(tolerance, show_progress) as progress:
        solution = value_iteration(chain, tolerance=tolerance, max_iterations=max_iterations,
                                   progress=progress)
    return time.perf_counter() - start, build_s, chain, solution


def main(argv=None) -> int:
    """Run the benchmark and return the process exit status.

    Parameters
    ----------
    argv : list of str, optional

    Returns
    -------
    int
        0 if every criterion holds, 1 otherwise.
    """
    args = parse_args(argv)
    params = TrackingParameters(control_penalty=args.epsilon)
    problem = tracking_problem(params)
    grid = problem.grid
    print(f'tracking MCA, epsilon = {args.epsilon:g}: grid {grid.shape[0]} x {grid.shape[1]} '
          f'({grid.size} cells), {problem.controls.size} controls, tolerance {args.tolerance:g}')

    fast_s, fast_times, fast = time_fast(problem, args.tolerance, args.repeats)
    print(f'fast     {fast.method}: best {fast_s:.3f} s of '
          f'[{", ".join(f"{t:.3f}" for t in fast_times)}], '
          f'{fast.iterations} fine-grid improvements, residual {fast.residual:.3e}')

    base_s, build_s, chain, base = time_baseline(problem, args.tolerance, args.max_iterations,
                                          show_progress=not args.no_progress)
    print(f'baseline value_iteration: {base_s:.2f} s (chain build {build_s:.2f} s), '
          f'{base.iterations} sweeps, residual {base.residual:.3e}')

    max_diff = float(np.max(np.abs(fast.value - base.value)))
    speedup = base_s / fast_s
    # a value-iteration stop at residual rho leaves an error of up to rho gamma / (1 - gamma),
    # gamma = max exp(-beta dt^h): the fast solution is far more accurate than the baseline
    gamma = float(chain.discount_factor.max())
    vi_bound = base.residual * gamma / (1.0 - gamma)
    v_scale = float(np.abs(base.value).max())
    print(f'max |V_fast - V_baseline| = {max_diff:.3e}  (max |V| = {v_scale:.1f}; '
          f'value-iteration error bound {vi_bound:.2e})')
    print(f'speed-up {speedup:.1f}x')

    failures = []
    if fast_s > args.max_fast_seconds:
        failures.append(f'fast solve {fast_s:.3f} s > {args.max_fast_seconds:g} s')
    if speedup < args.min_speedup:
        failures.append(f'speed-up {speedup:.1f} < {args.min_speedup:g}')
    for name, sol in (('fast', fast), ('baseline', base)):
        if not sol.residual <= args.tolerance:
            failures.append(f'{name} residual {sol.residual:.3e} > {args.tolerance:g}')

    record = {
        'problem': problem.name, 'parameters': params.to_dict(),
        'grid_shape': list(grid.shape), 'cells': grid.size,
        'controls': int(problem.controls.size), 'tolerance': args.tolerance,
        'fast': {'method': fast.method, 'best_s': fast_s, 'times_s': fast_times,
                 'iterations': fast.iterations, 'residual': fast.residual},
        'baseline': {'method': 'value_iteration', 'elapsed_s': base_s,
                     'chain_build_s': build_s, 'iterations': base.iterations,
                     'residual': base.residual},
        'max_abs_value_difference': max_diff, 'baseline_error_bound': vi_bound,
        'speedup': speedup, 'host': host(),
    }
    return finish(record, failures, args.json)

if __name__ == '__main__':
    sys.exit(main())
