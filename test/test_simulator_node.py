"""The simulator node as a process: lockstep with a controller, bad commands never actuate."""
import math
import subprocess
import sys

import pytest
import rclpy
from geometry_msgs.msg import PointStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock

from ros_helpers import spin_until


@pytest.fixture
def node():
    context = rclpy.context.Context()
    rclpy.init(context=context)
    n = rclpy.create_node('controller', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(n)
    yield n, executor
    executor.shutdown()
    n.destroy_node()
    rclpy.shutdown(context=context)


def start_simulator(env, *params):
    args = [sys.executable, '-m', 'sdc_guidance.nodes.simulator', '--ros-args']
    for p in params:
        args += ['-p', p]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def test_lockstep_with_bad_commands_and_observation_loss(node, ros_domain_env):
    n, executor = node
    odom, observed, clock = [], [], []
    cmd = n.create_publisher(TwistStamped, 'cmd_vel', 10)
    sequence = iter([math.nan, 5.0])  # a NaN first (dropped, counted), then beyond the bound

    def on_odom(msg):
        odom.append(msg)
        command = TwistStamped()
        command.header.stamp = msg.header.stamp
        command.twist.linear.x = 10.0
        command.twist.angular.z = next(sequence, 0.5)
        cmd.publish(command)
        if math.isnan(command.twist.angular.z):  # then one in a wrong frame, then the real one
            command.twist.angular.z = -1.0
            command.header.frame_id = 'map'
            cmd.publish(command)
            command.twist.angular.z = 0.5
            command.header.frame_id = 'base_link'
            cmd.publish(command)

    n.create_subscription(Odometry, 'odom', on_odom, 10)
    n.create_subscription(PointStamped, 'target/observation', observed.append, 10)
    n.create_subscription(Clock, '/clock', clock.append, 10)
    proc = start_simulator(ros_domain_env, 'duration:=5.0', 'step:=0.05',
                           "required_subscribers:=['odom=1','/clock=1','target/observation=1']",
                           'observation:=alternating', 'seen_duration:=2.0',
                           'unseen_duration:=1.0', 'target_model:=stationary')
    try:
        spin_until(executor, lambda: proc.poll() is not None, 60)
        output = proc.communicate(timeout=30)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output
    assert 'lockstep_timeouts=0' in output
    assert 'commands_dropped_not_finite=1' in output
    assert 'commands_dropped_wrong_frame=1' in output
    assert odom[1].twist.twist.angular.z == 0.5  # the step-0 command that was applied
    assert 'commands_clipped=1' in output
    assert len(odom) == 101
    rates = [m.twist.twist.angular.z for m in odom]
    assert all(math.isfinite(r) and abs(r) <= 1.0 for r in rates)
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in odom]
    assert stamps == pytest.approx([0.05 * k for k in range(101)])
    # seen on [0, 2) and [3, 5): 80 of the 101 states, never in the unseen second
    seen = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in observed]
    assert len(seen) == 80
    assert not any(2.0 + 1e-6 < t < 3.0 - 1e-6 for t in seen)
    assert len(clock) >= 100


def test_simulator_refuses_sim_time_and_bad_choices(ros_domain_env):
    for param, name in (('use_sim_time:=true', 'use_sim_time'),
                        ('target_model:=levy', 'target_model'),
                        ('step:=0.0', 'step'),
                        ("required_subscribers:=['odom']", 'required_subscribers')):
        proc = subprocess.run([sys.executable, '-m', 'sdc_guidance.nodes.simulator', '--ros-args',
                               '-p', param], env=ros_domain_env, capture_output=True, text=True,
                              timeout=60)
        assert proc.returncode == 2, (param, proc.stderr)
        assert f"parameter '{name}'" in proc.stderr


def test_simulator_gives_up_when_nobody_listens(ros_domain_env):
    proc = subprocess.run([sys.executable, '-m', 'sdc_guidance.nodes.simulator', '--ros-args',
                           '-p', 'start_timeout:=1.0', '-p', "required_subscribers:=['odom=5']"],
                          env=ros_domain_env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert 'still waiting for odom: 0 of 5' in proc.stderr + proc.stdout
