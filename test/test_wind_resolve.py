"""wind_guidance re-solves its table live (nodes/table_resolve.py) over real DDS: the vehicle
and wind parameters are accepted, every odometry is answered with the table in force while a
child process solves, and the new table commands from the first odometry stamped at or after
the moment it was ready, with the new speed and turn-rate bound."""
import math
import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from ros_helpers import spin_until
from sdc_guidance.models.wind import relative_state
from sdc_guidance.nodes.messages import make_odometry, ready_signal_qos, seconds_to_stamp
from sdc_guidance.nodes.wind_guidance import WindGuidanceNode
from sdc_guidance.policy.store import TableStore
from test_parameters_live import ParameterClient

#: a W1 table (about 5-8 s in-process) in a child at nice +10 on a shared machine
SOLVE_TIMEOUT_S = 300.0
#: Odometry is stamped when sent: the child solving beside the test must not make a message
#: stale on arrival (0.5 s by default; seen at 0.57 s on a loaded machine); not under test.
LIFTED_ODOM_AGE = Parameter('max_odom_age', value=60.0)
#: 1.5 m from the goal at (1, 2), heading 0.4 rad
POSE = (-0.2, 1.1, 0.4)


@pytest.fixture
def store(tmp_path, monkeypatch):
    monkeypatch.setenv('SDC_GUIDANCE_TABLE_STORE', str(tmp_path / 'store'))
    return TableStore(str(tmp_path / 'store'))


def _command_of(law, x, y, yaw):
    state = np.array(relative_state(x - 1.0, y - 2.0, yaw))[:, None]
    return float(law.command(state)[0]) * law.max_turn_rate


def test_wind_intensity_and_speed_resolve_in_the_background(ros_context, store):
    node = WindGuidanceNode(context=ros_context, parameter_overrides=[
        Parameter('use_sim_time', value=False), Parameter('diagnostics_period', value=0.1),
        LIFTED_ODOM_AGE])
    peer = rclpy.create_node('peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(peer)
    client = ParameterClient(ros_context, executor, 'wind_guidance')
    try:
        odom = peer.create_publisher(Odometry, 'odom', 10)
        goal = peer.create_publisher(PointStamped, 'goal', ready_signal_qos())
        commands, diagnostics = [], []
        peer.create_subscription(TwistStamped, 'cmd_vel', commands.append, 10)
        peer.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 10)
        assert spin_until(executor, lambda: odom.get_subscription_count() >= 1 and
                          goal.get_subscription_count() >= 1 and
                          peer.count_publishers('/cmd_vel') >= 1 and
                          node.count_publishers('/odom') >= 1 and
                          all(sub.get_publisher_count() >= 1 for sub in node.inputs), 30.0)

        def now():
            return peer.get_clock().now().nanoseconds * 1e-9

        def send(stamp=None):
            count = len(commands)
            odom.publish(make_odometry(seconds_to_stamp(now() if stamp is None else stamp),
                                       'map', 'base_link', *POSE, 1.0, 0.0))
            assert spin_until(executor, lambda: len(commands) > count), 'not answered'
            return commands[-1]
        g = PointStamped()
        g.header.stamp, g.header.frame_id = seconds_to_stamp(now()), 'map'
        g.point.x, g.point.y = 1.0, 2.0
        goal.publish(g)
        assert spin_until(executor, lambda: node.goal == (1.0, 2.0))
        before = node.law
        assert before.table.parameters['wind_intensity'] == 0.1
        result = client.set({'wind_intensity': 0.2, 'speed': 1.5})
        assert result.successful, result.reason
        assert node.tables.job is not None and node.tables.job.background.pid is not None
        answered = 0
        deadline = time.monotonic() + SOLVE_TIMEOUT_S     # wall time the child may take
        while node.tables.job is not None and node.tables.job.staged is None:
            assert time.monotonic() < deadline, 'not ready in time'
            command = send()
            answered += 1
            assert command.twist.linear.x == 1.0 and command.twist.angular.z == \
                pytest.approx(_command_of(before, *POSE), abs=1e-12)
        assert answered >= 1
        command = send(max(now(), node.tables.job.ready_at))
        law = node.law
        assert law is not before
        assert law.table.parameters['wind_intensity'] == 0.2
        assert law.table.parameters['speed'] == 1.5
        assert law.table.parameters['max_turn_rate'] == pytest.approx(1.5)   # v / rho_min
        assert command.twist.linear.x == 1.5
        assert command.twist.angular.z == pytest.approx(_command_of(law, *POSE), abs=1e-12)
        assert abs(command.twist.angular.z) <= 1.5 + 1e-12
        values = {}

        def reported():
            values.update({kv.key: kv.value for array in diagnostics[-1:]
                           for status in array.status for kv in status.values})
            return values.get('table_swaps') == '1'
        assert spin_until(executor, reported)
        assert 'wind_intensity=0.2' in values['table_parameters'] and \
            values['table_state'] == 'in force'
        assert math.isfinite(node.time_to_go())
    finally:
        client.destroy()
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()


def test_adapt_to_wind_measures_the_w2_wind_and_resolves_for_it(ros_context, store):
    """A W2 wind at 0.5 m/s whose direction diffuses with sigma_theta = 0.3 rad/sqrt(s)
    (the shipped W2 table: 0.1), sampled at 20 Hz for 30 s: the estimate's interval leaves
    the band [0.08, 0.125] and the node sets direction_intensity to the estimate (the
    speed, measured exactly, stays) and re-solves.  600 samples: a standard error of
    about 5 %, so 0.3 +- 25 % is 5 of them."""
    from geometry_msgs.msg import Vector3Stamped
    node = WindGuidanceNode(context=ros_context, parameter_overrides=[
        Parameter('use_sim_time', value=False), Parameter('wind_model', value='w2'),
        Parameter('adapt_to_wind', value=True), Parameter('max_wind_age', value=1000.0),
        Parameter('diagnostics_period', value=0.1), LIFTED_ODOM_AGE])
    peer = rclpy.create_node('peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(peer)
    try:
        wind = peer.create_publisher(Vector3Stamped, 'wind', 10)
        # both ends matched: a sample sent before the reader matched would be lost
        assert spin_until(executor, lambda: wind.get_subscription_count() >= 1 and
                          node.wind_sub.get_publisher_count() >= 1, 30.0)
        rng = np.random.default_rng(5)
        t0 = peer.get_clock().now().nanoseconds * 1e-9 - 40.0
        theta = 1.0
        for i in range(600):
            msg = Vector3Stamped()
            msg.header.stamp, msg.header.frame_id = seconds_to_stamp(t0 + 0.05 * i), 'map'
            msg.vector.x, msg.vector.y = 0.5 * math.cos(theta), 0.5 * math.sin(theta)
            theta += 0.3 * math.sqrt(0.05) * rng.standard_normal()
            for _ in range(10 if i == 0 else 1):    # the first may precede the match
                wind.publish(msg)
                if spin_until(executor, lambda: node.wind_watch.estimator.latest >=
                              t0 + 0.05 * i - 1e-6, 1.0 if i == 0 else 10.0):
                    break
            else:
                raise AssertionError(f'wind sample {i} not taken: {node.wind_gate.report()}')
        assert node.wind_watch.adaptations == 1
        assert 0.225 <= node.params['direction_intensity'] <= 0.375
        assert node.params['wind_speed'] == 0.5
        job = node.tables.job
        assert job is not None and job.values['direction_intensity'] == \
            node.params['direction_intensity']
        e = node.wind_watch.estimator.estimate()
        assert e.direction_intensity.low[0] < 0.3 < e.direction_intensity.high[0]
        assert e.speed.sigma[0] == pytest.approx(0.5, abs=1e-12)
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()
