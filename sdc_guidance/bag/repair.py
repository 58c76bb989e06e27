"""Make a bag whose recorder was killed a complete rosbag2 MCAP bag again.

A recorder killed with SIGKILL leaves ``.mcap`` files without summary and footer (and
possibly ending inside a chunk) and a ``metadata.yaml`` that is missing or behind.  Other
tools refuse such a bag (rosbags: "File end magic is invalid", ``mcap.reader.make_reader``
alike).  :func:`repair_bag` rewrites every unfinished file with every complete record it
holds -- the same messages :func:`sdc_guidance.bag.reader.read_messages` recovers -- plus
chunk indexes, statistics, summary and footer, and rebuilds ``metadata.yaml`` (topics,
types, serialization format, offered QoS, type hashes, counts, times, files) from the files
themselves, as ``ros2 bag reindex`` and ``mcap recover`` do.  What the files cannot tell (a
type hash that a writer such as rosbags keeps only in ``metadata.yaml``, the distro, custom
data) is taken from what the bag already stated: the old ``metadata.yaml`` and the
``rosbag2`` metadata records of its files.  A complete bag, whose ``metadata.yaml`` agrees
with its files, is left byte for byte as it is.

Original bytes are never overwritten in place: a repaired file is written beside the
original (``<name>.mcap.repair``), synced, and then renamed over it; the original stays as
``<name>.mcap.orig`` unless ``keep_original=False``.

This module never imports rclpy.
"""
from __future__ import annotations

import os
import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import yaml
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from sdc_guidance.bag.reader import (_MCAP_MAGIC, _has_footer, _index_suffix, _indexed_reader,
                                     _scan_records)
from sdc_guidance.bag.writer import (_COMPRESSIONS, _DEFAULT_CHUNK_SIZE, _LIBRARY,
                                     add_rosbag2_metadata_record, rosbag2_metadata,
                                     write_metadata_file)

__all__ = ['FileRepair', 'RepairReport', 'bag_needs_repair', 'repair_bag']

#: Suffixes of the files a repair writes beside a bag file.
REPAIR_SUFFIX, ORIGINAL_SUFFIX = '.repair', '.orig'


@dataclass(frozen=True)
class FileRepair:
    """What a repair found in one ``.mcap`` file."""

    path: Path
    #: Whether the file was rewritten (it had no usable footer/summary).
    rewritten: bool
    message_count: int
    #: Why reading stopped early, ``''`` for a complete file.
    reason: str = ''


@dataclass(frozen=True)
class RepairReport:
    """Result of :func:`repair_bag`."""

    bag: Path
    files: tuple[FileRepair, ...]
    #: Messages per topic in the repaired bag.
    message_counts: dict[str, int]
    #: Whether ``metadata.yaml`` was written; ``False``: the bag was complete, nothing changed.
    metadata_rebuilt: bool = True

    @property
    def message_count(self) -> int:
        """Messages in the repaired bag over all topics."""
        return sum(self.message_counts.values())

    @property
    def rewritten(self) -> list[Path]:
        """Files that were rewritten."""
        return [f.path for f in self.files if f.rewritten]

    @property
    def changed(self) -> bool:
        """Whether the repair changed anything in the bag."""
        return self.metadata_rebuilt or bool(self.rewritten)

    def describe(self) -> str:
        """One line for a user: what was repaired and what the bag now holds."""
        if not self.changed:
            return (f'nothing to repair in bag {str(self.bag)!r}: every file is complete and '
                    f'metadata.yaml agrees with them; {self.message_count} messages on '
                    f'{len(self.message_counts)} topics')
        fixed = ', '.join(p.name for p in self.rewritten) or 'no file (all were complete)'
        return (f'repaired bag {str(self.bag)!r}: rewrote {fixed}; metadata.yaml rebuilt; '
                f'{self.message_count} messages on {len(self.message_counts)} topics')


@dataclass
class _FileContent:
    """Channels, schemas and per-channel counts/times of one file."""

    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    counts: dict[int, int]
    start_ns: int | None
    end_ns: int | None
    #: The file's ``rosbag2`` metadata record, parsed (``None`` if it has none).
    rosbag2_info: dict[str, Any] | None = None


def _parse_rosbag2_info(text: str) -> dict[str, Any] | None:
    """``rosbag2_bagfile_information`` of a ``metadata.yaml`` text or of a ``rosbag2`` record's
    ``serialized_metadata`` (rosbag2 serializes it bare, rosbags under that key)."""
    try:
        info = yaml.safe_load(text)
    except yaml.YAMLError:
        return None
    if isinstance(info, dict) and isinstance(info.get('rosbag2_bagfile_information'), dict):
        info = info['rosbag2_bagfile_information']
    return info if isinstance(info, dict) else None


def _record_info(record: Metadata) -> dict[str, Any] | None:
    return _parse_rosbag2_info(record.metadata.get('serialized_metadata', ''))


def _metadata_file_info(directory: Path) -> dict[str, Any] | None:
    try:
        return _parse_rosbag2_info((directory / 'metadata.yaml').read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError):
        return None


def _topic_entries(info: dict[str, Any]) -> list[dict[str, Any]]:
    """``topic_metadata`` dicts (with ``message_count`` added) of a metadata dict, skipping
    malformed entries."""
    entries = info.get('topics_with_message_count')
    if not isinstance(entries, list):
        return []
    return [{**e['topic_metadata'], 'message_count': e.get('message_count')} for e in entries
            if isinstance(e, dict) and isinstance(e.get('topic_metadata'), dict)]


@dataclass
class _Stated:
    """What a bag already said about itself, first source first: its ``metadata.yaml``, then
    the ``rosbag2`` records of its files.  Consulted only for what the files' channels do
    not carry (rosbags, for one, keeps the type hash out of the channel metadata)."""

    infos: list[dict[str, Any]]

    def type_hash(self, topic: str, type_name: str) -> str:
        """The type hash stated for ``topic`` recorded as ``type_name``, or ``''``."""
        for info in self.infos:
            for entry in _topic_entries(info):
                value = entry.get('type_description_hash')
                if entry.get('name') == topic and entry.get('type') == type_name \
                        and isinstance(value, str) and value:
                    return value
        return ''

    def field(self, key: str, default: Any) -> Any:
        """The first stated non-empty value of a top-level ``metadata.yaml`` key."""
        for info in self.infos:
            value = info.get(key)
            if value not in (None, ''):
                return value
        return default

    def ros_distro(self) -> str:
        distro = self.field('ros_distro', '')
        return distro if isinstance(distro, str) and distro else \
            os.environ.get('ROS_DISTRO', '') or 'jazzy'

    def bag_fields(self) -> dict[str, Any]:
        """Keyword arguments of :func:`rosbag2_metadata` for the bag-wide fields."""
        return {'ros_distro': self.ros_distro(),
                'custom_data': self.field('custom_data', None),
                'compression_format': str(self.field('compression_format', '')),
                'compression_mode': str(self.field('compression_mode', ''))}


def _mcap_files(directory: Path) -> list[Path]:
    return sorted(directory.glob('*.mcap'), key=_index_suffix)


def _complete(path: Path) -> bool:
    """Whether the file has a footer and a readable summary (an empty one counts)."""
    with open(path, 'rb') as stream:
        if _indexed_reader(stream) is not None:
            return True
        if not _has_footer(stream):
            return False
        try:
            summary = SeekingReader(stream).get_summary()
        except (McapError, ValueError, OSError, EOFError):
            return False
        return summary is not None and summary.statistics is not None \
            and summary.statistics.message_count == 0


def _metadata_agrees(directory: Path, files: list[Path], contents: list[_FileContent]) -> bool:
    """Whether ``metadata.yaml`` lists exactly these files and their message counts."""
    info = _metadata_file_info(directory)
    if info is None:
        return False
    try:
        listed = sorted(Path(str(name)).name for name in info['relative_file_paths'])
        stated: dict[str, int] = {}
        for entry in _topic_entries(info):
            stated[entry['name']] = stated.get(entry['name'], 0) + int(entry['message_count'])
        total = int(info['message_count'])
    except (KeyError, TypeError, ValueError):
        return False
    _, counts = _topics_of(contents, _Stated([]))
    return listed == sorted(p.name for p in files) and total == sum(counts.values()) and \
        all(stated.get(name, 0) == counts.get(name, 0) for name in {*stated, *counts})


def bag_needs_repair(bag_path: str | os.PathLike[str]) -> bool:
    """Whether a bag directory has an unfinished ``.mcap`` file, or no ``metadata.yaml`` that
    lists its files and message counts.

    Raises
    ------
    FileNotFoundError
        If ``bag_path`` is not a directory holding ``.mcap`` files.
    """
    directory = _bag_directory(bag_path)
    files = _mcap_files(directory)
    if not all(_complete(p) for p in files):
        return True
    return not _metadata_agrees(directory, files, [_content_of_complete(p) for p in files])


def _bag_directory(bag_path: str | os.PathLike[str]) -> Path:
    directory = Path(bag_path)
    if not directory.is_dir():
        raise FileNotFoundError(f'no bag directory at {str(directory)!r}')
    if not _mcap_files(directory):
        raise FileNotFoundError(f'bag directory {str(directory)!r} holds no .mcap file')
    return directory


def _content_of_complete(path: Path) -> _FileContent:
    with open(path, 'rb') as stream:
        reader = SeekingReader(stream)
        summary = reader.get_summary()
        assert summary is not None
        stats = summary.statistics
        counts = dict(stats.channel_message_counts) if stats else {}
        if stats is None:  # a foreign file without statistics: count from the messages
            for _, channel, _ in reader.iter_messages():
                counts[channel.id] = counts.get(channel.id, 0) + 1
        has = stats is not None and stats.message_count > 0
        info = None
        try:
            for record in reader.iter_metadata():
                if record.name == 'rosbag2':
                    info = _record_info(record) or info
        except (McapError, ValueError, OSError, EOFError):
            pass  # a damaged metadata record only costs what it could have told
        return _FileContent(dict(summary.schemas), dict(summary.channels), counts,
                            stats.message_start_time if has else None,
                            stats.message_end_time if has else None, info)


def _chunk_compression(path: Path) -> str:
    """Compression of the file's first chunk, ``'none'`` if it has none readable."""
    with open(path, 'rb') as stream:
        try:
            for record in StreamReader(stream, emit_chunks=True).records:
                if isinstance(record, Chunk):
                    return record.compression or 'none'
        except Exception:  # noqa: BLE001 - a truncated file ends somewhere; no chunk seen
            pass
    return 'none'


def _rewrite(path: Path, out: Path, stated: _Stated) -> tuple[_FileContent, str]:
    """Copy every readable record of ``path`` into a finished MCAP file ``out``."""
    compression = _chunk_compression(path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    counts: dict[int, int] = {}
    start = end = None
    reason = ''
    new_schema: dict[int, int] = {}
    new_channel: dict[int, int] = {}
    rosbag2_record: Metadata | None = None
    profile = 'ros2'
    with open(out, 'xb') as raw:
        writer = Writer(raw, chunk_size=_DEFAULT_CHUNK_SIZE, compression=_COMPRESSIONS.get(
            compression, _COMPRESSIONS['none']))
        writer.start(profile=profile, library=_LIBRARY)
        with open(path, 'rb') as stream, warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always')
            for record in _scan_records(stream, path):
                if isinstance(record, Schema):
                    schemas[record.id] = record
                    new_schema[record.id] = writer.register_schema(
                        record.name, record.encoding, record.data)
                elif isinstance(record, Channel):
                    channels[record.id] = record
                    # a channel without schema (id 0) stays schemaless
                    schema_id = new_schema.get(record.schema_id, 0)
                    new_channel[record.id] = writer.register_channel(
                        record.topic, record.message_encoding, schema_id, dict(record.metadata))
                elif isinstance(record, Message):
                    if record.channel_id not in new_channel:
                        reason = f'message on unknown channel {record.channel_id}'
                        break
                    writer.add_message(new_channel[record.channel_id], record.log_time,
                                       record.data, record.publish_time, record.sequence)
                    counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                    start = record.log_time if start is None else min(start, record.log_time)
                    end = record.log_time if end is None else max(end, record.log_time)
                elif isinstance(record, Metadata) and record.name == 'rosbag2':
                    rosbag2_record = record  # replaced below by one matching the repaired file
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
            reason = reason or '; '.join(str(w.message) for w in caught)
        info = _record_info(rosbag2_record) if rosbag2_record is not None else None
        content = _FileContent(schemas, channels, counts, start, end, info)
        if info is not None:
            stated = _Stated([*stated.infos, info])
        topics, _ = _topics_of([content], stated)
        fields = stated.bag_fields()
        add_rosbag2_metadata_record(writer, rosbag2_metadata(
            topics, [{'path': path.name, 'start_ns': start, 'end_ns': end,
                      'message_count': sum(counts.values())}], **fields), fields['ros_distro'])
        writer.finish()
        raw.flush()
        os.fsync(raw.fileno())
    return content, reason


def _topics_of(contents: list[_FileContent],
               stated: _Stated) -> tuple[list[dict[str, Any]], dict[str, int]]:
    """metadata.yaml topic entries of the files, in order of first appearance.

    A topic may have several channels (the recorder re-declares a topic whose type or QoS
    it learnt late, before its first message): the last channel with messages describes it
    (the last one if none has any), counts add up over all of them.  Type, serialization
    format (the channel's message encoding) and offered QoS come from the channel -- rosbags
    pairs a channel with a ``metadata.yaml`` topic only if they agree -- the type hash from
    the channel (``topic_type_hash``, as rosbag2 stores it) or else from ``stated``.
    """
    entries: dict[str, dict[str, Any]] = {}
    counts: dict[str, int] = {}
    described_by_messages: set[str] = set()
    for content in contents:
        for channel_id in sorted(content.channels):
            channel = content.channels[channel_id]
            n = content.counts.get(channel_id, 0)
            counts[channel.topic] = counts.get(channel.topic, 0) + n
            if channel.topic in described_by_messages and n == 0:
                continue
            schema = content.schemas.get(channel.schema_id)
            type_name = schema.name if schema is not None else ''
            entries[channel.topic] = {
                'name': channel.topic,
                'type': type_name,
                'serialization_format': channel.message_encoding or 'cdr',
                'offered_qos_profiles': channel.metadata.get('offered_qos_profiles', ''),
                'type_description_hash': channel.metadata.get('topic_type_hash', '')
                or stated.type_hash(channel.topic, type_name),
            }
            if n:
                described_by_messages.add(channel.topic)
    topics = [{**entry, 'message_count': counts[name]} for name, entry in entries.items()]
    return topics, counts


def _swap(original: Path, repaired: Path, keep_original: bool) -> None:
    """Put ``repaired`` in place of ``original``; the name always points at a whole file."""
    if keep_original:
        backup = original.with_name(original.name + ORIGINAL_SUFFIX)
        if backup.exists():
            backup.unlink()
        try:
            os.link(original, backup)
        except OSError:  # a file system without hard links
            shutil.copy2(original, backup)
    os.replace(repaired, original)


def repair_bag(bag_path: str | os.PathLike[str], *, keep_original: bool = True) -> RepairReport:
    """Complete a bag directory left by a killed writer.

    Every ``.mcap`` file without usable summary and footer is rewritten with every complete
    record it holds (schemas, channels with their metadata, messages with their log and
    publish times and sequence numbers, metadata records), in the compression of its first
    chunk, with chunk indexes, statistics, summary and footer.  ``metadata.yaml`` is then
    rebuilt from all files: what their channels carry (type, serialization format, offered
    QoS, type hash), else what the bag stated before (the old ``metadata.yaml``, the files'
    ``rosbag2`` records: a type hash, the distro, custom data, rosbag2 compression).  A
    complete bag -- every file finished, ``metadata.yaml`` listing them and their message
    counts -- is not touched at all (:attr:`RepairReport.changed` is ``False``), whichever
    tool wrote it.

    Parameters
    ----------
    bag_path : str or os.PathLike
        The bag directory.
    keep_original : bool, optional
        Keep each rewritten file's original bytes as ``<name>.mcap.orig`` (default).

    Returns
    -------
    RepairReport
        Per-file findings and the message counts of the repaired bag, which equal what
        :func:`sdc_guidance.bag.reader.read_messages` read from the unrepaired one.

    Raises
    ------
    FileNotFoundError
        If there is no bag directory with ``.mcap`` files at ``bag_path``.
    ValueError
        If a ``.mcap`` file is not an MCAP file at all.

    See Also
    --------
    bag_needs_repair, sdc_guidance.bag.reader.read_messages
    """
    directory = _bag_directory(bag_path)
    files = _mcap_files(directory)
    for path in files:
        with open(path, 'rb') as stream:
            _check_magic(stream, path)
    finished = {path: _content_of_complete(path) for path in files if _complete(path)}
    if len(finished) == len(files):
        contents = [finished[path] for path in files]
        if _metadata_agrees(directory, files, contents):
            return RepairReport(
                directory, tuple(FileRepair(p, False, sum(c.counts.values()))
                                 for p, c in zip(files, contents)),
                _topics_of(contents, _Stated([]))[1], metadata_rebuilt=False)
    stated = _Stated([info for info in (_metadata_file_info(directory),
                                        *(c.rosbag2_info for c in finished.values()))
                      if info is not None])
    contents = []
    reports: list[FileRepair] = []
    for path in files:
        if path in finished:
            content, rewritten, reason = finished[path], False, ''
        else:
            tmp = path.with_name(path.name + REPAIR_SUFFIX)
            if tmp.exists():
                tmp.unlink()  # left by an interrupted repair; the original is intact
            try:
                content, reason = _rewrite(path, tmp, stated)
            except BaseException:
                tmp.unlink(missing_ok=True)
                raise
            _swap(path, tmp, keep_original)
            rewritten = True
            if content.rosbag2_info is not None:
                stated.infos.append(content.rosbag2_info)
        contents.append(content)
        reports.append(FileRepair(path, rewritten, sum(content.counts.values()), reason))
    topics, counts = _topics_of(contents, stated)
    file_entries = [{'path': p.name, 'start_ns': c.start_ns, 'end_ns': c.end_ns,
                     'message_count': sum(c.counts.values())} for p, c in zip(files, contents)]
    write_metadata_file(directory / 'metadata.yaml',
                        rosbag2_metadata(topics, file_entries, **stated.bag_fields()))
    (directory / 'metadata.yaml.tmp').unlink(missing_ok=True)
    return RepairReport(directory, tuple(reports), counts)


def _check_magic(stream: BinaryIO, path: Path) -> None:
    head = stream.read(len(_MCAP_MAGIC))
    if not _MCAP_MAGIC.startswith(head):
        raise ValueError(f'{str(path)!r} is not an MCAP file')

