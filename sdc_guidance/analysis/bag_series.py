"""Rebuild a :class:`TrackingSeries` from a bag that follows the topic contract."""
from __future__ import annotations

import bisect

import numpy as np

from sdc_guidance.analysis.tracking import TrackingSeries
from sdc_guidance.bag.reader import read_messages


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def tracking_series_from_bag(bag_path: str, namespace: str = '') -> TrackingSeries:
    """Samples at every odometry stamp, matched by header stamp to the ground truth and the
    command of the same step, and to the latest observation at or before it.

    Topics: ``<ns>/odom``, ``<ns>/target/ground_truth``, ``<ns>/target/observation``,
    ``<ns>/cmd_vel``.
    """
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    names = {f'{ns}/odom': 'odom', f'{ns}/target/ground_truth': 'truth',
             f'{ns}/target/observation': 'observation', f'{ns}/cmd_vel': 'cmd'}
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
    stamps = sorted(s for s in odom if s in truth)
    if not stamps:
        raise ValueError(f'{bag_path}: no odometry with matching target ground truth on '
                         f'{sorted(names)}')
    seen_stamps = sorted(observation)
    last_seen = []
    for s in stamps:
        i = bisect.bisect_right(seen_stamps, s) - 1
        last_seen.append(observation[seen_stamps[i]] if i >= 0 else (np.nan, np.nan))
    vehicle = np.array([odom[s] for s in stamps])
    target = np.array([truth[s] for s in stamps])
    seen = np.array(last_seen, dtype=float)
    return TrackingSeries(
        time=(np.array(stamps) - stamps[0]) * 1e-9,
        vehicle_x=vehicle[:, 0], vehicle_y=vehicle[:, 1],
        target_x=target[:, 0], target_y=target[:, 1],
        last_seen_x=seen[:, 0], last_seen_y=seen[:, 1],
        turn_rate=np.array([command.get(s, np.nan) for s in stamps]),
        seen=np.array([s in observation for s in stamps], dtype=bool))


def _observed_position(msg):
    """(x, y) of a target/observation message: PointStamped, PoseStamped, or PoseArray (its
    first pose; ``None`` for an empty one, "not seen at this stamp")."""
    if hasattr(msg, 'poses'):
        return (msg.poses[0].position.x, msg.poses[0].position.y) if msg.poses else None
    point = msg.point if hasattr(msg, 'point') else msg.pose.position
    return point.x, point.y
