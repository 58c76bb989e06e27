"""Fig. 6.3: MCA (our Markov-chain solver on a 4-D grid) vs the smoother on the 2-agent,
fixed-speed problem, slice θ = θ_1 = 0.

    python bench/formation_mca_compare.py [--out DIR]

Grid and controls at the dissertation's steps: Δx, Δy ∈ [−10, 10] m with 20 points (step 1.05),
θ, θ_1 with 8 points of step 0.078 rad around 0, ω and ω_1 each on 15 values of step 0.85
(225 pairs) — 25,600 cells.  v = v_1 = 1 m/s, δ = 5 m, cost (6.17), β = 0.5, λ = 100,
σ_θ = 0.1, Q = 100 I.  The smoother (IH, T = 10 s) is evaluated on the same 400 slice cells.
Prints both times, the sign agreement and the correlation of ω and ω_1; writes
formation_mca_compare.png (left MCA, right smoother, rows ω and ω_1).
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from sdc_guidance.laws.flocking import FlockingGains
from sdc_guidance.mca.grid import Axis, Grid
from sdc_guidance.mca.problem import ControlledDiffusion
from sdc_guidance.mca.solver import solve_problem
from sdc_guidance.models.team import FormationParameters, drift
from sdc_guidance.smoothing.path_integral import ih_control

DELTA = 5.0
SPEED = 1.0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--control-step', type=float, default=0.85,
                    help='MCA control step, rad/s (dissertation 0.85; at its R = λ/σ² every '
                         'interior optimum then rounds to 0, so also try 0.05)')
    ap.add_argument('--out', default=os.path.join(os.path.dirname(__file__), 'results'))
    a = ap.parse_args()
    gains = FlockingGains(fixed_speed=True)
    p = FormationParameters(sigma_v=1e-9, gains=gains)     # speeds carry no noise
    h = 0.078
    grid = Grid([Axis('dx', -10, 10, 20, unit='m'), Axis('dy', -10, 10, 20, unit='m'),
                 Axis('theta', -3.5 * h, 3.5 * h, 8, unit='rad'),
                 Axis('theta_1', -3.5 * h, 3.5 * h, 8, unit='rad')])
    levels = a.control_step * (np.arange(15) - 7)
    pairs = np.array([(w, w1) for w in levels for w1 in levels])       # (225, 2)
    R = p.lam / p.sigma_theta ** 2

    def view(states):
        dx, dy, th, th1 = states
        one = np.ones_like(dx)
        return np.stack([th, SPEED * one, dx, dy, th1, SPEED * one], -1)    # (cells, 6)

    def mca_drift(states, controls):
        f = drift(view(states), np.array([DELTA]), gains)                # (cells, 6)
        idx = controls[:, 0].astype(int)
        out = np.empty((4, len(idx), states.shape[1]))
        out[0] = f[:, 2]
        out[1] = f[:, 3]
        out[2] = f[:, 0] + pairs[idx, 0][:, None]
        out[3] = f[:, 4] + pairs[idx, 1][:, None]
        return out

    def diffusion(states, controls):
        d = np.zeros((4, 1, states.shape[1]))
        d[2:] = p.sigma_theta ** 2
        return d

    def cost(states, controls):
        dx, dy, th, th1 = states
        k = p.q * ((np.hypot(dx, dy) - DELTA) ** 2 + (th - th1) ** 2)
        u2 = np.sum(pairs[controls[:, 0].astype(int)] ** 2, -1)[:, None]
        return 0.5 * (k[None, :] + R * u2)

    problem = ControlledDiffusion(grid, np.arange(len(pairs), dtype=float), mca_drift, diffusion,
                                  cost, discount=p.beta, name='formation_two_agent')
    t0 = time.perf_counter()
    chain, sol = solve_problem(problem, coarse_levels=0)
    t_mca = time.perf_counter() - t0
    idx = np.full(grid.size, -1)
    idx[chain.active] = sol.control_index
    idx = idx.reshape(grid.shape)
    # slice θ = θ_1 = 0: the grid has no 0 (8 points); take the two nearest, mean of 2×2
    mid = [3, 4]
    sl = idx[:, :, mid][:, :, :, mid]
    # reflective boundary cells are not unknowns (index −1): compare on the interior
    inner = (sl >= 0).all(axis=(2, 3))
    mca_w = np.where(inner, pairs[sl, 0].mean(axis=(2, 3)), np.nan)
    mca_w1 = np.where(inner, pairs[sl, 1].mean(axis=(2, 3)), np.nan)
    xs = grid.axes[0].points
    X, Y = np.meshgrid(xs, grid.axes[1].points, indexing='ij')
    states = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size), np.zeros(X.size)])
    t0 = time.perf_counter()
    u = ih_control(view(states), np.full((X.size, 1), DELTA), p).u
    t_ks = time.perf_counter() - t0
    ks_w, ks_w1 = u[:, 0].reshape(X.shape), u[:, 2].reshape(X.shape)

    def compare(m, k):
        ok = np.isfinite(m)
        m, k = m[ok], k[ok]
        nz = np.abs(m) > 0
        # the smoother's control rounded to the MCA's control step (the dissertation's centre
        # column)
        rounded = a.control_step * np.round(k / a.control_step)
        return {'correlation': float(np.corrcoef(m, k)[0, 1]) if m.std() > 0 else None,
                'sign_agreement_where_mca_nonzero': float(np.mean(np.sign(m[nz]) == np.sign(k[nz])))
                if nz.any() else None,
                'mca_nonzero_fraction': float(nz.mean()),
                'smoother_rounded_equals_mca_fraction': float(np.mean(np.isclose(rounded, m)))}
    res = {'mca_seconds': t_mca, 'mca_cells': int(grid.size), 'mca_controls': len(pairs),
           'mca_residual': float(sol.residual), 'mca_iterations': int(sol.iterations),
           'smoother_seconds_400_cells': t_ks, 'smoother_seconds_per_cell': t_ks / X.size,
           'omega': compare(mca_w, ks_w), 'omega_1': compare(mca_w1, ks_w1)}
    res['control_step'] = a.control_step
    res['mca_omega_range'] = [float(np.nanmin(mca_w)), float(np.nanmax(mca_w))]
    res['smoother_omega_range'] = [float(ks_w.min()), float(ks_w.max())]
    print(json.dumps(res, indent=1))
    os.makedirs(a.out, exist_ok=True)
    tag = f'_{a.control_step:g}'
    with open(os.path.join(a.out, f'formation_mca_compare{tag}.json'), 'w') as f:
        json.dump(res, f, indent=2)
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(9, 7.5))
    for row, (m, k, name) in enumerate(((mca_w, ks_w, 'ω'), (mca_w1, ks_w1, 'ω₁'))):
        for col, (z, label) in enumerate(((m, 'MCA'), (k, 'Kalman smoother'))):
            lim = max(np.nanmax(np.abs(z)), 1e-9)
            im = axes[row, col].pcolormesh(X, Y, z, cmap='RdBu_r', vmin=-lim, vmax=lim)
            axes[row, col].set_title(f'{name}, {label}')
            axes[row, col].set_aspect('equal')
            fig.colorbar(im, ax=axes[row, col])
    for ax in axes[-1]:
        ax.set_xlabel('Δx₁, m')
    for ax in axes[:, 0]:
        ax.set_ylabel('Δy₁, m')
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, f'formation_mca_compare{tag}.png'), dpi=110)


if __name__ == '__main__':
    main()
