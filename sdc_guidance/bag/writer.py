"""Write rosbag2-compatible MCAP bags from serialized CDR messages.

A bag is a directory holding ``<dirname>_0.mcap`` (then ``_1.mcap`` ... when it is split by
size or duration) and the rosbag2 ``metadata.yaml`` that ``ros2 bag``, rosbags and Foxglove
expect.

Bounded loss: ``metadata.yaml`` is written as soon as the bag is opened and rewritten at
every flush, and the chunk in progress is closed and handed to the operating system at
least every ``flush_interval`` seconds (and whenever it reaches ``chunk_size``).  A writer
killed with SIGKILL therefore loses at most the messages of the last ``flush_interval``;
the rest is read by :func:`sdc_guidance.bag.reader.read_messages` and made a complete bag
again by :func:`sdc_guidance.bag.repair.repair_bag`.

This module never imports rclpy: it only handles bytes that were serialized elsewhere.
"""
from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import yaml
from mcap.writer import CompressionType, Writer

from sdc_guidance.bag.message_definitions import get_message_definition, normalize_type_name
from sdc_guidance.stamps import seconds_to_ns

__all__ = ['COMPRESSIONS', 'DEFAULT_FLUSH_INTERVAL_S', 'McapBagWriter',
           'ROSBAG2_METADATA_VERSION', 'bag_file_name', 'dump_metadata', 'rosbag2_metadata',
           'write_metadata_file']

#: rosbag2 metadata format written; version 8 (Jazzy) keeps offered_qos_profiles a string.
ROSBAG2_METADATA_VERSION = 8

#: Seconds between forced flushes by default: a SIGKILL loses at most this much recording
#: (plus the time a message takes to reach the writer); see docs/bags.md for the measured cost.
DEFAULT_FLUSH_INTERVAL_S = 0.5

_DEFAULT_CHUNK_SIZE = 64 * 1024
_COMPRESSIONS = {
    'none': CompressionType.NONE,
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
}
#: MCAP chunk compressions the writer accepts.
COMPRESSIONS = tuple(_COMPRESSIONS)
_LIBRARY = 'sdc_guidance McapBagWriter'
# Keep the multi-line QoS strings on one quoted line instead of PyYAML's 80-column folds.
_YAML_WIDTH = 1 << 30


def bag_file_name(bag_dir: str | os.PathLike[str], index: int) -> str:
    """rosbag2's name of file ``index`` of a bag: ``<dirname>_<index>.mcap``."""
    return f'{Path(bag_dir).resolve().name}_{index}.mcap'


def rosbag2_metadata(
    topics: Sequence[dict[str, Any]],
    files: Sequence[dict[str, Any]],
    ros_distro: str = 'jazzy',
    *,
    custom_data: Any = None,
    compression_format: str = '',
    compression_mode: str = '',
) -> dict[str, Any]:
    """rosbag2 ``metadata.yaml`` content (version :data:`ROSBAG2_METADATA_VERSION`).

    Parameters
    ----------
    topics : sequence of dict
        One per topic: ``name``, ``type``, ``offered_qos_profiles`` (rosbag2 YAML string),
        ``type_description_hash``, ``message_count`` and optionally
        ``serialization_format`` (default ``'cdr'``).
    files : sequence of dict
        One per file, in order: ``path`` (relative to the bag directory), ``start_ns`` and
        ``end_ns`` (log times of its first and last message, ``None`` if it has none) and
        ``message_count``.
    ros_distro : str, optional
    custom_data : dict, optional
        rosbag2's ``custom_data`` (``None``: none).
    compression_format, compression_mode : str, optional
        rosbag2's file- or message-level compression (``''``: none; MCAP chunk compression
        is inside the files and not named here).

    Returns
    -------
    dict
        ``{'rosbag2_bagfile_information': {...}}``, ready for :func:`dump_metadata`.

    See Also
    --------
    write_metadata_file
    """
    starts = [f['start_ns'] for f in files if f['start_ns'] is not None]
    ends = [f['end_ns'] for f in files if f['end_ns'] is not None]
    start = min(starts) if starts else 0
    duration = (max(ends) - start) if ends else 0

    def file_entry(f: dict[str, Any]) -> dict[str, Any]:
        first = f['start_ns'] if f['start_ns'] is not None else 0
        last = f['end_ns'] if f['end_ns'] is not None else first
        return {'path': f['path'], 'starting_time': {'nanoseconds_since_epoch': first},
                'duration': {'nanoseconds': last - first},
                'message_count': f['message_count']}

    return {
        'rosbag2_bagfile_information': {
            'version': ROSBAG2_METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(t['message_count'] for t in topics),
            'topics_with_message_count': [
                {
                    'topic_metadata': {
                        'name': t['name'],
                        'type': t['type'],
                        'serialization_format': t.get('serialization_format', 'cdr'),
                        'offered_qos_profiles': t['offered_qos_profiles'],
                        'type_description_hash': t['type_description_hash'],
                    },
                    'message_count': t['message_count'],
                }
                for t in topics
            ],
            # rosbag2's file-level compression; MCAP chunk compression is inside the files
            'compression_format': compression_format,
            'compression_mode': compression_mode,
            'relative_file_paths': [f['path'] for f in files],
            'files': [file_entry(f) for f in files],
            'custom_data': custom_data,
            'ros_distro': ros_distro,
        }
    }


def dump_metadata(metadata: dict[str, Any]) -> str:
    """YAML text of ``metadata`` as rosbag2 lays it out (QoS strings kept on one line)."""
    return yaml.safe_dump(metadata, sort_keys=False, default_flow_style=False, width=_YAML_WIDTH)


def write_metadata_file(path: str | os.PathLike[str], metadata: dict[str, Any]) -> None:
    """Replace ``path`` (a ``metadata.yaml``) atomically so a crash never leaves half a file."""
    path = Path(path)
    tmp = path.with_name(path.name + '.tmp')
    tmp.write_text(dump_metadata(metadata), encoding='utf-8')
    os.replace(tmp, path)


def add_rosbag2_metadata_record(writer: Writer, metadata: dict[str, Any],
                                ros_distro: str) -> None:
    """The ``rosbag2`` metadata record rosbag2's MCAP plugin puts in every file, so tools
    can recover the bag metadata from a ``.mcap`` alone."""
    embedded = yaml.safe_dump(metadata['rosbag2_bagfile_information'], sort_keys=False,
                              default_flow_style=False, width=_YAML_WIDTH)
    writer.add_metadata('rosbag2', {'serialized_metadata': embedded, 'ROS_DISTRO': ros_distro})


@dataclass
class _Topic:
    """Per-topic bookkeeping for the MCAP channels and the metadata file."""

    name: str
    type_name: str
    offered_qos_profiles: str
    type_description_hash: str
    message_count: int = 0


class _CountingStream:
    """Pass-through file wrapper that counts the bytes handed to it.

    ``mcap.writer.Writer`` writes to the stream only when a chunk (or a top-level
    record) is complete, so a change in the count after ``add_message`` tells us a
    chunk has just been emitted and is worth flushing; counting avoids a ``tell()``
    system call per message.
    """

    def __init__(self, raw: BinaryIO) -> None:
        self._raw = raw
        self.count = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        written = self._raw.write(data)
        self.count += len(data)
        return written

    def tell(self) -> int:
        return self.count

    def flush(self) -> None:
        self._raw.flush()


@dataclass
class _File:
    """One ``.mcap`` file of the bag being written."""

    path: Path
    raw: BinaryIO
    stream: _CountingStream
    writer: Writer
    channels: dict[str, int] = field(default_factory=dict)
    schemas: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    message_count: int = 0

    def summary(self) -> dict[str, Any]:
        return {'path': self.path.name, 'start_ns': self.start_ns, 'end_ns': self.end_ns,
                'message_count': self.message_count}


class McapBagWriter:
    """Record serialized CDR messages into a rosbag2 MCAP bag directory.

    Parameters
    ----------
    path_dir : str or os.PathLike
        Bag directory to create. It may exist only if it holds no bag yet.
    chunk_size : int, optional
        Uncompressed bytes per MCAP chunk (default 64 KiB).
    compression : {'none', 'zstd', 'lz4'}, optional
        MCAP chunk compression (default ``'none'``, as rosbag2's MCAP default).
    ros_distro : str, optional
        Value of ``ros_distro`` in ``metadata.yaml``.
    flush_interval : float, optional
        Seconds (wall time) after which the chunk in progress is written out and
        ``metadata.yaml`` rewritten, checked at each message and by :meth:`flush_if_due`;
        this bounds what a SIGKILL loses.  ``0`` flushes only at full chunks.  Default
        :data:`DEFAULT_FLUSH_INTERVAL_S`.
    max_bag_size : int, optional
        Start a new file once the current one holds this many bytes (0: never), like
        ``ros2 bag record --max-bag-size``.
    max_bag_duration : float, optional
        Start a new file before a message whose log time is this many seconds or more
        after the first of the current file (0: never), like ``--max-bag-duration``.

    Raises
    ------
    FileExistsError
        If ``path_dir`` already contains a bag.
    ValueError
        For an unknown compression, a non-positive chunk size or a negative limit.

    See Also
    --------
    sdc_guidance.bag.repair.repair_bag : completes a bag whose writer was killed.

    Examples
    --------
    >>> with McapBagWriter('/tmp/run1') as bag:                        # doctest: +SKIP
    ...     bag.add_topic('/odom', 'nav_msgs/msg/Odometry')
    ...     bag.write('/odom', serialize_message(odom), now_ns)
    """

    def __init__(
        self,
        path_dir: str | os.PathLike[str],
        *,
        chunk_size: int = _DEFAULT_CHUNK_SIZE,
        compression: str = 'none',
        ros_distro: str = 'jazzy',
        flush_interval: float = DEFAULT_FLUSH_INTERVAL_S,
        max_bag_size: int = 0,
        max_bag_duration: float = 0.0,
    ) -> None:
        if compression not in _COMPRESSIONS:
            raise ValueError(
                f'unknown compression {compression!r}; expected one of {list(_COMPRESSIONS)}'
            )
        if chunk_size <= 0:
            raise ValueError(f'chunk_size must be positive, got {chunk_size}')
        for name, value in (('flush_interval', flush_interval), ('max_bag_size', max_bag_size),
                            ('max_bag_duration', max_bag_duration)):
            if not value >= 0:
                raise ValueError(f'{name} must be >= 0, got {value}')
        self.path = Path(path_dir)
        self.metadata_path = self.path / 'metadata.yaml'
        self._ros_distro = ros_distro
        self._chunk_size = chunk_size
        self._compression = _COMPRESSIONS[compression]
        self._flush_interval = float(flush_interval)
        self._max_bag_size = int(max_bag_size)
        self._max_bag_duration_ns = seconds_to_ns(max_bag_duration)
        self._prepare_directory()

        self._topics: dict[str, _Topic] = {}
        self._files: list[_File] = []
        self._closed = False
        self._next_flush = float('inf')
        # something written or declared since the last flush (an idle bag is not rewritten)
        self._dirty = False
        self._open_file()

    def _prepare_directory(self) -> None:
        """Create the bag directory, refusing to mix two recordings in one."""
        if self.path.exists() and not self.path.is_dir():
            raise FileExistsError(f'bag path {str(self.path)!r} exists and is not a directory')
        self.path.mkdir(parents=True, exist_ok=True)
        if self.metadata_path.exists() or any(self.path.glob('*.mcap')):
            raise FileExistsError(f'bag directory {str(self.path)!r} already holds a bag')

    def _open_file(self) -> None:
        """Start the next ``.mcap`` file and declare every known topic in it."""
        path = self.path / bag_file_name(self.path, len(self._files))
        raw: BinaryIO = open(path, 'xb')
        stream = _CountingStream(raw)
        try:
            # every CRC the format has: chunks, the data section (message indexes, metadata
            # records), the summary; a reader can tell any damaged byte from an intact one
            writer = Writer(stream, chunk_size=self._chunk_size, compression=self._compression,
                            enable_data_crcs=True)
            writer.start(profile='ros2', library=_LIBRARY)
            stream.flush()
        except BaseException:
            raw.close()
            raise
        self._files.append(_File(path, raw, stream, writer))
        for topic in self._topics.values():
            self._register_channel(topic)
        # listed before it holds data: a killed writer's metadata names every file
        self._write_metadata()
        self._restart_flush_clock()

    def _restart_flush_clock(self) -> None:
        if self._flush_interval > 0:
            self._next_flush = time.monotonic() + self._flush_interval

    @property
    def _file(self) -> _File:
        return self._files[-1]

    @property
    def mcap_path(self) -> Path:
        """The file being written (the last file once closed)."""
        return self._file.path

    @property
    def files(self) -> list[Path]:
        """Every file of the bag so far, in order."""
        return [f.path for f in self._files]

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written so far, per topic, in the order topics were added."""
        return {name: topic.message_count for name, topic in self._topics.items()}

    @property
    def topics(self) -> dict[str, str]:
        """Type name of every added topic."""
        return {name: topic.type_name for name, topic in self._topics.items()}

    def offered_qos_profiles(self, name: str) -> str:
        """The publishers' QoS stored for topic ``name`` (``''`` if none was known)."""
        return self._topic(name).offered_qos_profiles

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f'bag {str(self.path)!r} is closed')

    def _register_channel(self, topic: _Topic) -> None:
        """Register the topic's schema (once per file) and a channel for it in the file."""
        current = self._file
        schema_id = current.schemas.get(topic.type_name)
        if schema_id is None:
            definition = get_message_definition(topic.type_name)
            schema_id = current.writer.register_schema(
                name=topic.type_name, encoding='ros2msg', data=definition.encode('utf-8'))
            current.schemas[topic.type_name] = schema_id
        current.channels[topic.name] = current.writer.register_channel(
            topic=topic.name,
            message_encoding='cdr',
            schema_id=schema_id,
            # rosbag2's MCAP plugin keeps the same two facts in channel metadata. They must
            # equal metadata.yaml's: rosbags pairs channels with topics by comparing them.
            metadata={
                'offered_qos_profiles': topic.offered_qos_profiles,
                'topic_type_hash': topic.type_description_hash,
            },
        )

    def add_topic(
        self,
        name: str,
        type_name: str,
        offered_qos_profiles: str = '',
        *,
        type_description_hash: str = '',
    ) -> None:
        """Declare a topic before writing to it; repeating a declaration is a no-op.

        Parameters
        ----------
        name : str
            Fully qualified topic name, e.g. ``/odom``.
        type_name : str
            Message type, ``pkg/msg/Type``.
        offered_qos_profiles : str, optional
            rosbag2 YAML list of the publishers' QoS profiles, or ``''``.
        type_description_hash : str, optional
            ``RIHS01_...`` type hash reported by the graph, or ``''``.  Readers such as
            rosbags check it against the stored definition.

        Raises
        ------
        ValueError
            If the topic was already added with another type, or the type name is invalid.
        MessageDefinitionNotFoundError
            If the type's ``.msg`` definition cannot be found.
        """
        self._check_open()
        package, namespace, short = normalize_type_name(type_name)
        type_name = f'{package}/{namespace}/{short}'
        existing = self._topics.get(name)
        if existing is not None:
            if existing.type_name != type_name:
                raise ValueError(
                    f'topic {name!r} already recorded as {existing.type_name!r}, not {type_name!r}'
                )
            return
        topic = _Topic(name, type_name, offered_qos_profiles, type_description_hash)
        self._register_channel(topic)
        self._topics[name] = topic
        self._dirty = True

    def replace_topic_type(
        self,
        name: str,
        type_name: str,
        offered_qos_profiles: str = '',
        *,
        type_description_hash: str = '',
    ) -> None:
        """Record a topic under another type, allowed only before any message of it.

        Meant for a type that was assumed and turned out wrong: the old channel stays
        in the file without messages, a new channel takes the topic over.

        Raises
        ------
        KeyError
            If the topic was never added.
        ValueError
            If messages were already written on the topic.
        """
        self._check_open()
        entry = self._topic(name)
        if entry.message_count:
            raise ValueError(
                f'topic {name!r} already has {entry.message_count} messages of type '
                f'{entry.type_name!r}; cannot record it as {type_name!r}'
            )
        channel = self._file.channels.pop(name)
        del self._topics[name]
        try:
            self.add_topic(
                name, type_name, offered_qos_profiles, type_description_hash=type_description_hash
            )
        except BaseException:
            self._topics[name] = entry
            self._file.channels[name] = channel
            raise

    def _topic(self, name: str) -> _Topic:
        entry = self._topics.get(name)
        if entry is None:
            raise KeyError(f'topic {name!r} was not added to bag {str(self.path)!r}')
        return entry

    def write(
        self,
        topic: str,
        cdr_bytes: bytes | bytearray | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Append one serialized message.

        Parameters
        ----------
        topic : str
            A topic previously passed to :meth:`add_topic`.
        cdr_bytes : bytes-like
            The message in CDR, including its 4-byte encapsulation header, as
            ``rclpy.serialization.serialize_message`` or a raw subscription yields it.
        log_time_ns : int
            Receive time, ns since the epoch of the recording clock.
        publish_time_ns : int, optional
            Publish time; defaults to ``log_time_ns`` as rosbag2 does.

        Raises
        ------
        KeyError
            If the topic was never added.
        ValueError
            If the bag is closed.
        """
        self._check_open()
        entry = self._topic(topic)
        if self._split_due(log_time_ns):
            self.split()
        current = self._file
        before = current.stream.count
        current.writer.add_message(
            channel_id=current.channels[topic],
            log_time=log_time_ns,
            data=bytes(cdr_bytes),
            publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
            sequence=entry.message_count & 0xFFFFFFFF,
        )
        entry.message_count += 1
        current.message_count += 1
        self._dirty = True
        if current.start_ns is None or current.end_ns is None:
            current.start_ns = current.end_ns = log_time_ns
        else:
            current.start_ns = min(current.start_ns, log_time_ns)
            current.end_ns = max(current.end_ns, log_time_ns)
        if time.monotonic() >= self._next_flush:
            self.flush()
        elif current.stream.count != before:
            # A chunk just reached the stream: push it to the OS so that it survives SIGKILL.
            current.stream.flush()

    def _split_due(self, log_time_ns: int) -> bool:
        current = self._file
        if not current.message_count:
            return False
        if self._max_bag_size and current.stream.count >= self._max_bag_size:
            return True
        return bool(self._max_bag_duration_ns) and current.start_ns is not None and \
            log_time_ns - current.start_ns >= self._max_bag_duration_ns

    def flush(self) -> None:
        """Write out the chunk in progress and rewrite ``metadata.yaml`` with what is on disk.

        Everything written before the call survives a SIGKILL of the process (not a power
        loss: the data reaches the operating system, it is not fsync'ed).
        """
        self._check_open()
        self._file.writer.flush()
        self._write_metadata()
        self._dirty = False
        self._restart_flush_clock()

    def flush_if_due(self) -> None:
        """:meth:`flush` if ``flush_interval`` has passed since the last one (for idle
        periods, when no :meth:`write` checks it)."""
        if not self._closed and time.monotonic() >= self._next_flush:
            if self._dirty:
                self.flush()
            else:
                self._restart_flush_clock()

    def split(self) -> None:
        """Close the current file (summary, footer) and continue in the next one, as
        ``ros2 bag record`` splits: ``<dirname>_0.mcap``, ``<dirname>_1.mcap``, ..."""
        self._check_open()
        self._finish_file()
        self._open_file()

    def _metadata(self) -> dict[str, Any]:
        """rosbag2 ``metadata.yaml`` content for what has been written."""
        topics = [{'name': t.name, 'type': t.type_name,
                   'offered_qos_profiles': t.offered_qos_profiles,
                   'type_description_hash': t.type_description_hash,
                   'message_count': t.message_count} for t in self._topics.values()]
        return rosbag2_metadata(topics, [f.summary() for f in self._files], self._ros_distro)

    def _write_metadata(self) -> None:
        write_metadata_file(self.metadata_path, self._metadata())

    def _finish_file(self) -> None:
        """Finish the current file: last chunk, rosbag2 metadata record, summary, footer."""
        current = self._file
        try:
            current.writer.flush()
            add_rosbag2_metadata_record(current.writer, self._metadata(), self._ros_distro)
            current.writer.finish()
            current.stream.flush()
        finally:
            current.raw.close()

    def close(self) -> None:
        """Finish the MCAP file (summary, footer) and write ``metadata.yaml``.

        Calling it again is harmless.
        """
        if self._closed:
            return
        self._closed = True
        try:
            self._finish_file()
        finally:
            self._write_metadata()

    def __enter__(self) -> McapBagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        # Close even on error: the messages recorded before the failure are the evidence.
        self.close()
