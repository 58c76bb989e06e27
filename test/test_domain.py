"""A domain of the run's own: a free ROS_DOMAIN_ID is chosen, strangers' publishers fail the run.

The foreign participant is an rclpy node in a context of its own on the domain it occupies
(another process would be seen the same way: discovery does not care).  The domains used
here (220-231) are outside the range the demos choose from (1-101) and the test sessions'
(120 + pid % 100), so other test sessions on this machine do not take them.
"""
from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections import Counter

import pytest
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool

from sdc_guidance.bag import McapBagWriter
from sdc_guidance.bag.checks import stamp_reversals
from sdc_guidance.app import cli
from sdc_guidance.app.demo import isolated_environment
from sdc_guidance.app.launcher import node_command
from sdc_guidance.nodes.messages import ready_signal_qos
from sdc_guidance.app.domain import (DomainError, ForeignPublisherError, RunWatch,
                                 choose_domain_id, domain_nodes)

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
            domain_nodes(bad)


def test_isolated_environment_keeps_a_domain_the_user_chose(monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '57')
    assert isolated_environment()['ROS_DOMAIN_ID'] == '57'
    assert isolated_environment(58)['ROS_DOMAIN_ID'] == '58'
    monkeypatch.delenv('ROS_DOMAIN_ID')
    import sdc_guidance.app.domain as domain
    monkeypatch.setattr(domain, 'choose_domain_id', lambda env: 99)
    env = isolated_environment()
    assert env['ROS_DOMAIN_ID'] == '99' and env['ROS_AUTOMATIC_DISCOVERY_RANGE']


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


class _Group:
    """What RunWatch.wait reads of a ProcessGroup: (label, process, log) per node."""

    def __init__(self, *processes):
        self.processes = [(str(k), p, None) for k, p in enumerate(processes)]


def _sleeping_node(node: str, seconds: float) -> subprocess.Popen:
    """A process launched as ProcessGroup launches ``node`` (it only sleeps)."""
    return subprocess.Popen([sys.executable, '-c', f'import time; time.sleep({seconds})',
                             *node_command(node)[1:]])


def test_run_watch_fails_the_run_for_a_stranger_publishing_on_its_topics(stranger, tmp_path):
    env = {**isolated_environment(BASE)}
    bag = _odometry_bag(tmp_path / 'bag', [0.0, 0.05])
    # the stranger is named as none of the run's nodes
    with RunWatch(env, ['odom', '/clock'], 1.0) as watch:
        simulator = _sleeping_node('simulator', 30.0)
        try:
            for _ in range(200):                           # bounded wait (10 s) for discovery
                watch._graph.spin(0.05)
                watch.sample(Counter(simulator=1))
                if watch.foreign:
                    break
        finally:
            simulator.kill()
            simulator.wait()
    assert watch.foreign == {'/odom': {'/stranger'}}
    with pytest.raises(ForeignPublisherError, match=r'/odom published by /stranger'):
        watch.check(bag)


def test_run_watch_accepts_the_runs_own_publisher(tmp_path):
    own = Stranger(BASE + 3, name='simulator')         # a node of the run's name: ours
    try:
        env = isolated_environment(BASE + 3)
        with RunWatch(env, ['odom'], 1.0) as watch:
            for _ in range(200):                     # bounded (10 s): discovered, with its name
                watch._graph.spin(0.05)
                if any(info.node_name == 'simulator' for info in
                       watch._graph.node.get_publishers_info_by_topic('/odom')):
                    break
            simulator = _sleeping_node('simulator', 0.5)
            assert watch.wait(simulator, _Group(simulator), 30.0) == 0
            assert watch.foreign == {}                 # the run's own simulator
            watch.check(_odometry_bag(tmp_path / 'bag', [0.0, 0.05]))
            watch.sample(Counter(recorder=1))          # as a stranger's, it is reported
        assert watch.foreign == {'/odom': {'/simulator'}}
    finally:
        own.close()


def test_a_demo_with_a_stranger_on_its_domain_fails_loudly(stranger, tmp_path, capsys):
    # the failed demo: another process's odometry in the bag
    assert cli.main(['demo', '--duration', '2', '--output', str(tmp_path),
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


def test_run_watch_shows_sim_time_from_diagnostics():
    env = isolated_environment(BASE + 4)
    node = Stranger(BASE + 4, name='simulator')
    publisher = node.node.create_publisher(DiagnosticArray, '/diagnostics', 10)
    try:
        with RunWatch(env, ['odom'], 2.0, 'test run') as watch:
            assert watch.bar.desc == 'test run (starting nodes)'
            message = DiagnosticArray()
            message.header.stamp = Time(sec=1, nanosec=250_000_000)
            for _ in range(200):                     # bounded (10 s): until matched and received
                publisher.publish(message)
                watch._graph.spin(0.05)
                if watch.sim_time:
                    break
            assert watch.sim_time == pytest.approx(1.25)
            assert watch.bar.n == pytest.approx(1.25) and watch.bar.total == 2.0
            assert watch.bar.desc == 'test run'
            message.header.stamp = Time(sec=9)       # past the duration: the bar stops full
            publisher.publish(message)
            for _ in range(200):
                watch._graph.spin(0.05)
                if watch.sim_time > 2:
                    break
            assert watch.bar.n == 2.0
    finally:
        node.close()


class ReportingTracker(Stranger):
    """A node named tracker that publishes a report on /diagnostics (:meth:`send_report`)
    and the recorder's latched ready signal (:meth:`say_ready`) when asked."""

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id, name='tracker')
        self.diagnostics = self.node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.ready = self.node.create_publisher(Bool, '/recorder/ready', ready_signal_qos())
        self.report = DiagnosticArray(status=[DiagnosticStatus(hardware_id='/tracker')])

    def send_report(self) -> None:
        self.diagnostics.publish(self.report)

    def say_ready(self) -> None:
        self.ready.publish(Bool(data=True))


def test_run_watch_counts_the_reports_that_come_once_the_recorder_matched():
    """A managed node reports its configuration and activation before the run starts, maybe
    before the recorder has discovered it: the recorder cannot be asked to hold those, so
    the watch counts only the reports after the latched /recorder/ready."""
    env = isolated_environment(BASE + 4)
    node = ReportingTracker(BASE + 4)
    try:
        with RunWatch(env, ['odom'], 2.0) as watch:
            for _ in range(200):                     # bounded (10 s): until matched and received
                node.send_report()
                watch._graph.spin(0.05)
                if '/tracker' in watch.reports:
                    break
            assert '/tracker' in watch.reports
            assert watch.diagnostics_seen == 0      # before the recorder matched: not counted
            node.say_ready()
            for _ in range(200):
                watch._graph.spin(0.05)
                if watch.recorder_matched:
                    break
            node.send_report()
            for _ in range(200):
                watch._graph.spin(0.05)
                if watch.diagnostics_seen:
                    break
            assert watch.diagnostics_seen == 1
    finally:
        node.close()


def test_run_watch_does_not_count_reports_queued_before_the_recorder_matched():
    """The watch spins only once the run's nodes are started, and then takes the reports
    queued before the ready signal in either order with it (seen under load: 8 counted, 5
    in a bag that held every step, and the run failed).  A report counts by when it was
    written, not by when it is taken."""
    env = isolated_environment(BASE + 4)
    node = ReportingTracker(BASE + 4)
    try:
        with RunWatch(env, ['odom'], 2.0) as watch:
            deadline = time.monotonic() + 20.0   # discovery, bounded; the watch is not spun
            while time.monotonic() < deadline and not (
                    node.diagnostics.get_subscription_count()
                    and node.ready.get_subscription_count()):
                time.sleep(0.05)
            assert node.diagnostics.get_subscription_count() and node.ready.get_subscription_count()
            for _ in range(3):
                node.send_report()               # before the recorder matched
            node.say_ready()
            node.send_report()                   # after
            for _ in range(200):                 # bounded (10 s): until all are taken
                watch._graph.spin(0.05)
                if watch.recorder_matched and len(watch._diagnostics_written) == 4:
                    break
            assert watch.recorder_matched and len(watch._diagnostics_written) == 4
            assert watch.diagnostics_seen == 1
    finally:
        node.close()
