"""The target's diffusion intensity sigma (m/sqrt(s)), measured from its observed positions.

Model: the target moves as dissertation eq. 4.2 with a drift, x(t) = x(0) + int v dt +
sigma W(t) in the plane, v a velocity that changes slowly (a target that is steadily going
somewhere) and W a 2-D Wiener process.

Estimator
---------
Three consecutive sightings (t0, p0), (t1, p1), (t2, p2), spacings h1 = t1 - t0 and
h2 = t2 - t1, give the change of the two velocity estimates

    e = (p2 - p1) / h2 - (p1 - p0) / h1.

A constant drift v cancels in e.  The Wiener increments leave, on each axis, a normal
variable of variance sigma^2 (1/h1 + 1/h2), so

    q = |e|^2 / (1/h1 + 1/h2)

is sigma^2 times a chi-square variable with 2 degrees of freedom, whatever the spacings: a
loss of the target between sightings changes only the weights.  Triples do not overlap (the
next one starts at p2), so their q are independent.  The estimate is

    sigma^2 = median(q) / (2 ln 2)          (2 ln 2: the median of chi-square with 2 dof)

over the triples of the last ``window`` seconds.  The median is unmoved by up to half the
triples being outliers (a false detection, a jump of the detector to another object).

Confidence interval
-------------------
Distribution-free, from order statistics.  Of n independent q, the number B below their
median is Binomial(n, 1/2), so the median lies between the l-th and the (n + 1 - l)-th
smallest q with probability 1 - 2 P(B <= l - 1); l is the largest index for which that is at
least ``confidence`` (95 %).  sigma's interval is the square root of that interval over
2 ln 2.  Its coverage needs only independent triples, not the chi-square shape.  For a
Brownian target the relative standard error of the estimate of sigma is about
0.72 / sqrt(n): the sample median of an exponential variable (q / sigma^2 / 2) has asymptotic
standard deviation 1 / (2 sqrt(n) f(m)) with f(m) = 1/2 at m = ln 2, i.e. 1 / sqrt(n), which
is 1 / (sqrt(n) ln 2) = 1.44 / sqrt(n) of the median, and half of that on sigma.  At 20
sightings per second a 30-s window holds 300 triples: 4.2 %.

Where the model does not hold
-----------------------------
* A drift that changes within a triple: an acceleration a makes e about a h (equal
  spacings h), which adds |a|^2 h^3 / 2 to q and about |a|^2 h^3 / 3 to the estimate of
  sigma^2: 7e-5 m^2/s for a 4-m/s target weaving at 1.3 m/s^2 at 20 Hz, 0.07 m^2/s at
  h = 0.5 s, 4.5 m^2/s across a 2-s gap.  So a spacing longer than ``max_gap`` (0.5 s) ends
  the triple -- after a loss the next one starts afresh.
* Position noise of the sensor, s per axis, adds about 3 s^2 / h to sigma^2: 0.6 m^2/s for a
  detector with 0.1-m noise at 20 Hz.  ``min_interval`` thins the sightings (at 1 s the same
  noise adds 0.03 m^2/s), at the price of fewer triples.

See Also
--------
sdc_guidance.policy.noise_adaptation : when the tracker re-solves for the estimate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
# imported with the module, not at the first estimate: scipy.stats takes 1-1.6 s to import,
# and the tracker's first /diagnostics stalled its executor that long (odometry lost)
from scipy.stats import binom

__all__ = ['MEDIAN_CHI2_2', 'NoiseEstimate', 'TargetNoiseEstimator', 'median_interval_ranks']

#: The median of a chi-square variable with 2 degrees of freedom.
MEDIAN_CHI2_2 = 2.0 * math.log(2.0)


@dataclass(frozen=True)
class NoiseEstimate:
    """Estimates of sigma, one per run (arrays (n_runs,); NaN without enough triples).

    Attributes
    ----------
    sigma : ndarray
        m/sqrt(s).
    low, high : ndarray
        The confidence interval, m/sqrt(s) (0 and inf while too few triples bound it).
    count : ndarray of int
        Triples in the window.
    """

    sigma: np.ndarray
    low: np.ndarray
    high: np.ndarray
    count: np.ndarray


def median_interval_ranks(n: np.ndarray, confidence: float = 0.95) -> np.ndarray:
    """0-based rank of the lower end of the order-statistics interval of a median from
    ``n`` values (the upper end is ``n - 1 - rank``); -1 where no interval reaches
    ``confidence`` (n < 6 at 95 %)."""
    n = np.asarray(n, dtype=np.int64)
    tail = (1.0 - confidence) / 2.0
    # smallest k with P(B <= k) >= tail: then P(B <= k - 1) < tail, and l = k (1-based)
    k = binom.ppf(tail, np.maximum(n, 1), 0.5).astype(np.int64)
    return np.where((n > 0) & (k >= 1), k - 1, -1)


class TargetNoiseEstimator:
    """sigma of ``n_runs`` targets from their sightings (see the module docstring).

    Parameters
    ----------
    n_runs : int
        Independent targets (1 for a node; one per run in a Monte Carlo).
    window : float
        Triples ending in the last ``window`` s count, s.
    max_gap : float
        Longest spacing within a triple, s; a longer gap starts a new triple.
    min_interval : float
        Sightings closer than this to the previous one used are skipped, s (0: all).
    capacity : int
        Triples kept per run (the window is shorter if more arrive in it).
    confidence : float
        Of the interval.
    """

    def __init__(self, n_runs: int = 1, window: float = 30.0, max_gap: float = 0.5,
                 min_interval: float = 0.0, capacity: int = 1024,
                 confidence: float = 0.95) -> None:
        if not (window > 0 and max_gap > 0 and min_interval >= 0 and capacity >= 1
                and 0 < confidence < 1):
            raise ValueError('need window > 0, max_gap > 0, min_interval >= 0, capacity >= 1 '
                             'and 0 < confidence < 1')
        self.n_runs, self.window, self.max_gap = int(n_runs), float(window), float(max_gap)
        self.min_interval, self.capacity = float(min_interval), int(capacity)
        self.confidence = float(confidence)
        self.reset()

    def reset(self) -> None:
        """Forget every sighting and triple (a new run)."""
        n = self.n_runs
        # the last sightings of the triple being built: p0 and p1 (t, x, y); stage 0, 1 or 2
        self._points = np.full((2, 3, n), np.nan)
        self._stage = np.zeros(n, dtype=np.int8)
        self._q = np.full((n, self.capacity), np.nan)
        self._t = np.full((n, self.capacity), -np.inf)
        self._next = np.zeros(n, dtype=np.int64)
        self.latest = np.full(n, -np.inf)       # stamp of the last sighting used, s

    def observe(self, t, x, y, seen=None) -> None:
        """Sightings at time ``t`` (s; scalar or per run) of the targets at (``x``, ``y``)
        (m, arrays (n_runs,) or scalars); ``seen`` masks the runs that saw theirs.
        A sighting not later than the previous one of its run is ignored."""
        n = self.n_runs
        t = np.broadcast_to(np.asarray(t, dtype=float), (n,))
        x = np.broadcast_to(np.asarray(x, dtype=float), (n,))
        y = np.broadcast_to(np.asarray(y, dtype=float), (n,))
        use = np.ones(n, dtype=bool) if seen is None else np.asarray(seen, dtype=bool).copy()
        use &= np.isfinite(t) & np.isfinite(x) & np.isfinite(y)
        since = t - self.latest
        use &= since > 0
        use &= ~((since < self.min_interval) & (self._stage > 0))
        if not np.any(use):
            return
        point = np.stack([t, x, y])
        restart = use & ((self._stage == 0) | (since > self.max_gap))
        second = use & ~restart & (self._stage == 1)
        third = use & ~restart & (self._stage == 2)
        self._points[0][:, restart] = point[:, restart]
        self._stage[restart] = 1
        self._points[1][:, second] = point[:, second]
        self._stage[second] = 2
        if np.any(third):
            p0, p1, p2 = self._points[0][:, third], self._points[1][:, third], point[:, third]
            h1, h2 = p1[0] - p0[0], p2[0] - p1[0]
            ex = (p2[1] - p1[1]) / h2 - (p1[1] - p0[1]) / h1
            ey = (p2[2] - p1[2]) / h2 - (p1[2] - p0[2]) / h1
            runs = np.flatnonzero(third)
            slot = self._next[runs] % self.capacity
            self._q[runs, slot] = (ex * ex + ey * ey) / (1.0 / h1 + 1.0 / h2)
            self._t[runs, slot] = p2[0]
            self._next[runs] += 1
            self._points[0][:, third] = p2          # the next triple starts here
            self._stage[third] = 1
        self.latest = np.where(use, t, self.latest)

    def estimate(self, now=None) -> NoiseEstimate:
        """sigma and its interval over the triples that ended in the ``window`` s before
        ``now`` (s; scalar or per run; default each run's last sighting)."""
        now = self.latest if now is None else np.broadcast_to(np.asarray(now, float),
                                                              (self.n_runs,))
        # an empty slot (q NaN, t -inf) is never inside, even before the first sighting
        inside = np.isfinite(self._q) & (self._t >= (now - self.window)[:, None])
        q = np.sort(np.where(inside, self._q, np.nan), axis=1)   # NaN (outside) last
        n = inside.sum(axis=1)
        rows = np.arange(self.n_runs)
        upper_mid, lower_mid = np.maximum(n // 2, 0), np.maximum((n - 1) // 2, 0)
        median = 0.5 * (q[rows, lower_mid] + q[rows, upper_mid])
        rank = median_interval_ranks(n, self.confidence)
        ok = rank >= 0
        low_q = np.where(ok, q[rows, np.maximum(rank, 0)], 0.0)
        high_q = np.where(ok, q[rows, np.clip(n - 1 - rank, 0, self.capacity - 1)], np.inf)
        has = n > 0
        sigma = np.where(has, np.sqrt(np.where(has, median, 0.0) / MEDIAN_CHI2_2), np.nan)
        return NoiseEstimate(sigma, np.sqrt(low_q / MEDIAN_CHI2_2),
                             np.sqrt(high_q / MEDIAN_CHI2_2), n)
