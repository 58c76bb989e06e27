"""A lockstep source waits for its reliable subscribers' acknowledgements before its writers go
(``nodes/process.py:wait_for_acknowledgements``), and with the shipped profile
(config/fastdds_lockstep.xml, set by whoever starts the process: ``lockstep_environment``)
they come within a heartbeat of 50 ms, not Fast DDS's default 3 s (docs/shutdown.md)."""
from __future__ import annotations

import subprocess
import sys
import time

import pytest

from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from sdc_guidance.app.launcher import lockstep_environment
from sdc_guidance.nodes.process import ACK_WAIT_S, wait_for_acknowledgements

TOPIC = 'lockstep_ack_probe'
BURSTS = 3
#: Upper bound of one wait, s.  With the default 3-s heartbeat a wait ended 0.5-2.8 s after
#: the last message (its phase is random): all three waits under 1 s would then happen about
#: once in 27 sessions.  With 50 ms they take 0.04-0.05 s; 1 s leaves room for a loaded host.
ACK_BOUND_S = 1.0

_SOURCE = f"""
import os, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from sdc_guidance.nodes import process


class Source(rclpy.node.Node):
    def __init__(self):
        super().__init__('ack_source')
        self.pub = self.create_publisher(
            String, {TOPIC!r}, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))

    def run(self):
        deadline = time.monotonic() + 30.0
        while self.pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, 'no subscriber'
            time.sleep(0.02)
        print('profiles', os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE'), flush=True)
        for burst in range({BURSTS}):
            for i in range(20):
                self.pub.publish(String(data=f'{{burst}} {{i}}'))
            start = time.monotonic()
            acked = process.wait_for_acknowledgements(self, 5.0)
            print('acked', acked, time.monotonic() - start, flush=True)
            time.sleep(0.2)


sys.exit(process.run_node(Source, drive=Source.run))
"""


def test_no_subscriber_means_nothing_to_wait_for(ros_context):
    import rclpy
    node = rclpy.create_node('ack_alone', context=ros_context)
    try:
        node.create_publisher(String, TOPIC + '_alone', 10)
        start = time.monotonic()
        assert wait_for_acknowledgements(node, ACK_WAIT_S)
        assert time.monotonic() - start < 0.5
    finally:
        node.destroy_node()


@pytest.mark.timing
def test_a_lockstep_source_is_acknowledged_within_its_short_heartbeat(ros_context,
                                                                     ros_domain_env):
    import rclpy
    node = rclpy.create_node('ack_sink', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    received = []
    node.create_subscription(String, TOPIC, lambda m: received.append(m.data),
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    env = lockstep_environment({k: v for k, v in ros_domain_env.items() if k not in (
        'FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')})
    proc = subprocess.Popen([sys.executable, '-c', _SOURCE], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60.0
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        out = proc.stdout.read()
        assert proc.wait(timeout=10) == 0, out
    finally:
        if proc.poll() is None:
            proc.kill()
        executor.shutdown()
        node.destroy_node()
    profiles = [line.split(None, 1)[1] for line in out.splitlines()
                if line.startswith('profiles ')]
    assert profiles and profiles[0].endswith('.xml'), out
    with open(profiles[0]) as f:
        assert '<heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec>' in f.read()
    waits = [line.split() for line in out.splitlines() if line.startswith('acked ')]
    assert len(waits) == BURSTS and all(w[1] == 'True' for w in waits), out
    assert max(float(w[2]) for w in waits) < ACK_BOUND_S, out
    assert len(received) == BURSTS * 20
