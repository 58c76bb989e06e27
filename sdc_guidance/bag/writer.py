"""Write rosbag2-compatible MCAP bags from serialized CDR messages.

A bag is a directory holding ``<dirname>_0.mcap`` and, once closed, the rosbag2
``metadata.yaml`` that ``ros2 bag``, rosbags and Foxglove expect.  Chunks are small and
flushed to the operating system as soon as each one is complete, so a recorder killed
with SIGKILL leaves a file that :func:`sdc_guidance.bag.reader.read_messages` still
reads up to its last complete chunk.

This module never imports rclpy: it only handles bytes that were serialized elsewhere.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import yaml
from mcap.writer import CompressionType, Writer

from sdc_guidance.bag.message_definitions import get_message_definition, normalize_type_name

__all__ = ['McapBagWriter', 'ROSBAG2_METADATA_VERSION']

#: rosbag2 metadata format written; version 8 (Jazzy) keeps offered_qos_profiles a string.
ROSBAG2_METADATA_VERSION = 8

_DEFAULT_CHUNK_SIZE = 64 * 1024
_COMPRESSIONS = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
}
_LIBRARY = 'sdc_guidance McapBagWriter'
# Keep the multi-line QoS strings on one quoted line instead of PyYAML's 80-column folds.
_YAML_WIDTH = 1 << 30


@dataclass
class _Topic:
    """Per-topic bookkeeping for the MCAP channel and the metadata file."""

    name: str
    type_name: str
    channel_id: int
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


class McapBagWriter:
    """Record serialized CDR messages into a rosbag2 MCAP bag directory.

    Parameters
    ----------
    path_dir : str or os.PathLike
        Bag directory to create. It may exist only if it holds no bag yet.
    chunk_size : int, optional
        Uncompressed bytes per MCAP chunk; a killed run loses at most one chunk.
    compression : {'zstd', 'lz4', 'none'}, optional
        Chunk compression.
    ros_distro : str, optional
        Value of ``ros_distro`` in ``metadata.yaml``.

    Raises
    ------
    FileExistsError
        If ``path_dir`` already contains a bag.
    ValueError
        For an unknown compression or a non-positive chunk size.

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
        compression: str = 'zstd',
        ros_distro: str = 'jazzy',
    ) -> None:
        if compression not in _COMPRESSIONS:
            raise ValueError(
                f'unknown compression {compression!r}; expected one of {sorted(_COMPRESSIONS)}'
            )
        if chunk_size <= 0:
            raise ValueError(f'chunk_size must be positive, got {chunk_size}')
        self.path = Path(path_dir)
        self.mcap_path = self.path / f'{self.path.resolve().name}_0.mcap'
        self.metadata_path = self.path / 'metadata.yaml'
        self._ros_distro = ros_distro
        self._prepare_directory()

        self._file: BinaryIO = open(self.mcap_path, 'xb')
        self._stream = _CountingStream(self._file)
        try:
            self._writer = Writer(
                self._stream,
                chunk_size=chunk_size,
                compression=_COMPRESSIONS[compression],
            )
            self._writer.start(profile='ros2', library=_LIBRARY)
            self._stream.flush()
        except BaseException:
            self._file.close()
            raise

        self._topics: dict[str, _Topic] = {}
        self._schema_ids: dict[str, int] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._closed = False

    def _prepare_directory(self) -> None:
        """Create the bag directory, refusing to mix two recordings in one."""
        if self.path.exists() and not self.path.is_dir():
            raise FileExistsError(f'bag path {str(self.path)!r} exists and is not a directory')
        self.path.mkdir(parents=True, exist_ok=True)
        if self.metadata_path.exists() or any(self.path.glob('*.mcap')):
            raise FileExistsError(f'bag directory {str(self.path)!r} already holds a bag')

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

    def _schema_id(self, type_name: str) -> int:
        """Register the type's ros2msg schema once and return its id."""
        schema_id = self._schema_ids.get(type_name)
        if schema_id is None:
            definition = get_message_definition(type_name)
            schema_id = self._writer.register_schema(
                name=type_name, encoding='ros2msg', data=definition.encode('utf-8')
            )
            self._schema_ids[type_name] = schema_id
        return schema_id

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
        channel_id = self._writer.register_channel(
            topic=name,
            message_encoding='cdr',
            schema_id=self._schema_id(type_name),
            # rosbag2's MCAP plugin keeps the same two facts in channel metadata. They must
            # equal metadata.yaml's: rosbags pairs channels with topics by comparing them.
            metadata={
                'offered_qos_profiles': offered_qos_profiles,
                'topic_type_hash': type_description_hash,
            },
        )
        self._topics[name] = _Topic(
            name=name,
            type_name=type_name,
            channel_id=channel_id,
            offered_qos_profiles=offered_qos_profiles,
            type_description_hash=type_description_hash,
        )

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
        del self._topics[name]
        try:
            self.add_topic(
                name, type_name, offered_qos_profiles, type_description_hash=type_description_hash
            )
        except BaseException:
            self._topics[name] = entry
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
        before = self._stream.count
        self._writer.add_message(
            channel_id=entry.channel_id,
            log_time=log_time_ns,
            data=bytes(cdr_bytes),
            publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
            sequence=entry.message_count & 0xFFFFFFFF,
        )
        entry.message_count += 1
        if self._start_ns is None or self._end_ns is None:
            self._start_ns = self._end_ns = log_time_ns
        else:
            self._start_ns = min(self._start_ns, log_time_ns)
            self._end_ns = max(self._end_ns, log_time_ns)
        if self._stream.count != before:
            # A chunk just reached the stream: push it to the OS so that it survives SIGKILL.
            self._stream.flush()

    def _metadata(self) -> dict[str, Any]:
        """rosbag2 ``metadata.yaml`` content for what has been written."""
        start = self._start_ns or 0
        duration = (self._end_ns - start) if self._end_ns is not None else 0
        total = sum(topic.message_count for topic in self._topics.values())
        relative = self.mcap_path.name
        return {
            'rosbag2_bagfile_information': {
                'version': ROSBAG2_METADATA_VERSION,
                'storage_identifier': 'mcap',
                'duration': {'nanoseconds': duration},
                'starting_time': {'nanoseconds_since_epoch': start},
                'message_count': total,
                'topics_with_message_count': [
                    {
                        'topic_metadata': {
                            'name': topic.name,
                            'type': topic.type_name,
                            'serialization_format': 'cdr',
                            'offered_qos_profiles': topic.offered_qos_profiles,
                            'type_description_hash': topic.type_description_hash,
                        },
                        'message_count': topic.message_count,
                    }
                    for topic in self._topics.values()
                ],
                'compression_format': '',
                'compression_mode': '',
                'relative_file_paths': [relative],
                'files': [
                    {
                        'path': relative,
                        'starting_time': {'nanoseconds_since_epoch': start},
                        'duration': {'nanoseconds': duration},
                        'message_count': total,
                    }
                ],
                'custom_data': None,
                'ros_distro': self._ros_distro,
            }
        }

    def _write_metadata_file(self, text: str) -> None:
        """Replace ``metadata.yaml`` atomically so a crash never leaves half a file."""
        tmp = self.metadata_path.with_name(self.metadata_path.name + '.tmp')
        tmp.write_text(text, encoding='utf-8')
        os.replace(tmp, self.metadata_path)

    def close(self) -> None:
        """Finish the MCAP file (summary, footer) and write ``metadata.yaml``.

        Calling it again is harmless.
        """
        if self._closed:
            return
        self._closed = True
        metadata = self._metadata()
        text = yaml.safe_dump(
            metadata, sort_keys=False, default_flow_style=False, width=_YAML_WIDTH
        )
        embedded = yaml.safe_dump(
            metadata['rosbag2_bagfile_information'],
            sort_keys=False,
            default_flow_style=False,
            width=_YAML_WIDTH,
        )
        try:
            # Same record as rosbag2's MCAP plugin, so tools can recover the bag metadata
            # from the .mcap alone.
            self._writer.flush()
            self._writer.add_metadata(
                'rosbag2',
                {'serialized_metadata': embedded, 'ROS_DISTRO': self._ros_distro},
            )
            self._writer.finish()
            self._stream.flush()
        finally:
            self._file.close()
        self._write_metadata_file(text)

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
