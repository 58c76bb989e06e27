"""Time one agent's formation correction: fast URTS vs the filterpy reference, same run.

    python bench/formation_control.py [--solves 100] [--reference-solves 5] [--out DIR]

Prints the median time per solve of IH (Algorithm 2, T = 10 s) and CUF (Algorithm 1, all ten
horizons) at M = 4 neighbours, the filterpy reference implementation of the same smoother on
the same states, their ratio, and how the fast solve grows with M = 1 … 8
(``formation_control_scaling.png``).  States are seeded random pentagon-task views.
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
from tqdm import tqdm

from sdc_guidance.models.team import FormationParameters, agent_views, complete_neighbours
from sdc_guidance.smoothing import path_integral as pi


def views(rng, m, count):
    out = []
    for _ in range(count):
        team = np.column_stack([rng.uniform(-10, 10, m + 1), rng.uniform(-10, 10, m + 1),
                                rng.uniform(-0.8, 0.8, m + 1), np.full(m + 1, 2.5)])
        out.append(agent_views(team, complete_neighbours(m + 1))[0])
    return np.stack(out), rng.uniform(5.0, 8.1, (count, m))


def median_time(fn, xs, ds, label):
    times = []
    for x, d in tqdm(list(zip(xs, ds)), desc=label, leave=False):
        t = time.perf_counter()
        fn(x, d)
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--solves', type=int, default=100)
    ap.add_argument('--reference-solves', type=int, default=5)
    ap.add_argument('--scaling-solves', type=int, default=30)
    ap.add_argument('--out', default=os.path.join(os.path.dirname(__file__), 'results'))
    a = ap.parse_args()
    p = FormationParameters()
    rng = np.random.default_rng(0)
    xs, ds = views(rng, 4, a.solves)
    fast = {
        'ih': lambda x, d: pi.ih_control(x[None], d[None], p),
        'cuf': lambda x, d: pi.cuf_control(x[None], d[None], p)}
    ref = {'ih': lambda x, d: pi.reference_ih_control(x, d, p),
           'cuf': lambda x, d: pi.reference_cuf_control(x, d, p)}
    for f in fast.values():
        f(xs[0], ds[0])                      # warm-up (imports, LAPACK)
    result = {'machine_cores': os.cpu_count(), 'M': 4, 'solves': a.solves,
              'reference_solves': a.reference_solves}
    for mode in ('ih', 'cuf'):
        tf = median_time(fast[mode], xs, ds, f'{mode} fast')
        tr = median_time(ref[mode], xs[:a.reference_solves], ds[:a.reference_solves],
                         f'{mode} filterpy')
        dev = max(np.abs(fast[mode](x, d).u[0] - ref[mode](x, d)).max()
                  for x, d in zip(xs[:2], ds[:2]))
        result[mode] = {'fast_median_ms': 1e3 * tf, 'filterpy_median_ms': 1e3 * tr,
                        'speedup': tr / tf, 'max_abs_difference': float(dev)}
        print(f'{mode.upper()}, M = 4: fast {1e3 * tf:.1f} ms (median of {a.solves}), '
              f'filterpy reference {1e3 * tr:.0f} ms (median of {a.reference_solves}), '
              f'{tr / tf:.0f}x faster, controls agree to {dev:.1e}')
    scaling = {'M': list(range(1, 9)), 'ih_ms': [], 'cuf_ms': []}
    for m in scaling['M']:
        xs_m, ds_m = views(rng, m, a.scaling_solves)
        for mode in ('ih', 'cuf'):
            scaling[f'{mode}_ms'].append(1e3 * median_time(fast[mode], xs_m, ds_m, f'{mode} M={m}'))
        print(f'M = {m}: IH {scaling["ih_ms"][-1]:.1f} ms, CUF {scaling["cuf_ms"][-1]:.1f} ms')
    result['scaling'] = scaling
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, 'formation_control.json'), 'w') as f:
        json.dump(result, f, indent=2)
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(scaling['M'], scaling['ih_ms'], 'o-', label='IH (T = 10 s)')
    ax.plot(scaling['M'], scaling['cuf_ms'], 's-', label='CUF (10 horizons)')
    ax.set_xlabel('neighbours M'); ax.set_ylabel('median time per solve, ms')
    ax.grid(alpha=0.3); ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, 'formation_control_scaling.png'), dpi=120)
    print('wrote', os.path.join(a.out, 'formation_control.json'))


if __name__ == '__main__':
    main()
