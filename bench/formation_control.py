#!/usr/bin/env python3
"""Time one agent's formation correction: compiled URTS, NumPy URTS and filterpy, same run.

    python bench/formation_control.py [--solves 100] [--reference-solves 5] [--out DIR]

Issue 5 (dissertation ch. 6): one agent's control with M = 4 neighbours, IH (Algorithm 2, T = 10 s)
≤ 10 ms and CUF (Algorithm 1, all ten horizons) ≤ 40 ms, median of ≥ 100 solves, ≥ 15× faster
than the filterpy reference implementation of the same smoother measured in this run.

Prints, for M = 4, the median time per solve of

* the compiled smoother (``backend='numba'``, :mod:`sdc_guidance.smoothing.compiled`),
* the NumPy smoother (``backend='numpy'``, :mod:`sdc_guidance.smoothing.urts`), interleaved
  with the compiled one on the same states, so both see the same machine load,
* the filterpy reference (``reference_ih_control`` / ``reference_cuf_control``) on the first
  ``--reference-solves`` of the same states,

their ratios and the largest difference of the controls; then the node's CUF call (with the
predicted trajectory and its likeliest horizon), batches of B agents × runs in one call (the
Monte Carlo case), how the time grows with M = 1 … 8 (``formation_control_scaling.png``), and
numba's compile time in fresh processes (cold: an empty cache; cached: loaded from it).
Writes ``formation_control.json`` in ``--out``; exits 1 if a target of the issue is missed.
States are seeded random pentagon-task views; the 1-min load average is recorded at the
start and the end (the machine is shared: a figure means little without it).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from tqdm import tqdm

from _report import finish, host
from sdc_guidance.models.team import FormationParameters, agent_views, complete_neighbours
from sdc_guidance.smoothing import path_integral as pi

BACKENDS = ('numba', 'numpy')
TARGET_MS = {'ih': 10.0, 'cuf': 40.0}
MIN_SPEEDUP = 15.0
MAX_DIFFERENCE = 1e-8


def views(rng, m, count):
    out = []
    for _ in range(count):
        team = np.column_stack([rng.uniform(-10, 10, m + 1), rng.uniform(-10, 10, m + 1),
                                rng.uniform(-0.8, 0.8, m + 1), np.full(m + 1, 2.5)])
        out.append(agent_views(team, complete_neighbours(m + 1))[0])
    return np.stack(out), rng.uniform(5.0, 8.1, (count, m))


def solvers(p: FormationParameters, trajectories: bool = False):
    """mode -> implementation -> f(x (B, n), δ (B, M)) -> u (B, 2 + 2M)."""
    out = {}
    for mode in ('ih', 'cuf'):
        out[mode] = {b: (lambda x, d, mode=mode, b=b:
                         pi.control(mode, x, d, p, trajectories, backend=b).u)
                     for b in BACKENDS}
        ref = pi.reference_ih_control if mode == 'ih' else pi.reference_cuf_control
        out[mode]['filterpy'] = lambda x, d, ref=ref: ref(x[0], d[0], p)[None]
    return out


def interleaved_medians(fns: dict, xs, ds, label: str, batch: int = 1) -> dict:
    """Median seconds per call of each function, the functions called in turn on each state."""
    times = {name: [] for name in fns}
    for i in tqdm(range(0, len(xs) - batch + 1, batch), desc=label, leave=False):
        x, d = xs[i:i + batch], ds[i:i + batch]
        for name, fn in fns.items():
            t = time.perf_counter()
            fn(x, d)
            times[name].append(time.perf_counter() - t)
    return {name: float(np.median(v)) for name, v in times.items()}


_COMPILE = ('import time; t = time.perf_counter(); '
            'from sdc_guidance.smoothing import compiled; i = time.perf_counter() - t; '
            'print(i, compiled.warm_up(), compiled.cache_dir())')


def compile_times() -> dict:
    """numba's start-up in a new process with an empty cache (cold) and then with it filled
    (cached): import of the compiled module and :func:`compiled.warm_up`, s."""
    out = {}
    with tempfile.TemporaryDirectory(prefix='sdc-numba-cache-') as cache:
        env = {**os.environ, 'NUMBA_CACHE_DIR': cache}
        env.pop(pi.BACKEND_ENV, None)
        for label in ('cold', 'cached'):
            r = subprocess.run([sys.executable, '-c', _COMPILE], env=env, capture_output=True,
                               text=True, timeout=900, check=True)
            imp, warm, where = r.stdout.split()
            assert where.startswith(cache), where
            out[label] = {'import_s': float(imp), 'warm_up_s': float(warm)}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--solves', type=int, default=100,
                    help='states timed at M = 4 for the compiled and NumPy paths (default 100)')
    ap.add_argument('--reference-solves', type=int, default=5,
                    help='of them, states timed for filterpy as well (default 5)')
    ap.add_argument('--scaling-solves', type=int, default=30,
                    help='states per M of the M = 1 … 8 scaling (default 30)')
    ap.add_argument('--batch-solves', type=int, default=10,
                    help='calls per batch size of the batched (B > 1) timing (default 10)')
    ap.add_argument('--no-compile-time', action='store_true',
                    help='skip the fresh-process compile-time measurement')
    ap.add_argument('--out', default=os.path.join(os.path.dirname(__file__), 'results'))
    a = ap.parse_args()
    if pi.BACKEND != 'numba':
        print(f'numba is not importable here ({pi.BACKEND_ENV} or a missing install): the '
              'compiled smoother cannot be timed', file=sys.stderr)
        return 1
    load_start = os.getloadavg()[0]
    print(f'load average (1 min) at the start: {load_start:.2f} on {os.cpu_count()} cores')
    p = FormationParameters()
    rng = np.random.default_rng(0)
    xs, ds = views(rng, 4, a.solves)
    fns = solvers(p)
    print(f'compiled smoother ready in {pi.warm_up():.2f} s (numba cache of this checkout)')
    for mode in fns:                                   # first calls: imports, caches, LAPACK
        for b in BACKENDS:
            fns[mode][b](xs[:1], ds[:1])

    result = {'M': 4, 'solves': a.solves, 'reference_solves': a.reference_solves,
              'targets_ms': TARGET_MS, 'min_speedup': MIN_SPEEDUP,
              'load_average_1min_start': load_start}
    failures = []
    for mode in ('ih', 'cuf'):
        t = interleaved_medians({b: fns[mode][b] for b in BACKENDS}, xs, ds, f'{mode} M=4')
        r = a.reference_solves
        tr = interleaved_medians({'filterpy': fns[mode]['filterpy'], 'numba': fns[mode]['numba']},
                                 xs[:r], ds[:r], f'{mode} filterpy')['filterpy']
        us = {b: np.concatenate([fns[mode][b](xs[i:i + 1], ds[i:i + 1]) for i in range(r)])
              for b in BACKENDS}
        ref = np.concatenate([fns[mode]['filterpy'](xs[i:i + 1], ds[i:i + 1]) for i in range(r)])
        dev_ref = float(np.abs(us['numba'] - ref).max())
        dev_np = float(np.abs(us['numba'] - us['numpy']).max())
        rec = {'compiled_median_ms': 1e3 * t['numba'], 'numpy_median_ms': 1e3 * t['numpy'],
               'filterpy_median_ms': 1e3 * tr, 'speedup_vs_filterpy': tr / t['numba'],
               'speedup_vs_numpy': t['numpy'] / t['numba'],
               'numpy_speedup_vs_filterpy': tr / t['numpy'],
               'max_abs_difference_vs_filterpy': dev_ref,
               'max_abs_difference_vs_numpy': dev_np}
        result[mode] = rec
        print(f'{mode.upper()}, M = 4: compiled {1e3 * t["numba"]:.2f} ms, NumPy '
              f'{1e3 * t["numpy"]:.1f} ms (medians of {a.solves}), filterpy reference '
              f'{1e3 * tr:.0f} ms (median of {r}): {tr / t["numba"]:.0f}x faster than filterpy, '
              f'{t["numpy"] / t["numba"]:.1f}x than NumPy; controls agree with filterpy to '
              f'{dev_ref:.1e}, with NumPy to {dev_np:.1e}')
        if 1e3 * t['numba'] > TARGET_MS[mode]:
            failures.append(f'{mode} {1e3 * t["numba"]:.1f} ms > {TARGET_MS[mode]:g} ms')
        if tr / t['numba'] < MIN_SPEEDUP:
            failures.append(f'{mode} speed-up {tr / t["numba"]:.1f} < {MIN_SPEEDUP:g}')
        if not dev_ref <= MAX_DIFFERENCE:
            failures.append(f'{mode} differs from filterpy by {dev_ref:.1e}')

    node = solvers(p, trajectories=True)['cuf']
    t = interleaved_medians({b: node[b] for b in BACKENDS}, xs, ds, 'cuf node call')
    result['cuf_with_trajectory'] = {f'{b}_median_ms': 1e3 * t[b] for b in BACKENDS}
    print(f'CUF as the node calls it (+ predicted path, likeliest horizon): compiled '
          f'{1e3 * t["numba"]:.2f} ms, NumPy {1e3 * t["numpy"]:.1f} ms')

    batches = {'B': [1, 5, 20], 'ih_ms': {b: [] for b in BACKENDS},
               'cuf_ms': {b: [] for b in BACKENDS}}
    for B in batches['B']:
        xb, db = views(rng, 4, B * a.batch_solves)
        for mode in ('ih', 'cuf'):
            t = interleaved_medians({b: fns[mode][b] for b in BACKENDS}, xb, db,
                                    f'{mode} B={B}', batch=B)
            for b in BACKENDS:
                batches[f'{mode}_ms'][b].append(1e3 * t[b])
        print(f'batch of B = {B} agents in one call, M = 4: IH compiled '
              f'{batches["ih_ms"]["numba"][-1]:.1f} ms / NumPy {batches["ih_ms"]["numpy"][-1]:.1f}'
              f' ms, CUF compiled {batches["cuf_ms"]["numba"][-1]:.1f} ms / NumPy '
              f'{batches["cuf_ms"]["numpy"][-1]:.1f} ms')
    result['batch'] = batches

    scaling = {'M': list(range(1, 9)), 'ih_ms': {b: [] for b in BACKENDS},
               'cuf_ms': {b: [] for b in BACKENDS}}
    for m in scaling['M']:
        xs_m, ds_m = views(rng, m, a.scaling_solves)
        for mode in ('ih', 'cuf'):
            t = interleaved_medians({b: fns[mode][b] for b in BACKENDS}, xs_m, ds_m,
                                    f'{mode} M={m}')
            for b in BACKENDS:
                scaling[f'{mode}_ms'][b].append(1e3 * t[b])
        print(f'M = {m} (n = {2 + 4 * m}): IH compiled {scaling["ih_ms"]["numba"][-1]:.2f} ms, '
              f'CUF compiled {scaling["cuf_ms"]["numba"][-1]:.2f} ms; NumPy '
              f'{scaling["ih_ms"]["numpy"][-1]:.1f} / {scaling["cuf_ms"]["numpy"][-1]:.1f} ms')
    result['scaling'] = scaling

    if not a.no_compile_time:
        result['compile'] = compile_times()
        c = result['compile']
        print(f'numba start-up in a new process: cold (empty cache) import '
              f'{c["cold"]["import_s"]:.1f} s + compile {c["cold"]["warm_up_s"]:.1f} s; cached '
              f'import {c["cached"]["import_s"]:.1f} s + load {c["cached"]["warm_up_s"]:.2f} s')
    result['load_average_1min_end'] = os.getloadavg()[0]
    result['host'] = host()
    print(f'load average (1 min) at the end: {result["load_average_1min_end"]:.2f}')

    os.makedirs(a.out, exist_ok=True)
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for mode, marker, label in (('ih', 'o', 'IH (T = 10 s)'), ('cuf', 's', 'CUF (10 horizons)')):
        ax.plot(scaling['M'], scaling[f'{mode}_ms']['numba'], marker + '-',
                label=f'{label}, compiled')
        ax.plot(scaling['M'], scaling[f'{mode}_ms']['numpy'], marker + '--', mfc='none',
                label=f'{label}, NumPy')
    for mode, ls in (('ih', ':'), ('cuf', '-.')):
        ax.axhline(TARGET_MS[mode], color='grey', ls=ls, lw=0.8)
        ax.text(8, TARGET_MS[mode], f'{mode.upper()} target (M = 4)', ha='right', va='bottom',
                fontsize=7, color='grey')
    ax.set_yscale('log')
    ax.set_xlabel('neighbours M (state size n = 2 + 4M)')
    ax.set_ylabel('median time per solve, ms')
    ax.grid(alpha=0.3, which='both')
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, 'formation_control_scaling.png'), dpi=120)
    return finish(result, failures, os.path.join(a.out, 'formation_control.json'))


if __name__ == '__main__':
    sys.exit(main())
