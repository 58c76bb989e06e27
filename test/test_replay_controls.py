"""Play controls of ``replay`` as ``ros2 bag play`` has them: play next, burst, seek, rate,
topic regexes, playback-until, delay, QoS override files.

The ROS-free cursor and clock are checked on plain numbers, also on a bag written by an
independent writer (``rosbags``) against what ``rosbags`` itself reads; then one node over DDS
is driven service by service from a client, which also sets the services' argument
parameters through the parameter service.  DDS waits are bounded and wait for a condition;
the only fixed waits check that nothing arrives while playback is paused.
"""
from __future__ import annotations

import math
import subprocess
import sys
import threading
import time
from functools import partial
from pathlib import Path

import pytest
import rclpy
import yaml
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from ros_helpers import spin_until as _spin_until
from sdc_guidance.bag.playback import BagPlayer
from sdc_guidance.bag.playback_clock import PlaybackClock
from sdc_guidance.bag.playback_options import PlaybackOptions
from sdc_guidance.bag.qos import QosSpec, parse_qos_overrides, read_qos_override_file
from sdc_guidance.errors import PlaybackError
from sdc_guidance.nodes.parameters import ParameterError
from sdc_guidance.nodes.replay import PARAMETERS, ReplayNode
from test_replay import STEP, T0, write_bag

TIMEOUT_S = 20.0
spin_until = partial(_spin_until, timeout=TIMEOUT_S, poll=0.02)


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> tuple[Path, dict]:
    """/points at steps 0..19 (50 ms apart from T0), /odom at the even steps."""
    path = tmp_path_factory.mktemp('controls') / 'bag'
    return path, write_bag(path)


def times(messages) -> list[int]:
    """Steps (0, 1, ...) of messages' bag times."""
    return [(m.bag_time_ns - T0) // STEP for m in messages]


# ------------------------------------------------------------------------- cursor: seek, burst

def test_cursor_take_and_seek_as_rosbag2(bag):
    path, _ = bag
    player = BagPlayer(path, PlaybackOptions(topics=('/points',)))
    cursor = player.cursor()
    assert times(cursor.take(3)) == [0, 1, 2]
    assert times([cursor.peek()]) == [3] and times([cursor.peek()]) == [3]  # peek plays nothing
    assert cursor.next().bag_time_ns == T0 + 3 * STEP
    # seek: the first message at or after the time, play time on the same timeline
    assert cursor.seek(T0 + 10 * STEP) == 10 * STEP
    assert times(cursor.take(2)) == [10, 11]
    assert cursor.seek(T0 + 10 * STEP + 1) == 10 * STEP + 1      # between messages: the next
    assert times([cursor.next()]) == [11]
    # burst 0 plays to the end; then nothing is left and a burst plays 0 messages
    assert times(cursor.take(0)) == list(range(12, 20))
    assert cursor.peek() is None and cursor.take(5) == []
    # a seek back after the end plays again; before the start means the start (clamped)
    assert cursor.seek(T0 - 10**9) == 0
    assert times(cursor.take(0)) == list(range(20))
    assert cursor.seek(T0 + 100 * STEP) == 100 * STEP and cursor.peek() is None
    assert player.played == {'/points': 3 + 1 + 2 + 1 + 8 + 20}
    with pytest.raises(PlaybackError, match='burst count'):
        cursor.take(-1)


def test_cursor_burst_zero_stops_at_the_end_of_a_loop_pass(bag):
    path, _ = bag
    cursor = BagPlayer(path, PlaybackOptions(topics=('/odom',), loop=True)).cursor()
    first = cursor.take(0)
    assert times(first) == list(range(0, 20, 2)) and {m.loop for m in first} == {0}
    second = cursor.take(12)                    # a count crosses passes
    assert [m.loop for m in second] == [1] * 10 + [2] * 2
    span = 18 * STEP                            # first to last /odom message
    # a seek inside pass 2 stays on the unbroken timeline of that pass
    assert cursor.seek(T0 + 6 * STEP) == 2 * span + 6 * STEP
    assert cursor.next().play_time_ns == 2 * span + 6 * STEP


def test_window_start_offset_and_seek_clamp_to_it(bag):
    path, _ = bag
    cursor = BagPlayer(path, PlaybackOptions(topics=('/points',), start_offset=0.25)).cursor()
    assert times([cursor.peek()]) == [5]
    assert cursor.seek(T0) == 0 and times([cursor.next()]) == [5]


# ------------------------------------------------------------------ selection and the window

def test_regex_and_exclude_regex_select_topics(bag):
    path, _ = bag
    assert set(BagPlayer(path, PlaybackOptions(regex='/po.*')).topics) == {'/points'}
    # the whole name must match (as rosbag2's MCAP storage, std::regex_match)
    assert set(BagPlayer(path, PlaybackOptions(regex='/po')).topics) == set()
    # topics and regex add up; exclude-regex wins over both
    both = PlaybackOptions(topics=('/odom',), regex='/points')
    assert set(BagPlayer(path, both).topics) == {'/odom', '/points'}
    assert set(BagPlayer(path, PlaybackOptions(exclude_regex='/od.m')).topics) == {'/points'}
    excluded = PlaybackOptions(topics=('/odom', '/points'), exclude_regex='/odom')
    assert set(BagPlayer(path, excluded).topics) == {'/points'}
    got = list(BagPlayer(path, PlaybackOptions(regex='/p.*')).messages())
    assert {m.source for m in got} == {'/points'} and len(got) == 20
    for name in ('regex', 'exclude_regex'):
        with pytest.raises(PlaybackError, match=f"'{name}'.*regular expression"):
            PlaybackOptions(**{name: '(unclosed'})


def test_playback_until_and_its_combination_with_duration(bag):
    path, _ = bag
    until = PlaybackOptions(topics=('/points',), playback_until_ns=T0 + 7 * STEP)
    assert times(BagPlayer(path, until).messages()) == list(range(8))   # until itself plays
    # with a duration the later end applies, as ros2 bag play
    later = PlaybackOptions(topics=('/points',), duration=0.5, playback_until_ns=T0 + 7 * STEP)
    assert times(BagPlayer(path, later).messages()) == list(range(11))
    earlier = PlaybackOptions(topics=('/points',), duration=0.1,
                              playback_until_ns=T0 + 7 * STEP)
    assert times(BagPlayer(path, earlier).messages()) == list(range(8))
    before = PlaybackOptions(topics=('/points',), playback_until_ns=T0 - 1)
    assert list(BagPlayer(path, before).messages()) == []
    # a burst and a seek stop at the end too
    cursor = BagPlayer(path, until).cursor()
    cursor.seek(T0 + 5 * STEP)
    assert times(cursor.take(0)) == [5, 6, 7]


# -------------------------------------------------------------------------------- the clock

def test_clock_rate_change_keeps_the_playback_time_reached():
    clock = PlaybackClock(1.0, now_s=100.0)
    assert clock.play_time_ns(101.0) == 10**9
    assert clock.set_rate(4.0, 101.0)
    assert clock.play_time_ns(101.0) == 10**9                # no jump at the change
    assert clock.play_time_ns(101.5) == 3 * 10**9            # 0.5 s at rate 4
    assert clock.wait_s(5 * 10**9, 101.5) == pytest.approx(0.5)
    for bad in (0.0, -1.0, math.nan, math.inf, True):
        assert not clock.set_rate(bad, 102.0)
    assert clock.rate == 4.0
    clock.pause(102.0)
    assert clock.set_rate(2.0, 103.0) and clock.play_time_ns(110.0) == 5 * 10**9
    clock.resume(110.0)
    assert clock.play_time_ns(111.0) == 7 * 10**9


def test_clock_delay_postpones_every_later_message():
    clock = PlaybackClock(2.0, now_s=10.0)
    clock.postpone(1.5)
    assert clock.wait_s(0, 10.0) == pytest.approx(1.5)
    assert clock.wait_s(10**9, 10.0) == pytest.approx(2.0)   # 1 s of bag time at rate 2
    paused = PlaybackClock(1.0, now_s=0.0, paused=True)
    paused.postpone(5.0)                                      # resuming starts from then
    paused.resume(1.0)
    assert paused.wait_s(0, 1.0) == 0.0


# ------------------------------------------------------------------------- QoS override file

def test_qos_override_file_in_rosbag2_format(tmp_path, bag):
    path, _ = bag
    content = {
        '/points': {'history': 'keep_all', 'depth': 0, 'reliability': 'best_effort',
                    'durability': 'transient_local', 'deadline': {'sec': 1, 'nsec': 5},
                    'lifespan': {'sec': 0, 'nsec': 200}, 'liveliness': 'automatic',
                    'liveliness_lease_duration': {'sec': 3, 'nsec': 0},
                    'avoid_ros_namespace_conventions': False},
        '/odom': {'reliability': 2, 'depth': 7},          # rosbag2's integer codes as well
        '/nowhere': {'durability': 'volatile'},
    }
    file = tmp_path / 'overrides.yaml'
    file.write_text(yaml.safe_dump(content))
    loaded = read_qos_override_file(file)
    player = BagPlayer(path, PlaybackOptions(qos_overrides=loaded))
    points, odom = player.topics['/points'].qos, player.topics['/odom'].qos
    assert (points.history, points.reliability, points.durability, points.liveliness) == \
        ('keep_all', 'best_effort', 'transient_local', 'automatic')
    assert (points.deadline_ns, points.lifespan_ns, points.liveliness_lease_duration_ns) == \
        (10**9 + 5, 200, 3 * 10**9)
    assert points.overridden and not points.from_bag
    # what the file leaves out keeps what the bag gave (default durability, volatile)
    assert (odom.reliability, odom.depth, odom.durability) == ('best_effort', 7, 'volatile')
    assert player.unused_qos_overrides == ['/nowhere']
    plain = BagPlayer(path).topics['/points'].qos
    assert not plain.overridden and plain == QosSpec()


@pytest.mark.parametrize('profile, message', [
    ({'reliability': 'sometimes'}, 'reliability'),
    ({'depht': 3}, 'unknown key.*depht'),
    ({'deadline': 1.5}, 'deadline must be'),
    ({'depth': -1}, 'depth'),
    ({'history': 'keep_last', 'depth': 0}, 'keeps nothing'),
    ({'avoid_ros_namespace_conventions': 'no'}, 'avoid_ros_namespace_conventions'),
    ('reliable', 'expected a mapping'),
])
def test_bad_qos_override_names_the_parameter_topic_and_key(profile, message):
    with pytest.raises(PlaybackError, match=f"'qos_profile_overrides_path'.*'/a'.*{message}"):
        parse_qos_overrides({'/a': profile})


def test_unreadable_qos_override_file(tmp_path):
    with pytest.raises(PlaybackError, match="'qos_profile_overrides_path'.*cannot read"):
        read_qos_override_file(tmp_path / 'missing.yaml')
    (tmp_path / 'list.yaml').write_text('- 1\n')
    with pytest.raises(PlaybackError, match='expected a mapping'):
        read_qos_override_file(tmp_path / 'list.yaml')


# ---------------------------------------------------------------- an independent writer's bag

def write_rosbags_bag(path: Path, steps: int = 40) -> None:
    """/a/points every 10 ms and /b/points every 20 ms, written by rosbags alone (MCAP)."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        a = writer.add_connection('/a/points', 'geometry_msgs/msg/PointStamped', typestore=ts)
        b = writer.add_connection('/b/points', 'geometry_msgs/msg/PointStamped', typestore=ts)
        for k in range(steps):
            ns = T0 + k * 10_000_000
            msg = T['geometry_msgs/msg/PointStamped'](
                header=T['std_msgs/msg/Header'](
                    stamp=T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
                    frame_id='map'),
                point=T['geometry_msgs/msg/Point'](x=float(k), y=0.0, z=0.0))
            data = bytes(ts.serialize_cdr(msg, msg.__msgtype__))
            writer.write(a, ns, data)
            if k % 2 == 0:
                writer.write(b, ns, data)


def test_controls_on_a_bag_written_by_rosbags(tmp_path):
    path = tmp_path / 'foreign'
    write_rosbags_bag(path)
    with AnyReader([path]) as reader:
        theirs = [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]
    until = T0 + 300_000_000
    options = PlaybackOptions(regex='/[ab]/points', exclude_regex='/b/.*',
                              playback_until_ns=until)
    player = BagPlayer(path, options)
    assert set(player.topics) == {'/a/points'}
    expected = [(t, d) for topic, t, d in theirs if topic == '/a/points' and t <= until]
    assert [(m.bag_time_ns, m.data) for m in player.messages()] == expected
    cursor = player.cursor()
    cursor.seek(T0 + 105_000_000)                # between two messages: the next one
    burst = cursor.take(4)
    assert [(m.bag_time_ns, m.data) for m in burst] == expected[11:15]
    assert [(m.bag_time_ns, m.data) for m in cursor.take(0)] == expected[15:]


def test_controls_on_a_killed_recording(tmp_path):
    """Our recorder's file cut in the middle (as a killed recorder leaves it; rosbags' own
    writer keeps its one chunk in memory, so a killed one leaves no message): seek and burst
    end at the last readable message, and what plays is what rosbags reads from the whole
    bag."""
    path = tmp_path / 'bag'
    write_bag(path, steps=400, chunk_size=1024)
    with AnyReader([path]) as reader:
        theirs = [(t, bytes(d)) for c, t, d in reader.messages() if c.topic == '/points']
    whole = next(path.glob('*.mcap'))
    cut = tmp_path / 'killed.mcap'
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    player = BagPlayer(cut, PlaybackOptions(topics=('/points',)))
    assert player.truncated
    cursor = player.cursor()
    readable = cursor.take(0)
    assert 100 < len(readable) < len(theirs)
    assert [(m.bag_time_ns, m.data) for m in readable] == theirs[:len(readable)]
    assert player.problems and 'last readable message' in player.problems[0]
    # a seek back into the readable part plays it again up to the same end
    cursor.seek(theirs[10][0])
    assert [(m.bag_time_ns, m.data) for m in cursor.take(0)] == theirs[10:len(readable)]
    cursor.seek(theirs[len(readable) + 5][0])          # into the lost part: nothing
    assert cursor.peek() is None


# --------------------------------------------------------------------------- node parameters

def test_replay_parameters_are_live_or_read_only():
    live = {s.name for s in PARAMETERS if not s.read_only}
    assert live == {'rate', 'delay', 'clock_frequency', 'burst.num_messages', 'seek.time',
                    'set_rate.rate', 'lockstep_timeout'}


def test_replay_node_applies_qos_overrides_and_rejects_bad_controls(bag, tmp_path,
                                                                  ros_context):
    path, _ = bag
    file = tmp_path / 'qos.yaml'
    file.write_text(yaml.safe_dump({'/points': {
        'history': 'keep_last', 'depth': 3, 'reliability': 'best_effort',
        'durability': 'transient_local', 'deadline': {'sec': 2, 'nsec': 0},
        'liveliness': 'manual_by_topic'}}))
    node = ReplayNode(context=ros_context, parameter_overrides=[
        Parameter('bag', value=str(path)), Parameter('qos_profile_overrides_path', value=str(file)),
        Parameter('exclude_regex', value='/odom')])
    try:
        assert set(node.publishers_by_source) == {'/points'}
        qos = node.publishers_by_source['/points'].qos_profile
        assert (qos.history, qos.depth, qos.reliability, qos.durability, qos.liveliness) == (
            HistoryPolicy.KEEP_LAST, 3, ReliabilityPolicy.BEST_EFFORT,
            DurabilityPolicy.TRANSIENT_LOCAL, LivelinessPolicy.MANUAL_BY_TOPIC)
        assert qos.deadline.nanoseconds == 2 * 10**9
    finally:
        node.destroy_node()
    cases = [({'regex': '(x'}, "'regex'"),
             ({'qos_profile_overrides_path': str(tmp_path / 'nope.yaml')},
              "'qos_profile_overrides_path'"),
             ({'playback_until_sec': 1.0, 'playback_until_nsec': 5}, "'playback_until_sec'"),
             ({'delay': -1.0}, "'delay'"),
             ({'regex': '/none', 'topics': []}, "'topics': nothing to play")]
    for params, message in cases:
        overrides = [Parameter('bag', value=str(path))] + \
            [Parameter(k, value=v) for k, v in params.items() if v != []]
        with pytest.raises(ParameterError, match=message):
            ReplayNode(context=ros_context, parameter_overrides=overrides).destroy_node()


# -------------------------------------------------------------------- the services over DDS

def test_services_play_next_burst_seek_set_rate_from_a_client(bag, ros_context):
    path, _ = bag
    replay = ReplayNode(context=ros_context, parameter_overrides=[
        Parameter('bag', value=str(path)), Parameter('topics', value=['/points']),
        Parameter('start_paused', value=True),
        Parameter('required_subscribers', value=['/points=1', '/clock=1'])])
    peer = rclpy.create_node('controls_peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(peer)
    received, clocks = [], []
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    peer.create_subscription(PointStamped, '/points', received.append, qos)
    peer.create_subscription(Clock, '/clock', lambda m: clocks.append(
        m.clock.sec * 10**9 + m.clock.nanosec), qos)
    services = ('play_next', 'burst', 'seek', 'set_rate', 'pause', 'resume', 'is_paused',
                'get_rate')
    clients = {n: peer.create_client(Trigger, f'/replay/{n}') for n in services}
    set_params = peer.create_client(SetParameters, '/replay/set_parameters')
    replay_executor = SingleThreadedExecutor(context=ros_context)
    replay_executor.add_node(replay)
    player = threading.Thread(target=replay.play, args=(
        lambda timeout: replay_executor.spin_once(timeout_sec=timeout),), daemon=True)

    def call(client, request):
        assert spin_until(executor, client.service_is_ready), f'{client.srv_name} not there'
        future = client.call_async(request)
        assert spin_until(executor, future.done), f'{client.srv_name} did not answer'
        return future.result()

    def trigger(name: str) -> Trigger.Response:
        return call(clients[name], Trigger.Request())

    def set_parameter(name: str, kind: int, field: str, value) -> None:
        msg = ParameterMsg(name=name, value=ParameterValue(type=kind, **{field: value}))
        result = call(set_params, SetParameters.Request(parameters=[msg])).results[0]
        assert result.successful, result.reason

    def steps() -> list[int]:
        return [round((m.point.x)) for m in received]

    try:
        player.start()
        assert spin_until(executor, lambda: replay.clock is not None), 'playback never started'
        assert trigger('is_paused').success and trigger('get_rate').message == '1'
        # play_next: one message while paused, the clock jumps to it
        response = trigger('play_next')
        assert response.success, response.message
        assert spin_until(executor, lambda: steps() == [0] and T0 in clocks)
        # burst: burst.num_messages (set through the parameter service) messages at once
        set_parameter('burst.num_messages', ParameterType.PARAMETER_INTEGER, 'integer_value', 3)
        response = trigger('burst')
        assert response.success and response.message == 'burst 3 messages'
        assert spin_until(executor, lambda: steps() == [0, 1, 2, 3])
        assert replay.counts['burst'] == 3
        # seek: to seek.time, forwards, then play_next plays the message there
        set_parameter('seek.time', ParameterType.PARAMETER_DOUBLE, 'double_value',
                      (T0 + 12 * STEP) / 1e9)
        assert trigger('seek').success
        assert trigger('play_next').success
        assert spin_until(executor, lambda: steps()[-1:] == [12])
        # backwards: /clock follows the jump back
        set_parameter('seek.time', ParameterType.PARAMETER_DOUBLE, 'double_value', T0 / 1e9)
        clocks.clear()
        assert trigger('seek').success
        assert spin_until(executor, lambda: T0 in clocks)
        # past the end: nothing to play, said so
        set_parameter('seek.time', ParameterType.PARAMETER_DOUBLE, 'double_value',
                      (T0 + 100 * STEP) / 1e9)
        assert not trigger('seek').success
        assert not trigger('play_next').success
        set_parameter('seek.time', ParameterType.PARAMETER_DOUBLE, 'double_value',
                      (T0 + 16 * STEP) / 1e9)
        assert trigger('seek').success
        # set_rate: applies set_rate.rate to the clock and the rate parameter; 0 is refused
        set_parameter('set_rate.rate', ParameterType.PARAMETER_DOUBLE, 'double_value', 4.0)
        assert trigger('set_rate').success
        assert replay.clock.rate == 4.0 and replay.get_parameter('rate').value == 4.0
        assert trigger('get_rate').message == '4'
        set_parameter('set_rate.rate', ParameterType.PARAMETER_DOUBLE, 'double_value', 0.0)
        assert not trigger('set_rate').success and replay.clock.rate == 4.0
        # play_next and burst only while paused (rosbag2): resume, then they are refused
        assert trigger('resume').success
        assert not trigger('is_paused').success
        assert not trigger('play_next').success
        assert not trigger('burst').success
        assert spin_until(executor, lambda: steps()[-4:] == [16, 17, 18, 19])
        player.join(timeout=TIMEOUT_S)
        assert not player.is_alive()
        assert steps() == [0, 1, 2, 3, 12, 16, 17, 18, 19]
    finally:
        executor.shutdown()
        replay_executor.shutdown()
        replay.destroy_node()
        peer.destroy_node()


def test_live_rate_and_delay_are_read_at_use(bag, ros_context):
    """A live parameter set at run time (nodes/parameters.py) applies from the next message
    on."""
    path, _ = bag
    replay = ReplayNode(context=ros_context, parameter_overrides=[
        Parameter('bag', value=str(path)), Parameter('topics', value=['/points']),
        Parameter('delay', value=0.3), Parameter('publish_clock', value=False)])
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(replay)
    published = []
    real_publish = replay._publish

    def publish(message):
        published.append((time.monotonic(), message))
        if len(published) == 5:
            replay.set_parameters([Parameter('rate', value=10.0)])   # as `ros2 param set`
        return real_publish(message)

    replay._publish = publish
    try:
        start = time.monotonic()
        replay.play(lambda timeout: executor.spin_once(timeout_sec=timeout))
        arrival = [t for t, _ in published]
        assert len(arrival) == 20
        assert arrival[0] - start >= 0.3                      # the delay
        # 4 steps of 50 ms at rate 1 after the delay (due times, not gaps: the schedule does
        # not slip with a late message), then 15 at rate 10 (5 ms each)
        assert arrival[4] - start >= 0.3 + 4 * 0.05 - 0.01
        assert arrival[-1] - arrival[4] >= 15 * 0.005 - 0.01
        assert arrival[-1] - arrival[4] < 15 * 0.05 / 2       # much faster than at rate 1
        assert replay.clock.rate == 10.0
    finally:
        executor.shutdown()
        replay.destroy_node()


# ------------------------------------------------------------------------ sdc-guidance replay

def test_cli_replay_with_rosbag2_play_options(bag, tmp_path, ros_context, ros_domain_env):
    path, written = bag
    overrides = tmp_path / 'qos.yaml'
    overrides.write_text(yaml.safe_dump({'/points': {
        'reliability': 'reliable', 'durability': 'transient_local', 'depth': 50}}))
    peer = rclpy.create_node('cli_replay_peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(peer)
    received = []
    peer.create_subscription(PointStamped, '/points', received.append,
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    until = T0 + 5 * STEP
    command = [sys.executable, '-m', 'sdc_guidance.app.cli', 'replay', str(path), '--rate', '2',
               '-e', '/[p]oints|/odom', '-x', '/od.*', '--playback-until-nsec', str(until),
               '--delay', '0.2', '--clock', '50', '--qos-profile-overrides-path',
               str(overrides), '--ros-args', '-p', "required_subscribers:=['/points=1']"]
    try:
        proc = subprocess.Popen(command, env=ros_domain_env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
        assert spin_until(executor, lambda: proc.poll() is not None), 'replay did not end'
        log = proc.stdout.read()
        assert proc.returncode == 0, log
        assert spin_until(executor, lambda: len(received) == 6), log
        assert [round(m.point.x) for m in received] == list(range(6))
        assert 'overriding QoS profile for topic /points' in log
        assert '/points [geometry_msgs/msg/PointStamped, reliable transient_local 50' in log
        assert 'played 6 messages (/points: 6)' in log and '0.2 s delay' in log
    finally:
        executor.shutdown()
        peer.destroy_node()
    bad = subprocess.run([sys.executable, '-m', 'sdc_guidance.app.cli', 'replay', str(path),
                          '--delay', '-1'], env=ros_domain_env, capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2
    # refused by the command line before the node starts, naming the option as typed
    assert '--delay' in bad.stderr and 'Traceback' not in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1, bad.stderr
