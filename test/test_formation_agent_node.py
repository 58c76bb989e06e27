"""formation_agent over DDS on its own: a neighbour that goes silent is dropped and reported,
commands keep coming.  Discovery is waited for through matched counts and the agent's latched
ready signal, never slept for."""
import signal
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
         '-p', 'max_odom_age:=600.0', '-p', 'diagnostics_period:=0.2'],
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
        # 20 Hz in stamps, not in wall time: silence is judged on stamps, so a test delayed
        # by a loaded machine must not make a1 look silent (max_odom_age is lifted for it).
        # The ghost's last stamp is step 2's (0.10 s): it is silent for > 0.5 s from step 13.
        start = time.time()
        for k in range(20):
            stamp = seconds_to_stamp(start + 0.05 * k)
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
    assert 'neighbour ghost silent' in out, out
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


@pytest.mark.parametrize('lag, pair, answered', [(0.0, True, 40), (0.03, True, 39),
                                                  (0.03, False, 40), (0.0, False, 40)])
def test_pair_neighbours_answers_each_odometry_once_its_neighbours_stamp_came(lag, pair,
                                                                          answered,
                                                                          ros_context):
    """Lockstep (``pair_neighbours``): the own odometry is held until the neighbour's of the
    same stamp (or a later one) has come -- the neighbour second here, as DDS may serve it --
    then answered; every one of 40 steps.  A neighbour 30 ms behind (never the own stamp, as
    on wall time) never releases a step: the next own odometry answers the held one, so 39
    of 40 (the last stays held).  Unpaired (the default, for a robot), every odometry is
    answered at once with the latest states."""
    from rclpy.parameter import Parameter

    import sdc_guidance.nodes.formation_agent as module

    overrides = [
        Parameter('neighbours', value=['a1']), Parameter('nominal_distances', value=[2.0]),
        Parameter('max_odom_age', value=10.0), Parameter('neighbour_timeout', value=10.0),
        Parameter('publish_path', value=False), Parameter('pair_neighbours', value=pair)]
    node = module.FormationAgentNode(context=ros_context, parameter_overrides=overrides)
    try:
        base = node.get_clock().now().nanoseconds * 1e-9 - 5.0
        for k in range(40):
            stamp = base + 0.05 * k
            node.on_own_odom(make_odometry(seconds_to_stamp(stamp), 'map', 'base_link',
                                           0.0, 0.0, 0.0, 1.0, 0.0))
            if pair and k and not lag:
                assert node.commands_sent == k      # step k held for its neighbour
            node.on_neighbour_odom('a1', make_odometry(seconds_to_stamp(stamp - lag), 'map',
                                                       'base_link', 0.0, 2.0, 0.0, 1.0, 0.0))
        assert node.commands_sent == answered
    finally:
        node.destroy_node()


@pytest.mark.timing
def test_default_answers_a_20_hz_agent_on_wall_time_with_a_lagging_neighbour(ros_domain_env,
                                                                            ros_context):
    """A robot's case over DDS, the agent with its defaults (``pair_neighbours`` off): own
    odometry at 20 Hz on wall time from a sensor-data (best-effort) publisher, the
    neighbour's 30 ms behind (another localisation's latency), so no neighbour ever carries
    the own stamp.  With the former default (0.5 s) this test saw 8 of 100 answered (one
    per 0.5 s); with 0, 99 and 100 of 100: >= 90 leaves room for messages lost best effort
    or a late start of the agent's executor on this loaded machine."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data

    from sdc_guidance.app.launcher import node_command

    proc = subprocess.Popen(
        node_command('formation_agent', ['--ros-args', '-r', '__ns:=/w0', '-p', 'mode:=ih',
                                         '-p', 'neighbours:=[w1]',
                                         '-p', 'nominal_distances:=[5.0]',
                                         '-p', 'publish_path:=false']),
        env=ros_domain_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    node = rclpy.create_node('formation_wall_time_test', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        pubs = {n: node.create_publisher(Odometry, f'/{n}/odom', qos_profile_sensor_data)
                for n in ('w0', 'w1')}
        commands, ready = [], []
        node.create_subscription(TwistStamped, '/w0/cmd_vel', commands.append, contract_qos())
        node.create_subscription(Bool, '/w0/formation_agent/ready',
                                 lambda m: ready.append(m.data), ready_signal_qos())
        assert spin_until(executor, lambda: ready and ready[-1] and all(
            p.get_subscription_count() > 0 for p in pubs.values())
            and node.count_publishers('/w0/cmd_vel') > 0, 60.0, poll=0.05), 'not ready'
        sent = set()
        start = time.monotonic()
        for k in range(100):
            now = time.time()
            stamp = seconds_to_stamp(now)
            pubs['w0'].publish(make_odometry(stamp, 'map', 'w0/base_link', 0.2 * k, 0.0, 0.0,
                                             2.0, 0.0))
            pubs['w1'].publish(make_odometry(seconds_to_stamp(now - 0.03), 'map', 'w1/base_link',
                                             0.2 * k, 5.0, 0.0, 2.0, 0.0))
            sent.add((stamp.sec, stamp.nanosec))
            # 20 Hz on wall time, serving the subscription meanwhile
            spin_until(executor, None, start + 0.05 * (k + 1) - time.monotonic(), poll=0.01)
        spin_until(executor, lambda: len(commands) >= 100, 2.0, poll=0.05)
        answered = {(c.header.stamp.sec, c.header.stamp.nanosec) for c in commands} & sent
        print(f'{len(answered)} of 100 odometry messages answered')
        assert len(answered) >= 90, f'{len(answered)} of 100 answered'
    finally:
        executor.shutdown()
        node.destroy_node()
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
