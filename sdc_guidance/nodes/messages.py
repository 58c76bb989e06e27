"""Conversions between ROS messages and plain numbers (SI units, REP 103)."""
from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from sdc_guidance.models.geometry import quaternion_from_yaw, yaw_from_quaternion
# stamp_to_seconds is imported from here by the nodes, as the other message conversions
from sdc_guidance.stamps import ns_to_sec_nanosec, seconds_to_ns, stamp_to_seconds  # noqa: F401


def seconds_to_stamp(seconds: float) -> Time:
    """A ``Time`` of ``seconds`` (s), rounded to the nanosecond (:mod:`sdc_guidance.stamps`)."""
    return ns_to_stamp(seconds_to_ns(seconds))


def ns_to_stamp(ns: int) -> Time:
    """A ``Time`` of integer nanoseconds (negative times: negative ``sec``)."""
    sec, nanosec = ns_to_sec_nanosec(ns)
    return Time(sec=sec, nanosec=nanosec)


def odometry_pose(msg: Odometry) -> tuple[float, float, float, float]:
    """(x, y, yaw, forward speed) from an Odometry message (m, m, rad, m/s)."""
    q = msg.pose.pose.orientation
    yaw = yaw_from_quaternion(q.x, q.y, q.z, q.w) if all(
        math.isfinite(c) for c in (q.x, q.y, q.z, q.w)) else math.nan
    p = msg.pose.pose.position
    return p.x, p.y, yaw, msg.twist.twist.linear.x


def make_odometry(stamp: Time, frame_id: str, child_frame_id: str, x: float, y: float,
                  yaw: float, speed: float, turn_rate: float) -> Odometry:
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = x
    msg.pose.pose.position.y = y
    qx, qy, qz, qw = quaternion_from_yaw(yaw)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = qx, qy, qz, qw
    # twist is in the child frame (REP 105): forward speed and yaw rate
    msg.twist.twist.linear.x = speed
    msg.twist.twist.angular.z = turn_rate
    return msg


def make_velocity_command(stamped: bool, stamp: Time, frame_id: str, speed: float,
                          turn_rate: float, linear_y: float = 0.0):
    """cmd_vel as TwistStamped (default) or plain Twist: linear.x (``speed``) and linear.y
    m/s in ``frame_id``, angular.z rad/s (:func:`sdc_guidance.nodes.vehicle_io.velocity_command`
    gives the world-frame velocity of a stack that takes one)."""
    twist = Twist()
    twist.linear.x = float(speed)
    twist.linear.y = float(linear_y)
    twist.angular.z = float(turn_rate)
    if not stamped:
        return twist
    msg = TwistStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.twist = twist
    return msg


def make_diagnostics(stamp: Time, name: str, hardware_id: str, level: int, message: str,
                     values: dict) -> DiagnosticArray:
    status = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=str(k), value=_format(v))
                                      for k, v in values.items()])
    array = DiagnosticArray()
    array.header.stamp = stamp
    array.status = [status]
    return array


def _format(value) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def contract_qos(transient_local: bool = False) -> QoSProfile:
    """QoS of the topic-contract streams (odom, cmd_vel, target/*, /clock).

    Reliable, volatile, keep-last.  The depth is the writer's repair window: a reliable
    keep-last writer never blocks, so a subscriber that falls behind (a recorder on a loaded
    machine) loses whatever the writer has already overwritten.  200 samples is 10 s of the
    simulator's 20 Hz stream and costs a few hundred kB.  ``transient_local`` publishers also
    hand that window to transient-local subscribers matched late (loss-free recording).
    """
    durability = DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE
    return QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE, durability=durability)


def diagnostics_qos() -> QoSProfile:
    """QoS of every node's /diagnostics publisher: reliable and volatile, as ROS 2's
    diagnostics are, with a history of :data:`DIAGNOSTICS_HISTORY` reports.

    A reliable writer resends a report lost in transit only while the report is still in its
    history, and only after its next heartbeat (Fast DDS: 3 s).  A lockstep run publishes
    a report per simulated second in a fraction of a wall second, so with 10 the reports
    lost early in a run (seen: a tracker's of sim time 1-4 s, dropped while the recorder
    took the run's burst) had left the history before the recorder could ask for them."""
    return QoSProfile(depth=DIAGNOSTICS_HISTORY, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


#: Reports a /diagnostics writer keeps for repair (:func:`diagnostics_qos`): 100 s of a node's
#: 1-Hz reports; a few kB each.
DIAGNOSTICS_HISTORY = 100


def ready_signal_qos() -> QoSProfile:
    """QoS of one-shot readiness signals (``recorder/ready``): reliable and latched, so a node
    that starts listening later still hears the signal."""
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def source_timestamp(info) -> int:
    """When a received message was written (ns, the writer's system clock), from the
    ``MessageInfo`` rclpy passes to a two-argument subscription callback; 0 if the rmw gives
    none."""
    return int((info or {}).get('source_timestamp', 0))
