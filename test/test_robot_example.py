"""The worked example of docs/robot.md: the tracker driven in real time by a stack written
elsewhere -- its own namespace and topic names, sensor-data (best-effort) QoS or reliable,
20 Hz odometry on wall time, a plain Twist cmd_vel (``stamped_cmd_vel:=false``)."""
from __future__ import annotations

import time

import pytest
import rclpy
from geometry_msgs.msg import PointStamped, Twist
from nav_msgs.msg import Odometry
from std_msgs.msg import Bool
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from ros_helpers import spin_until
from sdc_guidance.app.launcher import ProcessGroup, ros_args
from sdc_guidance.nodes.messages import ready_signal_qos
from sdc_guidance.models.geometry import quaternion_from_yaw

pytestmark = pytest.mark.timing   # pytest.ini: a session of their own, one at a time

RATE_HZ, DURATION_S = 20, 6.0

#: The tracker's command line in the example (docs/robot.md, "A worked example").
TRACKER_ARGS = ros_args({'stamped_cmd_vel': False}, namespace='guidance', remap={
    'odom': '/robot1/localization/odom',
    'target/observation': '/perception/target',
    'cmd_vel': '/robot1/cmd_vel'})

QOS = {'sensor_data': qos_profile_sensor_data,
       'reliable': QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)}


@pytest.mark.parametrize('qos', sorted(QOS))
def test_a_foreign_stack_gets_a_command_for_its_odometry(qos, tmp_path, ros_domain_env):
    context = rclpy.context.Context()
    rclpy.init(context=context)
    robot = rclpy.create_node('driver', namespace='robot1', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(robot)
    odom = robot.create_publisher(Odometry, 'localization/odom', QOS[qos])
    target = robot.create_publisher(PointStamped, '/perception/target', QOS[qos])
    commands = []
    cmd = robot.create_subscription(Twist, 'cmd_vel', commands.append, QOS[qos])
    # the tracker's latched ready: True once it has matched our publishers.  Matching is
    # seen on each side separately; samples of a writer the reader does not know yet are
    # lost (2 of the first odometry messages in one run that waited on our side only)
    ready = []
    robot.create_subscription(Bool, '/guidance/tracker/ready', lambda m: ready.append(m.data),
                              ready_signal_qos())
    group = ProcessGroup(str(tmp_path / 'logs'), ros_domain_env)
    try:
        with group:
            tracker = group.start('tracker', TRACKER_ARGS)
            assert spin_until(executor, lambda: tracker.poll() is None and
                              odom.get_subscription_count() >= 1 and
                              target.get_subscription_count() >= 1 and
                              cmd.get_publisher_count() >= 1 and ready[-1:] == [True],
                              timeout=60.0), \
                (tmp_path / 'logs' / 'tracker.log').read_text()
            steps = int(DURATION_S * RATE_HZ)
            start = time.monotonic()
            qx, qy, qz, qw = quaternion_from_yaw(1.2)
            for k in range(steps):
                stamp = robot.get_clock().now().to_msg()
                seen = PointStamped()
                seen.header.stamp, seen.header.frame_id = stamp, 'map'
                target.publish(seen)
                msg = Odometry()
                msg.header.stamp, msg.header.frame_id = stamp, 'map'
                msg.child_frame_id = 'robot1/base_link'
                msg.pose.pose.position.x, msg.pose.pose.position.y = -60.0 + 0.5 * k / RATE_HZ, 5.0
                o = msg.pose.pose.orientation
                o.x, o.y, o.z, o.w = qx, qy, qz, qw
                msg.twist.twist.linear.x = 10.0
                odom.publish(msg)
                # serve our subscription until the next step is due (real time, 20 Hz)
                due = start + (k + 1) / RATE_HZ
                spin_until(executor, None, due - time.monotonic(), poll=None)
            spin_until(executor, lambda: len(commands) >= steps, timeout=2.0)
            codes = group.stop()
    finally:
        executor.shutdown()
        robot.destroy_node()
        rclpy.shutdown(context=context)
    log = (tmp_path / 'logs' / 'tracker.log').read_text()
    assert codes['tracker'] == 0, log
    assert len(commands) >= 0.99 * steps, f'{len(commands)} commands for {steps} odometry\n{log}'
    assert len(commands) <= steps
    # the law answered (speed and a finite turn rate), not the waiting-for-target circle only
    assert all(c.linear.x == 10.0 for c in commands)
    assert 'dropped 0 inputs' in log, log
