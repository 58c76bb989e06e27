#!/usr/bin/env python3
"""Speed of the compiled Monte Carlo kernels against the NumPy reference, in one run.

Every case at 200 and at 2000 runs:

* tracking: :func:`simulate_tracking` with the shipped table (linear), a Brownian target
  (sigma = 5 m/sqrt(s)), 200 s at 20 Hz, continuous observation; and the observation-loss
  variant (a synthetic (r, phi, tau) table, loss 0.05/s, recovery 0.5/s).  Figure: run-steps
  per second (runs x steps / wall time).
* wind: :func:`simulate_wind` with the shipped W1 table and the shipped W2 table (nearest)
  from random states in r in [0.5, 3] m, every run flown to the target or to 60 s (the
  ``throughput`` case of ``bench/wind_monte_carlo.py``).  Figure: vehicle-steps per second
  (steps of the runs still flying / wall time).

Each case runs both backends on the same seed, checks that they agree (the largest difference
is printed), and prints both figures and their ratio.  Wall time is the best of ``--repeat``
(5) runs (the NumPy path once at 2000 runs: it takes seconds); the CPU time of the process is
printed beside it, since the machine may be shared (its load average is printed too).  The
kernels are compiled (or loaded from numba's disk cache) before timing; that time is printed
separately.  Fails if a compiled figure at 200 runs is below ``--min-rate`` (10 M/s).

Usage::

    python bench/monte_carlo_kernels.py [--repeat N] [--min-rate R] [--json PATH] [--plot PNG]
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np
from tqdm import tqdm

from _report import finish, host
from sdc_guidance.mca.grid import Axis, Boundary, Grid
from sdc_guidance.models.wind import WindW1Parameters, WindW2Parameters
from sdc_guidance.policy.defaults import load_default_tracking_table
from sdc_guidance.policy.table import PolicyTable
from sdc_guidance.policy.tracking_law import TrackingLaw
from sdc_guidance.policy.wind_law import TableWindLaw, load_default_wind_table
from sdc_guidance.sim.observation import ExponentialObservation
from sdc_guidance.sim.targets import BrownianTarget
from sdc_guidance.sim.tracking_run import simulate_tracking, table_controller
from sdc_guidance.sim.wind_run import simulate_wind


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    # a compiled 200-run case takes ~60 ms: on a shared machine 3 runs were not enough for one
    # without another process on the other core
    parser.add_argument('--repeat', type=int, default=5, help='timed runs per case (best kept)')
    parser.add_argument('--min-rate', type=float, default=10e6,
                        help='least compiled run-steps/s at 200 runs')
    parser.add_argument('--json', metavar='PATH')
    parser.add_argument('--plot', metavar='PATH', help='bar chart of the rates (PNG)')
    return parser.parse_args(argv)


def plot(record: dict, path: str) -> None:
    """Both backends' rates per case, wall time and CPU time, on a log axis."""
    cases = record['cases']
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    names = [c['case'].replace(', ', '\n', 1) for c in cases]
    y = np.arange(len(cases))
    fig, ax = plt.subplots(figsize=(10, 0.9 * len(cases) + 1.5))
    for offset, key, label in ((-0.3, 'numpy_per_s', 'NumPy, wall'),
                               (-0.1, 'numpy_per_cpu_s', 'NumPy, CPU'),
                               (0.1, 'compiled_per_s', 'compiled, wall'),
                               (0.3, 'compiled_per_cpu_s', 'compiled, CPU')):
        ax.barh(y + offset, [c[key] for c in cases], height=0.2, label=label)
    for k, c in enumerate(cases):
        ax.text(c['compiled_per_s'], k + 0.1, f" {c['ratio']:.1f}x", va='center', fontsize=8)
    ax.axvline(10e6, color='k', linestyle=':', label='10 M/s')
    ax.set_xscale('log')
    ax.set_yticks(y, names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel('run-steps (tracking) or vehicle-steps (wind) per second')
    load = record['uptime_after'].rpartition('load average:')[2].strip()
    ax.set_title(f'Monte Carlo kernels on {os.cpu_count()} CPUs, load average {load}',
                 fontsize=10)
    ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f'wrote {path}')


def loss_table() -> PolicyTable:
    """An (r, phi, tau) table shaped like the built-in observation-loss tables (the kernel's
    cost does not depend on the values; solving a real one takes minutes)."""
    grid = Grid([Axis('r', 10.0, 90.0, 161, unit='m'), Axis.periodic_angle('phi', 128),
                 Axis('tau', 0.0, 30.0, 31, Boundary.REFLECTIVE, Boundary.REFLECTIVE, 's')])
    base = load_default_tracking_table()[0].control
    control = np.repeat(base[:, :, None], 31, axis=2) * np.linspace(1.0, 0.5, 31)
    return PolicyTable(grid=grid, control=control, value=np.zeros(grid.shape),
                       control_set=np.linspace(-1.0, 1.0, 21), problem='tracking',
                       parameters={'max_turn_rate': 1.0}, solver={})


def timed(fn, repeat: int):
    """(result, best wall s, CPU s of that run)."""
    best = None
    for _ in range(repeat):
        wall, cpu = time.perf_counter(), time.process_time()
        result = fn()
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        if best is None or wall < best[1]:
            best = (result, wall, cpu)
    return best


def tracking_case(law, n_runs, observation, backend):
    return lambda: simulate_tracking(table_controller(law), BrownianTarget(5.0), n_runs, 200.0,
                                     10.0, 1.0, observation=observation, seed=1,
                                     backend=backend)


def tracking_difference(a, b) -> float:
    if not np.array_equal(a.seen, b.seen):
        return float('inf')
    return max(float(np.max(np.abs(getattr(a, f) - getattr(b, f))))
               for f in ('vehicle_x', 'vehicle_y', 'heading', 'target_x', 'distance',
                         'distance_to_last_seen', 'turn_rate'))


def wind_case(law, wind, state, backend):
    return lambda: simulate_wind(law, wind, state, state.shape[1], horizon=60.0, seed=1,
                                 backend=backend)


def wind_difference(a, b) -> float:
    if not (np.array_equal(a.hit, b.hit) and np.array_equal(a.first_pass, b.first_pass)):
        return float('inf')
    return float(np.max(np.abs(a.hitting_time[a.hit] - b.hitting_time[a.hit]), initial=0.0))


def main(argv=None) -> int:
    args = parse_args(argv)
    record = {'host': host(), 'uptime_before': subprocess.run(
        ['uptime'], capture_output=True, text=True).stdout.strip(), 'cases': []}
    print(record['uptime_before'])
    tracking = TrackingLaw(load_default_tracking_table()[0], 'linear')
    lossy = TrackingLaw(loss_table(), 'linear')
    loss = ExponentialObservation(0.05, 0.5)
    w1 = TableWindLaw(load_default_wind_table('wind_w1')[0])
    w2 = TableWindLaw(load_default_wind_table('wind_w2')[0])
    rng = np.random.default_rng(0)

    def starts(n, ndim):
        rows = [rng.uniform(0.5, 3.0, n), rng.uniform(-np.pi, np.pi, n)]
        return np.stack(rows + ([rng.uniform(-np.pi, np.pi, n)] if ndim == 3 else []))

    steps = int(round(200.0 / 0.05))
    w1_wind, w2_wind = WindW1Parameters(), WindW2Parameters()
    cases = []  # name, unit, factory of the closure of a backend, runs
    for n in (200, 2000):
        cases += [
            (f'tracking, {n} runs', 'run-steps',
             (lambda n: lambda b: tracking_case(tracking, n, None, b))(n), n),
            (f'tracking with observation loss (r, phi, tau), {n} runs', 'run-steps',
             (lambda n: lambda b: tracking_case(lossy, n, loss, b))(n), n),
            (f'wind W1 table, {n} runs', 'vehicle-steps',
             (lambda s: lambda b: wind_case(w1, w1_wind, s, b))(starts(n, 2)), n),
            (f'wind W2 table, {n} runs', 'vehicle-steps',
             (lambda s: lambda b: wind_case(w2, w2_wind, s, b))(starts(n, 3)), n),
        ]
    start = time.perf_counter()
    tracking_case(lossy, 2, loss, 'compiled')()        # compile or load every kernel
    wind_case(w1, WindW1Parameters(), starts(2, 2), 'compiled')()
    wind_case(w2, WindW2Parameters(), starts(2, 3), 'compiled')()
    record['compile_or_load_s'] = time.perf_counter() - start
    print(f"kernels compiled or loaded from the cache in {record['compile_or_load_s']:.1f} s")
    failures = []
    for name, unit, factory, n_runs in tqdm(cases, desc='cases', leave=False):
        results = {}
        for backend in ('numpy', 'compiled'):
            # the NumPy path once at 2000 runs: it takes seconds
            repeat = 1 if backend == 'numpy' and n_runs >= 2000 else args.repeat
            results[backend] = timed(factory(backend), repeat)
        rates = {}
        for backend, (runs, wall, cpu) in results.items():
            work = n_runs * steps if unit == 'run-steps' else runs.vehicle_steps
            rates[backend] = (work / wall, work / cpu)
        a, b = results['numpy'][0], results['compiled'][0]
        difference = tracking_difference(a, b) if unit == 'run-steps' else wind_difference(a, b)
        ratio = rates['compiled'][0] / rates['numpy'][0]
        tqdm.write(f'{name}: numpy {rates["numpy"][0]:.3g} {unit}/s '
                   f'(CPU {rates["numpy"][1]:.3g}), '
                   f'compiled {rates["compiled"][0]:.3g} {unit}/s (CPU {rates["compiled"][1]:.3g})'
                   f', ratio {ratio:.1f}x; largest difference {difference:.2g}')
        record['cases'].append({'case': name, 'unit': unit, 'numpy_per_s': rates['numpy'][0],
                                'numpy_per_cpu_s': rates['numpy'][1],
                                'compiled_per_s': rates['compiled'][0],
                                'compiled_per_cpu_s': rates['compiled'][1], 'ratio': ratio,
                                'largest_difference': difference})
        if difference > 1e-12:
            failures.append(f'{name}: backends differ by {difference:.2g}')
        if n_runs == 200 and rates['compiled'][0] < args.min_rate:
            failures.append(f'{name}: compiled {rates["compiled"][0]:.3g} {unit}/s < '
                            f'{args.min_rate:.3g}')
    record['uptime_after'] = subprocess.run(['uptime'], capture_output=True,
                                            text=True).stdout.strip()
    print(record['uptime_after'])
    if args.plot:
        plot(record, args.plot)
    return finish(record, failures, args.json)


if __name__ == '__main__':
    sys.exit(main())
