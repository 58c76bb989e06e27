"""Tests of MCAP recording and reading: writer, reader, schemas and the recorder node.

Bags written by ``McapBagWriter`` are checked with two independent readers (rosbags'
``AnyReader`` and ``mcap`` + ``mcap_ros2``) besides our own ``read_messages``; the
recorder is exercised over real DDS in its own domain.
"""
from __future__ import annotations

import array
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, TwistStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.typesys import get_types_from_msg
from rosgraph_msgs.msg import Clock

from sdc_guidance.bag import (
    McapBagWriter,
    MessageDefinitionNotFoundError,
    TruncatedBagWarning,
    get_message_definition,
    read_messages,
    topic_types,
)
from sdc_guidance.bag import message_definitions
from sdc_guidance.bag.reader import topic_info

REPO_ROOT = Path(__file__).resolve().parents[1]
DISCOVERY_TIMEOUT_S = 20.0

# ----------------------------------------------------------------------------------------
# helpers


def plain(value: Any, template: Any) -> Any:
    """Convert a message from any reader to Python primitives, shaped like ``template``.

    rclpy, rosbags and mcap_ros2 represent the same message with different classes,
    arrays (array.array, numpy, list) and ``byte`` fields (bytes vs int); walking the
    rclpy template's fields makes them comparable with ``==``.
    """
    if hasattr(template, 'get_fields_and_field_types'):
        return {
            name: plain(getattr(value, name), getattr(template, name))
            for name in template.get_fields_and_field_types()
        }
    if isinstance(template, (list, tuple, array.array, np.ndarray)):
        items = list(value)
        assert len(items) == len(template)
        return [plain(item, tmpl) for item, tmpl in zip(items, template)]
    if isinstance(value, (bytes, bytearray)) and len(value) == 1:
        return value[0]
    if isinstance(value, np.generic):
        return value.item()
    return value


def make_odometry(i: int) -> Odometry:
    msg = Odometry()
    msg.header.stamp = Time(sec=1000 + i, nanosec=i * 1000)
    msg.header.frame_id = 'odom'
    msg.child_frame_id = 'base_link'
    msg.pose.pose.position.x = 0.5 * i
    msg.pose.pose.position.y = -1.25 * i
    msg.pose.pose.orientation.z = 0.1
    msg.pose.pose.orientation.w = 0.995
    msg.pose.covariance = [float(i + k) for k in range(36)]
    msg.twist.twist.linear.x = 2.0 + i
    msg.twist.twist.angular.z = -0.01 * i
    msg.twist.covariance = [0.001 * k for k in range(36)]
    return msg


def make_twist(i: int) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp = Time(sec=i, nanosec=7)
    msg.header.frame_id = 'base_link'
    msg.twist.linear.x = 1.5 * i
    msg.twist.angular.z = 0.25
    return msg


def make_point(i: int) -> PointStamped:
    msg = PointStamped()
    msg.header.stamp = Time(sec=i, nanosec=0)
    msg.header.frame_id = 'map'
    msg.point.x, msg.point.y, msg.point.z = float(i), 2.0 * i, -3.0
    return msg


def make_diagnostics(i: int) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = Time(sec=i, nanosec=1)
    msg.status = [
        DiagnosticStatus(
            level=DiagnosticStatus.OK, name='tracker', message='nominal',
            hardware_id='cpu0', values=[KeyValue(key='rate', value=f'{50 + i}')],
        ),
        DiagnosticStatus(
            level=DiagnosticStatus.WARN, name='simulator', message='slow step',
            hardware_id='',
            values=[KeyValue(key='lag', value='0.2'), KeyValue(key='i', value=str(i))],
        ),
    ]
    return msg


def make_clock(i: int) -> Clock:
    return Clock(clock=Time(sec=i // 10, nanosec=(i % 10) * 100_000_000))


TOPICS = {
    '/odom': ('nav_msgs/msg/Odometry', make_odometry),
    '/cmd': ('geometry_msgs/msg/TwistStamped', make_twist),
    '/target': ('geometry_msgs/msg/PointStamped', make_point),
    '/diagnostics': ('diagnostic_msgs/msg/DiagnosticArray', make_diagnostics),
    '/clock': ('rosgraph_msgs/msg/Clock', make_clock),
}


def write_sample_bag(bag_dir: Path) -> list[tuple[str, int, Any]]:
    """Write a bag mixing every sample topic; return ``(topic, log_time, msg)`` in order.

    200 odometry messages (~150 kB of CDR) span several 64 KiB chunks.
    """
    written: list[tuple[str, int, Any]] = []
    with McapBagWriter(bag_dir) as bag:
        for topic, (type_name, _) in TOPICS.items():
            bag.add_topic(topic, type_name)
        bag.add_topic('/odom', 'nav_msgs/msg/Odometry')  # idempotent
        log_time = 1_700_000_000_000_000_000
        for i in range(200):
            topics = ['/odom'] + ([t for t in TOPICS if t != '/odom'] if i % 40 == 0 else [])
            for topic in topics:
                msg = TOPICS[topic][1](i)
                bag.write(topic, serialize_message(msg), log_time)
                written.append((topic, log_time, msg))
                log_time += 1_000_000
    return written


def write_script(tmp_path: Path, body: str) -> Path:
    script = tmp_path / 'script.py'
    script.write_text(textwrap.dedent(body))
    return script


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(REPO_ROOT), env.get('PYTHONPATH')]))
    env['PYTHONUNBUFFERED'] = '1'
    return env


# ----------------------------------------------------------------------------------------
# message definitions


def test_definition_layout_matches_rosbag2() -> None:
    def text(type_name: str) -> str:
        return message_definitions.find_msg_file(type_name).read_text()

    sep = '\n' + '=' * 80 + '\n'
    # rosbag2 orders dependencies like std::set (byte order) and recurses depth first.
    expected = (
        text('geometry_msgs/msg/PointStamped')
        + sep + 'MSG: geometry_msgs/Point\n' + text('geometry_msgs/msg/Point')
        + sep + 'MSG: std_msgs/Header\n' + text('std_msgs/msg/Header')
        + sep + 'MSG: builtin_interfaces/Time\n' + text('builtin_interfaces/msg/Time')
    )
    assert get_message_definition('geometry_msgs/msg/PointStamped') == expected


def test_definition_lists_each_dependency_once() -> None:
    definition = get_message_definition('nav_msgs/msg/Odometry')
    headers = [line for line in definition.splitlines() if line.startswith('MSG: ')]
    assert headers == [
        'MSG: geometry_msgs/PoseWithCovariance',
        'MSG: geometry_msgs/Pose',
        'MSG: geometry_msgs/Point',
        'MSG: geometry_msgs/Quaternion',
        'MSG: geometry_msgs/TwistWithCovariance',
        'MSG: geometry_msgs/Twist',
        'MSG: geometry_msgs/Vector3',
        'MSG: std_msgs/Header',
        'MSG: builtin_interfaces/Time',
    ]


def test_definition_located_with_and_without_ament_index(monkeypatch: pytest.MonkeyPatch) -> None:
    share = Path(sys.prefix, 'share', 'nav_msgs')
    monkeypatch.setenv('AMENT_PREFIX_PATH', sys.prefix)
    found = [p.resolve() for p in message_definitions._ament_index_share('nav_msgs')]
    assert found == [share.resolve()]
    # A plain venv has no AMENT_PREFIX_PATH: the interpreter prefix must still work.
    monkeypatch.delenv('AMENT_PREFIX_PATH')
    assert list(message_definitions._ament_index_share('nav_msgs')) == []
    message_definitions.find_msg_file.cache_clear()
    assert message_definitions.find_msg_file('nav_msgs/Odometry') == share / 'msg' / 'Odometry.msg'


def test_unknown_type_error_names_it() -> None:
    with pytest.raises(MessageDefinitionNotFoundError, match='nosuch_msgs/msg/Thing'):
        get_message_definition('nosuch_msgs/msg/Thing')
    with pytest.raises(ValueError, match='not a type'):
        get_message_definition('not a type')


# ----------------------------------------------------------------------------------------
# writer round trip


@pytest.fixture(scope='module')
def sample_bag(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Path, list[tuple[str, int, Any]]]:
    bag_dir = tmp_path_factory.mktemp('bags') / 'sample'
    return bag_dir, write_sample_bag(bag_dir)


def test_bag_layout_and_metadata(sample_bag: tuple[Path, list]) -> None:
    bag_dir, written = sample_bag
    assert sorted(p.name for p in bag_dir.iterdir()) == ['metadata.yaml', 'sample_0.mcap']
    info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] in (8, 9)
    assert info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['sample_0.mcap']
    assert info['message_count'] == len(written)
    assert info['starting_time']['nanoseconds_since_epoch'] == written[0][1]
    assert info['duration']['nanoseconds'] == written[-1][1] - written[0][1]
    counts = {
        t['topic_metadata']['name']: t['message_count'] for t in info['topics_with_message_count']
    }
    assert counts == {topic: sum(1 for w in written if w[0] == topic) for topic in TOPICS}
    for entry in info['topics_with_message_count']:
        meta = entry['topic_metadata']
        assert meta['type'] == TOPICS[meta['name']][0]
        assert meta['serialization_format'] == 'cdr'
        assert isinstance(meta['offered_qos_profiles'], str)


def test_rosbags_reads_bag(sample_bag: tuple[Path, list]) -> None:
    bag_dir, written = sample_bag
    with AnyReader([bag_dir]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            topic: spec[0] for topic, spec in TOPICS.items()
        }
        for connection in reader.connections:
            assert connection.msgdef.format == MessageDefinitionFormat.MSG
            parsed = get_types_from_msg(connection.msgdef.data, connection.msgtype)
            assert connection.msgtype in parsed
        got = [
            (c.topic, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()
        ]
    assert [(topic, t) for topic, t, _ in got] == [(topic, t) for topic, t, _ in written]
    for (_, _, actual), (_, _, expected) in zip(got, written):
        assert plain(actual, expected) == plain(expected, expected)


def test_mcap_ros2_reads_bag(sample_bag: tuple[Path, list]) -> None:
    bag_dir, written = sample_bag
    with open(bag_dir / 'sample_0.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        assert header.profile == 'ros2'
        assert summary is not None and len(summary.chunk_indexes) >= 3
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        got = [
            (channel.topic, message.log_time, decoded)
            for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True)
        ]
    assert [(topic, t) for topic, t, _ in got] == [(topic, t) for topic, t, _ in written]
    for (_, _, actual), (_, _, expected) in zip(got, written):
        assert plain(actual, expected) == plain(expected, expected)


def test_read_messages_round_trip(sample_bag: tuple[Path, list]) -> None:
    bag_dir, written = sample_bag
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # a complete bag must read without warnings
        got = list(read_messages(bag_dir))
        only_odom = list(read_messages(bag_dir / 'sample_0.mcap', topics=['/odom']))
    assert [(topic, t) for topic, t, _ in got] == [(topic, t) for topic, t, _ in written]
    for (_, _, actual), (_, _, expected) in zip(got, written):
        assert plain(actual, expected) == plain(expected, expected)
    assert got[0].msg.pose.pose.position.x == written[0][2].pose.pose.position.x
    assert [m.topic for m in only_odom] == ['/odom'] * 200
    assert topic_types(bag_dir) == {topic: spec[0] for topic, spec in TOPICS.items()}


def test_writer_rejects_misuse(tmp_path: Path) -> None:
    with McapBagWriter(tmp_path / 'bag') as bag:
        bag.add_topic('/a', 'geometry_msgs/msg/PointStamped')
        with pytest.raises(ValueError, match='already recorded'):
            bag.add_topic('/a', 'nav_msgs/msg/Odometry')
        with pytest.raises(KeyError):
            bag.write('/b', b'', 0)
        with pytest.raises(MessageDefinitionNotFoundError):
            bag.add_topic('/c', 'nosuch_msgs/msg/Thing')
    with pytest.raises(ValueError, match='closed'):
        bag.write('/a', serialize_message(PointStamped()), 0)
    with pytest.raises(FileExistsError):
        McapBagWriter(tmp_path / 'bag')
    assert [m.topic for m in read_messages(tmp_path / 'bag')] == []


# ----------------------------------------------------------------------------------------
# truncated files


def test_every_truncation_reads_a_prefix(sample_bag: tuple[Path, list], tmp_path: Path) -> None:
    bag_dir, written = sample_bag
    data = (bag_dir / 'sample_0.mcap').read_bytes()
    truncated = tmp_path / 'cut.mcap'
    previous = 0
    for cut in np.linspace(0, len(data) - 1, 60).astype(int):
        truncated.write_bytes(data[:cut])
        with pytest.warns(TruncatedBagWarning):
            got = list(read_messages(truncated))
        expected = [(topic, t) for topic, t, _ in written[:len(got)]]
        assert [(topic, t) for topic, t, _ in got] == expected
        assert len(got) >= previous
        previous = len(got)
    assert previous == len(written)  # the last cut only loses the footer


def test_killed_writer_leaves_readable_prefix(tmp_path: Path) -> None:
    bag_dir = tmp_path / 'killed'
    script = write_script(tmp_path, f"""
        import sys
        from geometry_msgs.msg import PointStamped
        from rclpy.serialization import serialize_message
        from sdc_guidance.bag import McapBagWriter

        bag = McapBagWriter({str(bag_dir)!r})
        bag.add_topic('/points', 'geometry_msgs/msg/PointStamped')
        msg = PointStamped()
        i = 0
        while True:
            msg.point.x = float(i)
            bag.write('/points', serialize_message(msg), 1_000 + i)
            i += 1
    """)
    proc = subprocess.Popen([sys.executable, str(script)], env=child_env(), stderr=subprocess.PIPE)
    mcap_file = bag_dir / 'killed_0.mcap'
    try:
        deadline = time.monotonic() + 20.0
        # Several compressed chunks on disk means several flushes happened.
        while not (mcap_file.exists() and mcap_file.stat().st_size > 20_000):
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, 'writer produced no chunks'
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        proc.stderr.close()
    # written at open and at every flush, so it names the file even after a SIGKILL
    listed = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())
    assert listed['rosbag2_bagfile_information']['relative_file_paths'] == ['killed_0.mcap']

    with pytest.warns(TruncatedBagWarning):
        got = list(read_messages(bag_dir))
    assert len(got) > 100
    assert [m.msg.point.x for m in got] == [float(i) for i in range(len(got))]
    assert [m.log_time_ns for m in got] == [1_000 + i for i in range(len(got))]
    with pytest.warns(TruncatedBagWarning):
        assert topic_types(bag_dir) == {'/points': 'geometry_msgs/msg/PointStamped'}


# ----------------------------------------------------------------------------------------
# recorder node over DDS


def assert_only_rosbag2_files(bag_dir: Path) -> None:
    """The bag directory holds what rosbag2 writes: metadata.yaml and the files it lists
    (no readiness file, no temporary file)."""
    info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert sorted(p.name for p in bag_dir.iterdir()) == \
        sorted(['metadata.yaml', *info['relative_file_paths']])


def ready_file(tmp_path: Path) -> Path:
    """The readiness file :func:`start_recorder` asks for (outside every bag directory)."""
    return tmp_path / 'recorder.ready'


def start_recorder(tmp_path: Path, *ros_args: str) -> tuple[subprocess.Popen, Path]:
    log = tmp_path / 'recorder.log'
    with open(log, 'wb') as out:
        proc = subprocess.Popen(
            [sys.executable, '-m', 'sdc_guidance.nodes.recorder', '--ros-args',
             '-p', f'ready_file:={ready_file(tmp_path)}', *ros_args],
            env=child_env(), cwd=REPO_ROOT, stdout=out, stderr=subprocess.STDOUT,
        )
    return proc, log


def wait_until(predicate, proc: subprocess.Popen, log: Path, what: str, spin=None) -> None:
    deadline = time.monotonic() + DISCOVERY_TIMEOUT_S
    while not predicate():
        assert proc.poll() is None, f'recorder exited early:\n{log.read_text()}'
        assert time.monotonic() < deadline, f'timed out waiting for {what}:\n{log.read_text()}'
        if spin is not None:
            spin()
        else:
            time.sleep(0.02)


def test_recorder_records_published_messages(tmp_path: Path, ros_context) -> None:
    bag_dir = tmp_path / 'recorded'
    # Relative topic name + namespace remap: the recorder must resolve /bag_test/points.
    proc, log = start_recorder(
        tmp_path, '-r', '__ns:=/bag_test', '-p', f'output:={bag_dir}', '-p', 'topics:=[points]',
    )
    node = rclpy.create_node('bag_test_publisher', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        pub = node.create_publisher(PointStamped, '/bag_test/points', qos)
        wait_until(lambda: pub.get_subscription_count() >= 1, proc, log, 'subscription',
                   spin=lambda: executor.spin_once(timeout_sec=0.02))
        wait_until(ready_file(tmp_path).exists, proc, log, 'readiness file')
        assert not list(bag_dir.glob('.*'))  # the handshake is not in the bag
        for i in range(50):
            pub.publish(make_point(i))
        assert pub.wait_for_all_acked(Duration(seconds=10))
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            returncode = proc.wait(timeout=15)
        finally:
            if proc.poll() is None:
                proc.kill()
            executor.shutdown()
            node.destroy_node()
    output = log.read_text()
    assert returncode == 0, output
    assert 'recorder ready' in output
    assert_only_rosbag2_files(bag_dir)
    assert not ready_file(tmp_path).exists()  # ready no more once the bag is closed

    got = list(read_messages(bag_dir))
    assert [m.topic for m in got] == ['/bag_test/points'] * 50
    assert [m.msg.point.x for m in got] == [float(i) for i in range(50)]
    assert [m.msg.header.stamp.sec for m in got] == list(range(50))
    stamps = [m.log_time_ns for m in got]
    assert stamps == sorted(stamps)
    info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    (topic,) = info['topics_with_message_count']
    assert topic['message_count'] == 50
    assert topic['topic_metadata']['offered_qos_profiles'].startswith('- history:')
    # rosbags recomputes the RIHS01 hash from the stored definition and compares.
    with AnyReader([bag_dir]) as reader:
        assert sum(1 for _ in reader.messages()) == 50


def test_recorder_requires_output(tmp_path: Path, ros_domain: str) -> None:
    proc, log = start_recorder(tmp_path, '-p', 'topics:=[/x]')
    assert proc.wait(timeout=20) != 0
    assert "'output'" in log.read_text()


@pytest.mark.parametrize('setting, named', [('compression:=zip', "'compression' must be one of"),
                                            ('qos_depth:=0', "'qos_depth'"),
                                            ('flush_interval:=-1.0', "'flush_interval'"),
                                            ('ready_file:={bag}/.ready', "'ready_file'")])
def test_recorder_refuses_a_bad_parameter_naming_it(tmp_path: Path, ros_domain: str,
                                                    setting: str, named: str) -> None:
    """The recorder's parameters are Specs like every node's: a bad value stops it with
    exit code 2 and a line naming the parameter (a readiness file inside the bag too)."""
    proc, log = start_recorder(tmp_path, '-p', f'output:={tmp_path / "bag"}',
                               '-p', setting.format(bag=tmp_path / 'bag'))
    assert proc.wait(timeout=20) == 2
    text = log.read_text()
    assert named in text and 'Traceback' not in text, text
    assert not (tmp_path / 'bag').exists()


def test_recorder_all_topics_stops_cleanly_on_sigterm(tmp_path: Path, ros_context) -> None:
    bag_dir = tmp_path / 'everything'
    proc, log = start_recorder(tmp_path, '-p', f'output:={bag_dir}')
    node = rclpy.create_node('bag_test_all_topics', context=ros_context)
    try:
        wait_until(ready_file(tmp_path).exists, proc, log, 'readiness file')
        # a topic appearing later is picked up by a graph scan, which saw the recorder's own
        # ~/ready as well (its publisher exists before the first scan)
        node.create_publisher(PointStamped, '/bag_test/later', 10)
        wait_until(lambda: 'subscribed to /bag_test/later' in log.read_text(), proc, log,
                   'the later topic subscribed')
    finally:
        proc.send_signal(signal.SIGTERM)
        returncode = proc.wait(timeout=15)
        node.destroy_node()
    assert returncode == 0, log.read_text()
    assert_only_rosbag2_files(bag_dir)
    assert not ready_file(tmp_path).exists()
    # The recorder hears its own /rosout; whatever it got must read back cleanly.
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        types = topic_types(bag_dir)
        list(read_messages(bag_dir))
    assert types.get('/rosout') == 'rcl_interfaces/msg/Log'
    assert types.get('/bag_test/later') == 'geometry_msgs/msg/PointStamped'
    # but not its own ready signal, which says nothing of the system recorded
    assert '/recorder/ready' not in types
    assert 'subscribed to /recorder/ready' not in log.read_text()


def test_recorder_ready_before_publishers_and_fixes_assumed_type(
    tmp_path: Path, ros_context
) -> None:
    bag_dir = tmp_path / 'early'
    early, retyped = '/bag_test/early', '/bag_test/retyped'
    proc, log = start_recorder(
        tmp_path, '-p', f'output:={bag_dir}',
        # retyped is announced with the wrong type; the recorder must follow the publisher.
        '-p', f'topics:=["{early}:geometry_msgs/msg/PointStamped", '
              f'"{retyped}:geometry_msgs/msg/TwistStamped"]',
    )
    node = rclpy.create_node('bag_test_early_publisher', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        # Typed entries need no publisher: readiness comes first, as an orchestrator wants.
        wait_until(ready_file(tmp_path).exists, proc, log, 'readiness file')
        pubs = [node.create_publisher(PointStamped, topic, 10) for topic in (early, retyped)]
        wait_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs), proc, log,
                   'subscriptions', spin=lambda: executor.spin_once(timeout_sec=0.02))
        for i in range(5):
            for pub in pubs:
                pub.publish(make_point(i))
        assert all(pub.wait_for_all_acked(Duration(seconds=10)) for pub in pubs)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            returncode = proc.wait(timeout=15)
        finally:
            if proc.poll() is None:
                proc.kill()
            executor.shutdown()
            node.destroy_node()
    output = log.read_text()
    assert returncode == 0, output
    assert 'is published as geometry_msgs/msg/PointStamped' in output

    assert topic_types(bag_dir) == {
        early: 'geometry_msgs/msg/PointStamped', retyped: 'geometry_msgs/msg/PointStamped',
    }
    got = list(read_messages(bag_dir))
    for topic in (early, retyped):
        assert [m.msg.point.x for m in got if m.topic == topic] == [float(i) for i in range(5)]
    info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in info['topics_with_message_count']}
    # both were subscribed before their publishers existed: the QoS comes with the first message
    assert qos[retyped].startswith('- history:') and qos[early].startswith('- history:')
    assert topic_info(bag_dir)[early].offered_qos_profiles == qos[early]
    with AnyReader([bag_dir]) as reader:
        assert sum(1 for _ in reader.messages()) == 10
