"""Read rosbag2 MCAP bags, including ones whose recorder was killed mid-run.

A cleanly closed MCAP file ends with a summary and footer that index every chunk; a
file left by a killed recorder has neither and may end inside a chunk.  The reader
uses the index when it is there and otherwise scans the file from the start, stopping
with a :class:`TruncatedBagWarning` at the first record it cannot read, so everything
up to the last complete chunk is still available.

This module never imports rclpy: messages are decoded by ``mcap_ros2`` from the
``ros2msg`` schemas stored in the file.
"""
from __future__ import annotations

import heapq
import io
import os
import re
import warnings
from collections.abc import Callable, Iterable, Iterator
from operator import attrgetter
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple, Optional

import yaml
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

__all__ = ['BagMessage', 'RawBagMessage', 'TopicInfo', 'TruncatedBagWarning', 'bag_files',
           'read_messages', 'read_raw_messages', 'topic_info', 'topic_types']

_MCAP_MAGIC = b'\x89MCAP0\r\n'

_RawMessage = tuple[Optional[Schema], Channel, Message]


class TruncatedBagWarning(UserWarning):
    """A bag file was not closed cleanly; only its readable prefix was returned."""


class BagMessage(NamedTuple):
    """One decoded message; unpacks as ``(topic, log_time_ns, msg)``."""

    topic: str
    log_time_ns: int
    msg: Any


class RawBagMessage(NamedTuple):
    """One message as stored: serialized bytes, not decoded."""

    topic: str
    log_time_ns: int
    #: The serialized message (CDR with its 4-byte encapsulation header for ROS 2 bags).
    data: bytes
    #: ``pkg/msg/Type`` from the channel's schema, ``''`` without schema.
    type_name: str
    #: Channel message encoding, ``'cdr'`` for ROS 2.
    message_encoding: str


class TopicInfo(NamedTuple):
    """What a bag says about one topic."""

    name: str
    #: ``pkg/msg/Type``, ``''`` for a channel without schema.
    type_name: str
    message_encoding: str
    #: rosbag2 ``offered_qos_profiles``: a YAML string (metadata version <= 8), a list of
    #: dicts (version 9), or ``''`` when the writer stored none.
    offered_qos_profiles: Any
    #: Messages on the topic (from the index, or counted while scanning a truncated file).
    message_count: int


def _index_suffix(path: Path) -> tuple[int, str]:
    """Sort key putting ``bag_2.mcap`` before ``bag_10.mcap`` as rosbag2 numbers splits."""
    match = re.search(r'_(\d+)$', path.stem)
    return (int(match.group(1)) if match else -1, path.name)


def bag_files(bag_path: str | os.PathLike[str]) -> list[Path]:
    """List the MCAP files of a bag.

    Parameters
    ----------
    bag_path : str or os.PathLike
        A ``.mcap`` file, or a bag directory.  A directory's ``metadata.yaml`` decides
        the files when present; without it (killed recorder) every ``*.mcap`` counts.

    Returns
    -------
    list of pathlib.Path
        Files in recording order.

    Raises
    ------
    FileNotFoundError
        If the path does not exist or holds no MCAP file.
    """
    path = Path(bag_path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise FileNotFoundError(f'no bag at {str(path)!r}')
    files = _files_from_metadata(path)
    if not files:
        files = sorted(path.glob('*.mcap'), key=_index_suffix)
    if not files:
        raise FileNotFoundError(f'bag directory {str(path)!r} holds no .mcap file')
    return files


def _files_from_metadata(directory: Path) -> list[Path]:
    """Files named by ``metadata.yaml`` that exist, or ``[]`` if it cannot tell."""
    metadata_path = directory / 'metadata.yaml'
    if not metadata_path.is_file():
        return []
    try:
        info = yaml.safe_load(metadata_path.read_text(encoding='utf-8'))
        names = info['rosbag2_bagfile_information']['relative_file_paths']
    except (yaml.YAMLError, KeyError, TypeError) as err:
        warnings.warn(
            f'ignoring unreadable {str(metadata_path)!r} ({err}); using the .mcap files found',
            stacklevel=3,
        )
        return []
    files = [directory / Path(name).name for name in names]
    return [f for f in files if f.is_file()]


def _has_footer(stream: BinaryIO) -> bool:
    """Whether the file ends in MCAP magic, i.e. its writer reached ``finish()``.

    Checking first keeps the seeking reader from parsing arbitrary chunk bytes of a
    truncated file as if they were a footer.
    """
    stream.seek(0, io.SEEK_END)
    size = stream.tell()
    if size < 2 * len(_MCAP_MAGIC):
        return False
    stream.seek(-len(_MCAP_MAGIC), io.SEEK_END)
    ends_with_magic = stream.read(len(_MCAP_MAGIC)) == _MCAP_MAGIC
    stream.seek(0)
    return ends_with_magic


def _warn_truncated(path: Path, reason: str) -> None:
    warnings.warn(f'{str(path)!r}: {reason}', TruncatedBagWarning, stacklevel=4)


_KILLED = 'its writer did not close it (killed run?)'


def _guarded(records: Iterator[Any], path: Path, cause: str = _KILLED) -> Iterator[Any]:
    """Yield from ``records`` until the first one that cannot be read, then stop.

    Parameters
    ----------
    records : iterator
        Records or messages from an mcap reader.
    path : pathlib.Path
        File being read, for the warning.
    cause : str
        Likely reason a record is unreadable, for the warning.
    """
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except EndOfFile:
            _warn_truncated(path, f'file ends early: {cause}; read up to its last complete record')
            return
        except Exception as err:  # noqa: BLE001 - any parse failure marks the end of usable data
            _warn_truncated(path, f'stopped at an unreadable record: {cause}; read everything '
                            f'before it [{type(err).__name__}: {err}]')
            return
        yield record


def _indexed_reader(stream: BinaryIO) -> SeekingReader | None:
    """A seeking reader if the file has a usable chunk index, else ``None``."""
    if not _has_footer(stream):
        return None
    try:
        reader = SeekingReader(stream)
        summary = reader.get_summary()
    except (McapError, ValueError, OSError, EOFError):
        return None
    if summary is None or not summary.chunk_indexes:
        return None
    return reader


def _scan_records(stream: BinaryIO, path: Path) -> Iterator[Any]:
    """All readable records of a file, in file order, tolerant of a missing end."""
    stream.seek(0)
    head = stream.read(len(_MCAP_MAGIC))
    # A short head is a file killed while starting; anything else must begin with the magic.
    if not _MCAP_MAGIC.startswith(head):
        raise ValueError(f'{str(path)!r} is not an MCAP file')
    stream.seek(0)
    yield from _guarded(iter(StreamReader(stream, validate_crcs=True).records), path)


def _scan_messages(
    stream: BinaryIO, path: Path, topics: frozenset[str] | None
) -> list[_RawMessage]:
    """Messages of a file without an index, sorted stably by log time."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    found: list[_RawMessage] = []
    for record in _scan_records(stream, path):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            channel = channels.get(record.channel_id)
            if channel is None:
                _warn_truncated(path, f'message on unknown channel {record.channel_id}; stopping')
                break
            if topics is None or channel.topic in topics:
                found.append((schemas.get(channel.schema_id), channel, record))
    # Stable: equal log times keep the order in which the recorder received them.
    found.sort(key=lambda item: item[2].log_time)
    return found


class _Decoders:
    """Per-file cache of ``mcap_ros2`` decoders, one per schema."""

    def __init__(self) -> None:
        self._factory = DecoderFactory()
        self._by_schema: dict[int, Callable[[bytes], Any]] = {}

    def decode(self, schema: Schema | None, channel: Channel, data: bytes) -> Any:
        key = schema.id if schema is not None else -1
        decoder = self._by_schema.get(key)
        if decoder is None:
            decoder = self._factory.decoder_for(channel.message_encoding, schema)
            if decoder is None:
                raise ValueError(
                    f'cannot decode topic {channel.topic!r}: message encoding '
                    f'{channel.message_encoding!r} with schema encoding '
                    f'{getattr(schema, "encoding", None)!r} is not ROS 2 CDR/ros2msg'
                )
            self._by_schema[key] = decoder
        return decoder(data)


def _file_raw_messages(path: Path, topics: frozenset[str] | None) -> Iterator[_RawMessage]:
    """Undecoded messages of one MCAP file in log-time order."""
    with open(path, 'rb') as stream:
        reader = _indexed_reader(stream)
        if reader is not None:
            raw: Iterable[_RawMessage] = _guarded(
                iter(reader.iter_messages(topics=topics, log_time_order=True)),
                path,
                cause='a chunk of the indexed file is damaged',
            )
        else:
            raw = _scan_messages(stream, path, topics)
        yield from raw


def _file_messages(path: Path, topics: frozenset[str] | None) -> Iterator[BagMessage]:
    """Decoded messages of one MCAP file in log-time order."""
    decoders = _Decoders()
    for schema, channel, message in _file_raw_messages(path, topics):
        yield BagMessage(
            channel.topic, message.log_time, decoders.decode(schema, channel, message.data)
        )


def _file_stored_messages(path: Path, topics: frozenset[str] | None) -> Iterator[RawBagMessage]:
    for schema, channel, message in _file_raw_messages(path, topics):
        yield RawBagMessage(channel.topic, message.log_time, bytes(message.data),
                            schema.name if schema is not None else '', channel.message_encoding)


def read_raw_messages(
    bag_path: str | os.PathLike[str],
    topics: Iterable[str] | str | None = None,
) -> Iterator[RawBagMessage]:
    """Iterate over the stored (serialized) messages of a bag in log-time order.

    Same files, order and truncation handling as :func:`read_messages`, without decoding,
    so messages can be republished byte for byte and types without a schema still pass.

    Parameters
    ----------
    bag_path : str or os.PathLike
        Bag directory or single ``.mcap`` file.
    topics : iterable of str or str, optional
        Only these topics; all when ``None``.

    Yields
    ------
    RawBagMessage

    Warns
    -----
    TruncatedBagWarning
        When a file was not closed cleanly; its readable prefix is still yielded.
    """
    wanted = None
    if topics is not None:
        wanted = frozenset([topics] if isinstance(topics, str) else topics)
    files = bag_files(bag_path)
    streams = [_file_stored_messages(path, wanted) for path in files]
    if len(streams) == 1:
        return streams[0]
    return heapq.merge(*streams, key=attrgetter('log_time_ns'))


def read_messages(
    bag_path: str | os.PathLike[str],
    topics: Iterable[str] | str | None = None,
) -> Iterator[BagMessage]:
    """Iterate over the decoded messages of a bag in log-time order.

    Parameters
    ----------
    bag_path : str or os.PathLike
        Bag directory or single ``.mcap`` file.
    topics : iterable of str or str, optional
        Only these topics; all when ``None``.

    Yields
    ------
    BagMessage
        ``(topic, log_time_ns, msg)``, ``msg`` supporting attribute access such as
        ``msg.pose.pose.position.x``.  Equal log times keep recording order.

    Warns
    -----
    TruncatedBagWarning
        When a file was not closed cleanly; its readable prefix is still yielded.

    Raises
    ------
    FileNotFoundError
        If there is no bag at ``bag_path``.
    """
    wanted = None
    if topics is not None:
        wanted = frozenset([topics] if isinstance(topics, str) else topics)
    # Resolve the files now so a wrong path fails at the call, not at the first next().
    return _bag_messages(bag_files(bag_path), wanted)


def _bag_messages(files: list[Path], topics: frozenset[str] | None) -> Iterator[BagMessage]:
    """Messages of all files of a bag, merged in log-time order."""
    streams = [_file_messages(path, topics) for path in files]
    if len(streams) == 1:
        yield from streams[0]
    else:
        # rosbag2 splits keep each file time ordered; merging keeps the whole bag so.
        yield from heapq.merge(*streams, key=attrgetter('log_time_ns'))


def topic_types(bag_path: str | os.PathLike[str]) -> dict[str, str]:
    """Map every recorded topic to its message type name.

    Parameters
    ----------
    bag_path : str or os.PathLike
        Bag directory or single ``.mcap`` file; truncated files are scanned.

    Returns
    -------
    dict of str to str
        ``{'/odom': 'nav_msgs/msg/Odometry', ...}``; ``''`` for a channel without schema.
    """
    # a re-typed topic reports the type its messages were recorded with (see topic_info)
    return {name: info.type_name for name, info in topic_info(bag_path).items()}


def _metadata_topics(directory: Path) -> dict[str, dict[str, Any]]:
    """``topic_metadata`` and ``message_count`` of each topic in ``metadata.yaml``, if any."""
    try:
        info = yaml.safe_load((directory / 'metadata.yaml').read_text(encoding='utf-8'))
        entries = info['rosbag2_bagfile_information']['topics_with_message_count']
        return {e['topic_metadata']['name']: {**e['topic_metadata'],
                                              'message_count': e.get('message_count')}
                for e in entries}
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return {}


def _file_topic_info(path: Path) -> dict[str, TopicInfo]:
    """Topic information of one file, from its summary or by scanning it."""
    with open(path, 'rb') as stream:
        reader = _indexed_reader(stream)
        if reader is not None:
            summary = reader.get_summary()
            assert summary is not None  # guaranteed by _indexed_reader
            schemas, channels = summary.schemas, summary.channels
            counts = dict(summary.statistics.channel_message_counts) if summary.statistics \
                else {}
        else:
            schemas, channels, counts = {}, {}, {}
            for record in _scan_records(stream, path):
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
    info: dict[str, TopicInfo] = {}
    for channel_id, channel in channels.items():
        schema = schemas.get(channel.schema_id)
        previous = info.get(channel.topic)
        count = counts.get(channel_id, 0) + (previous.message_count if previous else 0)
        # a re-typed topic (recorder) has an old channel without messages: the used one wins
        if previous is not None and counts.get(channel_id, 0) == 0:
            info[channel.topic] = previous._replace(message_count=count)
            continue
        info[channel.topic] = TopicInfo(
            channel.topic, schema.name if schema is not None else '', channel.message_encoding,
            channel.metadata.get('offered_qos_profiles', ''), count)
    return info


def topic_info(bag_path: str | os.PathLike[str]) -> dict[str, TopicInfo]:
    """Type, encoding, offered QoS profiles and message count of every recorded topic.

    Parameters
    ----------
    bag_path : str or os.PathLike
        Bag directory or single ``.mcap`` file; truncated files are scanned.

    Returns
    -------
    dict of str to TopicInfo
        By topic name.  QoS profiles come from ``metadata.yaml`` when the bag directory has
        one and it names them, else from the MCAP channel metadata (rosbag2 stores them in
        both places).
    """
    merged: dict[str, TopicInfo] = {}
    for path in bag_files(bag_path):
        for name, entry in _file_topic_info(path).items():
            before = merged.get(name)
            merged[name] = entry if before is None else entry._replace(
                message_count=entry.message_count + before.message_count)
    path = Path(bag_path)
    if path.is_dir():
        for name, meta in _metadata_topics(path).items():
            if name in merged and meta.get('offered_qos_profiles'):
                merged[name] = merged[name]._replace(
                    offered_qos_profiles=meta['offered_qos_profiles'])
    return merged
