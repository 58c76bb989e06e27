"""Standoff-distance metrics of a tracking run, from time series (ROS-free).

Used on Monte Carlo output and on series read back from a bag, so the demo's summary and a
user's own recording are scored the same way.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

#: The distances of a simulated run are to the target's ground truth ...
REFERENCE_GROUND_TRUTH = 'target/ground_truth'
#: ... those of a bag from a robot stack (no ground truth) to the last observation at or
#: before each odometry stamp.
REFERENCE_OBSERVATION = 'target/observation'
#: What each reference means, for printed output.
REFERENCE_MEANING = {
    REFERENCE_GROUND_TRUTH: 'distance to the target ground truth of the same stamp',
    REFERENCE_OBSERVATION: 'distance to the last target observation at or before each '
                           'odometry stamp (the bag has no ground truth)',
}


@dataclass
class TrackingSeries:
    """Synchronised samples of one run (all arrays (n,), SI units, time in s)."""

    time: np.ndarray
    vehicle_x: np.ndarray
    vehicle_y: np.ndarray
    target_x: np.ndarray
    target_y: np.ndarray
    last_seen_x: np.ndarray
    last_seen_y: np.ndarray
    turn_rate: np.ndarray
    #: whether the target was observed at each sample (None: not known)
    seen: Optional[np.ndarray] = None
    #: what ``target_x``/``target_y`` are: :data:`REFERENCE_GROUND_TRUTH` or, for a bag
    #: without ground truth, :data:`REFERENCE_OBSERVATION` (the last observation)
    reference: str = REFERENCE_GROUND_TRUTH

    @property
    def distance(self) -> np.ndarray:
        """Vehicle-target distance, m: to the true target, or to the last observation when
        :attr:`reference` is :data:`REFERENCE_OBSERVATION`."""
        return np.hypot(self.target_x - self.vehicle_x, self.target_y - self.vehicle_y)

    @property
    def distance_to_last_seen(self) -> np.ndarray:
        """Distance to the last observed target position, m."""
        return np.hypot(self.last_seen_x - self.vehicle_x, self.last_seen_y - self.vehicle_y)


def distance_statistics(distance: np.ndarray, time: np.ndarray, start_time: float = 0.0) -> dict:
    """Mean, std, min, max of ``distance`` over ``time >= start_time``; samples without a
    value (NaN: e.g. no sighting yet) are left out."""
    d = np.asarray(distance)[np.asarray(time) >= start_time]
    d = d[np.isfinite(d)]
    if d.size == 0:
        return {'samples': 0}
    return {'samples': int(d.size), 'mean_distance': float(d.mean()),
            'std_distance': float(d.std()), 'min_distance': float(d.min()),
            'max_distance': float(d.max())}


def tracking_summary(series: TrackingSeries, nominal_distance: float,
                     steady_start: float = 30.0) -> dict:
    """Metrics of a run: whole-run and steady-phase (``t >= steady_start``) distance statistics.

    The top-level ``mean_distance``/``std_distance`` are the whole run, as the dissertation reports
    them (Fig. 4.8); ``steady`` excludes the approach.  ``reference`` names what the
    distances are to (:data:`REFERENCE_MEANING`); ``observation_loss`` gives the loss
    periods (runs of samples without observation, s from the first sample).
    """
    whole = distance_statistics(series.distance, series.time)
    steady = distance_statistics(series.distance, series.time, steady_start)
    duration = float(series.time[-1] - series.time[0]) if series.time.size else 0.0
    summary = {'reference': series.reference, 'duration_s': duration,
               'nominal_distance': float(nominal_distance),
               **whole, 'steady_start_s': float(steady_start), 'steady': steady,
               'distance_to_last_seen': distance_statistics(series.distance_to_last_seen,
                                                            series.time)}
    turn = np.abs(series.turn_rate[np.isfinite(series.turn_rate)])
    if series.turn_rate.size:
        # steps without a recorded command have no turn rate; None if none has one
        summary['mean_abs_turn_rate'] = float(turn.mean()) if turn.size else None
    if series.seen is not None and series.time.size:
        from sdc_guidance.analysis.observation_loss import loss_intervals

        lost = ~np.asarray(series.seen, dtype=bool)
        steady_mask = series.time >= steady_start
        intervals = loss_intervals(series.time, lost)
        loss = {
            'lost_fraction': float(lost[steady_mask].mean()) if steady_mask.any() else 0.0,
            'loss_periods': len(intervals),
            'longest_loss_s': max((b - a for a, b in intervals), default=0.0),
            'loss_intervals_s': [list(i) for i in intervals]}
        if series.reference == REFERENCE_GROUND_TRUTH:
            # the dissertation's §4.4: true distance while the target is not observed, after the
            # approach
            loss['true_distance_while_lost'] = distance_statistics(
                np.where(lost, series.distance, np.nan), series.time, steady_start)
        loss['distance_to_last_seen_while_lost'] = distance_statistics(
            np.where(lost, series.distance_to_last_seen, np.nan), series.time, steady_start)
        summary['observation_loss'] = loss
    return summary
