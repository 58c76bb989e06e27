"""wind_guidance node: law selection, table checks, bad input, and the W2 scenario over DDS."""
import math
import subprocess
import sys

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PointStamped, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from ros_helpers import spin_until
from sdc_guidance.models.wind import relative_state
from sdc_guidance.nodes.messages import make_odometry, ready_signal_qos, seconds_to_stamp
from sdc_guidance.nodes.wind_guidance import WindGuidanceNode, build_law
from sdc_guidance.app.resources import config_file


@pytest.mark.parametrize('override, name', [
    # no table can be solved for these (other values re-solve the table at start-up)
    ('wind_intensity:=0.0', 'wind_intensity'),      # the deterministic problem: analytic laws
    ('target_radius:=10.0', 'target_radius'),       # beyond the table's 5-m domain
    ('law:=pure_pursuit', 'law'),
    ('wind_model:=w3', 'wind_model'),
    ('policy_table:=/nonexistent.npz', 'policy_table'),
])
def test_invalid_parameter_stops_startup_naming_it(override, name, ros_domain_env):
    proc = subprocess.run([sys.executable, '-m', 'sdc_guidance.nodes.wind_guidance',
                           '--ros-args', '-p', override], env=ros_domain_env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert f"parameter '{name}'" in proc.stderr


def test_w2_table_refuses_a_w1_table():
    from sdc_guidance.nodes.wind_guidance import default_wind_table_path
    from sdc_guidance.nodes.parameters import ParameterError
    params = dict(law='table', wind_model='w2', policy_table=default_wind_table_path('wind_w1'),
                  interpolation='nearest', speed=1.0, min_turn_radius=1.0, target_radius=0.1,
                  wind_intensity=0.1, wind_speed=0.5, direction_intensity=0.1)
    with pytest.raises(ParameterError, match="'policy_table'.*wind_w2"):
        build_law(params)


def test_commands_follow_the_w2_table_and_bad_input_never_commands(ros_context):
    node = WindGuidanceNode(context=ros_context, parameter_overrides=[
        Parameter('use_sim_time', value=False), Parameter('wind_model', value='w2'),
        Parameter('diagnostics_period', value=0.05)])
    peer = rclpy.create_node('peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(peer)
    try:
        odom = peer.create_publisher(Odometry, 'odom', 10)
        goal = peer.create_publisher(PointStamped, 'goal', ready_signal_qos())
        wind = peer.create_publisher(Vector3Stamped, 'wind', 10)
        commands = []
        peer.create_subscription(TwistStamped, 'cmd_vel', commands.append, 10)
        assert spin_until(executor, lambda: odom.get_subscription_count() >= 1 and
                          goal.get_subscription_count() >= 1 and
                          wind.get_subscription_count() >= 1 and
                          peer.count_publishers('/cmd_vel') >= 1)

        def now():
            return peer.get_clock().now().nanoseconds * 1e-9
        g = PointStamped()
        g.header.stamp, g.header.frame_id = seconds_to_stamp(now()), 'map'
        g.point.x, g.point.y = 1.0, 2.0
        goal.publish(g)
        assert spin_until(executor, lambda: node.goal == (1.0, 2.0))
        # before any wind estimate: pure pursuit (GPP) and a WARN regime
        odom.publish(make_odometry(seconds_to_stamp(now()), 'map', 'base_link', -1.0, 1.5,
                                   0.4, 1.0, 0.0))
        assert spin_until(executor, lambda: len(commands) == 1)
        assert node.regime.startswith('no wind')
        w = Vector3Stamped()
        w.header.stamp, w.header.frame_id = seconds_to_stamp(now()), 'map'
        w.vector.x, w.vector.y = 0.0, -0.5          # blowing toward -y: theta_w = -pi/2
        wind.publish(w)
        assert spin_until(executor, lambda: node.wind_direction is not None)
        odom.publish(make_odometry(seconds_to_stamp(now()), 'map', 'base_link', -1.0, 1.5,
                                   0.4, 1.0, 0.0))
        assert spin_until(executor, lambda: len(commands) == 2)
        state = np.array(relative_state(-1.0 - 1.0, 1.5 - 2.0, 0.4, -math.pi / 2))[:, None]
        expected = float(node.law.command(state)[0]) * 1.0 / 1.0
        assert commands[-1].twist.angular.z == pytest.approx(expected, abs=1e-12)
        assert commands[-1].twist.linear.x == 1.0
        assert node.regime == 'table'
        assert math.isfinite(node.time_to_go()) and node.time_to_go() > 0
        # NaN odometry and a wrong-frame goal are dropped and counted, never commanded
        odom.publish(make_odometry(seconds_to_stamp(now()), 'map', 'base_link', math.nan, 0.0,
                                   0.0, 1.0, 0.0))
        g.header.frame_id = 'odom'
        goal.publish(g)
        assert spin_until(executor, lambda: sum(node.odom_gate.rejected.values()) == 1 and
                          sum(node.goal_gate.rejected.values()) == 1)
        executor.spin_once(timeout_sec=0.2)
        assert len(commands) == 2
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()


def test_w2_scenario_over_dds_reaches_the_goal(tmp_path, tmp_path_factory):
    """Simulator (W2 wind), wind_guidance and recorder as three processes, from the shipped
    scenario file; the run ends when the vehicle enters the target disc."""
    from demo_runs import demo_run

    # also test_scenario_run's wind run (demo_runs.py makes it once)
    done = demo_run(tmp_path_factory, '--scenario', config_file('demo_wind_w2.yaml'))
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    summary = done.summary
    assert summary['reached_goal'] and summary['final_distance'] <= 0.1
    # the straight-line distance is 3.16 m; wind 0.5 m/s against 1 m/s air speed
    assert 3.16 / 1.5 < summary['time_to_goal'] < 3.16 / 0.5 + 2 * math.pi
    assert summary['arrival_time_simulator'] == pytest.approx(summary['time_to_goal'])
    assert summary['commands_recorded'] == summary['odometry_samples']
    from sdc_guidance.bag.reader import read_messages
    bag = summary['bag']
    winds = [m for _, _, m in read_messages(bag, ['/wind'])]
    goals = [m for _, _, m in read_messages(bag, ['/goal'])]
    assert len(winds) == summary['odometry_samples'] and len(goals) == 1
    assert all(abs(math.hypot(w.vector.x, w.vector.y) - 0.5) < 1e-12 for w in winds)
    assert (done.run_dir / 'summary.png').stat().st_size > 10_000
    markers = [m for _, _, m in read_messages(bag, ['/wind_guidance/markers'])]
    assert markers and {k.ns for k in markers[0].markers} == {'goal', 'target_set'}
    # `analyze` finds the goal metric in the bag and agrees with the run's summary
    from sdc_guidance.app.bag_metrics import analyze_bag
    result = analyze_bag(bag, tmp_path / 'analysis', plots=False)
    goal = result['metrics']['goal']
    assert goal['reached'] and goal['time_to_goal_s'] == pytest.approx(summary['time_to_goal'])
    assert 'tracking' in result['not_applicable']
