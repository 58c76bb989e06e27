"""Tracker observation-to-command latency inside the node's callback.

Runs a real :class:`~sdc_guidance.nodes.tracker.TrackerNode` (real rclpy, real publisher) and
calls its odometry callback directly with fresh messages, timing from callback entry to the
return of ``publish`` -- what the node adds between an input and the command it causes.

Baseline, measured in the same run: the same conversion and publish with the policy lookup
replaced by a constant, i.e. the floor that rclpy message handling alone costs.  The ratio
shows what the table lookup and fallback logic add on top.

Usage: ``python bench/tracker_latency.py [--samples 5000] [--json out.json]``; exits non-zero
if the p99 exceeds 1 ms.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PointStamped
from rclpy.parameter import Parameter

from sdc_guidance.nodes.messages import make_odometry, make_velocity_command, seconds_to_stamp
from sdc_guidance.nodes.tracker import TrackerNode

BUDGET_S = 1e-3


def _messages(n: int, rng: np.random.Generator):
    """Odometry around a target at the origin, in and out of the table's domain."""
    radius = rng.uniform(5.0, 120.0, n)
    bearing = rng.uniform(-math.pi, math.pi, n)
    yaw = rng.uniform(-math.pi, math.pi, n)
    return [make_odometry(seconds_to_stamp(0.0), 'map', 'base_link', r * math.cos(b),
                          r * math.sin(b), y, 10.0, 0.0) for r, b, y in zip(radius, bearing, yaw)]


def _percentiles(samples) -> dict:
    a = np.asarray(samples)
    return {'p50_ms': 1e3 * float(np.percentile(a, 50)),
            'p99_ms': 1e3 * float(np.percentile(a, 99)),
            'max_ms': 1e3 * float(a.max())}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=5000)
    parser.add_argument('--interpolation', default='linear', choices=['linear', 'nearest'])
    parser.add_argument('--json', help='write the numbers here')
    args = parser.parse_args()

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init()
    node = TrackerNode(parameter_overrides=[Parameter('interpolation', value=args.interpolation)])
    target = PointStamped()
    target.header.frame_id = 'map'
    target.header.stamp = node.get_clock().now().to_msg()
    node.on_observation(target)
    assert node.target is not None, 'the observation was not accepted'
    messages = _messages(args.samples, np.random.default_rng(0))
    node.latency = type(node.latency)(maxlen=args.samples)
    for msg in messages:
        msg.header.stamp = node.get_clock().now().to_msg()  # fresh and increasing: all served
        node.on_odom(msg)
    tracker = list(node.latency)

    baseline = []
    for msg in messages:
        start = time.perf_counter()
        node.cmd_pub.publish(make_velocity_command(True, msg.header.stamp, msg.child_frame_id,
                                                   10.0, 0.0))
        baseline.append(time.perf_counter() - start)

    node.destroy_node()
    rclpy.shutdown()
    result = {'samples': len(tracker), 'interpolation': args.interpolation,
              'tracker': _percentiles(tracker), 'baseline_publish_only': _percentiles(baseline)}
    result['p99_ratio_to_baseline'] = (result['tracker']['p99_ms']
                                       / result['baseline_publish_only']['p99_ms'])
    result['p99_ratio_to_budget'] = result['tracker']['p99_ms'] / (1e3 * BUDGET_S)
    print(f"tracker on_odom, {len(tracker)} calls ({args.interpolation}): "
          f"p50 {result['tracker']['p50_ms']:.3f} ms, p99 {result['tracker']['p99_ms']:.3f} ms, "
          f"max {result['tracker']['max_ms']:.3f} ms")
    print('baseline (convert + publish only): '
          f"p50 {result['baseline_publish_only']['p50_ms']:.3f} ms, "
          f"p99 {result['baseline_publish_only']['p99_ms']:.3f} ms")
    print(f"p99 ratio to baseline {result['p99_ratio_to_baseline']:.2f}x; "
          f"p99 is {100 * result['p99_ratio_to_budget']:.0f} % of the 1 ms budget")
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(result, f, indent=2)
    ok = len(tracker) == args.samples and result['tracker']['p99_ms'] <= 1e3 * BUDGET_S
    print('PASS' if ok else 'FAIL')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
