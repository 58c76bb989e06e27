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


def _spin_until(node, predicate, timeout):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, 'timed out'
        rclpy.spin_once(node, timeout_sec=0.05)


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
