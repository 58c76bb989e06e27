"""StartGate (nodes/start_gate.py): a source starts only once its peers can hear and answer it."""
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Bool, Empty

from sdc_guidance.nodes.messages import ready_signal_qos
from sdc_guidance.nodes.parameters import ParameterError
from sdc_guidance.nodes.start_gate import StartGate, parse_required_subscribers


def test_parse_required_subscribers():
    assert parse_required_subscribers(['odom=2', ' cmd_vel = 1']) == {'odom': 2, 'cmd_vel': 1}
    for bad in ('odom', '=2', 'odom=two'):
        with pytest.raises(ParameterError, match='required_subscribers'):
            parse_required_subscribers([bad])


def test_waits_for_subscribers_answering_publishers_and_triggers(ros_context):
    source = rclpy.create_node('source', context=ros_context)
    peer = rclpy.create_node('peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(source)
    executor.add_node(peer)
    try:
        out = source.create_publisher(Empty, 'state', 10)
        answer = source.create_subscription(Empty, 'answer', lambda _: None, 10)
        gate = StartGate(source, 0.3, {'state': 1, 'other': 1}, {'state': out},
                         {'answer': answer}, ['peer/ready', ''])
        assert gate.missing() == {'state': (0, 1), 'other': (0, 1), 'answer publishers': (0, 1),
                                  'True on peer/ready': (0, 1)}
        start = time.monotonic()
        with pytest.raises(TimeoutError, match=r'after 0.3 s still waiting for state: 0 of 1, '
                                               r'other: 0 of 1, answer publishers: 0 of 1'):
            gate.wait(executor.spin_once)
        assert time.monotonic() - start < 5.0

        # the peer appears: reads both topics, answers, says ready (latched) before we look
        peer.create_subscription(Empty, 'state', lambda _: None, 10)
        peer.create_subscription(Empty, 'other', lambda _: None, 10)
        peer.create_publisher(Empty, 'answer', 10)
        ready = peer.create_publisher(Bool, 'peer/ready', ready_signal_qos())
        ready.publish(Bool(data=True))
        polls = []
        gate.timeout = 10.0
        gate.wait(executor.spin_once, lambda: polls.append(1))
        assert gate.missing() == {} and polls
        assert gate.subscriber_count('state') == 1 and gate.subscriber_count('other') == 1
    finally:
        executor.shutdown()
        source.destroy_node()
        peer.destroy_node()
