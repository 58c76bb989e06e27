"""Closed-loop Monte Carlo of the five-agent pentagon (dissertation §6.5, Figs. 6.4–6.7, 6.9).

    python bench/formation_closed_loop.py [--runs 20] [--out DIR]

* CUF from seeded random starts at 2.5 m/s for 40 s vs the reference law alone for 60 s
  (same starts, same noise): fraction of runs reaching the formation set (6.63), reach times,
  closest approach of any pair.
* IH at 1 m/s for 30 s vs the reference law (same starts, same noise), in one batch: runs
  from random starts (realised discounted cost (6.17), both accountings, paired; largest
  distance error at 30 s) and runs from an exact pentagon ("keeps the pentagon": error at 30 s
  against the linearised noise-spread bound of sdc_guidance.models.team_linear).
* Morph (Fig. 6.9): from a settled pentagon (exact vertices, aligned headings, 1 m/s as in
  Fig. 6.6) to the line δ_mn = 5|m − n| at t = 0, CUF for 60 s, with the reference control
  dropped as the dissertation does (noisy and noise-free truth) and, for contrast, kept.

Writes formation_closed_loop.json (merged: a subset of --stages updates its keys only) and, when
every stage ran, formation_closed_loop.png (error vs time).
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
from scipy import stats

from sdc_guidance.laws.flocking import FlockingGains
from sdc_guidance.models.geometry import wrap_to_pi
from sdc_guidance.models.team import (FormationParameters, line_distances, pentagon_distances,
                                      team_distances)
from sdc_guidance.models.team_linear import distance_error_std, regular_polygon, union_bound
from sdc_guidance.smoothing import path_integral
from sdc_guidance.sim.team_run import (label_around_centroid, random_starts, settled_start,
                                       simulate_team)


def summary(run, horizon=None):
    reach = run.reach_time
    return {'reached_fraction': float(np.isfinite(reach).mean()),
            'reach_time_median_s': float(np.median(reach[np.isfinite(reach)]))
            if np.isfinite(reach).any() else None,
            'min_pair_distance_m': float(run.min_distance.min()),
            'final_error_median_m': float(np.median(run.error()[:, -1])),
            'final_error_max_m': float(np.max(run.error()[:, -1])),
            'cost_median': float(np.median(run.cost))}


def paired(a, b) -> dict:
    """Paired relative difference a/b − 1: mean, SE, 99 % one-sided upper t limit, share < 0."""
    d = np.asarray(a) / np.asarray(b) - 1.0
    se = d.std(ddof=1) / np.sqrt(d.size)
    return {'mean': float(d.mean()), 'se': float(se),
            'upper_99': float(d.mean() + stats.t.ppf(0.99, d.size - 1) * se),
            'fraction_below_zero': float(np.mean(d < 0))}


def binding(run, p) -> dict:
    """Share of the last 45 s in which each tolerance of (6.63) holds for every pair."""
    st = run.states[:, -450:]
    n = st.shape[-2]
    off = ~np.eye(n, dtype=bool)
    r_err = np.where(off, np.abs(team_distances(st) - run.distances), 0).max((-1, -2))
    th = st[..., 2]
    th_err = np.abs(wrap_to_pi(th[..., :, None] - th[..., None, :])).max((-1, -2))
    v = st[..., 3]
    v_err = np.abs(v[..., :, None] - v[..., None, :]).max((-1, -2))
    return {'r_within_eps': float(np.mean(r_err <= p.eps_r)),
            'theta_within_eps': float(np.mean(th_err <= p.eps_theta)),
            'v_within_eps': float(np.mean(v_err <= p.eps_v)),
            'all_within': float(run.formation[:, -450:].mean()),
            'median_max_speed_difference_m_s': float(np.median(v_err)),
            'final_mean_speed_range_m_s': [float(run.states[:, -1, :, 3].mean(-1).min()),
                                           float(run.states[:, -1, :, 3].mean(-1).max())]}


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
    out['smoother_backend'] = getattr(path_integral, 'BACKEND', 'numpy')
    runs = {}
    start = label_around_centroid(random_starts(a.runs, 5, np.random.default_rng(a.seed), 2.5))
    for key, mode, dur in (('reference_2.5', 'reference', 60.0), ('cuf_2.5', 'cuf', 40.0)):
        if 'cuf' not in stages:
            break
        t = time.time()
        runs[key] = simulate_team(mode, start, D, dur, p, seed=a.seed + 1, progress=True)
        out[key] = dict(summary(runs[key]), wall_s=time.time() - t)
        print(key, json.dumps(out[key]))
    n = a.runs
    slow = label_around_centroid(random_starts(n, 5, np.random.default_rng(a.seed + 2), 1.0))
    pent = regular_polygon(5, 5.0)
    batch = np.concatenate([slow, settled_start(pent, 1.0, n)])
    for key, mode in (('reference_1.0', 'reference'), ('ih_1.0', 'ih')):
        if 'ih' not in stages:
            break
        t = time.time()
        runs[key] = simulate_team(mode, batch, D, 30.0, p, seed=a.seed + 3, progress=True)
        whole = runs[key]
        runs[key], runs[key + '_kept'] = whole.select(slice(0, n)), whole.select(slice(n, None))
        out[key] = dict(summary(runs[key]), wall_s=time.time() - t, runs_in_batch=2 * n)
        print(key, json.dumps(out[key]))
    if 'ih' in stages:
        ih, ref = runs['ih_1.0'], runs['reference_1.0']
        out.pop('ih_cost_below_reference_fraction', None)
        # runs in which an agent reverses (v < 0) under either law: the reference law's
        # velocity alignment and the heading/speed terms of (6.15) disagree there (README)
        fwd = (ih.states[..., 3].min(axis=(1, 2)) > 0) & (ref.states[..., 3].min(axis=(1, 2)) > 0)
        out['ih_vs_reference_random_starts'] = {
            'cost': paired(ih.cost, ref.cost), 'link_cost': paired(ih.link_cost, ref.link_cost),
            'error_30s': paired(ih.error()[:, -1], ref.error()[:, -1]),
            'runs_without_reversing_agent': int(fwd.sum()),
            'cost_without_reversing': paired(ih.cost[fwd], ref.cost[fwd]),
            'link_cost_without_reversing': paired(ih.link_cost[fwd], ref.link_cost[fwd]),
            'cost_relative_per_run': (ih.cost / ref.cost - 1).round(5).tolist()}
        predicted = distance_error_std(pent, D, 0.0, 1.0, p.gains, p.dt, p.sigma_theta,
                                       p.sigma_v, 300)
        bound = union_bound(predicted, 0.01)
        iu = np.triu_indices(5, 1)
        kept = {}
        for key in ('ih_1.0_kept', 'reference_1.0_kept'):
            e = team_distances(runs[key].states[:, -1]) - D
            err = runs[key].error()[:, -1]
            kept[key] = {'error_30s_median_m': float(np.median(err)),
                         'error_30s_max_m': float(err.max()),
                         'runs_above_bound': int(np.sum(err > bound)),
                         'rms_over_predicted_std_per_pair':
                             (np.sqrt(np.mean(e[:, iu[0], iu[1]] ** 2, 0))
                              / predicted[iu]).round(3).tolist(),
                         'time_in_formation_set': float(runs[key].formation.mean())}
        out['ih_keeps_pentagon'] = dict(kept, bound_m=float(bound), alpha=0.01,
                                        predicted_std_m=predicted[iu].round(4).tolist())
        print(json.dumps(out['ih_vs_reference_random_starts']))
        print(json.dumps(out['ih_keeps_pentagon']))
    if 'morph' in stages:
        line = line_distances(5, 5.0)
        morph_runs = max(2, a.runs // 2)
        settled = settled_start(pent, 1.0, morph_runs)
        dropped = FormationParameters(gains=FlockingGains(k_p=0.0, k_v=0.0))
        for key, prm, noise in (('morph', dropped, True), ('morph_noise_free', dropped, False),
                                ('morph_reference_kept', p, True),
                                ('morph_reference_kept_noise_free', p, False)):
            t = time.time()
            start = settled if noise else settled[:1]
            runs[key] = simulate_team('cuf', start, line, 60.0, prm, seed=a.seed + 4,
                                      noise=noise, progress=True)
            reach = runs[key].reach_time
            out[key] = dict(summary(runs[key]), runs=int(len(start)), wall_s=time.time() - t,
                            reach_times_s=[float(r) for r in reach],
                            error_at_10_20_40_60_s=runs[key].error()[:, [100, 200, 400, 600]]
                            .round(3).tolist(),
                            last_45_s=binding(runs[key], prm))
            print(key, json.dumps(out[key]))
        out.pop('morph_line_cuf', None)
    os.makedirs(a.out, exist_ok=True)
    with open(path, 'w') as f:
        json.dump(out, f, indent=2)
    if not {'cuf', 'ih', 'morph'} <= stages:
        return                                  # the picture needs every stage's runs
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, keys, title in ((axes[0], ('reference_2.5', 'cuf_2.5'), 'CUF vs reference, 2.5 m/s'),
                            (axes[1], ('reference_1.0', 'ih_1.0'), 'IH vs reference, 1 m/s'),
                            (axes[2], ('morph', 'morph_reference_kept'),
                             'morph pentagon → line (CUF), 1 m/s')):
        for key in keys:
            if key not in runs:
                continue
            e = runs[key].error()
            ax.plot(runs[key].t, np.median(e, 0), label=f'{key} median')
            ax.fill_between(runs[key].t, *np.percentile(e, [10, 90], 0), alpha=0.2)
        ax.set(yscale='log', xlabel='t, s', ylabel='max |r − δ|, m', title=title)
        ax.legend()
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, 'formation_closed_loop.png'), dpi=110)


if __name__ == '__main__':
    main()
