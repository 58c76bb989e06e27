"""`bag repair` on bags other tools wrote (independent check F5, issue 16): a complete bag is
left byte for byte; a killed one keeps every field its files or its old metadata can tell
(type hash, offered QoS, serialization format), checked with rosbags and mcap."""
from __future__ import annotations

import io
import shutil
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer as RosbagsWriter
from rosbags.typesys import Stores, get_typestore

from sdc_guidance.app.cli import main as cli_main
from sdc_guidance.bag.message_definitions import get_message_definition
from sdc_guidance.bag.repair import bag_needs_repair, repair_bag
from test_bag import make_point, write_sample_bag
from test_bag_repair import mcap_count, ours

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
POINT = 'geometry_msgs/msg/PointStamped'
#: What rosbags and rosbag2 compute for PointStamped in Jazzy.
POINT_HASH = TYPESTORE.hash_rihs01(POINT)
LATCHED = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
              QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)


def bag_bytes(bag: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(bag.iterdir())}


def rosbags_bag(bag: Path, version: int, n: int = 300) -> None:
    """A complete bag from rosbags' writer: /points with a type hash (kept in metadata.yaml
    and the file's rosbag2 record, not in the channel) and latched QoS, /plain without QoS."""
    with RosbagsWriter(bag, version=version, storage_plugin=StoragePlugin.MCAP) as writer:
        points = writer.add_connection('/points', POINT, typestore=TYPESTORE,
                                       offered_qos_profiles=[LATCHED])
        plain = writer.add_connection('/plain', POINT, typestore=TYPESTORE)
        for i in range(n):
            writer.write(points if i % 3 else plain, 1_000_000_000 + i * 1_000_000,
                         bytes(serialize_message(make_point(i))))


def topics_of(bag: Path) -> dict[str, dict]:
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return {e['topic_metadata']['name']: {**e['topic_metadata'], 'count': e['message_count']}
            for e in info['topics_with_message_count']}


def rosbags_read(bag: Path) -> tuple[dict[str, tuple], list[float]]:
    """(digest, QoS, serialization format, count) per topic and every point's x, by rosbags."""
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        conns = {c.topic: (c.digest, tuple(c.ext.offered_qos_profiles),
                           c.ext.serialization_format, c.msgcount) for c in reader.connections}
        xs = [reader.deserialize(raw, c.msgtype).point.x for c, _, raw in reader.messages()]
    return conns, xs


@pytest.mark.parametrize('version', [8, 9])
def test_complete_foreign_bag_is_left_byte_for_byte(tmp_path, capsys, version):
    bag = tmp_path / f'rosbags{version}'
    rosbags_bag(bag, version)
    before = bag_bytes(bag)
    assert not bag_needs_repair(bag)
    report = repair_bag(bag)
    assert not report.changed and report.rewritten == []
    assert report.message_counts == {'/points': 200, '/plain': 100}
    assert bag_bytes(bag) == before
    assert topics_of(bag)['/points']['type_description_hash'] == POINT_HASH
    # the command says so, in one line, and changes nothing either
    assert cli_main(['bag', 'repair', str(bag)]) == 0
    out = capsys.readouterr().out
    assert out.count('\n') == 1 and out.startswith('nothing to repair')
    assert bag_bytes(bag) == before


def test_complete_bag_of_ours_is_left_byte_for_byte(tmp_path):
    bag = tmp_path / 'ours'
    write_sample_bag(bag)
    before = bag_bytes(bag)
    assert not repair_bag(bag).changed
    assert bag_bytes(bag) == before


def test_stale_metadata_of_complete_files_is_rebuilt_keeping_the_hash(tmp_path):
    """Complete files but a metadata.yaml missing or behind (a writer killed between
    finishing its file and writing metadata.yaml): only metadata.yaml is rewritten, the
    hash comes back from the file's rosbag2 record."""
    bag = tmp_path / 'stale'
    rosbags_bag(bag, 9)
    mcap_name = 'stale.mcap'
    data = (bag / mcap_name).read_bytes()
    for damage in ('missing', 'behind'):
        if damage == 'missing':
            (bag / 'metadata.yaml').unlink()
        else:
            text = (bag / 'metadata.yaml').read_text()
            (bag / 'metadata.yaml').write_text(text.replace('message_count: 200',
                                                            'message_count: 150'))
        assert bag_needs_repair(bag)
        report = repair_bag(bag)
        assert report.changed and report.rewritten == []
        assert (bag / mcap_name).read_bytes() == data
        topics = topics_of(bag)
        assert topics['/points']['type_description_hash'] == POINT_HASH
        assert topics['/points']['count'] == 200
        assert not bag_needs_repair(bag)
        conns, xs = rosbags_read(bag)
        assert conns['/points'][0] == POINT_HASH and conns['/points'][1] == (LATCHED,)
        assert len(xs) == 300
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        assert info['ros_distro'] == 'rosbags'  # what the bag said, not our default


def rosbag2_style_killed_file(path: Path, n: int, channel_hash: bool = True) -> None:
    """What rosbag2's MCAP plugin leaves when killed: channels carrying offered_qos_profiles
    and (unless ``channel_hash`` is false, as in a writer that keeps it elsewhere)
    topic_type_hash in their metadata, chunks, no summary, no footer."""
    qos = ('- history: 1\n  depth: 10\n  reliability: 1\n  durability: 1\n  deadline:\n'
           '    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n  liveliness: 1\n'
           '  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n'
           '  avoid_ros_namespace_conventions: false')
    stream = io.BytesIO()
    writer = McapWriter(stream, chunk_size=4096)
    writer.start(profile='ros2', library='rosbag2 (stand-in)')
    schema = writer.register_schema(POINT, 'ros2msg', get_message_definition(POINT).encode())
    metadata = {'offered_qos_profiles': qos}
    if channel_hash:
        metadata['topic_type_hash'] = POINT_HASH
    channel = writer.register_channel('/points', 'cdr', schema, metadata)
    for i in range(n):
        writer.add_message(channel, 10**9 + i * 10**6, bytes(serialize_message(make_point(i))),
                           10**9 + i * 10**6, i)
    path.write_bytes(stream.getvalue())  # never finished


def test_killed_rosbag2_style_bag_keeps_channel_fields(tmp_path):
    bag = tmp_path / 'r2'
    bag.mkdir()
    rosbag2_style_killed_file(bag / 'r2_0.mcap', 400)
    recovered = ours(bag)
    report = repair_bag(bag)
    (topic,) = topics_of(bag).values()
    assert topic['type_description_hash'] == POINT_HASH
    assert topic['serialization_format'] == 'cdr'
    assert yaml.safe_load(topic['offered_qos_profiles'])[0]['durability'] == 1
    conns, xs = rosbags_read(bag)
    assert conns['/points'][:3] == (POINT_HASH, (LATCHED,), 'cdr')
    assert 0 < len(xs) == len(recovered) == report.message_count == mcap_count(bag) < 400
    # and the repaired bag is now complete: a second repair changes nothing
    before = bag_bytes(bag)
    assert not repair_bag(bag).changed and bag_bytes(bag) == before


def test_killed_bag_whose_channels_lack_the_hash_takes_it_from_the_old_metadata(tmp_path):
    """A metadata.yaml left behind (from an earlier flush, counts behind) states the hash
    that the channels do not carry; the repair keeps it, QoS and format from the channel."""
    bag = tmp_path / 'old'
    rosbags_bag(bag, 8)  # its metadata.yaml: /points with the hash
    (bag / 'old.mcap').unlink()
    rosbag2_style_killed_file(bag / 'old_0.mcap', 400, channel_hash=False)
    recovered = ours(bag)
    report = repair_bag(bag, keep_original=False)
    assert report.rewritten == [bag / 'old_0.mcap']
    topics = topics_of(bag)
    assert set(topics) == {'/points'}  # the stale /plain entry is gone: no channel has it
    assert topics['/points']['type_description_hash'] == POINT_HASH
    assert topics['/points']['count'] == len(recovered) > 0
    conns, xs = rosbags_read(bag)
    assert conns['/points'][:3] == (POINT_HASH, (LATCHED,), 'cdr')
    assert len(xs) == len(recovered) == report.message_count == mcap_count(bag)


def test_split_foreign_bag_missing_its_metadata_takes_the_hash_from_a_finished_file(tmp_path):
    """A split bag killed in its second file, no metadata.yaml: the first, finished file's
    rosbag2 record (rosbags puts one in every file, as rosbag2 does) states the hash the
    second file's channel lacks."""
    bag = tmp_path / 'split'
    rosbags_bag(tmp_path / 'first', 9)
    bag.mkdir()
    shutil.copy(tmp_path / 'first' / 'first.mcap', bag / 'split_0.mcap')
    first = (bag / 'split_0.mcap').read_bytes()
    rosbag2_style_killed_file(bag / 'split_1.mcap', 400, channel_hash=False)
    recovered = ours(bag)
    report = repair_bag(bag)
    assert report.rewritten == [bag / 'split_1.mcap']
    assert (bag / 'split_0.mcap').read_bytes() == first
    assert topics_of(bag)['/points']['type_description_hash'] == POINT_HASH
    conns, xs = rosbags_read(bag)
    assert conns['/points'][0] == POINT_HASH
    assert len(xs) == len(recovered) == mcap_count(bag) == report.message_count > 300


def test_serialization_format_comes_from_the_channel(tmp_path):
    """A channel that is not CDR keeps its encoding in the rebuilt metadata.yaml (the old
    repair wrote 'cdr' for every topic); mcap reads the repaired file."""
    bag = tmp_path / 'mixed'
    bag.mkdir()
    stream = io.BytesIO()
    writer = McapWriter(stream, chunk_size=1024)
    writer.start(profile='', library='another tool')
    schema = writer.register_schema('Note', 'jsonschema', b'{"type": "object"}')
    channel = writer.register_channel('/notes', 'json', schema)
    for i in range(200):
        writer.add_message(channel, 10**9 + i, b'{"i": %d}' % i, 10**9 + i, i)
    (bag / 'mixed_0.mcap').write_bytes(stream.getvalue())  # never finished
    report = repair_bag(bag)
    (topic,) = topics_of(bag).values()
    assert topic['serialization_format'] == 'json' and topic['type'] == 'Note'
    with open(bag / 'mixed_0.mcap', 'rb') as f:  # the indexed reader: footer and summary
        reader = make_reader(f)
        n = sum(1 for _ in reader.iter_messages())
        assert reader.get_summary().statistics.message_count == n
    assert 0 < report.message_count == n == topic['count'] < 200
