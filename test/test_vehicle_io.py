"""The vehicle's state in and its command out in the shapes autopilot stacks speak
(sdc_guidance.vehicle_interface, sdc_guidance.nodes.vehicle_io), over real DDS in-process."""
import math
from pathlib import Path

import pytest
import rclpy
import yaml
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from ros_helpers import spin_until
from stack_models import StackVehicle
from sdc_guidance.input_gate import Rejection
from sdc_guidance.models.geometry import quaternion_from_yaw, relative_state
from sdc_guidance.nodes.messages import make_odometry, seconds_to_stamp
from sdc_guidance.nodes.tracker import TrackerNode
from sdc_guidance.nodes.vehicle_io import VehicleStateInput
from sdc_guidance.policy.defaults import load_default_tracking_table
from sdc_guidance.policy.tracking_law import TrackingLaw
from sdc_guidance.vehicle_interface import body_velocity, command_velocity, world_state_frame

#: What the ArduPilot profile sets (config/vehicles/ardupilot_dds.yaml).
ARDUPILOT = [Parameter('state_input', value='pose'),
             Parameter('world_frame_alias', value='base_link'),
             Parameter('command_frame', value='world')]


def test_the_command_is_the_same_motion_in_either_frame():
    for heading in (0.0, 0.7, -2.9, math.pi):
        vx, vy = command_velocity('world', 10.0, heading)
        assert math.hypot(vx, vy) == pytest.approx(10.0)
        assert math.atan2(vy, vx) == pytest.approx(math.atan2(math.sin(heading),
                                                              math.cos(heading)))
        assert body_velocity(vx, vy, heading) == pytest.approx((10.0, 0.0), abs=1e-12)
    assert command_velocity('body', 10.0, 0.7) == (10.0, 0.0)
    with pytest.raises(ValueError):
        command_velocity('ned', 1.0, 0.0)


def test_the_alias_means_the_world_frame_and_nothing_else_does():
    assert world_state_frame('base_link', 'map', 'base_link') == 'map'
    assert world_state_frame('map', 'map', 'base_link') == 'map'
    assert world_state_frame('odom', 'map', 'base_link') == 'odom'      # still wrong
    assert world_state_frame('base_link', 'map', '') == 'base_link'     # no alias: wrong


def _pose(stamp, x, y, yaw, frame='base_link'):
    msg = PoseStamped()
    msg.header.stamp, msg.header.frame_id = seconds_to_stamp(stamp), frame
    msg.pose.position.x, msg.pose.position.y = x, y
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = quaternion_from_yaw(yaw)
    return msg


def _twist(stamp, vx, vy, wz, frame='base_link'):
    msg = TwistStamped()
    msg.header.stamp, msg.header.frame_id = seconds_to_stamp(stamp), frame
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.angular.z = vx, vy, wz
    return msg


def test_pose_and_twist_reach_the_node_as_odometry(ros_context):
    """ArduPilot's shape: a base_link-labelled world pose and an ENU world velocity become the
    Odometry the node reads (pose in frame_id, body twist, child frame body_frame_id); a
    twist in another frame is dropped and counted, a pose without a recent twist has none."""
    node = rclpy.create_node('vehicle_io_test', context=ros_context)
    node.params = {'state_input': 'pose', 'frame_id': 'map', 'world_frame_alias': 'base_link',
                   'twist_frame': 'world', 'body_frame_id': 'base_link', 'max_odom_age': 0.5}
    states = []
    vehicle = VehicleStateInput(node, states.append, 'auto')
    peer = rclpy.create_node('ap', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    for n in (node, peer):
        executor.add_node(n)
    try:
        pose = peer.create_publisher(PoseStamped, 'pose', 10)
        twist = peer.create_publisher(TwistStamped, 'twist', 10)
        assert spin_until(executor, lambda: pose.get_subscription_count() >= 1
                          and twist.get_subscription_count() >= 1)
        now = node.get_clock().now().nanoseconds * 1e-9
        yaw = 0.5
        twist.publish(_twist(now, 3.0 * math.cos(yaw), 3.0 * math.sin(yaw), 0.2))
        assert spin_until(executor, lambda: vehicle.twist is not None)
        pose.publish(_pose(now, 4.0, -2.0, yaw))
        assert spin_until(executor, lambda: len(states) == 1)
        odom = states[0]
        assert isinstance(odom, Odometry)
        assert (odom.header.frame_id, odom.child_frame_id) == ('map', 'base_link')
        assert (odom.pose.pose.position.x, odom.pose.pose.position.y) == (4.0, -2.0)
        assert odom.twist.twist.linear.x == pytest.approx(3.0)       # forward speed
        assert odom.twist.twist.linear.y == pytest.approx(0.0, abs=1e-12)
        assert odom.twist.twist.angular.z == 0.2
        # a twist in another frame is dropped (the alias is for the world frame only)
        twist.publish(_twist(now + 0.1, 9.0, 9.0, 0.0, frame='odom'))
        gate = vehicle.twist_gate
        assert spin_until(executor, lambda: gate.rejected[Rejection.WRONG_FRAME] == 1)
        assert vehicle.report()['twist_dropped_wrong_frame'] == 1
        # a pose long after the last twist gets no twist; any other pose frame passes as
        # itself, for the node's gate to drop
        pose.publish(_pose(now + 2.0, 5.0, 5.0, yaw, frame='odom'))
        assert spin_until(executor, lambda: len(states) == 2)
        assert states[1].header.frame_id == 'odom'
        assert math.isnan(states[1].twist.twist.linear.x)
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()


class _Stack:
    """A peer publishing a stack's state to one tracker and collecting its commands."""

    def __init__(self, context, overrides, state_type, state_topic, twist_topic=None):
        self.tracker = TrackerNode(context=context, parameter_overrides=[
            Parameter('use_sim_time', value=False), *overrides])
        self.peer = rclpy.create_node('stack', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        for n in (self.tracker, self.peer):
            self.executor.add_node(n)
        self.state = self.peer.create_publisher(state_type, state_topic, 10)
        self.twist = None if twist_topic is None else \
            self.peer.create_publisher(TwistStamped, twist_topic, 10)
        self.commands = []
        self.peer.create_subscription(TwistStamped, 'cmd_vel', self.commands.append, 10)
        assert spin_until(self.executor, lambda: self.state.get_subscription_count() >= 1
                          and self.peer.count_publishers('/cmd_vel') >= 1
                          and (self.twist is None or self.twist.get_subscription_count() >= 1))

    def now(self):
        return self.peer.get_clock().now().nanoseconds * 1e-9

    def destroy(self):
        self.executor.shutdown()
        self.tracker.destroy_node()
        self.peer.destroy_node()


def test_tracker_on_ardupilot_state_commands_the_world_velocity(ros_context):
    """/ap/pose/filtered's shape in, /ap/cmd_vel's out: linear = 10 m/s along the heading in
    map (ENU), angular.z the table's turn rate, header map; with command_frame body (live)
    linear.x = 10 in base_link.  A pose in another frame, or base_link once the alias is
    unset (live), is dropped."""
    s = _Stack(ros_context, ARDUPILOT, PoseStamped, 'pose')
    try:
        s.tracker.controller.observe(0.0, 0.0, s.now())
        law = TrackingLaw(load_default_tracking_table()[0], 'linear')
        yaw = 1.2
        s.state.publish(_pose(s.now(), -60.0, 5.0, yaw))
        assert spin_until(s.executor, lambda: len(s.commands) == 1)
        cmd = s.commands[0]
        expected = float(law.command(*relative_state(-60.0, 5.0, yaw, 0.0, 0.0))[0])
        assert cmd.header.frame_id == 'map'
        assert (cmd.twist.linear.x, cmd.twist.linear.y) == pytest.approx(
            (10.0 * math.cos(yaw), 10.0 * math.sin(yaw)), abs=1e-12)
        assert cmd.twist.linear.z == 0.0
        assert cmd.twist.angular.z == pytest.approx(expected, abs=1e-12)

        assert s.tracker.set_parameters([Parameter('command_frame', value='body')])[0].successful
        s.state.publish(_pose(s.now(), -60.0, 5.0, yaw))
        assert spin_until(s.executor, lambda: len(s.commands) == 2)
        cmd = s.commands[1]
        assert cmd.header.frame_id == 'base_link'
        assert (cmd.twist.linear.x, cmd.twist.linear.y) == (10.0, 0.0)

        gate = s.tracker.odom_gate
        assert gate.name == 'pose'
        s.state.publish(_pose(s.now(), -60.0, 5.0, yaw, frame='odom'))
        assert spin_until(s.executor, lambda: gate.rejected[Rejection.WRONG_FRAME] == 1)
        assert s.tracker.set_parameters([Parameter('world_frame_alias', value='')])[0].successful
        s.state.publish(_pose(s.now(), -60.0, 5.0, yaw))
        assert spin_until(s.executor, lambda: gate.rejected[Rejection.WRONG_FRAME] == 2)
        assert len(s.commands) == 2
        refused = s.tracker.set_parameters([Parameter('state_input', value='odometry')])[0]
        assert not refused.successful          # read-only: it fixed the subscriptions
    finally:
        s.destroy()


def test_odometry_in_another_frame_is_said_once_in_the_log(ros_context, capfd):
    """The issue's case: odometry in frame odom against the default frame_id map gets no
    command; the log says why once (frame got and expected), not once per message."""
    s = _Stack(ros_context, [], Odometry, 'odom')
    try:
        gate = s.tracker.odom_gate
        for k in range(20):
            s.state.publish(make_odometry(seconds_to_stamp(s.now()), 'odom', 'base_link',
                                          0.0, 0.0, 0.0, 10.0, 0.0))
            assert spin_until(s.executor, lambda: gate.rejected[Rejection.WRONG_FRAME] == k + 1)
        assert s.commands == []
    finally:
        s.destroy()
    said = [line for line in capfd.readouterr().err.splitlines() if 'dropped odom' in line]
    assert len(said) == 1, said
    assert said[0].startswith('[WARN]')
    assert "frame 'odom', expected 'map' (parameter frame_id)" in said[0]


def _profile(name):
    """A shipped vehicle profile (config/vehicles/<name>.yaml) as parameter overrides."""
    path = Path(__file__).resolve().parents[1] / 'config' / 'vehicles' / f'{name}.yaml'
    values = yaml.safe_load(path.read_text())['/**']['ros__parameters']
    return [Parameter(k, value=v) for k, v in values.items()]


@pytest.mark.parametrize('stack', ['mavros', 'ardupilot_dds'])
def test_tracker_flies_through_the_profile_in_lockstep(ros_context, stack):
    """The tracker with a shipped profile over DDS, against a stand-in of the stack that
    publishes the state as the stack does and reads every command as the stack's code does
    (test/stack_models.py); one state, one command, one 50-ms step, 60 times.  The vehicle
    flies as the same stack model flown by the law directly (to 1e-9 m), towards the standoff
    circle; every command is taken."""
    mavros = stack == 'mavros'
    s = _Stack(ros_context, _profile(stack), Odometry if mavros else PoseStamped,
               'odom' if mavros else 'pose', twist_topic=None if mavros else 'twist')
    law = TrackingLaw(load_default_tracking_table()[0], 'linear')
    flown, replica = (StackVehicle(stack, x=-80.0, y=10.0, yaw=2.5) for _ in range(2))
    try:
        for k in range(60):
            stamp = s.now()
            s.tracker.controller.observe(0.0, 0.0, stamp)
            t = seconds_to_stamp(stamp)
            if mavros:                # local_position/odom: map, base_link, body twist
                forward, _, rate = flown.body_twist()
                s.state.publish(make_odometry(t, 'map', 'base_link', flown.x, flown.y,
                                              flown.yaw, forward, rate))
            else:                     # /ap/twist/filtered then /ap/pose/filtered
                ve, vn, rate = flown.velocity()
                s.twist.publish(_twist(stamp, ve, vn, rate))
                s.state.publish(_pose(stamp, flown.x, flown.y, flown.yaw))
            assert spin_until(s.executor, lambda: len(s.commands) == k + 1, timeout=5.0)
            cmd = s.commands[k]
            v = cmd.twist
            flown.command(cmd.header.frame_id, v.linear.x, v.linear.y, v.angular.z)
            u = float(law.command(*relative_state(replica.x, replica.y, replica.yaw,
                                                  0.0, 0.0))[0])
            replica.command('map', 10.0 * math.cos(replica.yaw),
                            10.0 * math.sin(replica.yaw), u)
            flown.step(0.05)
            replica.step(0.05)
            assert (flown.x, flown.y, flown.yaw) == pytest.approx(
                (replica.x, replica.y, replica.yaw), abs=1e-9)
        assert flown.taken == 60 and flown.dropped == 0
        assert math.hypot(flown.x, flown.y) < 80.0
    finally:
        s.destroy()
