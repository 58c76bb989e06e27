"""The W2 wind's statistics from velocity samples (analysis/wind_statistics.py); ROS-free.
200 runs x 600 samples at 20 Hz (fixed seeds): the median estimate's spread is about 5 %."""
import math

import numpy as np
import pytest

from sdc_guidance.analysis.wind_statistics import WindStatisticsEstimator

RUNS, SAMPLES, STEP = 200, 600, 0.05


def _runs(sigma, seed, gaps=False):
    rng = np.random.default_rng(seed)
    estimates = []
    for _ in range(RUNS):
        e = WindStatisticsEstimator(window=1e6)
        theta, t = 0.3, 0.0
        for i in range(SAMPLES):
            if not (gaps and (i // 40) % 2):        # half the time the topic is silent
                e.observe(t, 0.7 * math.cos(theta), 0.7 * math.sin(theta))
            theta += sigma * math.sqrt(STEP) * rng.standard_normal()
            t += STEP
        estimates.append(e.estimate())
    return estimates


@pytest.mark.parametrize('sigma', [0.1, 0.5])
def test_direction_intensity_is_unbiased_with_its_interval(sigma):
    runs = _runs(sigma, seed=int(sigma * 100))
    values = np.array([r.direction_intensity.sigma[0] for r in runs])
    assert abs(values.mean() / sigma - 1.0) < 0.02
    assert 0.03 < values.std() / sigma < 0.07
    covered = np.mean([r.direction_intensity.low[0] <= sigma <= r.direction_intensity.high[0]
                       for r in runs])
    assert 0.91 <= covered <= 0.99
    assert all(r.speed.sigma[0] == pytest.approx(0.7) for r in runs)


def test_gaps_only_start_afresh_and_a_steady_wind_reads_zero():
    runs = _runs(0.2, seed=3, gaps=True)
    values = np.array([r.direction_intensity.sigma[0] for r in runs])
    assert abs(values.mean() / 0.2 - 1.0) < 0.03       # the 2-s gaps counted no increment
    steady = WindStatisticsEstimator()
    for i in range(100):
        steady.observe(0.05 * i, 0.0, -0.5)
    e = steady.estimate()
    assert e.direction_intensity.sigma[0] == 0.0 and e.speed.sigma[0] == 0.5
    steady.observe(1.0, 0.0, 0.0)                      # no direction: ignored
    steady.observe(0.5, 1.0, 0.0)                      # not later: ignored
    assert steady.estimate().speed.count[0] == 100
