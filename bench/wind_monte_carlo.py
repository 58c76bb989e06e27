#!/usr/bin/env python3
"""Closed-loop Monte Carlo of the wind-guidance laws (dissertation Figs. 5.5, 5.11-5.13) and its
speed.

Sections (each prints its numbers; pictures go to ``--output``, default ``runs/wind``):

1. ``throughput``: 1000 closed-loop runs of the W1 table law from random states in
   r in [0.5, 3] m, every run flown to the target, vectorised over runs; vehicle-steps per
   second (best of 3).  Fails below ``--min-steps-per-second`` (1e6).
2. ``fig55``: P(hit within 10 s) from (r, phi) = (1, 0) against sigma_W, each sigma_W with
   its own optimal policy at the dissertation's grid; ``--runs`` (2000) runs per value ->
   fig5_5.png.
3. ``w1``: stochastic policy against OPP (sigma_W = 0.1) from the Fig. 5.11 scenario state and
   others: mean, std and standard error of the hitting time, first-pass fraction;
   fig5_3.png (T_DV level sets), fig5_11_w1.png (trajectories) and fig5_12.png (E and std
   differences over (r, phi), from the Markov chain, which gives the whole field at once; the
   table rows are Monte Carlo).
4. ``w2``: stochastic W2 policy against OPN, and against the sigma_theta = 0 table (the
   deterministic-model law computed the same way), in head-, cross- and tailwind;
   fig5_11_w2.png and fig5_13.png (chain maps at gamma = 0 and pi).

Monte Carlo sizes: a probability from n runs has standard error <= 0.5 / sqrt(n) (0.011 for
2000), a mean std / sqrt(n); both are printed with every figure.  Timings depend on the
machine's load.

Usage::

    python bench/wind_monte_carlo.py [--sections throughput fig55 w1 w2] [--runs N] [--json F]
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from tqdm import tqdm

from _report import finish, host
from sdc_guidance.mca.first_exit import hitting_time_moments, snap_to_controls
from sdc_guidance.mca.transitions import build_chain
from sdc_guidance.models.wind import WindW1Parameters, WindW2Parameters, wind_problem
from sdc_guidance.app.plots_wind import (plot_difference_maps, plot_hit_probability,
                                     plot_min_time, plot_trajectories)
from sdc_guidance.policy.wind_law import (AnalyticWindLaw, TableWindLaw, compute_wind_table,
                                          load_default_wind_table)
from sdc_guidance.sim.wind_run import simulate_wind

SECTIONS = ('throughput', 'fig55', 'w1', 'w2')
W1_STATES = {'Fig. 5.11 scenario': (0.5, -0.45), 'mirror image': (0.5, 0.45),
             'deeper in C-': (0.6, -0.6), 'closer': (0.4, -0.3), 'farther': (0.8, -0.6),
             'facing the target': (1.0, 0.0)}
W2_STATES = {'headwind, close': (0.5, 1.0, np.pi), 'headwind': (1.5, 2.0, np.pi),
             'crosswind': (1.0, 2.5, np.pi / 2), 'tailwind, in an OPN loop': (2.0, 0.7, 0.0),
             'Fig. 5.11 right (some OPN runs go round)': (1.8, 0.55, -0.2)}
SEED_FIRST_PASS = 0.756


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sections', nargs='+', choices=SECTIONS, default=list(SECTIONS))
    parser.add_argument('--runs', type=int, default=2000, help='runs per law and state (>= 1000)')
    parser.add_argument('--sigmas', type=float, nargs='+', default=[0.1, 0.3, 0.5, 0.8, 1.2, 2.0])
    parser.add_argument('--min-steps-per-second', type=float, default=1e6)
    parser.add_argument('--output', default=os.path.join('runs', 'wind'))
    parser.add_argument('--json', metavar='PATH')
    return parser.parse_args(argv)


def stats(runs) -> dict:
    mean, std, se = runs.time_statistics()
    return {'mean_s': mean, 'std_s': std, 'se_s': se, 'hit_fraction': float(runs.hit.mean()),
            'first_pass': float(runs.first_pass.mean()), 'runs': int(runs.hit.size)}


def fmt(s: dict) -> str:
    return (f"mean {s['mean_s']:6.3f} +- {s['se_s']:.3f} s, std {s['std_s']:.3f} s, "
            f"hit {s['hit_fraction']:.3f}, first pass {s['first_pass']:.3f}")


def throughput(args, w1_law) -> dict:
    rng = np.random.default_rng(0)
    state = np.stack([rng.uniform(0.5, 3.0, 1000), rng.uniform(-np.pi, np.pi, 1000)])
    results = [simulate_wind(w1_law, WindW1Parameters(), state, 1000, horizon=60.0, seed=k)
               for k in range(3)]
    best = max(results, key=lambda r: r.steps_per_second)
    print(f'throughput: 1000 runs, all to the target ({best.hit.mean():.0%} hit), '
          f'{best.vehicle_steps} vehicle-steps in {best.elapsed_s:.2f} s: '
          f'{best.steps_per_second:.3g} vehicle-steps/s (best of 3: '
          + ', '.join(f'{r.steps_per_second:.3g}' for r in results) + ')')
    return {'steps_per_second': best.steps_per_second, 'vehicle_steps': best.vehicle_steps,
            'elapsed_s': best.elapsed_s, 'all': [r.steps_per_second for r in results]}


def fig55(args) -> dict:
    rows = []
    for k, sigma in enumerate(tqdm(args.sigmas, desc='Fig. 5.5: sigma_W')):
        wind = WindW1Parameters(wind_intensity=sigma)
        table = compute_wind_table(wind)
        law = TableWindLaw(table)
        runs = simulate_wind(law, wind, (1.0, 0.0), args.runs, horizon=10.0, seed=100 + k)
        gpp = simulate_wind(AnalyticWindLaw('gpp'), wind, (1.0, 0.0), args.runs, horizon=10.0,
                            seed=200 + k)
        p, q = runs.hit_probability(10.0), gpp.hit_probability(10.0)
        rows.append({'wind_intensity': sigma, 'probability': p,
                     'standard_error': float(np.sqrt(p * (1 - p) / args.runs)),
                     'gpp_probability': q, 'solve_s': table.solver['elapsed_s']})
    print(f'Fig. 5.5: P(hit within 10 s) from (1, 0), {args.runs} runs per value, optimal '
          'policy of each sigma_W (GPP beside it):')
    for row in rows:
        print(f"  sigma_W {row['wind_intensity']:4.2f}: {row['probability']:.3f} +- "
              f"{row['standard_error']:.3f}   (GPP {row['gpp_probability']:.3f})")
    png = plot_hit_probability(np.array(args.sigmas), np.array([r['probability'] for r in rows]),
                               np.array([r['standard_error'] for r in rows]),
                               os.path.join(args.output, 'fig5_5.png'), n_runs=args.runs)
    print(f'  wrote {png}')
    return {'rows': rows, 'png': png}


def compare(args, laws: dict, wind, states: dict) -> list:
    rows = []
    for k, (name, state) in enumerate(states.items()):
        x = np.array(state)
        row = {'state': name, 'initial_state': list(map(float, state)),
               'first_controls': {n: float(np.ravel(law.command(x))[0])
                                  for n, law in laws.items()}}
        for j, (law_name, law) in enumerate(laws.items()):
            runs = simulate_wind(law, wind, state, args.runs, horizon=60.0,
                                 seed=1000 * (k + 1) + j)
            row[law_name] = stats(runs)
        rows.append(row)
        print(f'  {name} {tuple(round(float(v), 3) for v in state)}, first u '
              + ', '.join(f'{n} {u:+.1f}' for n, u in row['first_controls'].items()))
        for law_name in laws:
            print(f'      {law_name:>14}: {fmt(row[law_name])}')
    return rows


def chain_maps(params, policies: dict, gamma_slices=None):
    """E and std of the chain's hitting time under each policy (name -> law), per grid cell."""
    problem = wind_problem(params)
    chain = build_chain(problem)
    states = problem.grid.states()[:, chain.active]
    evaluation = 'direct' if problem.grid.ndim == 2 else 'iterative'
    out = {}
    for name, law in policies.items():
        policy = snap_to_controls(chain.controls, law.command(states))
        mean, std = hitting_time_moments(chain, policy, evaluation)
        out[name] = (chain.full_field(mean), chain.full_field(std))
    return problem.grid, out


def w1(args, w1_law) -> dict:
    print('W1, sigma_W = 0.1: stochastic policy (dissertation grid) against OPP, '
          f'{args.runs} runs each')
    wind = WindW1Parameters()
    laws = {'stochastic': w1_law, 'OPP': AnalyticWindLaw('opp')}
    rows = compare(args, laws, wind, W1_STATES)
    scenario = W1_STATES['Fig. 5.11 scenario']
    shown = {name: simulate_wind(law, wind, scenario, 500, horizon=60.0, seed=7, record=500)
             for name, law in laws.items()}
    first = shown['stochastic'].first_pass.mean()
    print(f'  first pass of the stochastic policy in the Fig. 5.11 scenario: '
          f"{rows[0]['stochastic']['first_pass']:.1%} of {args.runs} runs ({first:.1%} of the 500 "
          f'drawn); the dissertation reports {SEED_FIRST_PASS:.1%} for its unstated initial state')
    png1 = plot_trajectories(shown, os.path.join(args.output, 'fig5_11_w1.png'),
                             title=f'W1 sigma_W = 0.1 from (r, phi) = {scenario}')
    png0 = plot_min_time(os.path.join(args.output, 'fig5_3.png'))
    grid, maps = chain_maps(wind, laws)
    r, phi = grid.axes[0].points, grid.axes[1].points
    keep = r <= 3.0
    mean_diff = (maps['OPP'][0] - maps['stochastic'][0])[keep]
    std_diff = (maps['OPP'][1] - maps['stochastic'][1])[keep]
    differ = np.isfinite(mean_diff) & (np.abs(mean_diff) > 1e-9)
    png2 = plot_difference_maps(r[keep], phi, mean_diff, std_diff,
                                os.path.join(args.output, 'fig5_12.png'),
                                title='W1: E and std of T under OPP minus stochastic (chain)',
                                labels=('OPP', 'stoch'))
    share_std = float(np.mean(std_diff[differ] > 0))
    print(f'  chain map r <= 3 m: E(T_OPP) - E(T_stoch) >= {np.nanmin(mean_diff):.2e} s '
          f'everywhere (the stochastic policy is optimal on the chain), std(T_OPP) > '
          f'std(T_stoch) on {share_std:.1%} of the cells where the means differ')
    print(f'  wrote {png0}, {png1}, {png2}')
    return {'rows': rows, 'first_pass_scenario': rows[0]['stochastic']['first_pass'],
            'seed_first_pass': SEED_FIRST_PASS, 'std_higher_under_opp_share': share_std,
            'png': [png0, png1, png2]}


def w2(args, w2_law) -> dict:
    wind = WindW2Parameters()
    deterministic = TableWindLaw(compute_wind_table(WindW2Parameters(direction_intensity=0.0)))
    print(f'W2, v_w = 0.5, sigma_theta = 0.1: stochastic policy against OPN and against the '
          f'sigma_theta = 0 table, {args.runs} runs each')
    laws = {'stochastic': w2_law, 'OPN': AnalyticWindLaw('opn'),
            'sigma_theta=0 table': deterministic}
    rows = compare(args, laws, wind, W2_STATES)
    scenario = W2_STATES['Fig. 5.11 right (some OPN runs go round)']
    shown = {name: simulate_wind(law, wind, scenario, 500, horizon=60.0, seed=8, record=500)
             for name, law in list(laws.items())[:2]}
    png1 = plot_trajectories(shown, os.path.join(args.output, 'fig5_11_w2.png'),
                             title='W2 from (r, phi, gamma) = '
                                   f'{tuple(round(v, 2) for v in scenario)}')
    grid, maps = chain_maps(wind, {'stochastic': w2_law, 'OPN': laws['OPN']})
    r, phi, gamma = (a.points for a in grid.axes)
    keep = r <= 3.0
    pngs, shares = [png1], {}
    for name, k in (('tailwind', int(np.argmin(np.abs(gamma)))), ('headwind', 0)):
        mean_diff = (maps['OPN'][0] - maps['stochastic'][0])[keep, :, k]
        std_diff = (maps['OPN'][1] - maps['stochastic'][1])[keep, :, k]
        differ = np.isfinite(mean_diff) & (np.abs(mean_diff) > 1e-6)
        shares[name] = {'mean_lower_share': float(np.mean(mean_diff[differ] > 0)),
                        'std_lower_share': float(np.mean(std_diff[differ] > 0))}
        pngs.append(plot_difference_maps(
            r[keep], phi, mean_diff, std_diff, os.path.join(args.output, f'fig5_13_{name}.png'),
            title=f'W2 {name} (gamma = {gamma[k]:+.2f}): OPN minus stochastic (chain)',
            labels=('OPN', 'stoch')))
        print(f'  chain map {name}, r <= 3 m, cells where the means differ: E(T_OPN) > '
              f"E(T_stoch) on {shares[name]['mean_lower_share']:.1%}, std(T_OPN) > std(T_stoch) "
              f"on {shares[name]['std_lower_share']:.1%}")
    print(f"  wrote {', '.join(pngs)}")
    return {'rows': rows, 'chain_map_shares': shares, 'png': pngs}


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.runs < 1000:
        print(f'note: --runs {args.runs} is below the 1000 the issue asks for')
    os.makedirs(args.output, exist_ok=True)
    record = {'runs': args.runs, 'host': host()}
    failures = []
    w1_law = TableWindLaw(load_default_wind_table('wind_w1')[0])
    start = time.perf_counter()
    if 'throughput' in args.sections:
        record['throughput'] = throughput(args, w1_law)
        if record['throughput']['steps_per_second'] < args.min_steps_per_second:
            failures.append(f"throughput {record['throughput']['steps_per_second']:.3g} < "
                            f'{args.min_steps_per_second:.3g} vehicle-steps/s')
    if 'fig55' in args.sections:
        record['fig55'] = fig55(args)
        p = [row['probability'] for row in record['fig55']['rows']]
        if not all(b < a for a, b in zip(p, p[1:])):
            failures.append(f'Fig. 5.5 probabilities not decreasing: {p}')
    if 'w1' in args.sections:
        record['w1'] = w1(args, w1_law)
    if 'w2' in args.sections:
        record['w2'] = w2(args, TableWindLaw(load_default_wind_table('wind_w2')[0]))
    record['elapsed_s'] = time.perf_counter() - start
    return finish(record, failures, args.json)


if __name__ == '__main__':
    sys.exit(main())
