"""Killed recordings made whole again, bounded loss, and the record controls (split,
compression, snapshot) -- each checked with independent readers (rosbags' ``AnyReader``,
``mcap.reader.make_reader``) besides our own, and with a writer killed by SIGKILL.
"""
from __future__ import annotations

import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest
import rclpy
import yaml
from geometry_msgs.msg import PointStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from std_srvs.srv import Trigger

from sdc_guidance.bag import McapBagWriter, TruncatedBagWarning, read_messages
from sdc_guidance.bag.reader import topic_info
from sdc_guidance.bag.repair import bag_needs_repair, repair_bag
from sdc_guidance.bag.snapshot import SnapshotBuffer
from sdc_guidance.bag.writer import DEFAULT_FLUSH_INTERVAL_S
from sdc_guidance.app.cli import main as cli_main
from ros_helpers import sigkill_participant
from test_bag import (assert_only_rosbag2_files, child_env, make_point, ready_file,
                      start_recorder, wait_until, write_sample_bag, write_script)

#: Documented bound on what a SIGKILL loses with the default flush interval (docs/bags.md).
LOSS_BOUND_S = 1.0
assert DEFAULT_FLUSH_INTERVAL_S <= LOSS_BOUND_S / 2


def ours(bag: Path) -> list:
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', TruncatedBagWarning)
        return list(read_messages(bag))


def rosbags_messages(bag: Path) -> list[tuple[str, int, object]]:
    """Every message as rosbags decodes it from the directory (metadata.yaml + files)."""
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        got = [(c.topic, t, reader.deserialize(raw, c.msgtype))
               for c, t, raw in reader.messages()]
    assert sum(counts.values()) == len(got)
    return got


def mcap_count(bag: Path) -> int:
    """Messages of every file via the mcap library's indexed reader (needs a footer),
    each decoded by mcap_ros2 from the stored schema."""
    total = 0
    for path in sorted(bag.glob('*.mcap')):
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            assert summary is not None and summary.statistics is not None
            n = sum(1 for _ in reader.iter_decoded_messages())
            assert n == summary.statistics.message_count
            total += n
    return total


def kill_writer_script(tmp_path: Path, bag_dir: Path, **writer_args) -> subprocess.Popen:
    """A process writing PointStamped i with log time = wall time, 1 ms apart, forever."""
    script = write_script(tmp_path, f"""
        import time
        from geometry_msgs.msg import PointStamped
        from rclpy.serialization import serialize_message
        from sdc_guidance.bag import McapBagWriter

        bag = McapBagWriter({str(bag_dir)!r}, **{writer_args!r})
        bag.add_topic('/points', 'geometry_msgs/msg/PointStamped')
        msg = PointStamped()
        i = 0
        while True:
            msg.point.x = float(i)
            bag.write('/points', serialize_message(msg), time.time_ns())
            i += 1
            time.sleep(0.001)
    """)
    return subprocess.Popen([sys.executable, str(script)], env=child_env(),
                            stderr=subprocess.PIPE)


def run_then_kill(proc: subprocess.Popen, bag_dir: Path, seconds: float) -> int:
    """Let the writer run ``seconds`` after its bag appears, SIGKILL it; the kill time, ns."""
    deadline = time.monotonic() + 30.0
    while not (bag_dir / 'metadata.yaml').exists():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline
        time.sleep(0.02)
    time.sleep(seconds)
    killed_at = time.time_ns()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    proc.stderr.close()
    return killed_at


@pytest.mark.timing    # the loss is bounded in wall time (LOSS_BOUND_S)
@pytest.mark.parametrize('writer_args', [{}, {'compression': 'lz4', 'max_bag_size': 40_000}],
                         ids=['default', 'lz4-split'])
def test_killed_writer_loses_at_most_the_flush_window_and_repairs(tmp_path, writer_args):
    bag_dir = tmp_path / 'killed'
    killed_at = run_then_kill(kill_writer_script(tmp_path, bag_dir, **writer_args), bag_dir, 2.5)
    # other tools refuse the unrepaired bag (no footer), which is what repair is for
    assert bag_needs_repair(bag_dir)
    with pytest.raises(Exception):
        rosbags_messages(bag_dir)
    recovered = ours(bag_dir)
    before = {p.name: p.read_bytes() for p in bag_dir.glob('*.mcap')}

    report = repair_bag(bag_dir)

    assert report.rewritten  # at least the file being written at the kill
    # the original bytes of a rewritten file are kept beside it, untouched
    for path in report.rewritten:
        assert (bag_dir / (path.name + '.orig')).read_bytes() == before[path.name]
    assert not bag_needs_repair(bag_dir)
    # every message is kept, in order, as our reader recovered it from the killed bag
    xs = [m.msg.point.x for m in recovered]
    assert xs == [float(i) for i in range(len(xs))]
    got = rosbags_messages(bag_dir)
    assert [m.point.x for _, _, m in got] == xs
    assert mcap_count(bag_dir) == len(xs) == report.message_count
    # bounded loss: everything logged more than LOSS_BOUND_S before the kill survived
    assert got[-1][1] >= killed_at - int(LOSS_BOUND_S * 1e9), \
        f'lost {(killed_at - got[-1][1]) / 1e9:.3f} s'
    info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == len(xs)
    (topic,) = info['topics_with_message_count']
    assert topic['topic_metadata']['type'] == 'geometry_msgs/msg/PointStamped'
    assert sorted(info['relative_file_paths']) == sorted(before)
    assert sum(f['message_count'] for f in info['files']) == len(xs)
    if writer_args:
        assert len(before) > 1
    # a second repair finds nothing to rewrite
    assert repair_bag(bag_dir).rewritten == []


def test_repair_keeps_every_complete_record_of_any_cut(tmp_path):
    """Cuts anywhere in a file (inside chunks, the summary, the footer): the repaired bag
    holds exactly what our reader recovers, and rosbags and mcap read it."""
    source = tmp_path / 'sample'
    written = write_sample_bag(source)
    data = (source / 'sample_0.mcap').read_bytes()
    for k, cut in enumerate([0, 30, len(data) // 3, len(data) // 2 + 7, len(data) - 200,
                             len(data) - 1]):
        bag_dir = tmp_path / f'cut{k}'
        bag_dir.mkdir()
        (bag_dir / f'cut{k}_0.mcap').write_bytes(data[:cut])
        expected = [(m.topic, m.log_time_ns) for m in ours(bag_dir)]
        report = repair_bag(bag_dir, keep_original=False)
        assert not list(bag_dir.glob('*.orig'))
        assert report.message_count == len(expected)
        assert [(t, n) for t, n, _ in rosbags_messages(bag_dir)] == expected
        assert mcap_count(bag_dir) == len(expected)
        # the schemas and QoS strings survive: types as written
        if expected:
            assert {n: i.type_name for n, i in topic_info(bag_dir).items()}['/odom'] == \
                'nav_msgs/msg/Odometry'
    assert len(expected) == len(written)  # only the footer was cut


def test_cli_bag_repair(tmp_path, capsys):
    bag_dir = tmp_path / 'cli'
    write_sample_bag(bag_dir)
    (bag_dir / 'metadata.yaml').unlink()
    mcap_file = bag_dir / 'cli_0.mcap'
    mcap_file.write_bytes(mcap_file.read_bytes()[:-100])
    assert cli_main(['bag', 'repair', str(bag_dir), '--no-backup']) == 0
    out = capsys.readouterr().out
    assert 'rewrote cli_0.mcap' in out
    assert len(rosbags_messages(bag_dir)) == len(ours(bag_dir)) > 0
    assert cli_main(['bag', 'repair', str(tmp_path / 'missing')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'no bag directory' in err


# ---------------------------------------------------------------------- record controls


def _write_points(bag_dir: Path, n: int, step_ns: int, **writer_args) -> None:
    with McapBagWriter(bag_dir, **writer_args) as bag:
        bag.add_topic('/points', 'geometry_msgs/msg/PointStamped')
        for i in range(n):
            bag.write('/points', serialize_message(make_point(i)), 10**9 + i * step_ns)


@pytest.mark.parametrize('compression', ['zstd', 'lz4'])
def test_compressed_bag_is_read_by_rosbags_and_mcap(tmp_path, compression):
    bag_dir = tmp_path / compression
    _write_points(bag_dir, 3000, 10**6, compression=compression)
    plain_dir = tmp_path / 'none'
    _write_points(plain_dir, 3000, 10**6)
    assert (bag_dir / f'{compression}_0.mcap').stat().st_size < \
        0.8 * (plain_dir / 'none_0.mcap').stat().st_size
    with open(bag_dir / f'{compression}_0.mcap', 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert chunks and {c.compression for c in chunks} == {compression}
    assert [m.point.x for _, _, m in rosbags_messages(bag_dir)] == [float(i) for i in range(3000)]
    assert mcap_count(bag_dir) == 3000


def test_split_by_size_and_duration_names_and_lists_files(tmp_path):
    by_size = tmp_path / 'size'
    _write_points(by_size, 3000, 10**6, max_bag_size=50_000)
    by_time = tmp_path / 'time'
    _write_points(by_time, 300, 10**7, max_bag_duration=1.0)  # 3 s of log time
    for bag_dir, at_least in ((by_size, 3), (by_time, 3)):
        info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information']
        names = info['relative_file_paths']
        assert len(names) >= at_least
        assert names == [f'{bag_dir.name}_{i}.mcap' for i in range(len(names))]
        assert [f['path'] for f in info['files']] == names
        assert sum(f['message_count'] for f in info['files']) == info['message_count']
        assert sorted(p.name for p in bag_dir.glob('*.mcap')) == sorted(names)
        n = 3000 if bag_dir is by_size else 300
        assert [m.point.x for _, _, m in rosbags_messages(bag_dir)] == [float(i) for i in range(n)]
        assert mcap_count(bag_dir) == n
        assert [m.msg.point.x for m in ours(bag_dir)] == [float(i) for i in range(n)]
    for f in yaml.safe_load((by_time / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information']['files']:
        assert f['duration']['nanoseconds'] < 10**9
    sizes = [p.stat().st_size for p in by_size.glob('*.mcap')]
    assert max(sizes) < 50_000 + 2 * 64 * 1024  # a split comes at the next chunk boundary


def test_snapshot_buffer_keeps_the_last_window():
    buffer = SnapshotBuffer(1.0)
    for i in range(30):
        buffer.add('/a', b'x', i * 100_000_000)  # 10 Hz for 3 s
    taken = buffer.take()
    assert [m.log_time_ns for m in taken] == [i * 100_000_000 for i in range(19, 30)]
    assert len(buffer) == 0 and buffer.dropped == 19
    with pytest.raises(ValueError, match='snapshot duration'):
        SnapshotBuffer(0.0)


# ---------------------------------------------------------------------- recorder over DDS


def _publisher(ros_context, topic: str):
    node = rclpy.create_node('repair_test_publisher', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    return node, executor, node.create_publisher(PointStamped, topic, qos)


def test_sigkilled_recorder_bag_repaired_holds_what_was_published(tmp_path, ros_context):
    """Done-when of issue 16: after a SIGKILL and `bag repair`, rosbags reads >= 99 % of what
    was published up to the kill minus the flush window (here: every such message)."""
    bag_dir = tmp_path / 'rec'
    topic = '/repair_test/points'
    proc, log = start_recorder(tmp_path, '-p', f'output:={bag_dir}', '-p', f'topics:=[{topic}]',
                               '-p', 'compression:=zstd')
    node, executor, pub = _publisher(ros_context, topic)
    sent: list[int] = []
    try:
        wait_until(lambda: pub.get_subscription_count() >= 1, proc, log, 'subscription',
                   spin=lambda: executor.spin_once(timeout_sec=0.02))
        wait_until(ready_file(tmp_path).exists, proc, log, 'readiness file')
        start = time.monotonic()
        i = 0
        while time.monotonic() - start < 3.0:  # 200 Hz for 3 s
            pub.publish(make_point(i))
            sent.append(time.time_ns())
            i += 1
            time.sleep(0.005)
        killed_at = time.time_ns()
        sigkill_participant(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
        executor.shutdown()
        node.destroy_node()
    assert bag_needs_repair(bag_dir)
    recovered = len(ours(bag_dir))
    report = repair_bag(bag_dir)
    got = rosbags_messages(bag_dir)
    assert len(got) == recovered == report.message_count
    xs = [m.point.x for _, _, m in got]
    assert xs == [float(k) for k in range(len(xs))], 'a gap or reordering'
    due = sum(1 for t in sent if t <= killed_at - int(LOSS_BOUND_S * 1e9))
    assert len(xs) >= 0.99 * due, f'{len(xs)} of {due} messages published before the window'
    assert len(xs) >= due  # in fact none is missing
    assert mcap_count(bag_dir) == len(xs)


@pytest.mark.parametrize('stop', [signal.SIGINT, signal.SIGKILL], ids=['sigint', 'sigkill'])
def test_recorder_snapshot_and_split_parameters(tmp_path, ros_context, stop):
    bag_dir = tmp_path / 'snap'
    topic = '/repair_test/snap'
    proc, log = start_recorder(tmp_path, '-p', f'output:={bag_dir}', '-p', f'topics:=[{topic}]',
                               '-p', 'snapshot_duration:=0.5', '-p', 'max_bag_duration:=0.2')
    node, executor, pub = _publisher(ros_context, topic)
    client = node.create_client(Trigger, '/recorder/snapshot')
    try:
        wait_until(lambda: pub.get_subscription_count() >= 1, proc, log, 'subscription',
                   spin=lambda: executor.spin_once(timeout_sec=0.02))
        wait_until(client.service_is_ready, proc, log, 'snapshot service',
                   spin=lambda: executor.spin_once(timeout_sec=0.02))
        for i in range(150):  # 100 Hz for 1.5 s: only the last 0.5 s is kept
            pub.publish(make_point(i))
            time.sleep(0.01)
        assert pub.wait_for_all_acked(Duration(seconds=10))
        time.sleep(0.3)  # the recorder handles the queued messages before the request
        future = client.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=20)
        assert future.result() is not None and future.result().success
        for i in range(150, 160):
            pub.publish(make_point(i))   # after the snapshot: buffered, never asked for
        assert pub.wait_for_all_acked(Duration(seconds=10))
    finally:
        try:
            if stop == signal.SIGKILL:
                returncode = sigkill_participant(proc)
            else:
                proc.send_signal(stop)
                returncode = proc.wait(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
            executor.shutdown()
            node.destroy_node()
    if stop == signal.SIGKILL:
        # a snapshot is flushed when the service answers: a kill afterwards loses none of it
        assert returncode == -signal.SIGKILL
        assert bag_needs_repair(bag_dir)
        repair_bag(bag_dir)
    else:
        assert returncode == 0, log.read_text()
        assert_only_rosbag2_files(bag_dir)
    got = rosbags_messages(bag_dir)
    xs = [m.point.x for _, _, m in got]
    # the window: the newest messages, within 0.5 s of receive (log) time of the last one
    assert 10 <= len(xs) < 150, xs
    assert got[-1][1] - got[0][1] <= 500_000_000
    assert xs == [float(k) for k in range(150 - len(xs), 150)]
    assert mcap_count(bag_dir) == len(xs)
    assert 'snapshot: wrote' in log.read_text()
    # the snapshot is split like any recording: 0.2 s of log time per file
    files = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['relative_file_paths']
    assert len(files) >= 2 and set(files) == {p.name for p in bag_dir.glob('*.mcap')}


@pytest.mark.parametrize('setting, named', [('compression:=gzip', "'compression'"),
                                            ('max_bag_duration:=-1.0', "'max_bag_duration'")])
def test_recorder_bad_record_control_stops_startup_naming_it(tmp_path, ros_domain, setting,
                                                              named):
    proc, log = start_recorder(tmp_path, '-p', f'output:={tmp_path / "bad"}', '-p', setting)
    assert proc.wait(timeout=30) == 2
    lines = [line for line in log.read_text().splitlines() if 'FATAL' in line]
    assert len(lines) == 1 and named in lines[0]
    assert not (tmp_path / 'bad').exists()
