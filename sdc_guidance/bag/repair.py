"""Make a bag whose recorder was killed a complete rosbag2 MCAP bag again.

A recorder killed with SIGKILL leaves ``.mcap`` files without summary and footer (and
possibly ending inside a chunk) and a ``metadata.yaml`` that is missing or behind.  Other
tools refuse such a bag (rosbags: "File end magic is invalid", ``mcap.reader.make_reader``
alike).  :func:`repair_bag` rewrites every unfinished file with every complete record it
holds -- the same messages :func:`sdc_guidance.bag.reader.read_messages` recovers -- plus
chunk indexes, statistics, summary and footer, and rebuilds ``metadata.yaml`` (topics,
types, offered QoS, type hashes, counts, times, files) from the files themselves, as
``ros2 bag reindex`` and ``mcap recover`` do.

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

    @property
    def message_count(self) -> int:
        """Messages in the repaired bag over all topics."""
        return sum(self.message_counts.values())

    @property
    def rewritten(self) -> list[Path]:
        """Files that were rewritten."""
        return [f.path for f in self.files if f.rewritten]

    def describe(self) -> str:
        """One line for a user: what was repaired and what the bag now holds."""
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


def bag_needs_repair(bag_path: str | os.PathLike[str]) -> bool:
    """Whether a bag directory has an unfinished ``.mcap`` file or no ``metadata.yaml``.

    Raises
    ------
    FileNotFoundError
        If ``bag_path`` is not a directory holding ``.mcap`` files.
    """
    directory = _bag_directory(bag_path)
    return not (directory / 'metadata.yaml').is_file() or \
        not all(_complete(p) for p in _mcap_files(directory))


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
        return _FileContent(dict(summary.schemas), dict(summary.channels), counts,
                            stats.message_start_time if has else None,
                            stats.message_end_time if has else None)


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


def _rewrite(path: Path, out: Path) -> tuple[_FileContent, str]:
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
        content = _FileContent(schemas, channels, counts, start, end)
        distro = (rosbag2_record.metadata.get('ROS_DISTRO', '') if rosbag2_record else '') \
            or 'jazzy'
        topics, _ = _topics_of([content])
        add_rosbag2_metadata_record(writer, rosbag2_metadata(
            topics, [{'path': path.name, 'start_ns': start, 'end_ns': end,
                      'message_count': sum(counts.values())}], distro), distro)
        writer.finish()
        raw.flush()
        os.fsync(raw.fileno())
    return content, reason


def _topics_of(contents: list[_FileContent]) -> tuple[list[dict[str, Any]], dict[str, int]]:
    """metadata.yaml topic entries of the files, in order of first appearance.

    A topic may have several channels (the recorder re-declares a topic whose type or QoS
    it learnt late, before its first message): the last channel with messages describes it
    (the last one if none has any), counts add up over all of them.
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
            entries[channel.topic] = {
                'name': channel.topic,
                'type': schema.name if schema is not None else '',
                'offered_qos_profiles': channel.metadata.get('offered_qos_profiles', ''),
                'type_description_hash': channel.metadata.get('topic_type_hash', ''),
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
    record it holds (schemas, channels, messages with their log and publish times and
    sequence numbers, metadata records), in the compression of its first chunk, with chunk
    indexes, statistics, summary and footer.  ``metadata.yaml`` is then rebuilt from all
    files.  A complete bag passes through unchanged except for a rebuilt ``metadata.yaml``.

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
    contents: list[_FileContent] = []
    reports: list[FileRepair] = []
    files = _mcap_files(directory)
    for path in files:
        with open(path, 'rb') as stream:
            _check_magic(stream, path)
        if _complete(path):
            content, rewritten, reason = _content_of_complete(path), False, ''
        else:
            tmp = path.with_name(path.name + REPAIR_SUFFIX)
            if tmp.exists():
                tmp.unlink()  # left by an interrupted repair; the original is intact
            try:
                content, reason = _rewrite(path, tmp)
            except BaseException:
                tmp.unlink(missing_ok=True)
                raise
            _swap(path, tmp, keep_original)
            rewritten = True
        contents.append(content)
        reports.append(FileRepair(path, rewritten, sum(content.counts.values()), reason))
    topics, counts = _topics_of(contents)
    file_entries = [{'path': p.name, 'start_ns': c.start_ns, 'end_ns': c.end_ns,
                     'message_count': sum(c.counts.values())} for p, c in zip(files, contents)]
    write_metadata_file(directory / 'metadata.yaml',
                        rosbag2_metadata(topics, file_entries, _ros_distro(directory)))
    (directory / 'metadata.yaml.tmp').unlink(missing_ok=True)
    return RepairReport(directory, tuple(reports), counts)


def _check_magic(stream: BinaryIO, path: Path) -> None:
    head = stream.read(len(_MCAP_MAGIC))
    if not _MCAP_MAGIC.startswith(head):
        raise ValueError(f'{str(path)!r} is not an MCAP file')


def _ros_distro(directory: Path) -> str:
    """The distro an earlier metadata.yaml named, else ``ROS_DISTRO``, else jazzy."""
    try:
        info = yaml.safe_load((directory / 'metadata.yaml').read_text(encoding='utf-8'))
        distro = info['rosbag2_bagfile_information']['ros_distro']
        if isinstance(distro, str) and distro:
            return distro
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        pass
    return os.environ.get('ROS_DISTRO', '') or 'jazzy'
