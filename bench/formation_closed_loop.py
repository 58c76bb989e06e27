"""Closed-loop Monte Carlo of the five-agent pentagon (seed §6.5, Figs. 6.4–6.7, 6.9).

    python bench/formation_closed_loop.py [--runs 20] [--out DIR]

* CUF from seeded random starts at 2.5 m/s for 40 s vs the reference law alone for 60 s
  (same starts, same noise): fraction of runs reaching the formation set (6.63), reach times,
  closest approach of any pair.
* IH from starts at 1 m/s for 30 s vs the reference law: largest distance error at 30 s and
  the realised discounted cost (6.17).
* Morph (Fig. 6.9): CUF from a settled pentagon (exact vertices, aligned headings, 2.5 m/s)
  to the line δ_mn = 5|m − n| at t = 0.

Writes formation_closed_loop.json and formation_closed_loop.png (error vs time).
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from sdc_guidance.models.team import FormationParameters, line_distances, pentagon_distances
from sdc_guidance.sim.team_run import label_around_centroid, random_starts, simulate_team


def summary(run, horizon=None):
    reach = run.reach_time
    return {'reached_fraction': float(np.isfinite(reach).mean()),
            'reach_time_median_s': float(np.median(reach[np.isfinite(reach)]))
            if np.isfinite(reach).any() else None,
            'min_pair_distance_m': float(run.min_distance.min()),
            'final_error_median_m': float(np.median(run.error()[:, -1])),
            'final_error_max_m': float(np.max(run.error()[:, -1])),
            'cost_median': float(np.median(run.cost))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=20)
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--stages', default='cuf,ih,morph', help='comma-separated subset to run')
    ap.add_argument('--out', default=os.path.join(os.path.dirname(__file__), 'results'))
    a = ap.parse_args()
    p = FormationParameters()
    D = pentagon_distances()
    stages = set(a.stages.split(','))
    path = os.path.join(a.out, 'formation_closed_loop.json')
    out = json.load(open(path)) if os.path.exists(path) else {}
    out['runs'] = a.runs
    runs = {}
    start = label_around_centroid(random_starts(a.runs, 5, np.random.default_rng(a.seed), 2.5))
    for key, mode, dur in (('reference_2.5', 'reference', 60.0), ('cuf_2.5', 'cuf', 40.0)):
        if 'cuf' not in stages:
            break
        t = time.time()
        runs[key] = simulate_team(mode, start, D, dur, p, seed=a.seed + 1, progress=True)
        out[key] = dict(summary(runs[key]), wall_s=time.time() - t)
        print(key, json.dumps(out[key]))
    slow = label_around_centroid(random_starts(a.runs, 5, np.random.default_rng(a.seed + 2), 1.0))
    for key, mode in (('reference_1.0', 'reference'), ('ih_1.0', 'ih')):
        if 'ih' not in stages:
            break
        t = time.time()
        runs[key] = simulate_team(mode, slow, D, 30.0, p, seed=a.seed + 3, progress=True)
        out[key] = dict(summary(runs[key]), wall_s=time.time() - t)
        print(key, json.dumps(out[key]))
    if 'ih' in stages:
        out['ih_cost_below_reference_fraction'] = float(
            np.mean(runs['ih_1.0'].cost < runs['reference_1.0'].cost))
    if 'morph' in stages:
        # a settled pentagon: vertices of side 5 in index order, common heading and speed
        ang = 2 * np.pi * np.arange(5) / 5
        radius = 5.0 / (2 * np.sin(np.pi / 5))
        pent = np.column_stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(5),
                                np.full(5, 2.5)])
        morph_runs = max(2, a.runs // 5)
        line = line_distances(5, 5.0)
        runs['morph'] = simulate_team('cuf', np.repeat(pent[None], morph_runs, 0), line, 30.0, p,
                                      seed=a.seed + 4, progress=True)
        out['morph_line_cuf'] = dict(summary(runs['morph']), runs=morph_runs)
        print('morph', json.dumps(out['morph_line_cuf']))
    os.makedirs(a.out, exist_ok=True)
    with open(path, 'w') as f:
        json.dump(out, f, indent=2)
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, keys, title in ((axes[0], ('reference_2.5', 'cuf_2.5'), 'CUF vs reference, 2.5 m/s'),
                            (axes[1], ('reference_1.0', 'ih_1.0'), 'IH vs reference, 1 m/s'),
                            (axes[2], ('morph',), 'morph pentagon → line (CUF)')):
        for key in keys:
            if key not in runs:
                continue
            e = runs[key].error()
            ax.plot(runs[key].t, np.median(e, 0), label=f'{key} median')
            ax.fill_between(runs[key].t, *np.percentile(e, [10, 90], 0), alpha=0.2)
        ax.set_yscale('log'); ax.set_xlabel('t, s'); ax.set_ylabel('max |r − δ|, m')
        ax.set_title(title); ax.legend(); ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, 'formation_closed_loop.png'), dpi=110)


if __name__ == '__main__':
    main()
