"""Interoperation with bags of other tools, both ways.

1. A bag written by an independent writer (``rosbags``: MCAP storage, metadata version 9,
   its own CDR serializer) with other topic names and a ``geometry_msgs/PoseStamped`` target
   is replayed, remapped and adapted to ``PointStamped``, into a ``tracker`` process.  The
   recorded vehicle circles the target counter-clockwise 5 m outside the standoff distance;
   each command must be the tracking law applied to the recorded state (so the tracker
   accepted every odometry and observation), finite, and turning left, towards the target
   (the shipped epsilon = 0 policy is bang-bang: +u_max there).
2. A bag our recorder wrote opens with ``rosbags`` and ``mcap_ros2``, with a valid schema
   for every topic, and ``analyze`` reproduces the demo's ``summary.json`` numbers from it.
"""
from __future__ import annotations

import json
import math
from functools import partial
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (MessageDefinitionFormat, Qos, QosDurability, QosHistory,
                                QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from recorded_run import recorded_run
from ros_helpers import spin_until as _spin_until
from sdc_guidance.app.bag_metrics import analyze_bag
from sdc_guidance.bag import get_message_definition
from sdc_guidance.bag.playback import BagPlayer
from sdc_guidance.app.launcher import ProcessGroup, ros_args
from sdc_guidance.models.geometry import quaternion_from_yaw, relative_state, yaw_from_quaternion
from sdc_guidance.policy.defaults import load_default_tracking_table
from sdc_guidance.policy.tracking_law import TrackingLaw

T0_S = 1_700_000_000            # a wall-clock epoch, as a real robot's bag has
RATE_HZ, DURATION_S = 20, 5.0
TARGET = (10.0, -5.0)           # m, stationary
RADIUS, SPEED = 55.0, 10.0      # m, m/s: circling just outside the standoff distance
TIMEOUT_S = 30.0


def vehicle_state(k: int) -> tuple[float, float, float]:
    """x, y (m) and heading (rad) at step k: counter-clockwise circle around the target."""
    theta = SPEED / RADIUS * k / RATE_HZ
    return (TARGET[0] + RADIUS * math.cos(theta), TARGET[1] + RADIUS * math.sin(theta),
            theta + math.pi / 2)


def write_foreign_bag(path: Path) -> int:
    """Bag written by rosbags alone; returns the number of odometry messages."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    qos = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
              QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)

    def header(k: int):
        ns = T0_S * 10**9 + k * 10**9 // RATE_HZ
        stamp = T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)
        return ns, T['std_msgs/msg/Header'](stamp=stamp, frame_id='map')

    def pose(x: float, y: float, yaw: float):
        qx, qy, qz, qw = quaternion_from_yaw(yaw)
        return T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=x, y=y, z=0.0),
            orientation=T['geometry_msgs/msg/Quaternion'](x=qx, y=qy, z=qz, w=qw))

    def vector(x: float = 0.0, z: float = 0.0):
        return T['geometry_msgs/msg/Vector3'](x=x, y=0.0, z=z)

    steps = int(DURATION_S * RATE_HZ)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        target_topic = writer.add_connection('/robot/target_pose', 'geometry_msgs/msg/PoseStamped',
                                             typestore=ts, offered_qos_profiles=[qos])
        odom_topic = writer.add_connection('/robot/odometry', 'nav_msgs/msg/Odometry',
                                           typestore=ts, offered_qos_profiles=[qos])
        for k in range(steps):
            ns, hdr = header(k)
            if k % 2 == 0:                  # the target is seen at 10 Hz
                msg = T['geometry_msgs/msg/PoseStamped'](header=hdr, pose=pose(*TARGET, 0.0))
                writer.write(target_topic, ns, ts.serialize_cdr(msg, msg.__msgtype__))
            x, y, heading = vehicle_state(k)
            msg = T['nav_msgs/msg/Odometry'](
                header=hdr, child_frame_id='base_link',
                pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose(x, y, heading),
                                                               covariance=np.zeros(36)),
                twist=T['geometry_msgs/msg/TwistWithCovariance'](
                    twist=T['geometry_msgs/msg/Twist'](linear=vector(x=SPEED),
                                                       angular=vector(z=SPEED / RADIUS)),
                    covariance=np.zeros(36)))
            writer.write(odom_topic, ns, ts.serialize_cdr(msg, msg.__msgtype__))
    return steps


spin_until = partial(_spin_until, timeout=TIMEOUT_S, poll=0.02)


def test_foreign_bag_replayed_with_remap_and_adapter_drives_the_tracker(tmp_path, ros_domain_env):
    bag = tmp_path / 'foreign'
    steps = write_foreign_bag(bag)
    # the version-9 QoS (a list of names) is read back
    assert BagPlayer(bag).topics['/robot/odometry'].qos.depth == 10

    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('interop_listener', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    commands, diagnostics = [], []
    subscriptions = [
        node.create_subscription(TwistStamped, '/cmd_vel', commands.append, QoSProfile(
            depth=200, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL)),
        node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, 50)]
    group = ProcessGroup(str(tmp_path / 'logs'), ros_domain_env)
    try:
        with group:
            tracker = group.start('tracker', ros_args({'use_sim_time': True,
                                                       'transient_local': True}))
            # volatile diagnostics sent before our reader matched would be lost
            assert spin_until(executor, lambda: tracker.poll() is None and all(
                sub.get_publisher_count() >= 1 for sub in subscriptions)), 'no tracker'
            replay = group.start('replay', ros_args({
                'bag': str(bag),
                'remap': ['/robot/odometry:=odom', '/robot/target_pose:=target/observation'],
                'adapt': ['/robot/target_pose=pose_to_point'],
                'lockstep': True, 'transient_local': True,
                'required_subscribers': ['odom=1', 'target/observation=1', '/clock=1']}))
            assert spin_until(executor, lambda: len(commands) >= steps), \
                (tmp_path / 'logs' / 'replay.log').read_text()
            assert spin_until(executor, lambda: replay.poll() is not None)
            assert spin_until(executor, lambda: any(
                _value(d, 'observation_accepted') > 0 for d in diagnostics))
            codes = group.stop()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    log = (tmp_path / 'logs' / 'replay.log').read_text()
    assert codes['replay'] == 0, log
    assert '/robot/target_pose -> /target/observation' in log
    assert 'lockstep_timeouts=0' in log

    table, _ = load_default_tracking_table()
    law = TrackingLaw(table, 'linear')
    assert len(commands) == steps                           # one per recorded odometry
    turn = np.array([c.twist.angular.z for c in commands])
    assert np.all(np.isfinite(turn))
    expected = []
    for k in range(steps):
        x, y, heading = vehicle_state(k)
        yaw = yaw_from_quaternion(*quaternion_from_yaw(heading))   # as the odometry carries it
        expected.append(float(law.command(*relative_state(x, y, yaw, *TARGET))[0]))
    stamps = [c.header.stamp.sec * 10**9 + c.header.stamp.nanosec for c in commands]
    assert stamps == [T0_S * 10**9 + k * 10**9 // RATE_HZ for k in range(steps)]
    np.testing.assert_allclose(turn, expected, rtol=0, atol=1e-12)
    # outside d, counter-clockwise: the law turns towards the target, i.e. left, every step
    assert np.all(turn > 0)
    accepted = max(_value(d, 'observation_accepted') for d in diagnostics)
    assert 0 < accepted <= steps // 2


def _value(diagnostics: DiagnosticArray, key: str) -> float:
    for status in diagnostics.status:
        for kv in status.values:
            if kv.key == key:
                return float(kv.value)
    return -1.0


# ----------------------------------------------------------------- our bag, their readers

@pytest.fixture(scope='module')
def run(tmp_path_factory):
    return recorded_run(tmp_path_factory)


CONTRACT_TOPICS = {'/clock', '/odom', '/cmd_vel', '/target/observation', '/target/ground_truth',
                   '/diagnostics', '/tracker/markers'}


def test_recorded_bag_opens_with_rosbags_and_mcap_ros2_with_valid_schemas(run):
    run_dir, summary = run
    bag = run_dir / 'bag'
    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert set(types) == CONTRACT_TOPICS
        for connection in reader.connections:
            assert connection.msgdef.format == MessageDefinitionFormat.MSG
            assert connection.msgdef.data == get_message_definition(connection.msgtype)
            assert connection.msgtype in get_types_from_msg(connection.msgdef.data,
                                                            connection.msgtype)
        rosbags_counts = dict.fromkeys(types, 0)
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            rosbags_counts[connection.topic] += 1
    (mcap_file,) = bag.glob('*.mcap')
    with open(mcap_file, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary_record = reader.get_summary()
        for channel in summary_record.channels.values():
            schema = summary_record.schemas[channel.schema_id]
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            assert schema.name == types[channel.topic]
            assert schema.data.decode() == get_message_definition(schema.name)
        mcap_counts = dict.fromkeys(types, 0)
        for _, channel, _, decoded in reader.iter_decoded_messages():
            assert decoded is not None
            mcap_counts[channel.topic] += 1
    assert rosbags_counts == mcap_counts
    assert rosbags_counts['/cmd_vel'] == summary['commands_recorded']


def test_analyze_reproduces_the_demo_summary(run, tmp_path):
    run_dir, _ = run
    summary = json.loads((run_dir / 'summary.json').read_text())
    tracking = analyze_bag(run_dir / 'bag', tmp_path, plots=False)['metrics']['tracking']
    compared = ['duration_s', 'nominal_distance', 'samples', 'mean_distance', 'std_distance',
                'min_distance', 'max_distance', 'steady_start_s', 'steady',
                'distance_to_last_seen', 'mean_abs_turn_rate', 'commands_recorded']
    assert {k: tracking[k] for k in compared} == {k: summary[k] for k in compared}
    assert set(tracking) <= set(summary)
