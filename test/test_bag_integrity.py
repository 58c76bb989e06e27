"""Bags you can trust (issue 21): a chunk failing its CRC is skipped and named (file, byte,
messages lost per topic); the scoring commands refuse such a bag with their own exit code unless
--allow-corrupt, and then record what was skipped; bag repair keeps what checks and says what was
lost; warnings are one line; bag info reads bags rosbag2 wrote (split files, no metadata.yaml).

Independent checks: the mcap library's own CRC validation (``make_reader(validate_crcs=True)``)
says the corruptions are real and the repairs valid; rosbag2's metadata.yaml and the mcap
library's counts say what bag info must print.
"""
from __future__ import annotations

import io
import json
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from sdc_guidance.app.cli import main as cli_main
from sdc_guidance.bag.integrity import verify_bag
from sdc_guidance.bag.mcap_scan import scan_file
from sdc_guidance.bag.message_definitions import get_message_definition
from sdc_guidance.bag.playback import BagPlayer
from sdc_guidance.bag.reader import read_messages
from sdc_guidance.errors import CORRUPT_BAG_EXIT_CODE, CorruptBagWarning, TruncatedBagWarning
from small_bags import robot_stack_bag

ROSBAG2 = Path(__file__).parent / 'data' / 'rosbag2'
#: messages of robot_stack_bag: 200 odom, 200 cmd_vel, 80 observations
TOTAL = 480


@pytest.fixture(scope='module')
def base(tmp_path_factory) -> Path:
    return robot_stack_bag(tmp_path_factory.mktemp('base') / 'bag')


def only_file(bag: Path) -> Path:
    (path,) = bag.glob('*.mcap')
    return path


def damaged_copy(bag: Path, out: Path, offset: int, data: bytes) -> Path:
    """A copy of ``bag`` with ``data`` written over its file at ``offset``."""
    shutil.copytree(bag, out)
    path = only_file(out)
    raw = bytearray(path.read_bytes())
    raw[offset:offset + len(data)] = data
    path.write_bytes(bytes(raw))
    return out


def mcap_library_error(bag: Path) -> str:
    """What the mcap library's own CRC check says of the bag's files, ``''`` if it passes."""
    for path in sorted(bag.glob('*.mcap')):
        try:
            with open(path, 'rb') as stream:
                for _ in make_reader(stream, validate_crcs=True).iter_messages():
                    pass
        except Exception as exc:  # noqa: BLE001 - whatever the library raises is its verdict
            return f'{path.name}: {exc}'
    return ''


def mcap_library_count(path: Path) -> int:
    with open(path, 'rb') as stream:
        return sum(1 for _ in make_reader(stream, validate_crcs=True).iter_messages())


@pytest.fixture
def bad(base, tmp_path):
    """The bag with one byte flipped in the middle of its second chunk, and that chunk."""
    span = scan_file(only_file(base)).chunks[1]
    at = span.offset + span.length // 2
    byte = only_file(base).read_bytes()[at]
    bag = damaged_copy(base, tmp_path / 'bad', at, bytes([byte ^ 0x10]))
    assert 'crc' in mcap_library_error(bag).lower()     # a real CRC failure, as mcap says
    return bag, span


def lost_of(span, bag: Path) -> dict[str, int]:
    scan = scan_file(only_file(bag))
    return {scan.topic(c): n for c, n in span.counts.items()}


def test_a_chunk_failing_its_crc_is_skipped_and_named(bad, recwarn):
    bag, span = bad
    with pytest.warns(CorruptBagWarning) as caught:
        messages = list(read_messages(bag))
    assert len(messages) == TOTAL - sum(span.counts.values()) > 0
    (warning,) = [w for w in caught if issubclass(w.category, CorruptBagWarning)]
    text = str(warning.message)
    assert only_file(bag).name in text and f'chunk at byte {span.offset} fails its CRC' in text
    for topic, n in lost_of(span, bag).items():
        assert f'{topic} {n}' in text
    integrity = verify_bag(bag)
    assert integrity.corrupt and integrity.lost() == lost_of(span, bag)


def test_scoring_commands_refuse_a_corrupt_bag_with_their_own_exit_code(bad, tmp_path, capsys):
    bag, span = bad
    for argv in (['summarize', str(bag), '--steady-start', '0'],
                 ['analyze', str(bag), '--no-plots', '--output', str(tmp_path / 'a')]):
        assert cli_main(argv) == CORRUPT_BAG_EXIT_CODE == 3
        out, err = capsys.readouterr()
        assert out == ''
        (line,) = err.splitlines()
        assert line.startswith('error: ') and f'chunk at byte {span.offset}' in line
        assert '--allow-corrupt' in line
    assert not (tmp_path / 'a' / 'metrics.json').exists()


def test_allow_corrupt_scores_what_is_intact_and_records_what_was_skipped(bad, tmp_path,
                                                                          capsys):
    bag, span = bad
    assert cli_main(['summarize', str(bag), '--steady-start', '0', '--allow-corrupt']) == 0
    out, err = capsys.readouterr()
    summary = json.loads(out)
    (part,) = summary['skipped']['parts']
    assert (part['file'], part['offset'], part['what']) == (only_file(bag).name, span.offset,
                                                            'chunk')
    assert part['messages_lost'] == summary['skipped']['messages_lost'] == lost_of(span, bag)
    odom_lost = lost_of(span, bag)['/odom']
    assert summary['samples'] <= 200 - odom_lost
    warned = [line for line in err.splitlines() if line.startswith('warning:')]
    assert len(warned) == 1 and f'chunk at byte {span.offset}' in warned[0]
    assert cli_main(['analyze', str(bag), '--no-plots', '--output', str(tmp_path / 'a'),
                     '--allow-corrupt']) == 0
    capsys.readouterr()
    metrics = json.loads((tmp_path / 'a' / 'metrics.json').read_text())
    assert metrics['skipped']['messages_lost'] == lost_of(span, bag)


def run_cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'sdc_guidance.app.cli', *argv],
                          capture_output=True, text=True, timeout=120)


def test_warnings_are_one_line_once_per_file_in_a_real_process(bad, base, tmp_path):
    """Python's warning format (``file.py:N: Category: ...`` and the echoed source line) never
    reaches the terminal; a corrupt file and a truncated file each warn once, though the
    command reads them several times."""
    bag, span = bad
    cut = tmp_path / 'cut'
    shutil.copytree(base, cut)
    raw = only_file(cut).read_bytes()
    only_file(cut).write_bytes(raw[:len(raw) * 2 // 3])   # a killed writer's file
    for folder, expected in ((bag, f'chunk at byte {span.offset} fails its CRC'),
                             (cut, 'ends early')):
        result = run_cli('summarize', str(folder), '--steady-start', '0', '--allow-corrupt')
        assert result.returncode == 0, result.stderr
        lines = result.stderr.splitlines()
        assert not any('Warning:' in line or '.py:' in line for line in lines), lines
        assert all(line.startswith(('warning: ', 'reference ')) for line in lines), lines
        (warned,) = [line for line in lines if line.startswith('warning: ')]
        assert expected in warned and only_file(folder).name in warned


def test_replay_skips_a_damaged_chunk_and_says_so(bad):
    bag, span = bad
    player = BagPlayer(bag)
    assert len(player.damaged) == 1 and f'chunk at byte {span.offset}' in player.damaged[0]
    played = sum(1 for _ in player.messages())
    assert played == TOTAL - sum(span.counts.values())


def test_repair_keeps_every_intact_chunk_and_says_what_was_lost(bad, capsys):
    bag, span = bad
    lost = lost_of(span, bag)
    assert cli_main(['bag', 'repair', str(bag)]) == 0
    out, _ = capsys.readouterr()
    kept = TOTAL - sum(lost.values())
    assert f'kept {kept} messages' in out
    for topic, n in lost.items():
        assert f'{topic} {n}' in out
    # valid by the mcap library's own check, and by ours
    assert mcap_library_error(bag) == ''
    assert mcap_library_count(only_file(bag)) == kept
    assert not verify_bag(bag).corrupt
    stated = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert stated['message_count'] == kept
    assert cli_main(['bag', 'repair', str(bag)]) == 0
    assert 'nothing to repair' in capsys.readouterr().out


# ------------------------------------------------------------------------------- bag info

def info_json(bag: Path, capsys) -> dict:
    assert cli_main(['bag', 'info', '--json', str(bag)]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize('name', ['cdr_test', 'talker'])
def test_bag_info_of_rosbag2_bags_agrees_with_their_metadata(name, capsys):
    bag = ROSBAG2 / name
    stated = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    info = info_json(bag, capsys)
    assert {t['name']: (t['type'], t['message_count'], t['serialization_format'])
            for t in info['topics']} == {
        e['topic_metadata']['name']: (e['topic_metadata']['type'], e['message_count'],
                                      e['topic_metadata']['serialization_format'])
        for e in stated['topics_with_message_count']}
    assert info['message_count'] == stated['message_count']
    assert info['start_ns'] == stated['starting_time']['nanoseconds_since_epoch']
    assert info['duration_ns'] == stated['duration']['nanoseconds']
    assert info['corrupt'] == info['incomplete'] == []
    assert cli_main(['bag', 'info', str(bag)]) == 0
    text = capsys.readouterr().out
    for entry in stated['topics_with_message_count']:
        meta = entry['topic_metadata']
        assert (f"Topic: {meta['name']} | Type: {meta['type']} | Count: "
                f"{entry['message_count']} | Serialization Format: cdr") in text


def test_bag_info_of_split_rosbag2_files_without_metadata(capsys):
    bag = ROSBAG2 / 'multiple_files'
    assert not (bag / 'metadata.yaml').exists()
    files = sorted(bag.glob('*.mcap'))
    counts = [mcap_library_count(p) for p in files]
    info = info_json(bag, capsys)
    assert [f['path'] for f in info['files']] == [p.name for p in files]
    assert [f['message_count'] for f in info['files']] == counts
    (topic,) = info['topics']
    assert (topic['name'], topic['type'], topic['message_count']) == (
        '/chatter', 'std_msgs/msg/String', sum(counts))
    assert info['compression']['chunks'] == ['zstd']
    assert 'reliable' in cli_bag_info_text(bag, capsys)
    # one file of it alone
    info = info_json(files[1], capsys)
    assert info['message_count'] == counts[1]


def cli_bag_info_text(bag: Path, capsys) -> str:
    assert cli_main(['bag', 'info', str(bag)]) == 0
    return capsys.readouterr().out


QOS = ('- history: 1\n  depth: 10\n  reliability: 1\n  durability: 1\n  deadline:\n'
       '    sec: 0\n    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n  liveliness: 1\n'
       '  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n'
       '  avoid_ros_namespace_conventions: false')


def rosbag2_shaped_file(path: Path, first: int, n: int) -> None:
    """One split file as rosbag2_storage_mcap writes it: profile ros2, zstd chunks with CRCs,
    channels carrying offered_qos_profiles and topic_type_hash, a ``rosbag2`` metadata record
    holding the serialized metadata (with ros_distro)."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    stream = io.BytesIO()
    writer = Writer(stream, chunk_size=2048, compression=CompressionType.ZSTD)
    writer.start(profile='ros2', library='libmcap 1.4.0')
    schema = writer.register_schema('std_msgs/msg/String', 'ros2msg',
                                    get_message_definition('std_msgs/msg/String').encode())
    channel = writer.register_channel('/talk', 'cdr', schema, {
        'offered_qos_profiles': QOS, 'topic_type_hash': 'RIHS01_' + '0' * 64})
    for i in range(first, first + n):
        t = 10**9 + i * 10**7
        writer.add_message(channel, t, serialize_message(String(data=f'hello {i}')), t, i)
    writer.add_metadata('rosbag2', {'serialized_metadata': yaml.safe_dump(
        {'version': 9, 'ros_distro': 'jazzy', 'storage_identifier': 'mcap'})})
    writer.finish()
    path.write_bytes(stream.getvalue())


def test_bag_info_of_a_rosbag2_shaped_split_bag_corrupt_in_one_file(tmp_path, capsys):
    bag = tmp_path / 'talk'
    bag.mkdir()
    rosbag2_shaped_file(bag / 'talk_0.mcap', 0, 300)
    rosbag2_shaped_file(bag / 'talk_1.mcap', 300, 200)
    info = info_json(bag, capsys)
    assert info['ros_distro'] == 'jazzy' and info['message_count'] == 500
    assert info['topics'][0]['name'] == '/talk'
    assert 'Offered QoS: reliable, transient_local, keep_last 10' in cli_bag_info_text(bag,
                                                                                       capsys)
    # zero the compressed data of the second file's second chunk: named, the rest counted
    span = scan_file(bag / 'talk_1.mcap').chunks[1]
    raw = bytearray((bag / 'talk_1.mcap').read_bytes())
    raw[span.offset + 64:span.offset + span.length - 8] = bytes(span.length - 72)
    (bag / 'talk_1.mcap').write_bytes(bytes(raw))
    assert mcap_library_error(bag) != ''
    info = info_json(bag, capsys)
    (line,) = info['corrupt']
    assert line.startswith('talk_1.mcap: chunk at byte ') and str(span.offset) in line
    lost = sum(span.counts.values())
    assert info['messages_lost'] == {'/talk': lost}
    assert info['message_count'] == 500 - lost
    assert 'Problems:' in cli_bag_info_text(bag, capsys)


def test_a_rosbag2_bag_with_a_damaged_zstd_chunk_is_refused_then_repaired(tmp_path, capsys):
    bag = tmp_path / 'multiple_files'
    shutil.copytree(ROSBAG2 / 'multiple_files', bag)
    first = bag / 'multiple_files_0.mcap'
    count = mcap_library_count(first)
    raw = bytearray(first.read_bytes())
    raw[4000:4512] = bytes(512)
    first.write_bytes(bytes(raw))
    assert mcap_library_error(bag) != ''
    integrity = verify_bag(bag)
    assert integrity.lost() == {'/chatter': count}
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', CorruptBagWarning)
        assert sum(1 for _ in read_messages(bag)) == 3177 - count
    assert cli_main(['bag', 'repair', str(bag)]) == 0
    assert f'/chatter {count}' in capsys.readouterr().out
    assert mcap_library_error(bag) == ''
    info = info_json(bag, capsys)
    assert info['message_count'] == 3177 - count and info['corrupt'] == []
    assert (bag / 'metadata.yaml').is_file()


def test_bag_info_says_a_file_ends_early(base, tmp_path, capsys):
    bag = tmp_path / 'cut'
    shutil.copytree(base, bag)
    raw = only_file(bag).read_bytes()
    only_file(bag).write_bytes(raw[:len(raw) // 2])
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', TruncatedBagWarning)
        readable = sum(1 for _ in read_messages(bag))
    info = info_json(bag, capsys)
    (line,) = info['incomplete']
    assert line.startswith(only_file(bag).name) and 'ends early' in line
    assert info['corrupt'] == [] and info['message_count'] == readable > 0


# ------------------------------------------------------------- every consumer says it once

def test_replay_command_says_once_what_it_skips(bad):
    """``sdc-guidance replay`` of a bag with a damaged chunk: one warning line on stderr
    (the replay node's, before playback), the report naming what was skipped; no other
    mention, no traceback."""
    bag, span = bad
    result = run_cli('replay', str(bag), '--rate', '50')
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr
    said = [line for line in result.stderr.splitlines() if f'chunk at byte {span.offset}' in line]
    assert len(said) == 1 and 'WARN' in said[0], result.stderr
    assert 'skipped what is damaged in bag_0.mcap' in result.stdout      # the final report


def test_rerun_refuses_or_says_once_what_it_skips(bad, tmp_path, capsys, monkeypatch):
    """``rerun`` reads the recorded bag for its inputs and commands: refused (exit 3, one
    line) without --allow-corrupt; with it, one warning line and the report's ``skipped``
    (the run itself is stubbed here: no process starts)."""
    from sdc_guidance.app import scenario_run

    bag, span = bad
    params = tmp_path / 'tracker.yaml'
    params.write_text('/**:\n  ros__parameters:\n    speed: 12.0\n')
    contexts = []

    def stand_in(scenario, **kwargs):
        contexts.append(kwargs['context'])
        return {'status': 'ok', 'within_tolerance': True, 'rerun_bag': str(tmp_path / 'r')}
    monkeypatch.setattr(scenario_run, 'run_scenario', stand_in)
    argv = ['rerun', str(bag), '--tracker-params', str(params), '--output', str(tmp_path / 'o')]
    assert cli_main(argv) == CORRUPT_BAG_EXIT_CODE
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith('error: ') and f'chunk at byte {span.offset}' in line
    assert contexts == []
    cli_main([*argv, '--allow-corrupt'])
    err = capsys.readouterr().err
    said = [line for line in err.splitlines() if f'chunk at byte {span.offset}' in line]
    assert len(said) == 1 and said[0].startswith('warning: '), err
    (context,) = contexts
    lost = lost_of(span, bag)
    assert context['inputs_replayed'] == {'/odom': 200 - lost['/odom'],
                                          '/target/observation': 80 - lost.get(
                                              '/target/observation', 0)}
    report = json.loads((tmp_path / 'o' / 'rerun.json').read_text())
    assert report['skipped']['messages_lost'] == lost
