"""The W2 wind's statistics measured from wind velocity samples (the ``wind`` input).

Model W2 (dissertation ch. 5): the wind blows at a known speed v_w in a direction theta that
diffuses, d theta = sigma_theta dW.  From samples (t_i, w_x, w_y) of the wind velocity:

* ``wind_speed``: the median of |w| over the window (robust to a gust or a bad sample), with
  the order-statistics interval of a median;
* ``direction_intensity``: over consecutive samples at most ``max_gap`` apart,
  q_i = wrap(theta_{i+1} - theta_i)^2 / (t_{i+1} - t_i) is sigma_theta^2 chi^2_1, so
  sigma_theta^2 = median(q) / median(chi^2_1) (0.4549), with the median's interval.  A
  steady wind reads 0; a gap longer than ``max_gap`` (a dropped topic) only starts afresh.

Model W1 cannot be measured this way: its wind is a Brownian displacement of the vehicle
(white-noise velocity, sigma_W in m/sqrt(s)), which no velocity sample carries, and the
simulator publishes no ``wind`` for it.  ROS-free.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sdc_guidance.analysis.target_noise import NoiseEstimate, median_interval_ranks

__all__ = ['MEDIAN_CHI2_1', 'WindEstimate', 'WindStatisticsEstimator']

#: Median of the chi-squared distribution with one degree of freedom.
MEDIAN_CHI2_1 = 0.454936423119572


@dataclass(frozen=True)
class WindEstimate:
    """The two estimates, each as a one-run
    :class:`~sdc_guidance.analysis.target_noise.NoiseEstimate` (value, 95 % interval, count):
    ``speed`` m/s, ``direction_intensity`` rad/sqrt(s)."""

    speed: NoiseEstimate
    direction_intensity: NoiseEstimate


def _median_estimate(values: np.ndarray, scale, confidence: float) -> NoiseEstimate:
    """The median of ``values`` and its order-statistics interval, through ``scale``."""
    n = values.size
    if n == 0:
        nan = np.array([math.nan])
        return NoiseEstimate(nan, nan, nan, np.array([0]))
    q = np.sort(values)
    median = 0.5 * (q[(n - 1) // 2] + q[n // 2])
    rank = int(median_interval_ranks(np.array([n]), confidence)[0])
    low, high = (q[rank], q[n - 1 - rank]) if rank >= 0 else (0.0, math.inf)
    return NoiseEstimate(np.array([scale(median)]), np.array([scale(low)]),
                         np.array([scale(high)]), np.array([n]))


class WindStatisticsEstimator:
    """W2 wind speed and direction intensity from velocity samples (module docstring).

    Parameters
    ----------
    window : float
        Samples of the last ``window`` s count, s.
    max_gap : float
        Longest spacing of two samples whose direction increment counts, s.
    confidence : float
        Of the intervals.
    """

    def __init__(self, window: float = 30.0, max_gap: float = 0.5,
                 confidence: float = 0.95) -> None:
        if not (window > 0 and max_gap > 0 and 0 < confidence < 1):
            raise ValueError('need window > 0, max_gap > 0 and 0 < confidence < 1')
        self.window, self.max_gap, self.confidence = float(window), float(max_gap), confidence
        self.reset()

    def reset(self) -> None:
        """Forget every sample (a new run)."""
        self._speeds: deque = deque()          # (t, |w|)
        self._increments: deque = deque()      # (t, q)
        self._last = None                      # (t, theta)
        self.latest = -math.inf

    def observe(self, t: float, wx: float, wy: float) -> None:
        """A wind velocity sample (m/s, m/s) at ``t`` s; one not later than the last, not
        finite, or of zero speed (no direction) is ignored."""
        speed = math.hypot(wx, wy)
        if not (math.isfinite(t) and math.isfinite(speed) and speed > 0 and t > self.latest):
            return
        theta = math.atan2(wy, wx)
        if self._last is not None and t - self._last[0] <= self.max_gap:
            step = math.remainder(theta - self._last[1], 2 * math.pi)
            self._increments.append((t, step * step / (t - self._last[0])))
        self._speeds.append((t, speed))
        self._last, self.latest = (t, theta), t
        start = t - self.window
        for samples in (self._speeds, self._increments):
            while samples and samples[0][0] < start:
                samples.popleft()

    def estimate(self) -> WindEstimate:
        """Both estimates over the window ending at the last sample."""
        speeds = np.array([s for _, s in self._speeds])
        q = np.array([x for _, x in self._increments])
        return WindEstimate(_median_estimate(speeds, float, self.confidence),
                            _median_estimate(q, lambda m: math.sqrt(m / MEDIAN_CHI2_1),
                                             self.confidence))
