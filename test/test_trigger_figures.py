"""Seed Figs. 7.1, 7.2 and 7.4 reproduced by the vectorised Monte Carlo (seeded).

mean(tau) is the time average of the curve E(tau_i)(t) (see trigger/figures.py); its standard
error is std/sqrt(runs) over independent runs.  Measured at 1000 runs (seed 1): Fig. 7.1 mean
0.01014 s (seed 0.0104), std 6.9e-4 (7.54e-4), min 5.6e-4 s (3.78e-4); Fig. 7.2 A/B 0.01414
(0.0143), C/D 0.0450 (0.0511); Fig. 7.4 0.2246-0.2279 (0.2375) over seeds 1-2.  The default suite
runs fewer runs; every tolerance below is at least 5 standard errors at its size.  The 1000-run
cases are marked slow (``scripts/test -m slow``).
"""
import json
import math

import numpy as np
import pytest

from sdc_guidance import cli
from sdc_guidance.trigger.analytic import tau_ab
from sdc_guidance.trigger.examples import example
from sdc_guidance.trigger.figures import SEED_NUMBERS, figure_runs, statistics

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
    # spread over runs of the per-run average: within 50 % of the seed's 7.54e-4
    assert 0.5 * seed['std'] < stats['std'] < 1.5 * seed['std']
    # the shortest tau_i: the same order as the seed's (ours 5.6e-4 from |x0| = 5 exactly;
    # a box of half-width 5 gives the seed's 3.78e-4, see test_trigger_analytic.py)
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
    assert np.allclose(periodic.tau[late], 3.5e-5, rtol=0.01)   # the seed's 3.5e-5 s
    assert statistics(periodic)['ms_end'] < 1e-3


def test_fig7_4_wheeled_cart_1000_runs():
    """1000 runs of the cart take about a second (intervals of 0.02-0.46 s)."""
    res = figure_runs('fig7_4', runs=1000, seed=1)['A/B rule']
    stats = statistics(res)
    seed = SEED_NUMBERS['fig7_4']
    # 15 % of 0.2375 is 0.036; SE at 1000 runs is 1.1e-3 (ours 0.2246, 5 % low)
    assert abs(stats['mean'] - seed['mean']) < 0.15 * seed['mean']
    # the bound under (7.54): E|x| <= E(|x|^2)^(1/2) <= sigma^2 (1 + theta_d kbar / sqrt(theta))
    # / (k - kbar sqrt(theta)) "for a sufficiently large t"; k = min(k1, 0.1 k2) = 0.05,
    # kbar = max(k1, 0.1 k2) = 0.5, theta = 0.009, theta_d = 1/sigma (d_alpha = 1)
    sigma, k, kbar, theta = 0.4, 0.05, 0.5, 0.009
    bound = sigma ** 2 * (1 + (1 / sigma) * kbar / math.sqrt(theta)) / (k - kbar * math.sqrt(theta))
    assert bound == pytest.approx(884.0, rel=1e-3)
    late = res.ms_t >= 5.0
    assert np.all(np.sqrt(res.ms[late]) <= bound)
    # far inside it: the noise floor (disc of radius sigma / sqrt(k) = 1.8 for continuous
    # feedback) is reached; measured E|x|^2 ~ 0.64-0.68 at t = 10 s
    assert 0.3 < stats['ms_tail_mean'] < 1.0
    _settles_and_stays_bounded(stats, 25.0, drop=0.05)
    # Deviation: the seed's min(tau_i) = 0.195 s is not reproduced by any statistic here: the
    # first interval from |x0| = 5 is tau(5) = 0.023 s in every run, and the smallest per-run
    # time average is 0.13 s (horizons 10-30 s and a box start were tried; see README)
    assert stats['min'] == pytest.approx(float(tau_ab(5.0, example('cart').params)), rel=0.2)
    assert 0.10 < res.time_averaged_stats()['min'] < 0.16


def test_cli_writes_figures_and_numbers(tmp_path, capsys):
    code = cli.main(['trigger-figures', '--figures', 'fig7_1', 'fig7_4', '--runs', '10',
                     '--horizon', '1', '--output', str(tmp_path)])
    assert code == 0
    for name in ('fig7_1.png', 'fig7_4.png'):
        assert (tmp_path / name).stat().st_size > 20_000
    numbers = json.loads((tmp_path / 'numbers.json').read_text())
    assert set(numbers) == {'fig7_1', 'fig7_4'}
    assert numbers['fig7_4']['seed']['mean'] == 0.2375
    assert numbers['fig7_4']['ours']['runs'] == 10
    assert 'fig7_1' in capsys.readouterr().out
