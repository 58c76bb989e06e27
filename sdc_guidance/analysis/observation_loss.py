"""Metrics of tracking under observation loss (dissertation §4.4, Figs. 4.7 and 4.10).

ROS-free, on the arrays of :class:`~sdc_guidance.sim.tracking_run.TrackingRuns` (time along
axis 0, runs along axis 1), and the loss periods of a recording: gaps between observation
stamps (:func:`observation_gap`, :func:`loss_mask`, :func:`loss_intervals`).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np


def loss_period_distance(time: np.ndarray, distance: np.ndarray, seen: np.ndarray,
                         steady_start: float = 30.0) -> dict:
    """True distance to the target while it is not observed.

    Parameters
    ----------
    time : ndarray, shape (n_time,)
        s.
    distance, seen : ndarray, shape (n_time, n_runs)
        True vehicle-target distance (m) and whether the target is observed.
    steady_start : float
        Samples before this time (s) are ignored (the approach phase).

    Returns
    -------
    dict
        ``mean``, ``std`` (m) over every unobserved sample; ``per_run_mean`` (n_runs,) with
        NaN for runs without a loss, ``standard_error`` of the mean from the spread of the
        per-run means (runs are independent, samples within a run are not), ``samples``,
        ``loss_fraction`` (unobserved share of steady samples).
    """
    time = np.asarray(time, dtype=float)
    distance = np.asarray(distance, dtype=float)
    seen = np.asarray(seen, dtype=bool)
    steady = (time >= steady_start)[:, None] & np.ones(seen.shape[1], dtype=bool)[None, :]
    lost = steady & ~seen
    counts = lost.sum(axis=0)
    with np.errstate(invalid='ignore', divide='ignore'):
        per_run = np.where(counts > 0, np.where(lost, distance, 0.0).sum(axis=0) / counts,
                           np.nan)
    values = distance[lost]
    has = np.isfinite(per_run)
    return {
        'mean': float(values.mean()) if values.size else float('nan'),
        'std': float(values.std()) if values.size else float('nan'),
        'per_run_mean': per_run,
        'standard_error': float(np.std(per_run[has], ddof=1) / np.sqrt(has.sum()))
        if has.sum() > 1 else float('nan'),
        'samples': int(values.size),
        'loss_fraction': float(lost.sum() / max(steady.sum(), 1)),
    }


def paired_difference(per_run_a: np.ndarray, per_run_b: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of ``a - b`` over runs that both have a value.

    For two policies simulated with the same seed the target paths and loss periods are the
    same run by run, so the paired difference is far more precise than either mean.
    """
    both = np.isfinite(per_run_a) & np.isfinite(per_run_b)
    diff = per_run_a[both] - per_run_b[both]
    return float(diff.mean()), float(diff.std(ddof=1) / np.sqrt(diff.size))


def observation_gap(seen: np.ndarray, gap: Optional[float] = None) -> float:
    """Longest normal interval between observations, s.

    Parameters
    ----------
    seen : ndarray, shape (m,)
        Observation times, s, increasing.
    gap : float, optional
        The answer, if the user chose it.

    Returns
    -------
    float
        ``gap``, else 1.5 times the median interval of ``seen`` (an observation arriving half
        an interval late is not a loss), ``inf`` with fewer than two observations.

    See Also
    --------
    loss_mask : the samples inside longer gaps.
    """
    if gap is not None:
        return float(gap)
    seen = np.asarray(seen, dtype=float)
    if seen.size < 2:
        return math.inf
    return 1.5 * float(np.median(np.diff(seen)))


def loss_mask(samples: np.ndarray, seen: np.ndarray, gap: float) -> np.ndarray:
    """Which samples fall in a period without observations.

    A period without observations is a gap longer than ``gap`` between two consecutive
    observations, or after the last one when the recording goes on for longer than ``gap``;
    the samples strictly after the last observation before it and before the next one are
    lost.  Samples before the first observation are not (the target was never seen).

    Parameters
    ----------
    samples : ndarray, shape (n,)
        Sample times, s, increasing.
    seen : ndarray, shape (m,)
        Observation times, s, increasing.
    gap : float
        Longest normal interval between observations, s.

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    samples = np.asarray(samples, dtype=float)
    seen = np.asarray(seen, dtype=float)
    if seen.size == 0 or samples.size == 0:
        return np.zeros(samples.shape, dtype=bool)
    last = np.searchsorted(seen, samples, side='right') - 1
    valid = last >= 0
    previous = seen[np.clip(last, 0, None)]
    following = np.append(seen, samples[-1])[np.clip(last + 1, 0, None)]
    return valid & (samples > previous) & (following - previous > gap)


def loss_intervals(time: np.ndarray, lost: np.ndarray) -> list[tuple[float, float]]:
    """Runs of lost samples as ``(start, end)`` times.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Sample times, s, increasing.
    lost : ndarray of bool, shape (n,)
        Whether the target was not seen at each sample.

    Returns
    -------
    list of (float, float)
        First lost sample of a run and the first sample after it (the run's last sample
        when the run ends the recording), s.
    """
    intervals = []
    start = None
    for k, flag in enumerate(lost):
        if flag and start is None:
            start = k
        elif not flag and start is not None:
            intervals.append((float(time[start]), float(time[k])))
            start = None
    if start is not None:
        intervals.append((float(time[start]), float(time[-1])))
    return intervals
