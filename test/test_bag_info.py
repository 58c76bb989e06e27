"""``bag info`` and the reader on bags other writers wrote (issue 21): rosbag2's own split
bag with ``metadata.yaml`` and its bag with service events (test/data/rosbag2), and bags
``rosbags`` writes with rosbag2's zstd file and message compression; damage inside a
file-compressed split is found, and repair keeps the split compressed."""
from __future__ import annotations

import io
import json
import shutil
import warnings
from pathlib import Path

import pytest
import yaml
import zstandard
from mcap.reader import make_reader

from sdc_guidance.app.cli import main as cli_main
from sdc_guidance.bag.integrity import verify_bag
from sdc_guidance.bag.playback import BagPlayer
from sdc_guidance.bag.reader import read_messages
from sdc_guidance.errors import CORRUPT_BAG_EXIT_CODE, CorruptBagWarning

ROSBAG2 = Path(__file__).parent / 'data' / 'rosbag2'


def info_json(bag: Path, capsys) -> dict:
    assert cli_main(['bag', 'info', '--json', str(bag)]) == 0
    out, err = capsys.readouterr()
    assert err == ''
    return json.loads(out)


def info_text(bag: Path, capsys) -> str:
    assert cli_main(['bag', 'info', str(bag)]) == 0
    return capsys.readouterr().out


def stated(bag: Path) -> dict:
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def test_rosbag2_split_bag_with_metadata(capsys):
    bag = ROSBAG2 / 'wbag'
    meta = stated(bag)
    info = info_json(bag, capsys)
    assert [f['path'] for f in info['files']] == meta['relative_file_paths']
    assert {t['name']: (t['type'], t['message_count']) for t in info['topics']} == {
        e['topic_metadata']['name']: (e['topic_metadata']['type'], e['message_count'])
        for e in meta['topics_with_message_count']}
    assert info['message_count'] == meta['message_count'] == 6074
    assert info['corrupt'] == info['incomplete'] == info['missing_files'] == []
    # per file, what the mcap library counts
    for entry in info['files']:
        with open(bag / entry['path'], 'rb') as stream:
            assert entry['message_count'] == sum(
                1 for _ in make_reader(stream, validate_crcs=True).iter_messages())
    text = info_text(bag, capsys)
    assert 'Files:             wbag_0.mcap\n                   wbag_1.mcap\n' in text
    assert 'Topic: AAA | Type: std_msgs/msg/String | Count: 804 | Serialization Format: cdr' \
        in text


def test_rosbag2_bag_with_service_events_lists_them_apart(capsys):
    """As ``ros2 bag info``: service event topics under Service information, not counted
    in Messages."""
    bag = ROSBAG2 / 'bag_with_topics_and_service_events'
    meta = stated(bag)
    info = info_json(bag, capsys)
    events = {e['topic_metadata']['name']: e['message_count']
              for e in meta['topics_with_message_count']
              if e['topic_metadata']['name'].endswith('/_service_event')}
    assert {s['name']: s['message_count'] for s in info['services']} == events
    assert info['message_count'] == meta['message_count'] - sum(events.values()) == 2
    text = info_text(bag, capsys)
    assert 'Service:           2\n' in text
    assert ('Service information: Service: /test_service1 | Type: test_msgs/srv/BasicTypes | '
            'Event Count: 4 | Serialization Format: cdr') in text
    assert 'Topic: /test_topic1 | Type: test_msgs/msg/Strings | Count: 1 |' in text


def rosbags_bag(path: Path, mode: str, n: int = 300) -> Path:
    """A bag written by rosbags (an independent rosbag2 writer) with rosbag2's zstd
    compression in ``mode`` ('file': the split is one zstd frame, 'message': each message
    is), MCAP storage."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    string = store.types['std_msgs/msg/String']
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(getattr(CompressionMode, mode.upper()), CompressionFormat.ZSTD)
    writer.open()
    connection = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=store)
    for i in range(n):
        writer.write(connection, 10**9 + i * 10**7,
                     store.serialize_cdr(string(data=f'hello {i}'), 'std_msgs/msg/String'))
    writer.close()
    return path


@pytest.mark.parametrize('mode', ['file', 'message'])
def test_zstd_compressed_bags_are_read_like_any_other(mode, tmp_path, capsys):
    bag = rosbags_bag(tmp_path / mode, mode)
    meta = stated(bag)
    names = meta['relative_file_paths']
    assert names[0].endswith('.mcap.zstd' if mode == 'file' else '.mcap')
    info = info_json(bag, capsys)
    assert [f['path'] for f in info['files']] == names
    assert info['compression']['format'] == 'zstd' and info['compression']['mode'] == mode
    assert info['message_count'] == 300 and info['corrupt'] == []
    assert info['bag_size'] == sum((bag / n).stat().st_size for n in names)
    assert f'rosbag2 zstd ({mode})' in info_text(bag, capsys)
    with warnings.catch_warnings():
        warnings.simplefilter('error', CorruptBagWarning)
        messages = list(read_messages(bag))
    assert [m.msg.data for m in messages[:2]] == ['hello 0', 'hello 1'] and len(messages) == 300
    # replay republishes plain CDR, not the compressed frames
    played = [m.data for m in BagPlayer(bag).messages()]
    assert len(played) == 300 and all(d[:2] == b'\x00\x01' for d in played)
    assert cli_main(['bag', 'repair', str(bag)]) == 0
    assert 'nothing to repair' in capsys.readouterr().out


def test_damage_inside_a_file_compressed_split_is_found_and_repaired(tmp_path, capsys):
    bag = rosbags_bag(tmp_path / 'file', 'file', n=60000)
    (path,) = bag.glob('*.mcap.zstd')
    with open(path, 'rb') as stream:
        plain = bytearray(zstandard.ZstdDecompressor().stream_reader(stream).read())
    # garbage over the middle of the MCAP bytes, compressed again: the zstd frame is
    # sound, the MCAP inside is not
    middle = len(plain) // 2
    plain[middle:middle + 512] = bytes(range(256)) * 2
    path.write_bytes(zstandard.ZstdCompressor().compress(bytes(plain)))
    integrity = verify_bag(bag)
    assert integrity.corrupt
    assert cli_main(['summarize', str(bag)]) == CORRUPT_BAG_EXIT_CODE
    (line,) = capsys.readouterr().err.splitlines()
    assert path.name in line and 'corrupt' in line
    info = info_json(bag, capsys)
    assert info['corrupt'][0].startswith(path.name)
    readable = info['message_count']
    assert 0 < readable < 60000
    assert cli_main(['bag', 'repair', str(bag)]) == 0
    out = capsys.readouterr().out
    assert f'kept {readable} messages' in out and 'lost' in out
    # still one zstd frame holding a complete MCAP file the mcap library validates
    with open(path, 'rb') as stream:
        repaired = zstandard.ZstdDecompressor().stream_reader(stream).read()
    count = sum(1 for _ in make_reader(io.BytesIO(repaired), validate_crcs=True)
                .iter_messages())
    assert count == readable
    assert not verify_bag(bag).corrupt
    assert stated(bag)['message_count'] == readable
    assert stated(bag)['compression_mode'] == 'file'


def test_a_cut_file_compressed_split_is_incomplete_not_unreadable(tmp_path, capsys):
    bag = rosbags_bag(tmp_path / 'file', 'file', n=60000)
    (path,) = bag.glob('*.mcap.zstd')
    raw = path.read_bytes()
    path.write_bytes(raw[:len(raw) * 2 // 3])
    info = info_json(bag, capsys)
    assert info['incomplete'] and info['incomplete'][0].startswith(path.name)
    assert 0 < info['message_count'] < 60000


def test_a_damaged_message_frame_is_skipped_and_named(tmp_path, capsys):
    bag = rosbags_bag(tmp_path / 'message', 'message')
    shutil.copytree(bag, tmp_path / 'copy')
    bag = tmp_path / 'copy'
    (path,) = bag.glob('*.mcap')
    raw = bytearray(path.read_bytes())
    # the zstd magic of one message's frame (the chunks carry no CRC: rosbags writes none)
    at = raw.index(b'\x28\xb5\x2f\xfd', len(raw) // 3)
    raw[at + 4] ^= 0xff
    raw[at + 5] ^= 0xff
    path.write_bytes(bytes(raw))
    with pytest.warns(CorruptBagWarning, match='zstd message compression is damaged'):
        messages = list(read_messages(bag))
    assert len(messages) < 300
