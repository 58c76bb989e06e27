"""Is the IH correction optimal, or too weak?  A gain sweep of the applied correction.

    python bench/formation_ih_gain.py [--out DIR]

The IH law (Algorithm 2) lowers the realised cost (6.17) by well under 1 % against the
reference law alone.  A bug that scaled the correction (noise schedule 6.58–6.59, the
(E{x̃₁} − x)/Δt − f(x) step, R of 6.24) would show as a realised cost that keeps falling when
the applied correction is multiplied by c > 1.  So each run is repeated with c·u (same starts,
noise-free truth, so the comparison is exact per start) and the realised costs compared:

* a pair (N = 2): TeamRun.link_cost is then *each* agent's own (6.17), the objective the
  smoother minimises, and c = 1 should be (near) best;
* five agents from a perturbed pentagon: TeamRun.cost (every link in two agents' k(x)) and
  link_cost (each link once).

Also prints the linearised prediction: one link's distance error under the linearised
reference law (stiffness 2 k_p V''(δ) = 8/δ², damping 2 k_v) with the discounted LQ
correction (Q = q, R = λ/σ² per agent, both agents' accelerations on the link), cost ratio
optimal / reference for an initial error alone.

Writes formation_ih_gain.json.  The correction is scaled by wrapping the control function
that sdc_guidance.sim.team_run calls (a diagnostic only).
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import scipy.linalg as sl

import sdc_guidance.sim.team_run as team_run
from sdc_guidance.models.team import FormationParameters, pentagon_distances
from sdc_guidance.models.team_linear import regular_polygon
from sdc_guidance.smoothing import path_integral


def scaled_run(c, start, distances, duration, p, seed):
    """simulate_team with the applied correction multiplied by c (c = 0: reference law)."""
    original = team_run.control

    def control(mode, x, delta, params, *args, **kwargs):
        result = original(mode, x, delta, params, *args, **kwargs)
        return path_integral.Correction(c * result.u)

    team_run.control = control
    try:
        return team_run.simulate_team('ih' if c else 'reference', start, distances, duration,
                                      p, seed=seed, noise=False)
    finally:
        team_run.control = original


def lq_prediction(p: FormationParameters, delta: float = 5.0) -> dict:
    """Discounted LQ on one link's (e, ė): cost ratio optimal / reference law, for e(0) alone."""
    stiffness = 2 * p.gains.k_p * 4.0 / delta ** 2
    A = np.array([[0.0, 1.0], [-stiffness, -2 * p.gains.k_v]])
    B = np.array([[0.0], [1.0]])
    Q = np.diag([p.q, 0.0])
    R = np.array([[p.lam / p.sigma_v ** 2 / 2]])        # two agents' accelerations, each R
    Ab = A - p.beta / 2 * np.eye(2)
    P = sl.solve_continuous_are(Ab, B, Q, R)
    P_ref = sl.solve_continuous_lyapunov(Ab.T, -Q)
    K = np.linalg.solve(R, B.T @ P)
    return {'cost_ratio_optimal_over_reference': float(P[0, 0] / P_ref[0, 0]),
            'lq_gain_on_e_per_s2': float(K[0, 0]), 'reference_stiffness_per_s2': stiffness}


def sweep(scales, start, distances, duration, p, seed):
    costs, link = {}, {}
    for c in scales:
        t = time.time()
        run = scaled_run(c, start, distances, duration, p, seed)
        costs[c], link[c] = run.cost, run.link_cost
        print(f'  c = {c}: {time.time() - t:.0f} s', flush=True)
    out = {}
    for name, values in (('cost', costs), ('link_cost', link)):
        base = values[scales[0]]
        rel = {c: values[c] / base - 1 for c in scales}
        best = np.array([[values[c][i] for c in scales] for i in range(len(base))]).argmin(1)
        out[name] = {'mean_relative_to_reference': {str(c): float(rel[c].mean()) for c in scales},
                     'se': {str(c): float(rel[c].std(ddof=1) / np.sqrt(len(base)))
                            for c in scales},
                     'best_scale_per_run': [float(scales[b]) for b in best]}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--out', default=os.path.join(os.path.dirname(__file__), 'results'))
    ap.add_argument('--pairs', type=int, default=16)
    ap.add_argument('--teams', type=int, default=4)
    a = ap.parse_args()
    p = FormationParameters()
    out = {'lq_one_link': lq_prediction(p)}
    print(json.dumps(out['lq_one_link']))

    rng = np.random.default_rng(7)                 # pairs: separation 1.5–12 m, 1 m/s
    n = a.pairs
    pair = np.zeros((n, 2, 4))
    sep, ang = rng.uniform(1.5, 12.0, n), rng.uniform(-np.pi, np.pi, n)
    pair[:, 1, 0], pair[:, 1, 1] = sep * np.cos(ang), sep * np.sin(ang)
    pair[:, :, 2] = rng.uniform(-np.pi, np.pi, (n, 1)) + rng.uniform(-0.5, 0.5, (n, 2))
    pair[:, :, 3] = 1.0
    print('pair')
    out['pair'] = sweep([0.0, 0.5, 1.0, 1.5, 2.0, 3.0], pair, np.array([[0, 5.0], [5.0, 0]]),
                        20.0, p, 4)
    out['pair'].update(runs=n, duration_s=20.0)

    team = np.repeat(np.column_stack([regular_polygon(5, 5.0), np.zeros(5), np.ones(5)])[None],
                     a.teams, 0)                   # pentagon, positions perturbed ±1 m
    team[..., :2] += np.random.default_rng(5).uniform(-1.0, 1.0, (a.teams, 5, 2))
    print('team')
    out['team'] = sweep([0.0, 1.0, 2.0, 3.0], team, pentagon_distances(), 30.0, p, 4)
    out['team'].update(runs=a.teams, duration_s=30.0)
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, 'formation_ih_gain.json'), 'w') as f:
        json.dump(out, f, indent=2)
    print(json.dumps(out, indent=1))


if __name__ == '__main__':
    main()
