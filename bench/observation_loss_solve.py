"""Time the observation-loss tables (issue 3): both seed cases at the built-in resolution, and
the jump evaluation against the direct dense-kernel method on a coarse grid, in one run.

    python bench/observation_loss_solve.py [--coarse-n-r 41 --coarse-n-phi 32]

Prints, per case: solve time, sweeps, plane policy improvements and the final Bellman residual
over every (r, phi, tau) point (the seed took 48 h with value iteration on an i7).  Then, on a
coarse grid where the dense kernel fits in memory: the time of one jump evaluation (all tau)
by the Cartesian smoothing and by the dense (n x n per tau) kernel, the time of a whole solve
with each, the ratios, and the largest difference between the two tables' values.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from sdc_guidance.mca.hybrid import solve_loss_and_recovery  # noqa: E402
from sdc_guidance.mca.jumps import DenseRecoveryJump, RecoveryJump  # noqa: E402
from sdc_guidance.mca.solver import solve_problem  # noqa: E402
from sdc_guidance.models.observation_loss import (ObservationLossParameters,  # noqa: E402
                                                  observed_problem, unobserved_problem)
from sdc_guidance.models.tracking import TrackingParameters  # noqa: E402
from sdc_guidance.policy.defaults import BUILTIN_LOSS_TABLES  # noqa: E402
from sdc_guidance.policy.solve import compute_observation_loss_table  # noqa: E402

SEED_SECONDS = 48 * 3600.0


def _timed(fn, *args, repeat=1, **kwargs):
    best, result = np.inf, None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn(*args, **kwargs)
        best = min(best, time.perf_counter() - start)
    return best, result


def full_resolution() -> None:
    print('== built-in tables (dr = 1 m, 64 angles, dtau = 0.5 s, 21 controls) ==')
    for name, params in BUILTIN_LOSS_TABLES.items():
        t = params.tracking
        seconds, table = _timed(compute_observation_loss_table, params)
        report = table.solver
        print(f'{name}: grid {t.n_r}x{t.n_phi}x{params.n_tau} = '
              f'{t.n_r * t.n_phi * params.n_tau} points, {seconds:.1f} s, '
              f"{report['iterations']} sweeps, {report['plane_iterations']} plane improvements, "
              f"residual {report['residual']:.2e} (tolerance {report['tolerance']:.0e}); "
              f'seed 48 h = {SEED_SECONDS / seconds:.0f} x longer')


def coarse_comparison(n_r: int, n_phi: int) -> None:
    params = ObservationLossParameters(TrackingParameters(n_r=n_r, n_phi=n_phi), 0.05, 0.5,
                                       tau_step=1.0)
    grid = observed_problem(params).grid
    taus = params.taus[1:]
    print(f'\n== coarse grid {n_r}x{n_phi}x{params.n_tau}, lambda 0.05/0.5: smoothing vs dense '
          f'kernel ({grid.size}^2 x {taus.size} = {grid.size ** 2 * taus.size:.2e} entries) ==')
    build_fast, fast = _timed(RecoveryJump, grid, params.tracking.target_noise, taus)
    build_dense, dense = _timed(DenseRecoveryJump, grid, params.tracking.target_noise, taus)
    _, continuous = solve_problem(observed_problem(params))
    value = continuous.value
    call_fast, _ = _timed(fast.expectation, value, repeat=5)
    call_dense, _ = _timed(dense.expectation, value, repeat=5)
    print(f'jump operator set-up: smoothing {build_fast:.3f} s, dense kernel {build_dense:.3f} s '
          f'({build_dense / build_fast:.1f} x)')
    print(f'one jump evaluation (all tau): smoothing {1e3 * call_fast:.1f} ms, dense kernel '
          f'{1e3 * call_dense:.1f} ms ({call_dense / call_fast:.1f} x)')
    args = (observed_problem(params), unobserved_problem(params), params.loss_rate,
            params.recovery_rate, params.tau_step, params.n_tau)
    t_fast, sol_fast = _timed(solve_loss_and_recovery, *args, fast.expectation,
                              initial_value=value)
    t_dense, sol_dense = _timed(solve_loss_and_recovery, *args, dense.expectation,
                                initial_value=value)
    t_dense += build_dense
    t_fast += build_fast
    diff = np.max(np.abs(sol_fast.value - sol_dense.value)) / np.max(np.abs(sol_dense.value))
    print(f'whole solve incl. set-up: smoothing {t_fast:.2f} s (residual '
          f'{sol_fast.residual:.1e}), dense kernel {t_dense:.2f} s (residual '
          f'{sol_dense.residual:.1e}): ratio {t_dense / t_fast:.1f} x; max relative value '
          f'difference {diff:.2e}')
    # the dense kernel grows as (n_r n_phi)^2: what it would need at the built-in grid
    big = BUILTIN_LOSS_TABLES['observation_loss_0.05_0.5']
    n_big = big.tracking.n_r * big.tracking.n_phi
    scale = (n_big / grid.size) ** 2 * (big.n_tau - 1) / taus.size
    print(f'dense kernel at the built-in grid: {8 * n_big ** 2 * (big.n_tau - 1) / 2 ** 30:.0f} '
          f'GiB, about {scale * call_dense * 1e3:.0f} ms per evaluation (extrapolated as n^2)')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--coarse-n-r', type=int, default=41)
    parser.add_argument('--coarse-n-phi', type=int, default=32)
    parser.add_argument('--skip-full', action='store_true')
    args = parser.parse_args()
    print(f'machine: {os.cpu_count()} cores; numpy {np.__version__}')
    if not args.skip_full:
        full_resolution()
    coarse_comparison(args.coarse_n_r, args.coarse_n_phi)
    return 0


if __name__ == '__main__':
    sys.exit(main())
