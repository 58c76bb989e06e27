"""The dissertation's Figs. 7.1, 7.2 and 7.4 reproduced by the vectorised Monte Carlo (seeded).

mean(tau) is the time average of the curve E(tau_i)(t) (see app/trigger_figures.py); its
standard error is std/sqrt(runs) over independent runs.  Measured at 1000 runs (random seed
1): Fig. 7.1 mean 0.01014 s (dissertation 0.0104), std 6.9e-4 (7.54e-4), min 5.6e-4 s
(3.78e-4); Fig. 7.2 A/B 0.01414 (0.0143), C/D 0.0450 (0.0511); Fig. 7.4 0.2246-0.2279
(0.2375) over seeds 1-2.  The default suite runs fewer runs; every tolerance below is at
least 5 standard errors at its size.  The 1000-run cases are marked slow
(``scripts/test -m slow``).
"""
import dataclasses
import json
import math

import numpy as np
import pytest

from sdc_guidance.app import cli
from sdc_guidance.trigger.analytic import tau_ab
from sdc_guidance.trigger.examples import example
from sdc_guidance.app.trigger_figures import SEED_NUMBERS, figure_runs, statistics

TABUADA_RANGE = (0.0058, 0.0237)   # deterministic inter-execution times of [248], s


def _settles_and_stays_bounded(stats, start, drop=0.01):
    """E|x|^2 falls from its start and, over the last 20 % of the run, neither grows away
    nor leaves a band around its level (the run has reached its noise floor)."""
    assert stats['ms_max'] <= start * 1.01
    assert stats['ms_end'] < drop * start
    assert stats['ms_tail_max'] <= 1.5 * stats['ms_tail_mean']


def _check_fig7_1(stats, runs):
    seed = SEED_NUMBERS['fig7_1']
    # 15 % of 0.0104 is 1.6e-3; the standard error at 200 runs is 5e-5
    assert abs(stats['mean'] - seed['mean']) < 0.15 * seed['mean']
    assert 5 * stats['se_mean'] < 0.15 * seed['mean']
    assert TABUADA_RANGE[0] < stats['mean'] < TABUADA_RANGE[1]
    # spread over runs of the per-run average: within 50 % of the dissertation's 7.54e-4
    assert 0.5 * seed['std'] < stats['std'] < 1.5 * seed['std']
    # the shortest tau_i: the same order as the dissertation's (ours 5.6e-4 from |x0| = 5 exactly;
    # a box of half-width 5 gives the dissertation's 3.78e-4, see test_trigger_analytic.py)
    assert seed['min'] / 2 < stats['min'] < 2 * seed['min']
    _settles_and_stays_bounded(stats, 25.0)


def test_fig7_1_linear_system_200_runs():
    stats = statistics(figure_runs('fig7_1', runs=200, seed=1)['A/B rule'])
    _check_fig7_1(stats, 200)


@pytest.mark.slow
def test_fig7_1_linear_system_1000_runs():
    stats = statistics(figure_runs('fig7_1', runs=1000, seed=1)['A/B rule'])
    _check_fig7_1(stats, 1000)
    assert abs(stats['mean'] - 0.0104) < 0.05 * 0.0104    # measured: 2.5 % low


def _fig7_2_rows(runs):
    """The A/B and C/D rows of Fig. 7.2 (the periodic row is covered by
    test_trigger_analytic.test_switch_to_periodic_uses_periodic_tau_after_switch)."""
    ex = example('linear', sigma=0.0, sigma_x=0.1)
    from sdc_guidance.trigger.simulation import (initial_states, rule_ab, rule_cd,
                                                 simulate_self_triggered)
    rng = np.random.default_rng(2)
    x0 = initial_states(rng, runs, 2, 1.0)
    return {rule: statistics(simulate_self_triggered(ex.system, make(ex.params), x0, 10.0, rng,
                                                     n_sub=4))
            for rule, make in (('ab', rule_ab), ('cd', rule_cd))}


def _check_fig7_2(rows):
    ab, cd = rows['ab'], rows['cd']
    for key, stats in (('fig7_2_ab', ab), ('fig7_2_cd', cd)):
        seed = SEED_NUMBERS[key]
        # within 15 %: A/B is 1 % low, C/D 12 % low (SE at 100 runs: 3e-5 and 4e-4)
        assert abs(stats['mean'] - seed['mean']) < 0.15 * seed['mean'], key
        # sigma = 0: g(0, 0) = 0, so E|x|^2 keeps falling to 0 (mean-square stability): over
        # the last 2 s it halves at least (measured: 4 times smaller at 10 s than at 8 s)
        assert stats['ms_end'] < 1e-3 and stats['ms_end'] < 0.5 * stats['ms_tail_max']
    # the C/D rule gives the longer intervals (seed: 0.0511 against 0.0143)
    assert cd['mean'] > 2.5 * ab['mean']


def test_fig7_2_cd_rule_samples_less_often_than_ab_100_runs():
    _check_fig7_2(_fig7_2_rows(100))


@pytest.mark.slow
def test_fig7_2_1000_runs_with_periodic_switch():
    _check_fig7_2(_fig7_2_rows(1000))
    rows = figure_runs('fig7_2', runs=1000, seed=1)
    periodic = rows['C/D, periodic from 0.8 T']
    late = periodic.t >= 8.0
    assert np.allclose(periodic.tau[late], 3.5e-5, rtol=0.01)   # the dissertation's 3.5e-5 s
    assert statistics(periodic)['ms_end'] < 1e-3


def test_fig7_4_wheeled_cart_1000_runs():
    """Fig. 7.4 (1000 runs, about a second): what is reproduced, and what is not and why.

    Checked: mean(tau) within 15 % of 0.2375 s; the spread over runs within 50 % of 0.0282 s;
    E|x|^2 inside the bound under (7.54) and settled; and the minimum tau_i is the rule's own
    tau at the largest sampled |x_i|, i.e. at most tau(|x0| = 5) = 0.023 s, not the dissertation's
    0.195 s (the reason is test_fig7_4_min_tau_is_out_of_reach_of_the_rule below).
    """
    res = figure_runs('fig7_4', runs=1000, seed=1)['A/B rule']
    stats = statistics(res)
    seed = SEED_NUMBERS['fig7_4']
    params = example('cart').params
    # 15 % of 0.2375 is 0.036; SE at 1000 runs is 1.1e-3 (ours 0.2246, 5 % low)
    assert abs(stats['mean'] - seed['mean']) < 0.15 * seed['mean']
    assert 5 * stats['se_mean'] < 0.15 * seed['mean']
    # spread over runs of the per-run time average (ours 0.034 s against 0.0282 s)
    assert 0.5 * seed['std'] < stats['std'] < 1.5 * seed['std']
    # the bound under (7.54): E|x| <= E(|x|^2)^(1/2) <= sigma^2 (1 + theta_d kbar / sqrt(theta))
    # / (k - kbar sqrt(theta)) "for a sufficiently large t"; k = min(k1, 0.1 k2) = 0.05,
    # kbar = max(k1, 0.1 k2) = 0.5, theta = 0.009, theta_d = 1/sigma (d_alpha = 1)
    sigma, k, kbar, theta = 0.4, 0.05, 0.5, 0.009
    bound = sigma ** 2 * (1 + (1 / sigma) * kbar / math.sqrt(theta)) / (k - kbar * math.sqrt(theta))
    assert bound == pytest.approx(884.0, rel=1e-3)
    late = res.ms_t >= 5.0
    assert np.all(np.sqrt(res.ms[late]) <= bound) and np.all(res.ms[late] <= bound)
    # far inside it: the noise floor (disc of radius sigma / sqrt(k) = 1.8 for continuous
    # feedback) is reached; measured E|x|^2 ~ 0.64-0.68 at t = 10 s
    assert 0.3 < stats['ms_tail_mean'] < 1.0
    _settles_and_stays_bounded(stats, 25.0, drop=0.05)
    # min(tau_i): tau(|x|) decreases in |x|, so the shortest interval is tau at the largest
    # sampled norm (noise pushes |x| a little past 5 early on), never above tau(5) = 0.023 s,
    # which every run's first interval is
    tau5 = float(tau_ab(5.0, params))
    assert stats['min'] == pytest.approx(float(tau_ab(res.xnorm.max(), params)), rel=1e-9)
    assert stats['min'] <= tau5 < 0.15 * seed['min']
    np.testing.assert_allclose(res.tau[res.t == 0.0], tau5, rtol=1e-12)


def test_fig7_4_min_tau_is_out_of_reach_of_the_rule():
    """Why min(tau_i) = 0.195 s (dissertation Fig. 7.4) cannot be a minimum over the tau_i of
    (7.54).

    Every run starts at |x0| = 5, so min(tau_i) <= tau(5).  The cart's rule is Theorem 7.4.1
    with A, B (7.28-7.29; C, D need g(0, 0) = 0, and sigma = 0.4 does not vanish), identity
    alpha_v and lambda_c, K = kbar/2 v sigma^2 = 0.25 and d_alpha = theta_d^2 sigma^2 = 1:
    A(5, tau) <= theta B(5, tau) + 1 gives tau(5) = 0.023 s.  Both bounds scale with |x_i|^2
    (A ~ (2/3)|x|^2 (e^{12 K tau} - 1), B ~ |x|^2 (5/3 e^{-6 K tau} - 2/3)), so tau has a
    large-|x| limit, but one fixed by theta alone: 2 (E^2 - 1) = theta (5/E - 2), E =
    e^{6 K tau}, i.e. tau_inf ~ 3 theta / (4 * 6 K) = 0.0044 s.  To lift tau(5) to 0.195 s
    one needs either d_alpha = 13.4 (then tau(|x| <= 2) > 0.56 s and the 10-s mean is
    0.80 s, 3.4x the dissertation's 0.2375) or theta = 0.92 for the limit alone, 92x the largest
    theta < (k/kbar)^2 = 0.01 for which (7.54) proves stability.  The "inside" placement
    (7.39) only shortens tau (<= 0.009 s for every |x|).  Measured besides (300 runs,
    10 s, K = 0.25): theta = 0.9 gives min 0.197 s but mean 0.29 s; theta = 0.9, d_alpha = 0.5
    mean 0.22 s, std 0.009 s -- no (theta, d_alpha) pair gives the dissertation's three numbers.
    """
    from scipy.optimize import brentq
    params = example('cart').params
    assert (params.K, params.theta, params.d_alpha) == (0.25, 0.009, 1.0)
    x = np.linspace(0.0, 50.0, 2001)
    tau = tau_ab(x, params)
    assert np.all(np.diff(tau) < 0)                       # decreasing in |x|
    assert float(tau_ab(5.0, params)) == pytest.approx(0.0230, abs=5e-5)
    assert float(tau_ab(1e300, params)) == pytest.approx(0.00442, abs=1e-5)
    # d_alpha that would make tau(5) = 0.195 s, and what it does near the noise floor
    d = brentq(lambda d: float(tau_ab(5.0, dataclasses.replace(params, d_alpha=d))) - 0.195,
               1.0, 100.0)
    assert d == pytest.approx(13.39, abs=0.01)
    assert np.all(tau_ab(np.linspace(0, 2, 21), dataclasses.replace(params, d_alpha=d)) > 0.56)
    # theta that would make the large-|x| limit 0.195 s: far outside theta < 0.01
    theta = brentq(lambda th: float(tau_ab(1e300, dataclasses.replace(params, theta=th)))
                   - 0.195, 0.01, 0.999)
    assert theta == pytest.approx(0.918, abs=1e-3)
    inside = dataclasses.replace(params, placement='inside')
    assert np.all(tau_ab(x, inside) < 0.0095)


def test_cli_writes_figures_and_numbers_into_a_run_folder(tmp_path, capsys):
    code = cli.main(['trigger-figures', '--figures', 'fig7_1', 'fig7_4', '--runs', '10',
                     '--horizon', '1', '--output', str(tmp_path)])
    assert code == 0
    run = tmp_path / 'latest'
    assert run.is_symlink() and run.resolve().name.endswith('-trigger_figures')
    for name in ('fig7_1.png', 'fig7_4.png', 'summary.png'):
        assert (run / name).stat().st_size > 20_000
    numbers = json.loads((run / 'numbers.json').read_text())
    assert set(numbers) == {'fig7_1', 'fig7_4'}
    assert numbers['fig7_4']['dissertation']['mean'] == 0.2375
    assert numbers['fig7_4']['ours']['runs'] == 10
    summary = json.loads((run / 'summary.json').read_text())
    assert (summary['status'], summary['runs'], summary['numbers']) == ('complete', 10, numbers)
    out = capsys.readouterr().out.strip().splitlines()
    assert 'fig7_1' in out[0] and '(dissertation ' in out[-2]
    assert out[-1] == (f"summary: {run.resolve() / 'summary.json'}, picture: "
                       f"{run.resolve() / 'summary.png'}")
