"""Small bags written with the package's own bag writer, for the bag tools' input tests.

``robot_stack_bag`` is what a user's own stack records: ``odom`` and ``target/observation``
(no ground truth, no simulator), odometry at 20 Hz, observations at 10 Hz with a loss period.
"""
from __future__ import annotations

import math
from pathlib import Path

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from sdc_guidance.bag import McapBagWriter

NS = 1_000_000_000
ODOM_STEP_NS = 50_000_000          # 20 Hz
OBSERVATION_STEP_NS = 100_000_000  # 10 Hz
#: the robot-stack bag: 10 s of odometry; no observation in [LOSS_S[0], LOSS_S[1])
DURATION_S = 10.0
LOSS_S = (4.0, 6.0)
#: the vehicle circles the observed (still) target at this distance, m
RADIUS = 30.0


def _time(ns: int) -> Time:
    return Time(sec=ns // NS, nanosec=ns % NS)


def _odometry(ns: int, x: float, y: float) -> Odometry:
    msg = Odometry()
    msg.header.stamp = _time(ns)
    msg.header.frame_id = 'odom'
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    return msg


def _point(ns: int, x: float, y: float) -> PointStamped:
    msg = PointStamped()
    msg.header.stamp = _time(ns)
    msg.header.frame_id = 'odom'
    msg.point.x, msg.point.y = x, y
    return msg


def robot_stack_bag(path: Path, compression: str = 'none', max_bag_size: int = 0) -> Path:
    """odom (20 Hz) circling (0, 0) at RADIUS, target/observation (10 Hz) of a target at the
    origin, none during LOSS_S; also stamped cmd_vel, as a robot stack's tracker sends.
    ``compression``: the MCAP chunk compression (``'none'``, ``'zstd'``, ``'lz4'``);
    ``max_bag_size``: split the bag into files of about this many bytes (0: one file)."""
    with McapBagWriter(path, compression=compression, max_bag_size=max_bag_size) as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        writer.add_topic('/target/observation', 'geometry_msgs/msg/PointStamped')
        writer.add_topic('/cmd_vel', 'geometry_msgs/msg/TwistStamped')
        for k in range(int(DURATION_S * NS // ODOM_STEP_NS)):
            ns = k * ODOM_STEP_NS
            angle = 0.1 * ns / NS
            if ns % OBSERVATION_STEP_NS == 0 and not LOSS_S[0] <= ns / NS < LOSS_S[1]:
                # observed a little before the odometry of the same step, as a sensor is
                writer.write('/target/observation', serialize_message(_point(ns, 0.0, 0.0)),
                             ns + 1)
            writer.write('/odom', serialize_message(
                _odometry(ns, RADIUS * math.cos(angle), RADIUS * math.sin(angle))), ns + 2)
            command = TwistStamped()
            command.header.stamp = _time(ns)
            command.twist.linear.x, command.twist.angular.z = 3.0, 0.1
            writer.write('/cmd_vel', serialize_message(command), ns + 3)
    return path


def tracking_bag(path: Path, steps: int = 5, truth_offset_ns: int = 0) -> Path:
    """odom and target/ground_truth, 1 s apart (a simulated tracking run, briefly); the
    ground truth stamped ``truth_offset_ns`` after the odometry (0: matched)."""
    with McapBagWriter(path) as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        writer.add_topic('/target/ground_truth', 'geometry_msgs/msg/PointStamped')
        for k in range(steps):
            writer.write('/target/ground_truth', serialize_message(
                _point(k * NS + truth_offset_ns, 0.0, 0.0)), k * NS)
            writer.write('/odom', serialize_message(_odometry(k * NS, -40.0 - k, 0.0)), k * NS)
    return path


def wind_bag(path: Path) -> Path:
    """odom and goal: what a wind-guidance run records."""
    with McapBagWriter(path) as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        writer.add_topic('/goal', 'geometry_msgs/msg/PointStamped')
        writer.write('/goal', serialize_message(_point(0, 0.0, 0.0)), 0)
        for k in range(5):
            writer.write('/odom', serialize_message(_odometry(k * NS, -3.0 + k, 1.0)), k * NS)
    return path


def clock_bag(path: Path) -> Path:
    """Only /clock: a bag of no scenario."""
    with McapBagWriter(path) as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        writer.write('/clock', serialize_message(Clock()), 0)
    return path


def empty_bag(path: Path) -> Path:
    """A valid MCAP bag with a topic and no message."""
    with McapBagWriter(path) as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
    return path
