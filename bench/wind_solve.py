#!/usr/bin/env python3
"""Benchmark the wind-guidance solves (dissertation ch. 5) against plain value iteration.

For W1 (sigma_W = 0.1, the dissertation's grid 246 x 252) and W2 (the dissertation's grid 50 x 78 x
52), 21 controls each,
it times

(a) the fast solver: proper policy iteration, coarse to fine
    (:func:`sdc_guidance.mca.first_exit.solve_first_exit`, seeded by OPP / OPN), and
(b) the baseline the seed used: plain synchronous ``value_iteration`` from V = 0 on the same
    fine chain (chain build included in both), with a tqdm bar.

By default the baseline runs to the tolerance (about 1 minute each on two cores).  With
``--vi-sweeps N`` it stops after N sweeps and *extrapolates* the sweep count from the
geometric decay of its residual over the last 20 % of the sweeps; the output says so.

Prints grid sizes, wall times, iterations, residuals, max |V_fast - V_VI|, the speed-up, and
exits 1 if a fast solve exceeds its limit (W1 30 s, W2 180 s) or a speed-up is below
``--min-speedup`` (10).  The W2 ratio depends on the control-set size: a value-iteration sweep
costs one product per control, a policy evaluation does not (``--w2-controls 11``: measured
6.7x against 11.5x with 21).  ``--r-max-check`` also solves W1 and W2 on a larger domain and reports
how much the reflective outer radius changes the policy and value where the seed looks
(r <= 3 m).  Timings depend on the machine's load: others share this CPU.

Usage::

    python bench/wind_solve.py [--model w1|w2|both] [--vi-sweeps N] [--r-max-check] [--json F]
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace

import numpy as np

from _report import finish, host, value_iteration_progress
from sdc_guidance.mca.first_exit import solve_first_exit
from sdc_guidance.mca.interpolation import interpolate
from sdc_guidance.mca.solver import value_iteration
from sdc_guidance.mca.transitions import build_chain
from sdc_guidance.models.wind import WindW1Parameters, WindW2Parameters, wind_problem
from sdc_guidance.policy.wind_law import initial_law

LIMITS_S = {'w1': 30.0, 'w2': 180.0}


def parse_args(argv=None) -> argparse.Namespace:
    """Command-line options (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--model', choices=['w1', 'w2', 'both'], default='both')
    parser.add_argument('--tolerance', type=float, default=1e-6,
                        help='Bellman residual max|TV - V| both solvers must reach (s)')
    parser.add_argument('--repeats', type=int, default=1, help='fast solves; the best counts')
    parser.add_argument('--vi-sweeps', type=int, default=0,
                        help='stop value iteration after this many sweeps and extrapolate '
                             '(0: run it to the tolerance)')
    parser.add_argument('--min-speedup', type=float, default=10.0)
    parser.add_argument('--w2-controls', type=int, default=0,
                        help="W2 control-set size (default: the shipped table's); value "
                             'iteration costs grow with it, policy evaluations do not')
    parser.add_argument('--r-max-check', action='store_true',
                        help='also measure the effect of the reflective r_max')
    parser.add_argument('--json', metavar='PATH', help='also write the numbers to this file')
    parser.add_argument('--no-progress', action='store_true')
    return parser.parse_args(argv)


def parameters(model: str, w2_controls: int = 0):
    """The dissertation's case of ``model`` at the dissertation's grid (the shipped tables'
    parameters), for W2
    optionally with another control-set size."""
    if model == 'w1':
        return WindW1Parameters()
    return WindW2Parameters(n_controls=w2_controls) if w2_controls else WindW2Parameters()


def time_fast(params, tolerance: float, repeats: int):
    """Best wall time of the coarse-to-fine proper policy iteration (chain builds included).

    Returns
    -------
    best_s : float
    times : list of float
    solution : Solution
    """
    problem = wind_problem(params)
    seed = initial_law(params).command
    times, solution = [], None
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        _, solution = solve_first_exit(problem, seed, tolerance=tolerance,
                                       require_convergence=False)
        times.append(time.perf_counter() - start)
    return min(times), times, solution


def time_baseline(params, tolerance: float, sweeps: int, show_progress: bool):
    """Plain synchronous value iteration from V = 0 on the fine chain.

    Parameters
    ----------
    sweeps : int
        0 to run to ``tolerance``; else stop after this many sweeps and extrapolate.

    Returns
    -------
    dict
        ``elapsed_s`` (measured), ``sweeps`` (run), ``residual``, ``estimated_sweeps`` and
        ``estimated_s`` (equal to the measured ones when run to convergence), ``extrapolated``,
        ``rate`` (residual decay per sweep at the end), ``build_s``, ``solution``.
    """
    start = time.perf_counter()
    chain = build_chain(wind_problem(params))
    build_s = time.perf_counter() - start
    with value_iteration_progress(tolerance, show_progress) as progress:
        solution = value_iteration(chain, tolerance=tolerance,
                                   max_iterations=sweeps if sweeps else 1_000_000,
                                   progress=progress)
    elapsed = time.perf_counter() - start
    history = np.asarray(solution.history)
    tail = history[int(0.8 * history.size):]
    rate = float((tail[-1] / tail[0]) ** (1.0 / max(tail.size - 1, 1))) if tail.size > 1 else 1.0
    result = {'elapsed_s': elapsed, 'build_s': build_s, 'sweeps': solution.iterations,
              'residual': solution.residual, 'rate': rate, 'solution': solution,
              'extrapolated': not solution.converged}
    if solution.converged:
        result.update(estimated_sweeps=solution.iterations, estimated_s=elapsed)
    else:
        more = math.log(solution.residual / tolerance) / -math.log(rate) if rate < 1 else math.inf
        per_sweep = (elapsed - build_s) / solution.iterations
        result.update(estimated_sweeps=solution.iterations + more,
                      estimated_s=build_s + per_sweep * (solution.iterations + more))
    return result


def r_max_check(show: bool) -> list[dict]:
    """Policy and value for r <= 3 m with r_max = 5 m against a larger domain."""
    rows = []
    cases = [('W1 sigma_W=0.1', WindW1Parameters(), 8.0),
             ('W1 sigma_W=0.5', WindW1Parameters(wind_intensity=0.5), 8.0),
             ('W2', WindW2Parameters(), 8.0)]
    for name, base, larger in cases:
        solutions = {}
        for r_max in (base.r_max, larger):
            params = replace(base, r_max=r_max)
            problem = wind_problem(params)
            chain, solution = solve_first_exit(problem, initial_law(params).command)
            solutions[r_max] = (problem.grid, solution)
        grid, small = solutions[base.r_max]
        big_grid, big = solutions[larger]
        states = grid.states()
        view = (states[0] > base.target_radius) & (states[0] <= 3.0)
        u_big = interpolate(big_grid, big.control, states[:, view], 'nearest')
        v_big = interpolate(big_grid, big.value, states[:, view], 'nearest')
        u_small = small.control.ravel()[view]
        v_small = small.value.ravel()[view]
        row = {'case': name, 'r_max': base.r_max, 'larger_r_max': larger,
               'policy_agreement_r_le_3': float(np.mean(u_small == u_big)),
               'max_relative_value_change_r_le_3': float(np.max(np.abs(v_small - v_big) / v_big)),
               'mean_relative_value_change_r_le_3': float(np.mean(np.abs(v_small - v_big) / v_big))}
        rows.append(row)
        if show:
            print(f"r_max check {name}: r_max {base.r_max:g} vs {larger:g} m, r <= 3 m: policy "
                  f"agrees on {row['policy_agreement_r_le_3']:.2%} of cells, value changes by "
                  f"{row['mean_relative_value_change_r_le_3']:.2%} on average, at most "
                  f"{row['max_relative_value_change_r_le_3']:.2%}")
    return rows


def main(argv=None) -> int:
    """Run the benchmark; 0 if every criterion holds, else 1."""
    args = parse_args(argv)
    models = ['w1', 'w2'] if args.model == 'both' else [args.model]
    failures, record = [], {'tolerance': args.tolerance, 'models': {},
                            'host': host()}
    for model in models:
        params = parameters(model, args.w2_controls)
        problem = wind_problem(params)
        grid = problem.grid
        print(f"{model.upper()}: grid {' x '.join(map(str, grid.shape))} ({grid.size} cells), "
              f'{problem.controls.size} controls, tolerance {args.tolerance:g}')
        fast_s, times, fast = time_fast(params, args.tolerance, args.repeats)
        print(f'  fast     {fast.method}: best {fast_s:.2f} s of '
              f"[{', '.join(f'{t:.2f}' for t in times)}], {fast.iterations} fine-grid "
              f'improvements, residual {fast.residual:.2e}')
        base = time_baseline(params, args.tolerance, args.vi_sweeps, not args.no_progress)
        vi = base['solution']
        if base['extrapolated']:
            print(f"  baseline value_iteration: {base['sweeps']} sweeps in "
                  f"{base['elapsed_s']:.1f} s (chain build {base['build_s']:.2f} s), residual "
                  f"{base['residual']:.2e}; EXTRAPOLATED at the final decay rate "
                  f"{base['rate']:.5f}/sweep to {base['estimated_sweeps']:.0f} sweeps, "
                  f"{base['estimated_s']:.1f} s")
        else:
            print(f"  baseline value_iteration: {base['sweeps']} sweeps, "
                  f"{base['elapsed_s']:.1f} s (chain build {base['build_s']:.2f} s), residual "
                  f"{base['residual']:.2e} (run to the tolerance, not extrapolated)")
        max_diff = float(np.nanmax(np.abs(fast.value - vi.value)))
        speedup = base['estimated_s'] / fast_s
        print(f'  max |V_fast - V_VI| = {max_diff:.2e} s (max V = {np.nanmax(fast.value):.2f} s)')
        print(f'  speed-up {speedup:.1f}x' + (' (against the extrapolated baseline)'
                                             if base['extrapolated'] else ''))
        if fast_s > LIMITS_S[model]:
            failures.append(f'{model} fast solve {fast_s:.1f} s > {LIMITS_S[model]:g} s')
        if speedup < args.min_speedup:
            failures.append(f'{model} speed-up {speedup:.1f} < {args.min_speedup:g}')
        if not fast.residual <= args.tolerance:
            failures.append(f'{model} fast residual {fast.residual:.2e} > {args.tolerance:g}')
        record['models'][model] = {
            'grid_shape': list(grid.shape), 'cells': grid.size,
            'controls': int(problem.controls.size), 'parameters': params.to_dict(),
            'fast': {'method': fast.method, 'best_s': fast_s, 'times_s': times,
                     'iterations': fast.iterations, 'residual': fast.residual,
                     'history': fast.history},
            'baseline': {k: v for k, v in base.items() if k != 'solution'},
            'max_abs_value_difference': max_diff, 'speedup': speedup}
    if args.r_max_check:
        record['r_max_check'] = r_max_check(True)
    return finish(record, failures, args.json)


if __name__ == '__main__':
    sys.exit(main())
