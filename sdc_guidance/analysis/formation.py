"""Formation metrics from a recorded bag: per-agent odometry -> team states -> (6.63) checks."""
from __future__ import annotations

import numpy as np

from sdc_guidance.bag.reader import read_messages
from sdc_guidance.models.geometry import yaw_from_quaternion
from sdc_guidance.models.team import (FormationParameters, formation_error, team_distances,
                                      team_in_formation)
from sdc_guidance.stamps import stamp_to_seconds


def team_states_from_bag(bag: str, names: list[str]):
    """(t (K,), states (K, N, 4)) from the agents' odom, at the stamps every agent has."""
    series = {n: {} for n in names}
    for msg in read_messages(bag, [f'/{n}/odom' for n in names]):
        n = msg.topic.strip('/').split('/')[0]
        m = msg.msg
        q = m.pose.pose.orientation
        t = stamp_to_seconds(m.header.stamp)
        series[n][round(t, 6)] = (m.pose.pose.position.x, m.pose.pose.position.y,
                                  yaw_from_quaternion(q.x, q.y, q.z, q.w), m.twist.twist.linear.x)
    common = sorted(set.intersection(*(set(s) for s in series.values())))
    states = np.array([[series[n][t] for n in names] for t in common])
    return np.array(common), states


def formation_summary_from_bag(bag: str, names: list[str], distances: np.ndarray,
                               params: FormationParameters | None = None) -> dict:
    """Reach time of (6.63), final and minimum formation error, closest approach."""
    p = params or FormationParameters()
    t, states = team_states_from_bag(bag, names)
    inside = team_in_formation(states, distances, p)
    err = formation_error(states, distances)
    r = team_distances(states)
    n = len(names)
    r = np.where(np.eye(n, dtype=bool), np.inf, r)
    return {'steps_recorded': int(len(t)), 'duration_s': float(t[-1] - t[0]) if len(t) else 0.0,
            'reach_time_s': float(t[np.argmax(inside)]) if inside.any() else None,
            'final_formation_error_m': float(err[-1]), 'initial_formation_error_m': float(err[0]),
            'min_pair_distance_m': float(r.min()),
            'odom_messages': {n: int(len(t)) for n in names}}
