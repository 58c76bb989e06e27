"""Read rosbag2 MCAP bags, including ones whose recorder was killed mid-run or whose bytes
were damaged since.

Every file is first checked record by record (:func:`sdc_guidance.bag.mcap_scan.scan_file`):
chunk CRCs, the data-section and summary CRCs, compressed frames.  Only what is intact is
read; a file that ends early (killed writer) is read up to its last complete record.  What
could not be read is said once per file and kind, as a :class:`TruncatedBagWarning` (the file
ends early) or a :class:`CorruptBagWarning` (a checksum fails or a record is damaged: which
record, at which byte, how many messages on which topics are lost).  The summary and index
of a file are never trusted for what the records themselves tell.

This module never imports rclpy: messages are decoded by ``mcap_ros2`` from the
``ros2msg`` schemas stored in the file.
"""
from __future__ import annotations

import heapq
import os
import re
import warnings
from collections.abc import Callable, Iterable, Iterator
from operator import attrgetter
from pathlib import Path
from typing import Any, NamedTuple, Optional

import yaml
from mcap.records import Channel, Schema
from mcap_ros2.decoder import DecoderFactory

from sdc_guidance.bag.file_compression import COMPRESSED_SUFFIX, ZSTD_MAGIC
from sdc_guidance.bag.mcap_scan import FileScan, scan_file
from sdc_guidance.errors import (BagInputError, BagWarning, CorruptBagWarning,
                                 TruncatedBagWarning, UnreadableRecordError)

__all__ = ['BagMessage', 'CorruptBagWarning', 'RawBagMessage', 'TopicInfo',
           'TruncatedBagWarning', 'bag_files', 'listed_files', 'read_messages',
           'read_raw_messages', 'cached_scan', 'scan_bag_file', 'topic_info', 'topic_types']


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
    #: Readable messages on the topic (intact chunks only).
    message_count: int


def _index_suffix(path: Path) -> tuple[int, str]:
    """Sort key putting ``bag_2.mcap`` before ``bag_10.mcap`` as rosbag2 numbers splits."""
    stem = path.name.removesuffix(COMPRESSED_SUFFIX).removesuffix('.mcap')
    match = re.search(r'_(\d+)$', stem)
    return (int(match.group(1)) if match else -1, path.name)


def bag_files(bag_path: str | os.PathLike[str]) -> list[Path]:
    """List the MCAP files of a bag.

    Parameters
    ----------
    bag_path : str or os.PathLike
        A ``.mcap`` file, or a bag directory: every ``*.mcap`` (and rosbag2 file-compressed
        ``*.mcap.zstd``) in it, and every file its ``metadata.yaml`` lists (a listed file
        that is missing is warned about).

    Returns
    -------
    list of pathlib.Path
        Files in recording order.

    Warns
    -----
    CorruptBagWarning
        When ``metadata.yaml`` lists a file that is not there.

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
    files, missing = listed_files(path)
    for name in missing:
        warnings.warn(CorruptBagWarning(
            f'{str(path)!r}: metadata.yaml lists {name}, which is missing: its messages are '
            'lost', str(path), f'missing {name}'), stacklevel=2)
    # files metadata.yaml does not list (written after its last update by a killed recorder,
    # or no metadata.yaml at all) are part of the bag too, as bag repair takes them
    unlisted = [f for f in mcap_files_in(path) if f not in files]
    if unlisted:
        files = sorted([*files, *unlisted], key=_index_suffix)
    if not files:
        raise FileNotFoundError(f'bag directory {str(path)!r} holds no .mcap file')
    return files


def mcap_files_in(directory: Path) -> list[Path]:
    """The ``*.mcap`` files of a folder and rosbag2's file-compressed ``*.mcap.zstd``, in
    recording order."""
    return sorted([*directory.glob('*.mcap'), *directory.glob('*.mcap' + COMPRESSED_SUFFIX)],
                  key=_index_suffix)


def listed_files(directory: Path) -> tuple[list[Path], list[str]]:
    """The files ``metadata.yaml`` names that exist, and the names of those that do not.

    ``([], [])`` when the folder has no readable ``metadata.yaml`` (a
    :class:`~sdc_guidance.errors.BagWarning` says why it is unreadable).
    """
    metadata_path = directory / 'metadata.yaml'
    if not metadata_path.is_file():
        return [], []
    try:
        info = yaml.safe_load(metadata_path.read_text(encoding='utf-8'))
        names = [str(n) for n in info['rosbag2_bagfile_information']['relative_file_paths']]
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError) as err:
        reason = ' '.join(str(err).split())
        warnings.warn(BagWarning(f'ignoring unreadable {str(metadata_path)!r} ({reason}); '
                                 'using the .mcap files found', str(metadata_path), 'metadata'),
                      stacklevel=3)
        return [], []
    files = [directory / Path(name).name for name in names]
    return [f for f in files if f.is_file()], [f.name for f in files if not f.is_file()]


def scan_bag_file(path: str | os.PathLike[str]) -> FileScan:
    """:func:`~sdc_guidance.bag.mcap_scan.scan_file`, with the file's problems said as one
    warning per kind.

    Warns
    -----
    TruncatedBagWarning
        When the file ends early (its writer did not close it).
    CorruptBagWarning
        When a checksum fails or a record is damaged: where, and the messages lost.

    Raises
    ------
    ValueError
        If the file is not an MCAP file.
    """
    scan = cached_scan(Path(path))
    where = str(scan.path)
    if scan.incomplete:
        warnings.warn(TruncatedBagWarning(f'{where!r}: {scan.incomplete}', where, 'incomplete'),
                      stacklevel=2)
    if scan.damage:
        warnings.warn(CorruptBagWarning(f'{where!r}: corrupt: {scan.describe_damage()}; '
                                        'reading what is intact', where, 'damage'),
                      stacklevel=2)
    return scan


#: Scans by (path, inode, size, mtime): the commands read one bag many times (a topic at a
#: time), and a scan reads and decompresses every chunk.
_SCANS: dict[tuple[str, int, int, int], FileScan] = {}
_SCANS_KEPT = 32


def cached_scan(path: Path) -> FileScan:
    """:func:`scan_file`, remembered while the file is unchanged (its chunks are checked
    again as they are read, so a file changed in place still yields only intact chunks)."""
    stat = path.stat()
    key = (str(path.resolve()), stat.st_ino, stat.st_size, stat.st_mtime_ns)
    scan = _SCANS.get(key)
    if scan is None:
        scan = scan_file(path)
        if len(_SCANS) >= _SCANS_KEPT:
            _SCANS.pop(next(iter(_SCANS)))
        _SCANS[key] = scan
    return scan


#: What :meth:`_Decoders.decode` returns for a message it cannot decode.
_UNDECODABLE = object()


def _undecodable(data: bytes) -> object:
    """The decoder of a schema that cannot be parsed."""
    return _UNDECODABLE


class _Decoders:
    """Per-file cache of ``mcap_ros2`` decoders, one per schema; a schema or message that
    cannot be decoded is skipped with one warning per topic."""

    def __init__(self, path: Path) -> None:
        self._path = path
        self._factory = DecoderFactory()
        self._by_schema: dict[int, Callable[[bytes], Any]] = {}
        self._failed: set[str] = set()

    def decode(self, schema: Optional[Schema], channel: Channel, data: bytes) -> Any:
        key = schema.id if schema is not None else -1
        decoder = self._by_schema.get(key)
        if decoder is None:
            try:
                decoder = self._factory.decoder_for(channel.message_encoding, schema)
            except Exception as exc:  # noqa: BLE001 - mcap_ros2 raises what its parser meets
                self.skip(channel, f'its schema {getattr(schema, "name", "")!r} cannot be '
                                    f'parsed ({" ".join(str(exc).split())})')
                self._by_schema[key] = _undecodable
                return _UNDECODABLE
            if decoder is None:
                raise BagInputError(
                    f'cannot decode topic {channel.topic!r}: message encoding '
                    f'{channel.message_encoding!r} with schema encoding '
                    f'{getattr(schema, "encoding", None)!r} is not ROS 2 CDR/ros2msg'
                )
            self._by_schema[key] = decoder
        try:
            return decoder(data)
        except Exception as exc:  # noqa: BLE001 - a CDR payload that does not fit its schema
            self.skip(channel, f'a message does not fit its schema '
                                f'{getattr(schema, "name", "")!r} ({type(exc).__name__}: {exc})')
            return _UNDECODABLE

    def skip(self, channel: Channel, why: str) -> None:
        """Warn once per topic that its messages are skipped, and why."""
        if channel.topic in self._failed:
            return
        self._failed.add(channel.topic)
        where = str(self._path)
        warnings.warn(CorruptBagWarning(
            f'{where!r}: messages on {channel.topic} cannot be decoded: {why}; skipping them',
            where, f'undecodable {channel.topic}'), stacklevel=4)


def message_data(data: bytes) -> bytes:
    """A message's serialized bytes, decompressed if rosbag2 compressed it (a bag recorded
    with ``--compression-mode message``: each message one zstd frame; a CDR message never
    begins with the zstd magic, its first byte being 0).

    Raises
    ------
    sdc_guidance.errors.UnreadableRecordError
        If the frame cannot be decompressed.
    """
    if not data.startswith(ZSTD_MAGIC):
        return data
    import zstandard

    try:
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=1 << 31)
    except zstandard.ZstdError as exc:
        raise UnreadableRecordError(
            f'its zstd message compression is damaged ({" ".join(str(exc).split())})') from None


def _payloads(path: Path, topics: frozenset[str] | None, decoders: '_Decoders'):
    """``(schema, channel, message, data)`` of one MCAP file in log-time order, ``data`` the
    message's bytes decompressed; a message that cannot be is skipped (``decoders`` warns)."""
    for schema, channel, message in scan_bag_file(path).messages(topics):
        try:
            data = message_data(message.data)
        except UnreadableRecordError as exc:
            decoders.skip(channel, f'a message {exc}')
            continue
        yield schema, channel, message, data


def _file_messages(path: Path, topics: frozenset[str] | None) -> Iterator[BagMessage]:
    """Decoded messages of one MCAP file in log-time order."""
    decoders = _Decoders(path)
    for schema, channel, message, data in _payloads(path, topics, decoders):
        msg = decoders.decode(schema, channel, data)
        if msg is not _UNDECODABLE:
            yield BagMessage(channel.topic, message.log_time, msg)


def _file_stored_messages(path: Path, topics: frozenset[str] | None) -> Iterator[RawBagMessage]:
    decoders = _Decoders(path)          # only to warn about what cannot be decompressed
    for schema, channel, message, data in _payloads(path, topics, decoders):
        yield RawBagMessage(channel.topic, message.log_time, bytes(data),
                            schema.name if schema is not None else '', channel.message_encoding)


def _wanted(topics: Iterable[str] | str | None) -> frozenset[str] | None:
    if topics is None:
        return None
    return frozenset([topics] if isinstance(topics, str) else topics)


def read_raw_messages(
    bag_path: str | os.PathLike[str],
    topics: Iterable[str] | str | None = None,
) -> Iterator[RawBagMessage]:
    """Iterate over the stored (serialized) messages of a bag in log-time order.

    Same files, order and handling of damaged and truncated files as :func:`read_messages`,
    without decoding, so messages can be republished byte for byte and types without a
    schema still pass.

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
    CorruptBagWarning
        When a file fails a checksum or holds damaged records; what is intact is yielded.
    """
    return _merged([_file_stored_messages(path, _wanted(topics))
                    for path in bag_files(bag_path)])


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
        ``msg.pose.pose.position.x``.  Equal log times keep recording order.  Only messages
        of intact chunks (see :mod:`sdc_guidance.bag.mcap_scan`); a message that cannot be
        decoded with its schema is skipped.

    Warns
    -----
    TruncatedBagWarning
        When a file was not closed cleanly; its readable prefix is still yielded.
    CorruptBagWarning
        When a file fails a checksum, holds damaged records or messages that cannot be
        decoded: one warning per file and kind, naming where and what is lost.

    Raises
    ------
    FileNotFoundError
        If there is no bag at ``bag_path``.
    sdc_guidance.errors.BagInputError
        If a topic is not ROS 2 CDR with a ``ros2msg`` schema.

    See Also
    --------
    sdc_guidance.bag.integrity.verify_bag : every problem of a bag, before reading it.
    """
    # Resolve the files now so a wrong path fails at the call, not at the first next().
    return _merged([_file_messages(path, _wanted(topics)) for path in bag_files(bag_path)])


def _merged(streams: list[Iterator]) -> Iterator:
    """The messages of every file of a bag, merged in log-time order."""
    if len(streams) == 1:
        return streams[0]
    # rosbag2 splits keep each file time ordered; merging keeps the whole bag so.
    return heapq.merge(*streams, key=attrgetter('log_time_ns'))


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
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError):
        return {}


def file_topic_info(scan: FileScan) -> dict[str, TopicInfo]:
    """Topic information of one scanned file: every channel, its readable messages.

    A topic may have several channels (the recorder re-declares a topic whose type it
    learnt late, before its first message): the one with messages describes it, counts add
    up.
    """
    info: dict[str, TopicInfo] = {}
    for channel_id, channel in sorted(scan.channels.items()):
        schema = scan.schemas.get(channel.schema_id)
        previous = info.get(channel.topic)
        count = scan.counts.get(channel_id, 0) + (previous.message_count if previous else 0)
        # a re-typed topic (recorder) has an old channel without messages: the used one wins
        if previous is not None and scan.counts.get(channel_id, 0) == 0:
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
        Bag directory or single ``.mcap`` file; every file is checked (damaged chunks do
        not count) and truncated files are read up to their end.

    Returns
    -------
    dict of str to TopicInfo
        By topic name.  QoS profiles come from ``metadata.yaml`` when the bag directory has
        one and it names them, else from the MCAP channel metadata (rosbag2 stores them in
        both places).

    Warns
    -----
    TruncatedBagWarning, CorruptBagWarning
        As :func:`read_messages`.
    """
    merged: dict[str, TopicInfo] = {}
    for path in bag_files(bag_path):
        for name, entry in file_topic_info(scan_bag_file(path)).items():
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
