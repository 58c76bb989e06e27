"""Replay of recorded bags: the ROS-free player and clock, then the `replay` node over DDS.

The timing logic (rate, window, loop, pause) is checked on plain numbers; the node is checked
for byte-identical republication, /clock from bag time, pause/resume services, unknown types,
truncated bags and parameter errors.  DDS waits are bounded and wait for matching, never for
a fixed time; the only fixed waits check that nothing arrives while playback is paused.
"""
from __future__ import annotations

import itertools
import math
import threading
import time
import warnings
from functools import partial
from pathlib import Path

import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped, PoseStamped, TwistStamped
from mcap.writer import Writer as RawMcapWriter
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from ros_helpers import spin_until as _spin_until
from sdc_guidance.bag import McapBagWriter, TruncatedBagWarning, get_message_definition
from sdc_guidance.bag.adapters import ADAPTERS, parse_adapt_entries
from sdc_guidance.bag.cdr import cdr_stamp_ns
from sdc_guidance.bag.playback import BagPlayer
from sdc_guidance.bag.playback_clock import PlaybackClock
from sdc_guidance.bag.playback_options import PlaybackOptions, parse_remap_entries
from sdc_guidance.bag.qos import replay_qos
from sdc_guidance.bag.reader import read_raw_messages
from sdc_guidance.errors import PlaybackError
from sdc_guidance.app.launcher import ProcessGroup, ros_args
from sdc_guidance.nodes.parameters import ParameterError
from sdc_guidance.nodes.message_types import message_class
from sdc_guidance.nodes.qos import publisher_qos, qos_profiles_to_yaml, spec_of_profile
from sdc_guidance.nodes.replay import ReplayNode

T0 = 1_000 * 10**9        # bag start, ns
STEP = 50_000_000         # 50 ms between messages
TIMEOUT_S = 20.0


def point(k: int) -> PointStamped:
    msg = PointStamped()
    msg.header.stamp = Time(sec=(T0 + k * STEP) // 10**9, nanosec=(T0 + k * STEP) % 10**9)
    msg.header.frame_id = 'map'
    msg.point.x, msg.point.y, msg.point.z = float(k), -2.0 * k, 0.5
    return msg


def odometry(k: int) -> Odometry:
    msg = Odometry()
    msg.header.stamp = point(k).header.stamp
    msg.header.frame_id = 'map'
    msg.pose.pose.position.x = 3.0 * k
    return msg


def write_bag(path: Path, steps: int = 20, qos: str = '', chunk_size: int = 64 * 1024
              ) -> dict[str, list[tuple[int, bytes]]]:
    """/points every step, /odom every other step, from T0; returns (log time, bytes) per topic."""
    written: dict[str, list[tuple[int, bytes]]] = {'/points': [], '/odom': []}
    with McapBagWriter(path, chunk_size=chunk_size) as bag:
        bag.add_topic('/points', 'geometry_msgs/msg/PointStamped', qos)
        bag.add_topic('/odom', 'nav_msgs/msg/Odometry')
        for k in range(steps):
            t = T0 + k * STEP
            data = serialize_message(point(k))
            bag.write('/points', data, t)
            written['/points'].append((t, data))
            if k % 2 == 0:
                data = serialize_message(odometry(k))
                bag.write('/odom', data, t)
                written['/odom'].append((t, data))
    return written


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> tuple[Path, dict]:
    path = tmp_path_factory.mktemp('replay') / 'bag'
    return path, write_bag(path)


# ------------------------------------------------------------------------ ROS-free player

def test_player_plays_every_message_in_order_with_recorded_bytes(bag):
    path, written = bag
    player = BagPlayer(path)
    assert set(player.topics) == {'/points', '/odom'}
    got = list(player.messages())
    expected = sorted([(t, topic, data) for topic, items in written.items()
                       for t, data in items], key=lambda item: item[0])
    assert [(m.bag_time_ns, m.data) for m in got] == [(t, d) for t, _, d in expected]
    assert [m.play_time_ns for m in got] == [t - T0 for t, _, _ in expected]
    assert player.played == {'/points': 20, '/odom': 10}
    assert not player.problems and not player.truncated


def test_player_selects_remaps_and_cuts_a_window(bag):
    path, written = bag
    options = PlaybackOptions(topics=('/points',), remap={'/points': '/robot/points'},
                              start_offset=0.2, duration=0.3)
    got = list(BagPlayer(path, options).messages())
    # window [T0 + 0.2 s, T0 + 0.5 s], both ends included: steps 4..10
    assert [m.bag_time_ns for m in got] == [T0 + k * STEP for k in range(4, 11)]
    assert {m.topic for m in got} == {'/robot/points'}
    assert {m.source for m in got} == {'/points'}
    assert got[0].play_time_ns == 0
    assert [m.data for m in got] == [d for _, d in written['/points'][4:11]]


def test_player_loops_with_unbroken_timeline(bag):
    path, _ = bag
    options = PlaybackOptions(topics=('/odom',), loop=True)
    got = list(itertools.islice(BagPlayer(path, options).messages(), 25))
    span = 18 * STEP                      # first to last /odom message
    assert [m.loop for m in got] == [0] * 10 + [1] * 10 + [2] * 5
    assert [m.play_time_ns for m in got[:12]] == [k * 2 * STEP for k in range(10)] + \
        [span, span + 2 * STEP]
    assert got[10].data == got[0].data and got[10].bag_time_ns == got[0].bag_time_ns
    times = [m.play_time_ns for m in got]
    assert times == sorted(times)


def test_player_rejects_bad_options_naming_them(bag):
    path, _ = bag
    with pytest.raises(PlaybackError, match="'topics'.*'/nope'"):
        BagPlayer(path, PlaybackOptions(topics=('/nope',)))
    with pytest.raises(PlaybackError, match="'remap'"):
        BagPlayer(path, PlaybackOptions(remap={'/nope': '/x'}))
    with pytest.raises(PlaybackError, match="'remap'.*both"):
        BagPlayer(path, PlaybackOptions(remap={'/points': '/odom'}))
    with pytest.raises(PlaybackError, match="'rate'"):
        PlaybackOptions(rate=0.0)
    with pytest.raises(PlaybackError, match="'duration'"):
        PlaybackOptions(duration=math.nan)
    with pytest.raises(PlaybackError, match="'loop'"):
        list(BagPlayer(path, PlaybackOptions(loop=True, start_offset=100.0)).messages())
    with pytest.raises(FileNotFoundError):
        BagPlayer(path.parent / 'missing')
    with pytest.raises(PlaybackError, match="'remap'"):
        parse_remap_entries(['/a=/b'])
    with pytest.raises(PlaybackError, match='unknown adapter'):
        parse_adapt_entries(['/t=nope'])
    assert parse_remap_entries([' /a := b ']) == {'/a': 'b'}


def test_playback_clock_rate_pause_and_resume():
    clock = PlaybackClock(rate=2.0, now_s=100.0)
    assert clock.wait_s(1_000_000_000, 100.0) == pytest.approx(0.5)   # 1 bag s at rate 2
    assert clock.play_time_ns(100.25) == 500_000_000
    assert clock.pause(100.25) and not clock.pause(100.3)
    assert clock.wait_s(1_000_000_000, 105.0) == math.inf
    assert clock.play_time_ns(105.0) == 500_000_000                    # frozen while paused
    assert clock.resume(110.0) and not clock.resume(110.0)
    assert clock.wait_s(1_000_000_000, 110.0) == pytest.approx(0.25)   # the rest of it
    clock.hold(1_000_000_000, 120.0)                                   # lockstep ran late
    assert clock.wait_s(1_100_000_000, 120.0) == pytest.approx(0.05)
    paused = PlaybackClock(rate=1.0, now_s=0.0, paused=True)
    assert paused.wait_s(0, 1.0) == math.inf
    with pytest.raises(PlaybackError, match="'rate'"):
        PlaybackClock(rate=-1.0, now_s=0.0)


def test_replay_qos_follows_offered_profiles():
    reliable = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)
    # metadata version 8 (our recorder, rosbag2 Jazzy): a YAML string with integers
    qos = replay_qos(qos_profiles_to_yaml([reliable]))
    assert (qos.reliability, qos.durability, qos.depth, qos.from_bag) == \
        ('reliable', 'transient_local', 200, True)
    mixed = replay_qos(qos_profiles_to_yaml([reliable, best_effort]))
    assert (mixed.reliability, mixed.durability, mixed.depth) == ('best_effort', 'volatile', 200)
    assert 'mixed' in mixed.note
    # metadata version 9: a list with policy names
    v9 = replay_qos([{'history': 'keep_last', 'depth': 7, 'reliability': 'best_effort',
                      'durability': 'volatile'}])
    assert (v9.reliability, v9.durability, v9.depth) == ('best_effort', 'volatile', 7)
    default = replay_qos('', default_depth=42)
    assert (default.reliability, default.durability, default.depth, default.from_bag) == \
        ('reliable', 'volatile', 42, False)
    assert replay_qos('not: [valid').from_bag is False


def test_message_class_by_type_name():
    assert message_class('geometry_msgs/msg/PointStamped') is PointStamped
    assert message_class('geometry_msgs/PoseStamped') is PoseStamped
    with pytest.raises(ImportError, match='no message'):
        message_class('geometry_msgs/msg/NoSuchType')
    with pytest.raises(ImportError):
        message_class('no_such_pkg/msg/Type')


def test_qos_profiles_in_the_bag_form_and_back():
    """What the recorder stores (metadata version 8: rmw's integer codes, {sec, nsec}) and
    what replay publishes with keep every policy of an rclpy profile."""
    profile = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=0,
                         reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE,
                         deadline=Duration(seconds=1, nanoseconds=5),
                         liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
                         liveliness_lease_duration=Duration(seconds=3),
                         avoid_ros_namespace_conventions=True)
    assert yaml.safe_load(qos_profiles_to_yaml([profile])) == [{
        'history': 2, 'depth': 0, 'reliability': 2, 'durability': 2,
        'deadline': {'sec': 1, 'nsec': 5}, 'lifespan': {'sec': 0, 'nsec': 0},
        'liveliness': 3, 'liveliness_lease_duration': {'sec': 3, 'nsec': 0},
        'avoid_ros_namespace_conventions': True}]
    assert qos_profiles_to_yaml([]) == ''
    back = publisher_qos(spec_of_profile(profile))
    for policy in ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
                   'liveliness', 'liveliness_lease_duration',
                   'avoid_ros_namespace_conventions'):
        assert getattr(back, policy) == getattr(profile, policy), policy


def test_player_uses_stored_qos(tmp_path):
    offered = qos_profiles_to_yaml([QoSProfile(depth=33, reliability=ReliabilityPolicy.RELIABLE,
                                               durability=DurabilityPolicy.TRANSIENT_LOCAL)])
    write_bag(tmp_path / 'bag', steps=2, qos=offered)
    topics = BagPlayer(tmp_path / 'bag').topics
    assert (topics['/points'].qos.durability, topics['/points'].qos.depth) == \
        ('transient_local', 33)
    assert topics['/odom'].qos.from_bag is False


def test_truncated_bag_plays_up_to_its_last_readable_message(tmp_path):
    path = tmp_path / 'bag'
    write_bag(path, chunk_size=1024)            # several chunks: a cut keeps some
    data = next(path.glob('*.mcap')).read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: len(data) // 4])   # the schemas, then a few chunks
    with pytest.warns(TruncatedBagWarning):
        readable = list(read_raw_messages(cut))
    assert 0 < len(readable) < 30
    player = BagPlayer(cut)
    assert player.truncated
    with warnings.catch_warnings():
        warnings.simplefilter('error')         # reported in player.problems, not raised
        got = list(player.messages())
    assert [m.data for m in got] == [m.data for m in readable]
    assert player.problems and 'last readable message' in player.problems[0]


def test_cdr_stamp_and_adapters():
    assert cdr_stamp_ns(serialize_message(point(3))) == T0 + 3 * STEP
    assert cdr_stamp_ns(serialize_message(odometry(4))) == T0 + 4 * STEP
    assert cdr_stamp_ns(serialize_message(Clock(clock=Time(sec=7, nanosec=9)))) == 7 * 10**9 + 9
    with pytest.raises(ValueError):
        cdr_stamp_ns(b'\x00\x01\x00')
    pose = PoseStamped()
    pose.header.stamp, pose.header.frame_id = Time(sec=5, nanosec=6), 'map'
    pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = 1.0, 2.0, 3.0
    pose.pose.orientation.w = 1.0
    adapter = ADAPTERS['pose_to_point']
    out = adapter.convert(pose, PointStamped)
    assert isinstance(out, PointStamped)
    assert (out.point.x, out.point.y, out.point.z) == (1.0, 2.0, 3.0)
    assert out.header == pose.header
    odom = odometry(2)
    assert ADAPTERS['odometry_to_point'].convert(odom, PointStamped).point.x == 6.0


# ------------------------------------------------------------------------- node over DDS

spin_until = partial(_spin_until, timeout=TIMEOUT_S, poll=0.02)


def replay_node(context, **params) -> ReplayNode:
    overrides = [Parameter(name, value=value) for name, value in params.items()]
    return ReplayNode(context=context, parameter_overrides=overrides)


def test_replay_node_republishes_recorded_bytes_and_bag_clock(bag, ros_context):
    path, written = bag
    replay = replay_node(ros_context, bag=str(path), rate=2.0, topics=['/points'],
                         remap=['/points:=/replayed/points'],
                         required_subscribers=['/replayed/points=1', '/clock=1'])
    peer = rclpy.create_node('replay_peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(replay)
    executor.add_node(peer)
    received, clocks = [], []
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    peer.create_subscription(PointStamped, '/replayed/points',
                             lambda data: received.append((time.monotonic(), data)), qos,
                             raw=True)
    peer.create_subscription(Clock, '/clock', lambda msg: clocks.append(
        msg.clock.sec * 10**9 + msg.clock.nanosec), qos)
    try:
        start = time.monotonic()
        replay.play(lambda timeout: executor.spin_once(timeout_sec=timeout))
        last = written['/points'][-1][0]
        assert spin_until(executor, lambda: len(received) == 20 and last in clocks)
        arrival = [t for t, _ in received]
        # 19 steps of 50 ms at rate 2: the last message cannot be sent before 0.475 s
        assert arrival[-1] - start >= 19 * 0.05 / 2 - 0.01
        assert [data for _, data in received] == [data for _, data in written['/points']]
        times = [t for t, _ in written['/points']]
        assert clocks == sorted(clocks)
        assert set(times) <= set(clocks) and clocks[-1] == times[-1]
        assert replay.player.played == {'/points': 20}
        assert '/odom' not in replay.publishers_by_source
    finally:
        executor.shutdown()
        replay.destroy_node()
        peer.destroy_node()


def test_replay_pause_and_resume_services(bag, ros_context):
    path, written = bag
    replay = replay_node(ros_context, bag=str(path), topics=['/points'], start_paused=True,
                         required_subscribers=['/points=1'], publish_clock=False)
    assert replay.paused
    peer = rclpy.create_node('replay_pause_peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(peer)
    received = []
    peer.create_subscription(PointStamped, '/points', received.append,
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    clients = {name: peer.create_client(Trigger, f'/replay/{name}')
               for name in ('pause', 'resume', 'toggle_paused')}
    replay_executor = SingleThreadedExecutor(context=ros_context)
    replay_executor.add_node(replay)
    player = threading.Thread(target=replay.play, args=(
        lambda timeout: replay_executor.spin_once(timeout_sec=timeout),), daemon=True)

    def call(name: str) -> str:
        assert spin_until(executor, clients[name].service_is_ready), f'{name} not available'
        future = clients[name].call_async(Trigger.Request())
        assert spin_until(executor, future.done)
        return future.result().message

    try:
        player.start()
        assert spin_until(executor, lambda: replay.clock is not None), 'playback never started'
        spin_until(executor, lambda: False, timeout=0.3)    # paused: nothing may come
        assert received == []
        assert call('resume') == 'playing'
        assert spin_until(executor, lambda: len(received) >= 4)
        assert call('pause') == 'paused'
        count = len(received)
        spin_until(executor, lambda: False, timeout=0.3)
        assert len(received) <= count + 1                   # at most one already in flight
        assert replay.player.played['/points'] < 20
        assert call('toggle_paused') == 'playing'
        assert spin_until(executor, lambda: len(received) == 20)
        player.join(timeout=TIMEOUT_S)
        assert not player.is_alive()
        assert [m.point.x for m in received] == [float(k) for k in range(20)]
    finally:
        executor.shutdown()
        replay_executor.shutdown()
        replay.destroy_node()
        peer.destroy_node()


def test_lockstep_waits_for_each_answer_and_goes_on_after_an_unanswered_step(bag, ros_context):
    """Playback publishes a step only once the previous one is answered; a consumer that
    never answers a step costs one bounded wait (counted), then playback goes on."""
    path, written = bag
    replay = replay_node(ros_context, bag=str(path), lockstep=True, lockstep_timeout=0.3,
                         publish_clock=False, required_subscribers=['/odom=1', '/points=1'])
    peer = rclpy.create_node('lockstep_peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(replay)
    executor.add_node(peer)
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    answer = peer.create_publisher(TwistStamped, 'cmd_vel', qos)
    stamp = lambda k: T0 + k * STEP                                        # noqa: E731
    arrivals, points, pending = [], [], []
    never = {stamp(8)}

    def on_odom(msg: Odometry) -> None:
        t = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        arrivals.append(t)
        # playback must wait: no later odometry before this one is answered
        assert not pending, 'odometry published before the previous one was answered'
        if t not in never:
            pending.append(msg.header.stamp)

    peer.create_subscription(Odometry, '/odom', on_odom, qos)
    peer.create_subscription(PointStamped, '/points', points.append, qos)
    peer.create_timer(0.005, lambda: pending and answer.publish(
        TwistStamped(header=Header(stamp=pending.pop()))))
    try:
        replay.play(lambda timeout: executor.spin_once(timeout_sec=timeout))
        assert spin_until(executor, lambda: len(points) == 20)
        assert arrivals == [t for t, _ in written['/odom']]       # each step once, in order
        assert sorted(m.point.x for m in points) == [float(k) for k in range(20)]
        assert replay.counts['lockstep_timeouts'] == 1
        assert replay.counts['published'] == 30
    finally:
        executor.shutdown()
        replay.destroy_node()


def test_replay_node_rejects_bad_parameters(bag, ros_context):
    path, _ = bag
    cases = [({}, "'bag' is required"), ({'bag': str(path.parent / 'missing')}, "'bag'"),
             ({'bag': str(path), 'rate': -1.0}, "'rate'"),
             ({'bag': str(path), 'topics': ['/nope']}, "'topics'"),
             ({'bag': str(path), 'adapt': ['/points=pose_to_point']}, "'adapt'.*PointStamped"),
             ({'bag': str(path), 'lockstep': True, 'lockstep_input': 'elsewhere'},
              "'lockstep_input'"),
             ({'bag': str(path), 'use_sim_time': True}, "'use_sim_time'")]
    for params, message in cases:
        with pytest.raises(ParameterError, match=message):
            replay_node(ros_context, **params)


def _bag_with_unknown_type(path: Path, steps: int = 400) -> None:
    """An MCAP file (rosbag2 profile) with /points and a /thing of a type not installed."""
    with open(path, 'wb') as stream:
        writer = RawMcapWriter(stream, chunk_size=4096)
        writer.start(profile='ros2', library='test')
        known = writer.register_schema('geometry_msgs/msg/PointStamped', 'ros2msg',
                                       get_message_definition(
                                           'geometry_msgs/msg/PointStamped').encode())
        unknown = writer.register_schema('nosuch_msgs/msg/Thing', 'ros2msg', b'float64 x\n')
        points = writer.register_channel('/points', 'cdr', known)
        thing = writer.register_channel('/thing', 'cdr', unknown)
        for k in range(steps):
            t = T0 + k * 1_000_000          # 1 ms apart: 0.4 s of bag time
            writer.add_message(points, t, serialize_message(point(k)), t)
            writer.add_message(thing, t, b'\x00\x01\x00\x00' + bytes(8), t)
        writer.finish()


def test_replay_process_skips_unknown_type_and_plays_truncated_bag(tmp_path, ros_context,
                                                                  ros_domain_env):
    whole = tmp_path / 'whole.mcap'
    _bag_with_unknown_type(whole)
    data = whole.read_bytes()
    cut = tmp_path / 'killed.mcap'
    cut.write_bytes(data[: len(data) // 2])
    with pytest.warns(TruncatedBagWarning):
        readable = [m.data for m in read_raw_messages(cut, ['/points'])]
    assert 50 < len(readable) < 400

    peer = rclpy.create_node('replay_process_peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(peer)
    received = []
    peer.create_subscription(PointStamped, '/points', received.append,
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
                             raw=True)
    group = ProcessGroup(str(tmp_path / 'logs'), ros_domain_env)
    try:
        with group:
            proc = group.start('replay', ros_args({'bag': str(cut), 'rate': 4.0,
                                                   'required_subscribers': ['/points=1']}))
            assert spin_until(executor, lambda: proc.poll() is not None), 'replay did not end'
            codes = group.stop()
        log = (tmp_path / 'logs' / 'replay.log').read_text()
        assert codes == {'replay': 0}, log
        assert spin_until(executor, lambda: len(received) == len(readable)), log
        assert received == readable
        assert 'skipping /thing: message type nosuch_msgs/msg/Thing is not installed' in log
        assert 'not closed cleanly' in log and 'last readable message' in log
        assert f'played {len(readable)} messages (/points: {len(readable)})' in log

        with group:
            proc = group.start('replay', ros_args({'bag': str(tmp_path / 'nothing')}),
                               name='bad')
            assert spin_until(executor, lambda: proc.poll() is not None)
        assert proc.returncode == 2
        assert "parameter 'bag'" in (tmp_path / 'logs' / 'bad.log').read_text()
    finally:
        executor.shutdown()
        peer.destroy_node()
