"""formation_agent over DDS on its own: a neighbour that goes silent is dropped and reported,
commands keep coming.  Discovery is waited for through matched counts and the agent's latched
ready signal, never slept for."""
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip('rclpy')
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402

from sdc_guidance.nodes.messages import (contract_qos, make_odometry, ready_signal_qos,  # noqa: E402
                                         seconds_to_stamp)
from sdc_guidance.nodes.spin import spin_until  # noqa: E402


def _spin_until(node, predicate, timeout):
    assert spin_until(node, predicate, timeout, poll=0.05), 'timed out'


def test_silent_neighbour_is_dropped_and_reported(ros_domain_env):
    proc = subprocess.Popen(
        [sys.executable, '-m', 'sdc_guidance.nodes.formation_agent', '--ros-args',
         '-r', '__ns:=/a0', '-p', 'mode:=ih', '-p', 'neighbours:=[a1,ghost]',
         '-p', 'nominal_distances:=[5.0,5.0]', '-p', 'neighbour_timeout:=0.5',
         '-p', 'neighbour_wait:=0.2', '-p', 'diagnostics_period:=0.2'],
        env=ros_domain_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    rclpy.init()
    node = rclpy.create_node('formation_agent_test')
    try:
        pubs = {n: node.create_publisher(Odometry, f'/{n}/odom', contract_qos())
                for n in ('a0', 'a1', 'ghost')}
        commands, messages, ready = [], [], []
        node.create_subscription(TwistStamped, '/a0/cmd_vel', commands.append, contract_qos())
        node.create_subscription(DiagnosticArray, '/diagnostics',
                                 lambda m: messages.extend(s.message for s in m.status), 10)
        node.create_subscription(Bool, '/a0/formation_agent/ready',
                                 lambda m: ready.append(m.data), ready_signal_qos())
        _spin_until(node, lambda: ready and all(p.get_subscription_count() > 0
                                                for p in pubs.values()), 30.0)
        positions = {'a0': (0.0, 0.0), 'a1': (6.0, 0.0), 'ghost': (0.0, 6.0)}
        for k in range(20):
            stamp = seconds_to_stamp(time.time())
            talking = ['a1', 'a0'] if k >= 3 else ['ghost', 'a1', 'a0']   # ghost stops at k = 3
            for n in talking:
                x, y = positions[n]
                pubs[n].publish(make_odometry(stamp, 'map', f'{n}/base_link', x + 0.2 * k, y,
                                              0.0, 2.0, 0.0))
            _spin_until(node, lambda: len(commands) > k, 10.0)
            assert (commands[k].header.stamp.sec, commands[k].header.stamp.nanosec) == \
                (stamp.sec, stamp.nanosec)
        _spin_until(node, lambda: any('dropped ghost' in m for m in messages), 10.0)
        assert not any('dropped a1' in m for m in messages)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        proc.terminate()
        out, _ = proc.communicate(timeout=30)
    assert 'neighbour ghost silent' in out
    # the compiled smoother is compiled/loaded during start-up, before the subscriptions and
    # the ready signal (logged at the end of start-up): the first command is not late for it
    assert 0 <= out.find('smoother: numba, ready in') < out.find('ih formation agent observing')


def test_morph_and_retune_at_run_time_atomically(ros_context):
    """The dissertation's Fig. 6.9 morph as a user does it on a running agent: new nominal distances
    and the reference law dropped (k_p = k_v = 0) in one request; a request with one bad value
    changes nothing; read-only parameters are refused, the mode is live."""
    import numpy as np
    from rclpy.parameter import Parameter

    from sdc_guidance.nodes.formation_agent import FormationAgentNode

    node = FormationAgentNode(context=ros_context, parameter_overrides=[
        Parameter('mode', value='reference'), Parameter('neighbours', value=['a1', 'a2']),
        Parameter('nominal_distances', value=[5.0, 5.0])])
    try:
        result = node.set_parameters_atomically([
            Parameter('nominal_distances', value=[5.0, 10.0]),
            Parameter('k_p', value=0.0), Parameter('k_v', value=0.0)])
        assert result.successful, result.reason
        assert (node.core.gains.k_p, node.core.gains.k_v) == (0.0, 0.0)
        np.testing.assert_array_equal(node.delta, [5.0, 10.0])

        core, delta = node.core, node.delta
        result = node.set_parameters_atomically([
            Parameter('nominal_distances', value=[6.0, 6.0]), Parameter('k_p', value=2.0),
            Parameter('lam', value=0.0)])
        assert not result.successful and "'lam'" in result.reason
        assert node.core is core and node.delta is delta

        result = node.set_parameters_atomically([Parameter('lam', value=50.0)])
        assert result.successful and node.core.lam == 50.0 and node.core.gains.k_p == 0.0

        result = node.set_parameters([Parameter('dt', value=0.2)])[0]
        assert not result.successful and 'read-only' in result.reason and 'dt' in result.reason
        assert node.params['dt'] == 0.1 and node.core.dt == 0.1

        result = node.set_parameters([Parameter('mode', value='ih')])[0]
        assert result.successful and node.params['mode'] == 'ih'
    finally:
        node.destroy_node()


@pytest.mark.parametrize('lag, expected', [(0.0, 40), (0.03, 6)])
def test_wall_time_wait_is_bounded_from_the_oldest_unanswered_odometry(lag, expected,
                                                                       ros_context,
                                                                       monkeypatch):
    """On wall time a neighbour's odometry never carries the agent's own stamp: with stamps
    30 ms behind the own (another localisation's latency), every new own odometry used to
    restart ``neighbour_wait``, so at 20 Hz the wait never ended (1 command for 100 messages
    from an outside driver).  The wait now runs from the oldest unanswered odometry: at most
    ``neighbour_wait`` after it, the newest is answered.  Equal stamps (lockstep) are
    answered at once, every one.  Wall time is a fake clock here, so the count is exact:
    neighbour_wait 0.22 s, 20 Hz -> answered at steps 5, 11, ..., 35 of 40."""
    import types

    from rclpy.parameter import Parameter

    import sdc_guidance.nodes.formation_agent as module

    wall = [0.0]
    monkeypatch.setattr(module, 'time', types.SimpleNamespace(
        monotonic=lambda: wall[0], perf_counter=time.perf_counter))
    node = module.FormationAgentNode(context=ros_context, parameter_overrides=[
        Parameter('neighbours', value=['a1']), Parameter('nominal_distances', value=[2.0]),
        Parameter('neighbour_wait', value=0.22), Parameter('max_odom_age', value=10.0),
        Parameter('neighbour_timeout', value=10.0), Parameter('publish_path', value=False)])
    try:
        base = node.get_clock().now().nanoseconds * 1e-9 - 5.0
        for k in range(40):
            wall[0] = 0.05 * k
            stamp = base + 0.05 * k
            node.on_own_odom(make_odometry(seconds_to_stamp(stamp), 'map', 'base_link',
                                           0.0, 0.0, 0.0, 1.0, 0.0))
            node.on_neighbour_odom('a1', make_odometry(seconds_to_stamp(stamp - lag), 'map',
                                                       'base_link', 0.0, 2.0, 0.0, 1.0, 0.0))
            node.on_wait_timer()
        assert node.commands_sent == expected
    finally:
        node.destroy_node()
