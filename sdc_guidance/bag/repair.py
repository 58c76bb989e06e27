"""Make a bag whose recorder was killed, or whose files were damaged, a complete rosbag2 MCAP
bag again.

A recorder killed with SIGKILL leaves ``.mcap`` files without summary and footer (and
possibly ending inside a chunk) and a ``metadata.yaml`` that is missing or behind; a file
damaged since (a bad disk, a broken copy) has chunks that fail their CRC, or records that
cannot be read.  Other tools refuse such a bag (rosbags: "File end magic is invalid", the
mcap library: "crc validation failed in Chunk").  :func:`repair_bag` rewrites every file that
is unfinished or damaged with every record that is intact -- the messages of the chunks that
check (:mod:`sdc_guidance.bag.mcap_scan`), exactly what
:func:`sdc_guidance.bag.reader.read_messages` reads -- plus chunk indexes, statistics,
summary and footer, and rebuilds ``metadata.yaml`` (topics, types, serialization format,
offered QoS, type hashes, counts, times, files) from the files themselves, as ``ros2 bag
reindex`` and ``mcap recover`` do.  It says how many messages each file lost, per topic.
What the files cannot tell (a type hash that a writer such as rosbags keeps only in
``metadata.yaml``, the distro, custom data) is taken from what the bag already stated: the old
``metadata.yaml`` and the ``rosbag2`` metadata records of its files.  A complete, intact bag,
whose ``metadata.yaml`` agrees with its files, is left byte for byte as it is.

Original bytes are never overwritten in place: a repaired file is written beside the
original (``<name>.mcap.repair``), synced, and then renamed over it; the original stays as
``<name>.mcap.orig`` unless ``keep_original=False``.

This module never imports rclpy.
"""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import yaml
from mcap.records import Channel, Metadata, Schema
from mcap.writer import Writer

from sdc_guidance.bag.mcap_scan import FileScan, describe_lost, scan_file
from sdc_guidance.bag.file_compression import COMPRESSED_SUFFIX
from sdc_guidance.bag.reader import mcap_files_in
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
    #: Whether the file was rewritten (it was unfinished or damaged).
    rewritten: bool
    #: Messages the (repaired) file holds.
    message_count: int
    #: What was wrong with it (where it ends early, what is damaged), ``''`` if nothing.
    reason: str = ''
    #: Messages it lost per topic (to damage); ``None`` when the file cannot tell how many.
    lost: Optional[dict[str, int]] = None
    #: Whether something in it was damaged (not only cut short by a killed writer).
    damaged: bool = False

    def describe(self) -> str:
        """``'bag_0.mcap: kept 2852 messages; 246 messages lost (/odom 48, ...) (chunk at
        ...)'``; a damaged file says ``no message lost`` when its damage cost none."""
        lost = '; ' + describe_lost(self.lost) if self.damaged or self.lost != {} else ''
        return (f'{self.path.name}: kept {self.message_count} messages{lost}'
                + (f' ({self.reason})' if self.reason else ''))


@dataclass(frozen=True)
class RepairReport:
    """Result of :func:`repair_bag`."""

    bag: Path
    files: tuple[FileRepair, ...]
    #: Messages per topic in the repaired bag.
    message_counts: dict[str, int]
    #: Whether ``metadata.yaml`` was written; ``False``: the bag was complete, nothing changed.
    metadata_rebuilt: bool = True
    #: Whether every file of the repaired bag is complete and intact (checked after writing).
    valid: bool = True

    @property
    def lost(self) -> Optional[dict[str, int]]:
        """Messages lost per topic over the rewritten files; ``None`` if some cannot tell."""
        total: dict[str, int] = {}
        for entry in self.files:
            if entry.lost is None:
                return None
            for topic, n in entry.lost.items():
                total[topic] = total.get(topic, 0) + n
        return total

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
        lost = self.lost
        return (f'repaired bag {str(self.bag)!r}: rewrote {fixed}; metadata.yaml rebuilt; '
                f'{self.message_count} messages on {len(self.message_counts)} topics'
                + ('' if lost == {} else f'; {describe_lost(lost)}'))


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
    return mcap_files_in(directory)


def _compress_file(path: Path) -> None:
    """Compress ``path`` in place into one zstd frame, as rosbag2's file compression."""
    import zstandard

    packed = path.with_name(path.name + '.zstd')
    with open(path, 'rb') as source, open(packed, 'xb') as sink:
        zstandard.ZstdCompressor(write_checksum=True).copy_stream(source, sink)
        sink.flush()
        os.fsync(sink.fileno())
    os.replace(packed, path)


def _scans(files: list[Path]) -> dict[Path, FileScan]:
    """Every file scanned (without warnings: the repair reports what it finds)."""
    return {path: scan_file(path) for path in files}


def _intact(scan: FileScan) -> bool:
    """Whether a file is finished and nothing in it is damaged."""
    return not scan.incomplete and not scan.damage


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
    """Whether a bag directory has an unfinished or damaged ``.mcap`` file, or no
    ``metadata.yaml`` that lists its files and message counts.

    Raises
    ------
    FileNotFoundError
        If ``bag_path`` is not a directory holding ``.mcap`` files.
    ValueError
        If a ``.mcap`` file is not an MCAP file at all.
    """
    directory = _bag_directory(bag_path)
    files = _mcap_files(directory)
    scans = _scans(files)
    if not all(_intact(scan) for scan in scans.values()):
        return True
    return not _metadata_agrees(directory, files, [_content(scans[p]) for p in files])


def _bag_directory(bag_path: str | os.PathLike[str]) -> Path:
    directory = Path(bag_path)
    if not directory.is_dir():
        raise FileNotFoundError(f'no bag directory at {str(directory)!r}')
    if not _mcap_files(directory):
        raise FileNotFoundError(f'bag directory {str(directory)!r} holds no .mcap file')
    return directory


def _content(scan: FileScan) -> _FileContent:
    """What a file holds that is intact: schemas, channels, counts, times, rosbag2 record."""
    info = None
    for record in scan.metadata:
        if record.name == 'rosbag2':
            info = _record_info(record) or info
    return _FileContent(dict(scan.schemas), dict(scan.channels), dict(scan.counts),
                        scan.start_ns, scan.end_ns, info)


def _rewrite(scan: FileScan, out: Path, stated: _Stated) -> _FileContent:
    """Write every intact record of a scanned file into a finished MCAP file ``out``: its
    schemas and channels (with their metadata), the messages of its intact chunks (log and
    publish times, sequence numbers), its metadata records, in the compression of its first
    chunk, with a ``rosbag2`` record describing the result."""
    compressions = scan.compressions
    compression = compressions[0] if compressions else 'none'
    with open(out, 'xb') as raw:
        writer = Writer(raw, chunk_size=_DEFAULT_CHUNK_SIZE, compression=_COMPRESSIONS.get(
            compression, _COMPRESSIONS['none']), enable_data_crcs=True)
        writer.start(profile=scan.profile or 'ros2', library=_LIBRARY)
        new_schema = {schema_id: writer.register_schema(schema.name, schema.encoding,
                                                        schema.data)
                      for schema_id, schema in sorted(scan.schemas.items())}
        # a channel without schema (id 0) stays schemaless
        new_channel = {channel_id: writer.register_channel(
            channel.topic, channel.message_encoding, new_schema.get(channel.schema_id, 0),
            dict(channel.metadata))
            for channel_id, channel in sorted(scan.readable_channels().items())}
        for _, channel, message in scan.messages():
            writer.add_message(new_channel[channel.id], message.log_time, message.data,
                               message.publish_time, message.sequence)
        rosbag2_record = None
        for record in scan.metadata:
            if record.name == 'rosbag2':
                rosbag2_record = record   # replaced below by one matching the repaired file
            else:
                writer.add_metadata(record.name, dict(record.metadata))
        info = _record_info(rosbag2_record) if rosbag2_record is not None else None
        content = _FileContent(dict(scan.schemas), scan.readable_channels(),
                               dict(scan.counts), scan.start_ns, scan.end_ns, info)
        if info is not None:
            stated = _Stated([*stated.infos, info])
        topics, _ = _topics_of([content], stated)
        fields = stated.bag_fields()
        add_rosbag2_metadata_record(writer, rosbag2_metadata(
            topics, [{'path': scan.path.name, 'start_ns': scan.start_ns,
                      'end_ns': scan.end_ns, 'message_count': scan.message_count}],
            **fields), fields['ros_distro'])
        writer.finish()
        raw.flush()
        os.fsync(raw.fileno())
    return content


def _findings(scan: FileScan) -> str:
    """What was wrong with a file, for its :class:`FileRepair`."""
    damage = '; '.join(d.where() for d in scan.damage)
    return '; '.join(part for part in (scan.incomplete, damage) if part)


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
    """Complete a bag directory left by a killed writer, or whose files were damaged.

    Every ``.mcap`` file that is unfinished (no usable summary and footer) or damaged (a
    chunk fails its CRC, a record cannot be read, the summary fails its CRC) is rewritten
    with every intact record it holds (schemas, channels with their metadata, the messages
    of its intact chunks with their log and publish times and sequence numbers, metadata
    records), in the compression of its first chunk, with chunk indexes, statistics,
    summary, footer and CRCs; what it lost is reported per topic.  ``metadata.yaml`` is then
    rebuilt from all files: what their channels carry (type, serialization format, offered
    QoS, type hash), else what the bag stated before (the old ``metadata.yaml``, the files'
    ``rosbag2`` records: a type hash, the distro, custom data, rosbag2 compression).  A
    complete bag -- every file finished and intact, ``metadata.yaml`` listing them and their
    message counts -- is not touched at all (:attr:`RepairReport.changed` is ``False``), whichever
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
        Per-file findings, the messages each file lost per topic and the message counts of
        the repaired bag, which equal what :func:`sdc_guidance.bag.reader.read_messages`
        read from the unrepaired one; ``valid`` says whether every file checks afterwards.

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
    scans = _scans(files)
    intact = {path for path, scan in scans.items() if _intact(scan)}
    if len(intact) == len(files):
        contents = [_content(scans[path]) for path in files]
        if _metadata_agrees(directory, files, contents):
            return RepairReport(
                directory, tuple(FileRepair(p, False, sum(c.counts.values()), '', {})
                                 for p, c in zip(files, contents)),
                _topics_of(contents, _Stated([]))[1], metadata_rebuilt=False)
    stated = _Stated([info for info in (_metadata_file_info(directory),
                                        *(_content(scans[p]).rosbag2_info for p in files
                                          if p in intact))
                      if info is not None])
    contents = []
    reports: list[FileRepair] = []
    for path in files:
        scan = scans[path]
        if path in intact:
            content, rewritten, lost = _content(scan), False, {}
        else:
            tmp = path.with_name(path.name + REPAIR_SUFFIX)
            if tmp.exists():
                tmp.unlink()  # left by an interrupted repair; the original is intact
            try:
                content = _rewrite(scan, tmp, stated)
                if path.name.endswith(COMPRESSED_SUFFIX):
                    _compress_file(tmp)     # a file-compressed split stays one
            except BaseException:
                tmp.unlink(missing_ok=True)
                raise
            _swap(path, tmp, keep_original)
            rewritten, lost = True, scan.lost() if scan.damage else {}
            if content.rosbag2_info is not None:
                stated.infos.append(content.rosbag2_info)
        contents.append(content)
        reports.append(FileRepair(path, rewritten, sum(content.counts.values()),
                                  _findings(scan), lost, bool(scan.damage)))
    topics, counts = _topics_of(contents, stated)
    file_entries = [{'path': p.name, 'start_ns': c.start_ns, 'end_ns': c.end_ns,
                     'message_count': sum(c.counts.values())} for p, c in zip(files, contents)]
    write_metadata_file(directory / 'metadata.yaml',
                        rosbag2_metadata(topics, file_entries, **stated.bag_fields()))
    (directory / 'metadata.yaml.tmp').unlink(missing_ok=True)
    valid = all(_intact(scan_file(p)) for p in files if p not in intact)
    return RepairReport(directory, tuple(reports), counts, valid=valid)
