"""The target-noise estimate (analysis/target_noise.py) and the re-solve rule built on it
(policy/noise_adaptation.py), on simulated sightings with fixed seeds.

Tolerances: 400 independent runs of 300 triples each.  The estimate's relative standard
error per run is about 0.72 / sqrt(300) = 4.2 % (the module docstring), so the mean of 400
runs has a standard error of 0.21 %: a 1 % bound on the bias is 4.8 standard errors.  The
interval's coverage over 400 runs has a binomial standard deviation of
sqrt(0.95 * 0.05 / 400) = 1.1 %: [0.91, 0.99] is more than 3.5 standard deviations.
"""
import math

import numpy as np
import pytest

from sdc_guidance.analysis.target_noise import TargetNoiseEstimator, median_interval_ranks
from sdc_guidance.policy.noise_adaptation import NoiseAdaptation, round_sigma

RUNS, RATE, DURATION = 400, 20.0, 45.0     # 45 s at 20 Hz: the 30-s window holds 300 triples


def _paths(sigma, seed, drift=(0.0, 0.0), weave=0.0):
    """(t (n,), x (runs, n), y (runs, n)): Brownian targets of intensity ``sigma`` plus a
    velocity ``drift`` (m/s) turning at ``weave`` rad/s."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(DURATION * RATE) + 1) / RATE
    h = 1.0 / RATE
    steps = rng.normal(0.0, sigma * math.sqrt(h), (2, RUNS, t.size - 1))
    angle = weave * t[:-1]
    vx = drift[0] * np.cos(angle) - drift[1] * np.sin(angle)
    vy = drift[0] * np.sin(angle) + drift[1] * np.cos(angle)
    x = np.concatenate([np.zeros((RUNS, 1)), np.cumsum(steps[0] + vx * h, axis=1)], axis=1)
    y = np.concatenate([np.zeros((RUNS, 1)), np.cumsum(steps[1] + vy * h, axis=1)], axis=1)
    return t, x, y


def _estimate(t, x, y, seen=None, **kwargs):
    est = TargetNoiseEstimator(n_runs=RUNS, **kwargs)
    for i, ti in enumerate(t):
        est.observe(ti, x[:, i], y[:, i], None if seen is None else seen[:, i])
    return est.estimate(now=t[-1])


def test_a_brownian_target_is_measured_without_bias_and_the_interval_covers_it():
    e = _estimate(*_paths(1.0, seed=1))
    assert np.all((e.count >= 300) & (e.count <= 301))     # both ends of the window count
    assert abs(e.sigma.mean() - 1.0) < 0.01
    spread = e.sigma.std()
    assert 0.035 < spread < 0.05                 # about 0.72 / sqrt(300) = 4.2 %
    coverage = np.mean((e.low <= 1.0) & (1.0 <= e.high))
    assert 0.91 <= coverage <= 0.99, coverage
    assert np.all(e.low < e.sigma) and np.all(e.sigma < e.high)


def test_a_steadily_moving_target_does_not_read_as_noise():
    # 4 m/s weaving at 0.3 rad/s (1.2 m/s^2): sub-millimetre-per-root-second
    still = _estimate(*_paths(0.0, seed=2, drift=(4.0, 0.0), weave=0.3))
    assert np.all(still.sigma < 0.02)
    # and with noise, the drift changes nothing (the same Wiener increments)
    moving = _estimate(*_paths(2.0, seed=3, drift=(4.0, 1.0), weave=0.1))
    plain = _estimate(*_paths(2.0, seed=3))
    assert np.allclose(moving.sigma, plain.sigma, rtol=0.01)


def test_loss_gaps_change_only_the_weights():
    t, x, y = _paths(1.0, seed=4)
    rng = np.random.default_rng(5)
    # the target is lost half the time, in gaps of 1-40 sightings (0.05-2 s)
    seen = np.ones(x.shape, dtype=bool)
    for run in range(RUNS):
        i = 0
        while i < t.size:
            i += int(rng.integers(1, 40))
            gap = int(rng.integers(1, 40))
            seen[run, i:i + gap] = False
            i += gap
    e = _estimate(t, x, y, seen)
    assert 0.35 < seen.mean() < 0.65
    assert np.all(e.count > 60)
    # fewer triples: the mean of 400 runs still within 2 %
    assert abs(e.sigma.mean() - 1.0) < 0.02
    coverage = np.mean((e.low <= 1.0) & (1.0 <= e.high))
    assert 0.91 <= coverage <= 0.99, coverage


def test_outliers_move_the_median_little_and_the_mean_a_lot():
    t, x, y = _paths(1.0, seed=6)
    rng = np.random.default_rng(7)
    wrong = rng.random(x.shape) < 0.05           # a detector jumping to another object
    x = np.where(wrong, x + 20.0, x)
    e = _estimate(t, x, y)
    # 5 % bad sightings spoil about 10 % of the triples (one sighting ends one triple and
    # starts the next): the median moves to their 56th percentile, sigma by about 10 %
    assert 1.0 < np.median(e.sigma) < 1.15
    est = TargetNoiseEstimator(n_runs=RUNS)
    for i, ti in enumerate(t):
        est.observe(ti, x[:, i], y[:, i])
    q = est._q[:, :300]
    mean_sigma = np.sqrt(np.nanmean(q, axis=1) / 2.0)   # the mean of chi2(2) is 2
    assert np.median(mean_sigma) > 10.0


def test_too_few_triples_give_an_unbounded_interval_and_stale_ones_leave_the_window():
    est = TargetNoiseEstimator(window=2.0)
    e = est.estimate()
    assert math.isnan(e.sigma[0]) and e.count[0] == 0
    for i in range(9):                             # 4 triples
        est.observe(i * 0.1, i * 0.01 * (-1) ** i, 0.0)
    e = est.estimate()
    assert e.count[0] == 4 and e.low[0] == 0.0 and e.high[0] == math.inf
    assert est.estimate(now=10.0).count[0] == 0   # all older than the 2-s window
    est.observe(0.5, 1.0, 1.0)                     # not later than the last: ignored
    assert est.latest[0] == pytest.approx(0.8)


def test_median_interval_ranks_cover_at_least_the_confidence():
    from scipy.stats import binom
    n = np.array([5, 6, 20, 300])
    ranks = median_interval_ranks(n)
    assert ranks[0] == -1 and ranks[1] == 0
    for size, rank in zip(n[1:], ranks[1:]):
        coverage = 1.0 - 2.0 * binom.cdf(rank, size, 0.5)
        assert coverage >= 0.95
        assert 1.0 - 2.0 * binom.cdf(rank + 1, size, 0.5) < 0.95   # the narrowest such


def _point(sigma, low, high, count=300):
    from sdc_guidance.analysis.target_noise import NoiseEstimate
    return NoiseEstimate(np.array([sigma]), np.array([low]), np.array([high]),
                         np.array([count]))


def test_the_rule_resolves_once_the_interval_leaves_the_band_and_then_holds():
    rule = NoiseAdaptation(band=0.25)
    assert rule.bounds(5.0) == pytest.approx((4.0, 6.25))
    # within or overlapping the band: keep
    assert np.isnan(rule.decide(5.0, _point(4.5, 4.2, 4.9)))
    assert np.isnan(rule.decide(5.0, _point(4.1, 3.8, 4.4)))
    # wholly below: re-solve for the estimate, two significant digits
    assert rule.decide(5.0, _point(1.0234, 0.98, 1.07))[0] == pytest.approx(1.0)
    # the table now solved for 1.0: the same estimate, or one wandering within its interval,
    # does not re-solve again (hysteresis)
    for sigma, low, high in ((1.0234, 0.98, 1.07), (1.2, 1.15, 1.26), (0.85, 0.81, 0.9)):
        assert np.isnan(rule.decide(1.0, _point(sigma, low, high)))
    # ... until it has moved by more than the band
    assert rule.decide(1.0, _point(1.5, 1.3, 1.7))[0] == pytest.approx(1.5)
    # too few triples: never
    assert np.isnan(rule.decide(5.0, _point(1.0, 0.9, 1.1, count=10)))
    # a still target: the floor's table serves it
    assert rule.decide(5.0, _point(0.0, 0.0, 0.01))[0] == pytest.approx(0.1)
    assert np.isnan(rule.decide(0.1, _point(0.0, 0.0, 0.01)))
    with pytest.raises(ValueError):
        NoiseAdaptation(band=0.0)


def test_round_sigma_keeps_two_significant_digits():
    assert round_sigma(np.array([0.01, 0.123, 1.234, 12.34, 5.0])).tolist() == \
        pytest.approx([0.1, 0.12, 1.2, 12.0, 5.0])
