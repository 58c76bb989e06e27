"""Who sees a recorded run: nobody by default; on a domain asked for, strangers fail the run.

The foreign participant is an rclpy node in a context of its own on the domain it occupies
(another process would be seen the same way: discovery does not care).  The domains used
here (220-231) are outside the test sessions' (120 + pid % 100, test/free_domain.py), so
other test sessions on this machine do not take them.
"""
from __future__ import annotations

import os
import threading

import pytest
import rclpy
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from sdc_guidance.bag import McapBagWriter
from sdc_guidance.bag.checks import stamp_reversals
from sdc_guidance.app import cli
from sdc_guidance.app.composed_run import run_environment
from sdc_guidance.app.domain import DomainError, check_domain_id
from free_domain import choose_domain_id, domain_nodes

# a per-session pick from 220-231 (BASE + 4 at most 231: ids above 232 have no valid port),
# so two sessions running this file at once rarely collide
BASE = 220 + os.getpid() % 8


class Stranger:
    """A node named ``name`` on ``domain_id`` that publishes odometry at 10 Hz (stamps from
    1000 s, far from any run's) while it lives."""

    def __init__(self, domain_id: int, name: str = 'stranger') -> None:
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.publisher = self.node.create_publisher(Odometry, '/odom', 10)
        self.sent = 0
        self.node.create_timer(0.1, self._publish)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _publish(self) -> None:
        msg = Odometry()
        msg.header.stamp = Time(sec=1000 + self.sent)
        self.publisher.publish(msg)
        self.sent += 1

    def close(self) -> None:
        self.executor.shutdown()
        self.thread.join(timeout=5)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def stranger():
    occupant = Stranger(BASE)
    yield occupant
    occupant.close()


def test_choose_domain_id_skips_a_domain_with_another_node(stranger):
    # an occupied domain answers as soon as its node is discovered; the waits here are far
    # above DISCOVERY_WAIT_S so that a slow discovery on a loaded machine does not fail this
    assert '/stranger' in domain_nodes(BASE, wait=15.0)      # the look can see it ...
    said = []
    chosen = choose_domain_id([BASE, BASE + 1], wait=6.0, log=said.append)
    assert chosen == BASE + 1                                # ... and goes elsewhere
    assert f'ROS domain {BASE} is in use (/stranger); trying another' in said
    assert said[-1] == f'ROS domain {BASE + 1}: no other node seen, the run uses it'
    with pytest.raises(DomainError, match=rf'no free ROS domain among \[{BASE}\]'):
        choose_domain_id([BASE], wait=15.0, log=said.append)


def test_a_domain_id_without_ports_is_refused_before_dds_sees_it():
    # Fast DDS would exit the process without a word: the port of domain 233 is above 65535
    for bad in (233, -1):
        with pytest.raises(DomainError, match=f'ROS domain {bad}.*0-232'):
            check_domain_id(bad)
        with pytest.raises(DomainError, match=f'ROS domain {bad}.*0-232'):
            run_environment(bad)


def test_a_run_without_a_domain_is_invisible_and_one_with_a_domain_is_on_localhost():
    base = {'ROS_DOMAIN_ID': '57', 'ROS_STATIC_PEERS': '10.0.0.2', 'PATH': '/bin'}
    alone = run_environment(None, base)
    assert alone['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'OFF' and 'ROS_STATIC_PEERS' not in alone
    assert alone['FASTDDS_BUILTIN_TRANSPORTS'] == 'UDPv4' and alone['PATH'] == '/bin'
    seen = run_environment(58, base)
    assert seen['ROS_DOMAIN_ID'] == '58' and seen['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    # a range the user set stays (SUBNET: ros2 topic echo from another machine)
    assert run_environment(58, {**base, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})[
        'ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert base == {'ROS_DOMAIN_ID': '57', 'ROS_STATIC_PEERS': '10.0.0.2', 'PATH': '/bin'}


def test_a_run_without_a_domain_does_not_see_a_stranger_on_its_domain(stranger, tmp_path,
                                                                     monkeypatch):
    # the stranger publishes /odom on the very domain the run's process gets: it is not seen
    monkeypatch.setenv('ROS_DOMAIN_ID', str(BASE))
    assert cli.main(['demo', '--duration', '2', '--output', str(tmp_path)]) == 0
    assert (tmp_path / 'latest' / 'summary.json').exists()
    assert stamp_reversals(str(tmp_path / 'latest' / 'bag')) == {}


def _odometry_bag(path, stamps_s, clock_s=()):
    with McapBagWriter(path) as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for k, t in enumerate(stamps_s):
            msg = Odometry()
            msg.header.stamp = Time(sec=int(t), nanosec=int(round((t % 1) * 1e9)))
            writer.write('/odom', serialize_message(msg), k)
        for k, t in enumerate(clock_s):
            writer.write('/clock', serialize_message(Clock(clock=Time(sec=int(t)))), k)
    return path


def test_stamp_reversals_find_a_second_source(tmp_path):
    assert stamp_reversals(_odometry_bag(tmp_path / 'own', [0.0, 0.05, 0.1, 0.1],
                                         [0, 1, 2])) == {}
    # two simulators interleaved: ours at 0, 1, 2, 3 s and a stranger's at 100, 101 s
    mixed = _odometry_bag(tmp_path / 'mixed', [0, 100, 1, 2, 101, 3], [5, 6, 0])
    assert stamp_reversals(mixed) == {'/odom': 2, '/clock': 1}


def test_a_demo_with_a_stranger_on_its_domain_fails_loudly(stranger, tmp_path, capsys):
    # the failed demo: another process's odometry in the bag.  60 s of simulated
    # time last some 4 s of wall time: discovery on localhost takes up to about 3 s
    assert cli.main(['demo', '--duration', '60', '--output', str(tmp_path),
                     '--domain-id', str(BASE)]) == 1
    err = capsys.readouterr().err.replace('\r', '\n')
    errors = [line for line in err.splitlines() if line.startswith('error: ')]
    assert len(errors) == 1 and 'Traceback' not in err, err
    message = errors[0]
    assert f'ROS domain {BASE}' in message and '/odom published by /stranger' in message
    # whether the stranger's messages also reached the bag depends on the QoS the recorder
    # chose before it discovered the stranger; test_stamp_reversals_find_a_second_source
    # checks that bag check
    assert not (tmp_path / 'latest').exists()       # no summary of a contaminated run


