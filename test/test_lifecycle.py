"""The four commanding nodes as managed (lifecycle) nodes, driven from this separate process
through the lifecycle_msgs services that ``ros2 lifecycle set`` and Nav2's lifecycle manager
call (``~/change_state``, ``~/get_state``).

Each node is started with ``autostart:=false`` and taken through configure, activate,
deactivate, activate, (deactivate: cleanup is not a transition of the active state) cleanup
and shutdown while this process feeds it inputs stamped with
fresh stamps; it must answer (commands echo the input stamps) only while active, say
"inactive" on /diagnostics when deactivated, signal ready (latched) only while active, and
release its publishers on cleanup.
"""
import signal
import subprocess
import sys
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, TwistStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Empty

from sdc_guidance.nodes.messages import (contract_qos, make_odometry, ready_signal_qos,
                                         seconds_to_stamp)
from sdc_guidance.nodes.spin import spin_until as _spin_until

FEED_PERIOD = 0.05      # s between fed inputs
QUIET_WINDOW = 0.6      # s of inputs fed while the node must stay silent


def _key(stamp):
    return stamp.sec, stamp.nanosec


class Feeder:
    """Inputs for one node, and the topic its commands come back on."""

    def __init__(self, node, name):
        self.node, self.name = node, name
        self.goal_sent = False
        if name == 'tracker':
            self.pubs = [node.create_publisher(PointStamped, '/target/observation',
                                               contract_qos()),
                         node.create_publisher(Odometry, '/odom', contract_qos())]
            self.command_topic, self.command_type = '/cmd_vel', TwistStamped
        elif name == 'wind_guidance':
            self.goal = node.create_publisher(PointStamped, '/goal', ready_signal_qos())
            self.pubs = [node.create_publisher(Odometry, '/odom', contract_qos())]
            self.command_topic, self.command_type = '/cmd_vel', TwistStamped
        elif name == 'formation_agent':
            self.pubs = [node.create_publisher(Odometry, f'/{ns}/odom', contract_qos())
                         for ns in ('lc1', 'lc0')]
            self.command_topic, self.command_type = '/lc0/cmd_vel', TwistStamped
        else:
            self.pubs = [node.create_publisher(JointState, '/state', contract_qos())]
            self.command_topic, self.command_type = '/control', JointState
            # its ready signal also needs a reader of its requests
            node.create_subscription(Empty, '/sample_request', lambda m: None, contract_qos())

    def matched(self) -> bool:
        return all(p.get_subscription_count() > 0 for p in self.pubs)

    def feed(self, k: int):
        """Publish the inputs of step ``k``; return the stamp a command must echo."""
        stamp = seconds_to_stamp(time.time())
        if self.name == 'tracker':
            obs = PointStamped()
            obs.header.stamp, obs.header.frame_id = stamp, 'map'
            self.pubs[0].publish(obs)
            self.pubs[1].publish(make_odometry(stamp, 'map', 'base_link', -60.0, 0.1 * k, 1.0,
                                               10.0, 0.0))
        elif self.name == 'wind_guidance':
            goal = PointStamped()
            goal.header.stamp, goal.header.frame_id = stamp, 'map'
            goal.point.x = 5.0
            self.goal.publish(goal)
            self.pubs[0].publish(make_odometry(stamp, 'map', 'base_link', 0.01 * k, 0.0, 0.0,
                                               1.0, 0.0))
        elif self.name == 'formation_agent':
            for i, pub in enumerate(self.pubs):
                pub.publish(make_odometry(stamp, 'map', f'lc{i}/base_link', 0.1 * k,
                                          6.0 * (1 - i), 0.0, 2.0, 0.0))
        else:
            msg = JointState()
            msg.header.stamp = stamp
            msg.name = ['x1', 'x2']
            msg.position = [1.0 + 0.01 * k, -0.5]
            self.pubs[0].publish(msg)
        return _key(stamp)


NODES = {   # name: (arguments, node name, ready topic)
    'tracker': ([], '/tracker', '/tracker/ready'),
    'wind_guidance': ([], '/wind_guidance', '/wind_guidance/ready'),
    'formation_agent': (['-r', '__ns:=/lc0', '-p', 'mode:=cuf', '-p', 'neighbours:=[lc1]',
                         '-p', 'nominal_distances:=[5.0]'],
                        '/lc0/formation_agent', '/lc0/formation_agent/ready'),
    'self_trigger': ([], '/self_trigger', '/self_trigger/ready'),
}


@pytest.mark.parametrize('name', sorted(NODES))
def test_lifecycle_sequence_commands_only_while_active(ros_domain_env, name):
    args, fqn, ready_topic = NODES[name]
    proc = subprocess.Popen(
        [sys.executable, '-m', f'sdc_guidance.nodes.{name}', '--ros-args',
         '-p', 'autostart:=false', '-p', 'diagnostics_period:=0.2', *args],
        env=ros_domain_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(f'lifecycle_test_{name}', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)

    def alive_until(predicate):
        def check():
            if predicate():
                return True
            assert proc.poll() is None, f'{name} exited: {proc.stdout.read()}'
            return False
        return check

    def spin_until(predicate, timeout, what):
        assert _spin_until(executor, alive_until(predicate), timeout, poll=0.02), \
            f'{name}: timed out waiting for {what}'

    try:
        feeder = Feeder(node, name)
        commands = set()
        node.create_subscription(feeder.command_type, feeder.command_topic,
                                 lambda m: commands.add(_key(m.header.stamp)), contract_qos())
        ready = []
        node.create_subscription(Bool, ready_topic, lambda m: ready.append(m.data),
                                 ready_signal_qos())
        diagnostics = []
        node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diagnostics.extend(
            s for s in m.status if s.hardware_id == fqn), 50)
        change = node.create_client(ChangeState, f'{fqn}/change_state')
        get = node.create_client(GetState, f'{fqn}/get_state')
        spin_until(lambda: change.service_is_ready() and get.service_is_ready(), 30.0,
                   'the lifecycle services')

        def call(client, request, timeout):
            """The response, or None: a service is "ready" once its request topic matched,
            and a response sent before its own topic matched us is lost."""
            future = client.call_async(request)
            _spin_until(executor, alive_until(future.done), timeout, poll=0.02)
            return future.result() if future.done() else None

        def state() -> str:
            for _ in range(5):
                response = call(get, GetState.Request(), 2.0)
                if response is not None:
                    return response.current_state.label
            raise AssertionError(f'{name}: no get_state response')

        def transition(transition_id, expected):
            request = ChangeState.Request(transition=Transition(id=transition_id))
            for _ in range(3):
                response = call(change, request, 60.0)    # configure may compile kernels
                if response is not None:
                    assert response.success, f'{name}: transition {transition_id} failed'
                    break
                if state() == expected:                   # done, its response was lost
                    break
            assert state() == expected

        k = [0]

        def feed_for(seconds):
            """Feed inputs for ``seconds``; the stamps fed."""
            fed, end = set(), time.monotonic() + seconds
            while time.monotonic() < end:
                fed.add(feeder.feed(k[0]))
                k[0] += 1
                _spin_for(executor, FEED_PERIOD)
            return fed

        def answered_while_active():
            fed = set()
            deadline = time.monotonic() + 20.0
            while len(fed & commands) < 3:
                assert time.monotonic() < deadline, f'{name}: no commands while active'
                fed.add(feeder.feed(k[0]))
                k[0] += 1
                _spin_for(executor, FEED_PERIOD)

        def silent():
            fed = feed_for(QUIET_WINDOW)
            _spin_for(executor, 0.3)     # anything in flight arrives
            assert not fed & commands, f'{name}: commanded while not active'

        assert state() == 'unconfigured'
        assert node.count_publishers(feeder.command_topic) == 0   # nothing before configure
        transition(Transition.TRANSITION_CONFIGURE, 'inactive')
        spin_until(lambda: feeder.matched() and node.count_publishers(feeder.command_topic) > 0,
                   15.0, 'inputs and commands matched')
        silent()
        assert True not in ready, 'ready before active'
        transition(Transition.TRANSITION_ACTIVATE, 'active')
        spin_until(lambda: ready[-1:] == [True], 10.0, 'ready once active')
        answered_while_active()
        transition(Transition.TRANSITION_DEACTIVATE, 'inactive')
        spin_until(lambda: ready[-1:] == [False], 10.0, 'ready withdrawn')
        spin_until(lambda: any(('lifecycle_state', 'inactive') in
                               {(v.key, v.value) for v in s.values} and s.level[0] == 1
                               and s.message.startswith('inactive') for s in diagnostics),
                   10.0, 'diagnostics saying inactive')
        silent()
        transition(Transition.TRANSITION_ACTIVATE, 'active')
        answered_while_active()
        refused = call(change, ChangeState.Request(       # not from active: refused, and
            transition=Transition(id=Transition.TRANSITION_CLEANUP)), 10.0)   # the node lives
        assert refused is not None and not refused.success and state() == 'active'
        transition(Transition.TRANSITION_DEACTIVATE, 'inactive')
        transition(Transition.TRANSITION_CLEANUP, 'unconfigured')
        spin_until(lambda: node.count_publishers(feeder.command_topic) == 0, 10.0,
                   'the command publisher released')
        silent()
        transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN, 'finalized')
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert proc.returncode == 0, out


def _spin_for(executor, seconds):
    _spin_until(executor, None, seconds)


def test_autostart_is_active_at_once(ros_context):
    """Default autostart: the node is active when constructed, as before lifecycle."""
    from sdc_guidance.nodes.tracker import TrackerNode
    tracker = TrackerNode(context=ros_context)
    try:
        assert tracker.active and tracker._state_machine.current_state[1] == 'active'
        assert tracker.cmd_pub.is_activated
    finally:
        tracker.destroy_node()


def test_an_invalid_transition_over_the_service_is_refused_and_the_node_runs_on(ros_context):
    """cleanup while active is no transition of the active state: rclpy's lifecycle node
    raises out of the executor for it; ManagedNode wraps the ``~/change_state`` service's
    callback (public rclpy API: Node.services, Service.callback) so that it answers
    success False, and the node, still active, takes the next valid transition."""
    from rclpy.executors import SingleThreadedExecutor

    from sdc_guidance.nodes.tracker import TrackerNode

    tracker = TrackerNode(context=ros_context)
    client_node = rclpy.create_node('lifecycle_client', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(tracker)
    executor.add_node(client_node)
    try:
        change = client_node.create_client(ChangeState, '/tracker/change_state')
        assert _spin_until(executor, change.service_is_ready, 20.0), 'no change_state service'

        def call(transition_id):
            future = change.call_async(ChangeState.Request(
                transition=Transition(id=transition_id)))
            assert _spin_until(executor, future.done, 10.0), 'no answer'
            return future.result()

        assert not call(Transition.TRANSITION_CLEANUP).success
        assert tracker.active and tracker._state_machine.current_state[1] == 'active'
        assert call(Transition.TRANSITION_DEACTIVATE).success
        assert not tracker.active and tracker._state_machine.current_state[1] == 'inactive'
    finally:
        executor.shutdown()
        client_node.destroy_node()
        tracker.destroy_node()


def test_a_lifecycle_node_without_the_change_state_service_is_not_built(ros_context):
    """Were rclpy to stop providing ~/change_state as a Service of the node, the guard
    could not be installed: that fails loudly instead of leaving invalid transitions
    raising out of the executor."""
    from sdc_guidance.nodes.managed import _refuse_invalid_transitions

    plain = rclpy.create_node('no_lifecycle', context=ros_context)
    try:
        with pytest.raises(RuntimeError, match='ChangeState'):
            _refuse_invalid_transitions(plain)
    finally:
        plain.destroy_node()
