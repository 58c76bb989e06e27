"""Rebuild a :class:`TrackingSeries` from a bag that follows the topic contract."""
from __future__ import annotations

import bisect
from typing import Optional

import numpy as np

from sdc_guidance.analysis.observation_loss import loss_mask, observation_gap
from sdc_guidance.analysis.tracking import (REFERENCE_GROUND_TRUTH, REFERENCE_OBSERVATION,
                                            TrackingSeries)
from sdc_guidance.bag.reader import read_messages
from sdc_guidance.contract import CMD_VEL, GROUND_TRUTH, OBSERVATION, ODOM, absolute_topic
from sdc_guidance.stamps import ns_to_seconds, stamp_to_ns


def _stamp(msg) -> int:
    return stamp_to_ns(msg.header.stamp)


def tracking_series_from_bag(bag_path: str, namespace: str = '',
                             gap: Optional[float] = None) -> TrackingSeries:
    """Samples at every odometry stamp of a tracking bag, scored against the best reference.

    With ``target/ground_truth`` (a simulated run) the samples are the odometry stamps that
    have a ground truth of the same stamp, matched to the command of the same step and to
    the latest observation at or before it; ``seen`` is whether an observation has the
    sample's stamp.  Without ground truth (a bag recorded from a robot stack) every
    odometry stamp is a sample and the target is the last observation at or before it
    (NaN before the first one); ``seen`` is false inside periods without observations
    (:func:`~sdc_guidance.analysis.observation_loss.loss_mask` with ``gap``).

    Parameters
    ----------
    bag_path : str
        Bag directory or ``.mcap`` file.  Topics: ``<ns>/odom``, ``<ns>/target/ground_truth``,
        ``<ns>/target/observation``, ``<ns>/cmd_vel``.
    namespace : str
        Namespace of those topics.
    gap : float, optional
        Observations further apart than this, s, mark a loss of the target (observation
        reference only); default 1.5 times their median interval.

    Returns
    -------
    TrackingSeries
        ``reference`` says which reference the distances are to.

    Raises
    ------
    ValueError
        If the bag has no odometry, or neither ground truth nor observations.
    """
    names = {absolute_topic(ODOM, namespace): 'odom',
             absolute_topic(GROUND_TRUTH, namespace): 'truth',
             absolute_topic(OBSERVATION, namespace): 'observation',
             absolute_topic(CMD_VEL, namespace): 'cmd'}
    odom, truth, observation, command = {}, {}, {}, {}
    for topic, _, msg in read_messages(bag_path, list(names)):
        kind = names[topic]
        if kind == 'odom':
            odom[_stamp(msg)] = (msg.pose.pose.position.x, msg.pose.pose.position.y)
        elif kind == 'truth':
            truth[_stamp(msg)] = (msg.point.x, msg.point.y)
        elif kind == 'observation':
            seen = _observed_position(msg)
            if seen is not None:
                observation[_stamp(msg)] = seen
        elif hasattr(msg, 'header'):  # TwistStamped; plain Twist has no stamp to match
            command[_stamp(msg)] = msg.twist.angular.z
    reference = REFERENCE_GROUND_TRUTH if truth else REFERENCE_OBSERVATION
    stamps = sorted(s for s in odom if s in truth) if truth else sorted(odom)
    if not stamps or not (truth or observation):
        raise ValueError(f'{bag_path}: no odometry with target ground truth or observations '
                         f'on {sorted(names)}')
    seen_stamps = sorted(observation)
    last_seen = []
    for s in stamps:
        i = bisect.bisect_right(seen_stamps, s) - 1
        last_seen.append(observation[seen_stamps[i]] if i >= 0 else (np.nan, np.nan))
    vehicle = np.array([odom[s] for s in stamps])
    seen = np.array(last_seen, dtype=float).reshape(-1, 2)
    if truth:
        target = np.array([truth[s] for s in stamps])
        observed = np.array([s in observation for s in stamps], dtype=bool)
    else:
        target = seen
        sample_s = ns_to_seconds(np.array(stamps, dtype=float))
        seen_s = ns_to_seconds(np.array(seen_stamps, dtype=float))
        observed = ~loss_mask(sample_s, seen_s, observation_gap(seen_s, gap))
    return TrackingSeries(
        time=ns_to_seconds(np.array(stamps) - stamps[0]),
        vehicle_x=vehicle[:, 0], vehicle_y=vehicle[:, 1],
        target_x=target[:, 0], target_y=target[:, 1],
        last_seen_x=seen[:, 0], last_seen_y=seen[:, 1],
        turn_rate=np.array([command.get(s, np.nan) for s in stamps]),
        seen=observed, reference=reference)


def _observed_position(msg):
    """(x, y) of a target/observation message: PointStamped, PoseStamped, or PoseArray (its
    first pose; ``None`` for an empty one, "not seen at this stamp")."""
    if hasattr(msg, 'poses'):
        return (msg.poses[0].position.x, msg.poses[0].position.y) if msg.poses else None
    point = msg.point if hasattr(msg, 'point') else msg.pose.position
    return point.x, point.y
