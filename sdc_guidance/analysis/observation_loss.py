"""Metrics of tracking under observation loss (seed §4.4, Figs. 4.7 and 4.10).

ROS-free, on the arrays of :class:`~sdc_guidance.sim.tracking_run.TrackingRuns` (time along
axis 0, runs along axis 1).
"""
from __future__ import annotations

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
