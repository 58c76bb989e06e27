"""Walk one MCAP file record by record, check every checksum it carries, and tell what of it
is intact.

An MCAP file (https://mcap.dev/spec) is a magic, a header, a *data section* of records --
schemas, channels, chunks (compressed groups of schema, channel and message records, each
with a CRC-32 of its uncompressed records), the message indexes after each chunk, metadata and
attachments -- ending in a ``DataEnd`` record that may hold a CRC-32 of the whole data section;
then a *summary* (copies of the schemas and channels, statistics, chunk indexes) whose CRC-32
the footer holds, and the magic again.  zstd and lz4 frames may carry checksums of their own.

:func:`scan_file` reads the data section in file order, without trusting the index, and for
every record decides whether it is intact:

* a chunk is intact when it decompresses (its frame checksums, if any, hold) to exactly the
  size it states, its CRC matches (a CRC of 0 means the writer stored none: then the chunk is
  taken as intact when its records parse) and its records parse;
* a chunk that is not is skipped and recorded as :class:`Damage`, with the messages lost per
  channel when its message index (after it, or named by the summary) tells them;
* a record whose length cannot be right (it runs past the end, or what follows it is no
  record) makes the scan look for the next offset that provably starts a record: a chunk
  whose CRC matches, a chunk the checked summary indexes, the data end; the bytes between
  are recorded as damaged;
* the data-section CRC, the summary CRC and attachment CRCs are checked where the file has
  them; the message indexes, the summary's chunk indexes and statistics are compared with
  what the chunks hold.

A file that ends early without a footer (a killed writer) is *incomplete*, not damaged: its
readable prefix is what there is.  What the scan keeps is small (offsets, counts, schemas,
channels); :meth:`FileScan.messages` reads the messages of the intact chunks afterwards,
checking each chunk again as it reads it.

This module never imports rclpy.
"""
from __future__ import annotations

import heapq
import io
import os
import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import (Attachment, Channel, ChunkIndex, Header, Message, MessageIndex,
                          Metadata, Schema, Statistics)

from sdc_guidance.bag.file_compression import COMPRESSED_SUFFIX, decompressed, is_zstd_file
from sdc_guidance.errors import NotMcapError
from sdc_guidance.errors import UnreadableRecordError as _Unreadable

__all__ = ['ChunkSpan', 'Damage', 'FileScan', 'MCAP_MAGIC', 'NotMcapError', 'scan_file']

#: The 8 bytes an MCAP file begins and ends with.
MCAP_MAGIC = b'\x89MCAP0\r\n'

_RECORD_HEADER = struct.Struct('<BQ')           # opcode, content length
_CHUNK_HEAD = struct.Struct('<QQQII')           # start, end, uncompressed size, CRC, len(name)
_MESSAGE_HEAD = struct.Struct('<HIQQ')          # channel id, sequence, log time, publish time
_FOOTER = struct.Struct('<QQI')                 # summary start, summary offset start, CRC
_FOOTER_RECORD = _RECORD_HEADER.size + _FOOTER.size
_COMPRESSIONS = ('', 'none', 'zstd', 'lz4')
#: Opcodes the specification defines; 0x80 and above are private records a reader skips.
_DEFINED = frozenset(range(Opcode.HEADER, Opcode.DATA_END + 1))
_PRIVATE = 0x80
#: Bytes read at a time while looking for the next record after damage.
_SEARCH_BLOCK = 1 << 20
#: A chunk claiming more than this many uncompressed bytes is taken as damaged (the mcap
#: library's own record limit is 4 GiB).
_MAX_CHUNK_BYTES = 4 << 30


@dataclass(frozen=True)
class Damage:
    """A part of a file that cannot be used.

    Attributes
    ----------
    offset : int
        Byte offset in the file of the damaged record (its opcode byte) or region.
    what : str
        What is damaged: ``'chunk'``, ``'schema record'``, ``'channel record'``,
        ``'message record'``, ``'metadata record'``, ``'attachment'``, ``'message index'``,
        ``'bytes'`` (a region that holds no readable record), ``'data section'``,
        ``'summary'``, ``'footer'`` or ``'messages'`` (messages whose channel was lost).
    reason : str
        Why, e.g. ``'fails its CRC'``.
    lost : dict of int to int, or None
        Messages lost here per channel id; ``{}`` when no message is lost, ``None`` when the
        file cannot tell how many.
    end : int
        For a region, the offset where reading resumed; else 0.
    """

    offset: int
    what: str
    reason: str
    lost: Optional[dict[int, int]] = None
    end: int = 0

    def where(self) -> str:
        """``'chunk at byte 1234 fails its CRC'`` and the like."""
        if self.what == 'bytes':
            return f'bytes {self.offset}-{self.end} {self.reason}'
        if self.what == 'data section':
            return f'the data section {self.reason}'
        if self.what == 'messages':
            return self.reason
        resumed = f' (nothing readable up to byte {self.end})' if self.end else ''
        return f'{self.what} at byte {self.offset} {self.reason}{resumed}'


@dataclass
class ChunkSpan:
    """An intact chunk: where it is and what it holds.

    Attributes
    ----------
    offset, length : int
        The chunk record in the file (opcode byte first), bytes.
    compression : str
        ``''`` (none), ``'zstd'`` or ``'lz4'``.
    start_ns, end_ns : int
        Log times of its first and last message, from its messages.
    counts : dict of int to int
        Messages per channel id.
    crc_checked : bool
        Whether the writer stored a CRC (and it matched); ``False``: the chunk is taken as
        intact because its records parse.
    """

    offset: int
    length: int
    compression: str
    start_ns: int
    end_ns: int
    counts: dict[int, int]
    crc_checked: bool


@dataclass
class _Loose:
    """A message record outside chunks (a file written without chunking)."""

    offset: int
    length: int
    channel_id: int
    log_time: int


@dataclass
class FileScan:
    """What :func:`scan_file` found in one MCAP file.

    Attributes
    ----------
    path : pathlib.Path
    size : int
        Bytes of the file on disk.
    profile, library : str
        From the header (``'ros2'``, the writer's name).
    schemas, channels : dict
        Every intact schema and channel by id: from the data section, else from the summary.
    chunks : list of ChunkSpan
        Intact chunks in file order.
    counts : dict of int to int
        Readable messages per channel id (only channels in ``channels``).
    metadata : list of mcap.records.Metadata
        Intact metadata records (rosbag2 keeps its ``rosbag2`` record there).
    damage : list of Damage
        What is damaged, in file order; empty for an intact file.
    incomplete : str
        Why the file ends early (its writer did not close it), ``''`` for a closed file.
    expected : dict of int to int, or None
        Messages per channel id the summary's statistics state (``None`` without a usable
        summary).
    crc_chunks : int
        Intact chunks whose CRC was checked (the rest have none stored).
    data_crc, summary_crc : str
        ``'checked'``, ``'none'`` (the writer stored none) or ``'failed'``; ``'absent'`` when
        the file has no data end / summary.
    """

    path: Path
    size: int
    profile: str = ''
    library: str = ''
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    chunks: list[ChunkSpan] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    damage: list[Damage] = field(default_factory=list)
    incomplete: str = ''
    expected: Optional[dict[int, int]] = None
    crc_chunks: int = 0
    data_crc: str = 'absent'
    summary_crc: str = 'absent'
    #: Where the MCAP bytes are read from when ``path`` is a rosbag2 file-compressed split
    #: (``.mcap.zstd``, decompressed by :mod:`sdc_guidance.bag.file_compression`); offsets
    #: are then of the decompressed bytes.
    data_path: Optional[Path] = None
    _loose: list[_Loose] = field(default_factory=list, repr=False)
    _times: list[int] = field(default_factory=list, repr=False)
    #: Topics by channel id from a summary that fails its CRC: used only to name what was
    #: lost when no intact channel record is left (the topic of a lost chunk's messages).
    _unchecked_topics: dict[int, str] = field(default_factory=dict, repr=False)

    # ---------------------------------------------------------------------- what it holds
    @property
    def message_count(self) -> int:
        """Readable messages over all channels."""
        return sum(self.counts.values())

    @property
    def start_ns(self) -> Optional[int]:
        """Log time of the first readable message, ``None`` without messages."""
        return min(self._times) if self._times else None

    @property
    def end_ns(self) -> Optional[int]:
        """Log time of the last readable message, ``None`` without messages."""
        return max(self._times) if self._times else None

    @property
    def compressions(self) -> list[str]:
        """Chunk compressions in use (``'none'`` for uncompressed chunks), in order of use."""
        return list(dict.fromkeys(c.compression or 'none' for c in self.chunks))

    def readable_channels(self) -> dict[int, Channel]:
        """The channels whose messages can be read: schemaless, or with a known schema."""
        return {c: ch for c, ch in self.channels.items() if _readable(ch, self.schemas)}

    def topic(self, channel_id: int) -> str:
        """The topic of a channel id; if no intact channel record of it is left, the topic a
        summary failing its CRC names, else ``'channel N'``."""
        channel = self.channels.get(channel_id)
        if channel is not None:
            return channel.topic
        return self._unchecked_topics.get(channel_id, f'channel {channel_id}')

    def lost(self) -> Optional[dict[str, int]]:
        """Messages lost to damage, per topic; ``None`` when some damage cannot tell how many.

        The larger of what the damaged records' indexes tell and what the summary's
        statistics count beyond the readable messages.
        """
        by_channel: dict[int, int] = {}
        unknown = False
        for damage in self.damage:
            if damage.lost is None:
                unknown = True
                continue
            for channel_id, n in damage.lost.items():
                by_channel[channel_id] = by_channel.get(channel_id, 0) + n
        if self.expected is not None:
            stated = {c: max(0, n - self.counts.get(c, 0)) for c, n in self.expected.items()}
            if unknown and sum(stated.values()) > 0:
                unknown = False   # the statistics tell what the damage could not
            for channel_id, n in stated.items():
                by_channel[channel_id] = max(by_channel.get(channel_id, 0), n)
        if unknown:
            return None
        lost: dict[str, int] = {}
        for channel_id, n in sorted(by_channel.items()):
            if n:
                topic = self.topic(channel_id)
                lost[topic] = lost.get(topic, 0) + n
        return lost

    def describe_damage(self, limit: int = 4) -> str:
        """One line: every damaged part (the first ``limit``) and the messages lost."""
        if not self.damage:
            return ''
        parts = [d.where() for d in self.damage[:limit]]
        if len(self.damage) > limit:
            parts.append(f'and {len(self.damage) - limit} more damaged parts')
        return '; '.join(parts) + f': {describe_lost(self.lost())}'

    # ----------------------------------------------------------------------- the messages
    def messages(self, topics: Optional[Iterable[str]] = None
                 ) -> Iterator[tuple[Optional[Schema], Channel, Message]]:
        """The readable messages in log-time order (equal log times in file order).

        Each chunk is read and checked again as it is reached: a chunk that no longer
        checks (the file changed since the scan) is skipped like a damaged one.

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics; all when ``None``.

        Yields
        ------
        (mcap.records.Schema or None, mcap.records.Channel, mcap.records.Message)
        """
        wanted = frozenset(c for c, ch in self.readable_channels().items()
                           if topics is None or ch.topic in topics)
        spans = sorted((s for s in self.chunks if wanted.intersection(s.counts)),
                       key=lambda s: (s.start_ns, s.offset))
        loose = [m for m in self._loose if m.channel_id in wanted]
        with open(self.data_path or self.path, 'rb') as stream:
            source = _Source(stream.fileno(), os.fstat(stream.fileno()).st_size)
            groups: list[tuple[int, int, Iterator[Message]]] = [
                (s.start_ns, s.offset, _lazy(self._chunk_messages, source, s, wanted))
                for s in spans]
            if loose:
                first = min(m.log_time for m in loose)
                groups.append((first, loose[0].offset, _lazy(self._loose_messages, source,
                                                             loose)))
            groups.sort(key=lambda g: (g[0], g[1]))
            for message in _merge_groups(groups):
                channel = self.channels[message.channel_id]
                yield self.schemas.get(channel.schema_id), channel, message

    def _chunk_messages(self, source: _Source, span: ChunkSpan,
                        wanted: frozenset[int]) -> list[tuple[int, int, int, Message]]:
        try:
            records = _chunk_records(source.read(span.offset + _RECORD_HEADER.size,
                                                 span.length - _RECORD_HEADER.size))
            content = _parse_chunk_records(records)
        except _Unreadable:
            return []   # changed since the scan: nothing of it is trusted
        return [(log, span.offset, k, Message(channel_id, log, records[start:end], publish,
                                              sequence))
                for k, (_, channel_id, sequence, log, publish, start, end)
                in enumerate(content.messages) if channel_id in wanted]

    @staticmethod
    def _loose_messages(source: _Source, loose: list[_Loose]
                        ) -> list[tuple[int, int, int, Message]]:
        found = []
        for m in loose:
            content = source.read(m.offset + _RECORD_HEADER.size, m.length)
            if len(content) < m.length:
                continue
            channel_id, sequence, log, publish = _MESSAGE_HEAD.unpack_from(content)
            found.append((log, m.offset, 0,
                          Message(channel_id, log, content[_MESSAGE_HEAD.size:], publish,
                                  sequence)))
        return found


def describe_lost(lost: Optional[dict[str, int]]) -> str:
    """``'40 messages lost (/odom 20, /cmd_vel 20)'``, ``'no message lost'`` or
    ``'an unknown number of messages lost'``."""
    if lost is None:
        return 'an unknown number of messages lost'
    total = sum(lost.values())
    if not total:
        return 'no message lost'
    listed = ', '.join(f'{topic} {n}' for topic, n in sorted(lost.items(), key=lambda x: -x[1]))
    return f'{total} message{"s" if total != 1 else ""} lost ({listed})'


def _readable(channel: Channel, schemas: dict[int, Schema]) -> bool:
    """Whether a channel's messages can be read: schemaless, or its schema is known."""
    return channel.schema_id == 0 or channel.schema_id in schemas


def _lazy(function, *args) -> Iterator[Message]:
    """An iterator calling ``function(*args)`` (a list) only when first advanced."""
    yield from function(*args)


def _merge_groups(groups: list[tuple[int, int, Iterator]]) -> Iterator[Message]:
    """Merge groups of ``(log_time, file_offset, k, message)`` sorted by their first log time.

    A group is read only once the heap's earliest message is not before its first log time,
    so at any moment only the overlapping chunks are in memory.
    """
    heap: list[tuple[int, int, int, Message]] = []
    k = 0
    while k < len(groups) or heap:
        while k < len(groups) and (not heap or groups[k][0] <= heap[0][0]):
            for entry in groups[k][2]:
                heapq.heappush(heap, entry)
            k += 1
        if heap:
            yield heapq.heappop(heap)[3]


# ------------------------------------------------------------------------------ reading bytes

class _Source:
    """Random access to a file's bytes through one cached window (``os.pread``)."""

    _WINDOW = 1 << 16

    def __init__(self, fd: int, size: int) -> None:
        self.fd, self.size = fd, size
        self._start, self._buffer = 0, b''

    def read(self, offset: int, n: int) -> bytes:
        """Up to ``n`` bytes at ``offset`` (fewer at the end of the file)."""
        if n > self._WINDOW:
            return os.pread(self.fd, n, offset)
        if not (self._start <= offset and offset + n <= self._start + len(self._buffer)):
            self._start, self._buffer = offset, os.pread(self.fd, self._WINDOW, offset)
        return self._buffer[offset - self._start:offset - self._start + n]


def _stream(content: bytes) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(content))


def _parse(kind, content: bytes):
    """A record parsed by the mcap library from exactly its own bytes."""
    try:
        return kind.read(_stream(content))
    except (EndOfFile, UnicodeDecodeError, struct.error) as exc:
        raise _Unreadable(_error_text(exc)) from None


def _error_text(exc: Exception) -> str:
    if isinstance(exc, EndOfFile):
        return 'a field runs past the end of the record'
    if isinstance(exc, UnicodeDecodeError):
        return f'a text field is not UTF-8 ({exc.reason} at position {exc.start})'
    return str(exc) or type(exc).__name__


# ------------------------------------------------------------------------------------ chunks

@dataclass
class _ChunkContent:
    schemas: list[Schema]
    channels: list[Channel]
    #: (record offset, channel id, sequence, log time, publish time, data start, data end)
    messages: list[tuple[int, int, int, int, int, int, int]]


def _chunk_head(content: bytes, length: Optional[int] = None
                ) -> tuple[int, int, int, int, str, int, int]:
    """(start, end, uncompressed size, CRC, compression, data offset, data length) of a chunk
    record's content (or of its first bytes, ``length`` being the content's), checked for
    consistency."""
    length = len(content) if length is None else length
    if len(content) < _CHUNK_HEAD.size + 8:
        raise _Unreadable('is shorter than a chunk header')
    start, end, size, crc, name_length = _CHUNK_HEAD.unpack_from(content)
    if name_length > 16:
        raise _Unreadable('has an unreadable compression name')
    at = _CHUNK_HEAD.size + name_length
    try:
        compression = content[_CHUNK_HEAD.size:at].decode('ascii')
    except UnicodeDecodeError:
        raise _Unreadable('has an unreadable compression name') from None
    if len(content) < at + 8:
        raise _Unreadable('is shorter than a chunk header')
    (data_length,) = struct.unpack_from('<Q', content, at)
    at += 8
    if at + data_length > length:
        raise _Unreadable('holds less data than it states')
    if compression not in _COMPRESSIONS:
        raise _Unreadable(f'has an unknown compression {compression!r}')
    if size > _MAX_CHUNK_BYTES or (compression in ('', 'none') and size != data_length):
        raise _Unreadable(f'states an impossible uncompressed size ({size} bytes)')
    return start, end, size, crc, compression, at, data_length


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    """The chunk's records, at most ``size + 1`` bytes produced whatever the frame claims."""
    try:
        if compression == 'zstd':
            import zstandard
            with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data)) as reader:
                out = _read_at_most(reader, size + 1)
        elif compression == 'lz4':
            import lz4.frame
            decompressor = lz4.frame.LZ4FrameDecompressor()
            out = decompressor.decompress(data, max_length=size + 1)
            if not decompressor.eof and len(out) <= size:
                raise _Unreadable('cannot be decompressed (lz4: the frame ends early)')
        else:
            return data
    except _Unreadable:
        raise
    except Exception as exc:  # noqa: BLE001 - zstd/lz4 raise their own types on bad frames
        raise _Unreadable(f'cannot be decompressed ({compression}: {exc})') from None
    if len(out) != size:
        raise _Unreadable(f'decompresses to {"more" if len(out) > size else len(out)} bytes, '
                          f'not the {size} it states')
    return out


def _read_at_most(reader, limit: int) -> bytes:
    parts, total = [], 0
    while total < limit:
        part = reader.read(min(1 << 20, limit - total))
        if not part:
            break
        parts.append(part)
        total += len(part)
    return b''.join(parts)


def _chunk_records(content: bytes) -> bytes:
    """A chunk record's uncompressed records, checked against its CRC (when it has one)."""
    _, _, size, crc, compression, at, length = _chunk_head(content)
    records = _decompress(compression, content[at:at + length], size)
    if crc and zlib.crc32(records) != crc:
        raise _Unreadable('fails its CRC')
    return records


def _parse_chunk_records(records: bytes) -> _ChunkContent:
    """Schemas, channels and message positions of a chunk's uncompressed records."""
    content = _ChunkContent([], [], [])
    at, end = 0, len(records)
    while at < end:
        if at + _RECORD_HEADER.size > end:
            raise _Unreadable('holds a record cut short')
        opcode, length = _RECORD_HEADER.unpack_from(records, at)
        body = at + _RECORD_HEADER.size
        if body + length > end:
            raise _Unreadable('holds a record running past its end')
        if opcode == Opcode.MESSAGE:
            if length < _MESSAGE_HEAD.size:
                raise _Unreadable('holds a message record shorter than its header')
            channel_id, sequence, log, publish = _MESSAGE_HEAD.unpack_from(records, body)
            content.messages.append((at, channel_id, sequence, log, publish,
                                     body + _MESSAGE_HEAD.size, body + length))
        elif opcode == Opcode.SCHEMA:
            content.schemas.append(_parse(Schema, records[body:body + length]))
        elif opcode == Opcode.CHANNEL:
            content.channels.append(_parse(Channel, records[body:body + length]))
        elif opcode == 0 or opcode not in _DEFINED and opcode < _PRIVATE:
            raise _Unreadable(f'holds a record of unknown opcode 0x{opcode:02x}')
        at = body + length
    return content


# --------------------------------------------------------------------------------- the scan

@dataclass
class _Summary:
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    counts: Optional[dict[int, int]]
    #: chunk offset -> message index offsets by channel id
    chunk_index: dict[int, dict[int, int]]
    checked: bool


class _Scanner:
    """One pass over a file (see :func:`scan_file`)."""

    def __init__(self, path: Path, source: _Source) -> None:
        self.path, self.source = path, source
        self.scan = FileScan(path, source.size)
        self.summary: Optional[_Summary] = None
        self.closed = False          # the file ends in a footer (and the end magic)
        self.limit = source.size     # where the data section ends at the latest
        #: data-section definitions by id: (record, in a CRC-checked chunk, offset)
        self._schemas: dict[int, tuple[Schema, bool, int]] = {}
        self._channels: dict[int, tuple[Channel, bool, int]] = {}
        #: the last chunk: (offset, its span or None if damaged, its messages by channel)
        self._last_chunk: Optional[tuple[int, Optional[ChunkSpan], dict]] = None
        #: damaged chunks one of whose message indexes is damaged too
        self._uncertain: set[int] = set()

    # -------------------------------------------------------------------------- top level
    def run(self) -> FileScan:
        head = self.source.read(0, len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            if MCAP_MAGIC.startswith(head):
                self.scan.incomplete = 'the file ends inside its magic (killed at start-up?)'
                return self.scan
            raise NotMcapError(f'{str(self.path)!r} is not an MCAP file')
        self._read_end()
        self._walk()
        self._settle()
        return self.scan

    def _damage(self, offset: int, what: str, reason: str,
                lost: Optional[dict[int, int]] = None, end: int = 0) -> None:
        self.scan.damage.append(Damage(offset, what, reason, lost, end))

    # ------------------------------------------------------------------ footer and summary
    def _read_end(self) -> None:
        size = self.source.size
        if size < 2 * len(MCAP_MAGIC) + _FOOTER_RECORD:
            return
        end_magic = size - len(MCAP_MAGIC)
        footer_at = end_magic - _FOOTER_RECORD
        record = self.source.read(footer_at, _FOOTER_RECORD)
        opcode, length = _RECORD_HEADER.unpack_from(record)
        summary_start, offset_start, crc = _FOOTER.unpack_from(record, _RECORD_HEADER.size)
        is_footer = opcode == Opcode.FOOTER and length == _FOOTER.size
        magic = self.source.read(end_magic, len(MCAP_MAGIC)) == MCAP_MAGIC
        if not (magic or is_footer):
            return                   # no end: a killed writer's file
        self.closed = True
        if not magic:
            self._damage(end_magic, 'end magic', 'is damaged', {})
        if not is_footer or not (summary_start == 0 or
                                 len(MCAP_MAGIC) < summary_start <= footer_at):
            self._damage(footer_at, 'footer', 'cannot be read', {})
            return
        self.limit = summary_start or footer_at
        if summary_start:
            self._read_summary(summary_start, footer_at, offset_start, crc)
            if self.summary is None:
                self.limit = footer_at   # the footer's offsets are not to be trusted either

    def _read_summary(self, start: int, footer_at: int, offset_start: int, crc: int) -> None:
        blob = self.source.read(start, footer_at - start)
        if crc:
            footer_fields = struct.pack('<BQQQ', Opcode.FOOTER, _FOOTER.size, start, offset_start)
            if zlib.crc32(footer_fields, zlib.crc32(blob)) != crc:
                self.scan.summary_crc = 'failed'
                self._damage(start, 'summary', 'fails its CRC', {})
                self.scan._unchecked_topics = _channel_names(blob)
                return
        summary = _Summary({}, {}, None, {}, bool(crc))
        at = 0
        try:
            while at < len(blob):
                if at + _RECORD_HEADER.size > len(blob):
                    raise _Unreadable('ends inside a record')
                opcode, length = _RECORD_HEADER.unpack_from(blob, at)
                body = blob[at + _RECORD_HEADER.size:at + _RECORD_HEADER.size + length]
                if len(body) < length:
                    raise _Unreadable('holds a record running past its end')
                _summary_record(summary, opcode, body)
                at += _RECORD_HEADER.size + length
        except _Unreadable as exc:
            self.scan.summary_crc = 'failed' if crc else 'none'
            self._damage(start + at, 'summary', f'cannot be read ({exc})', {})
            return
        self.scan.summary_crc = 'checked' if crc else 'none'
        self.summary = summary

    # ------------------------------------------------------------------------ data section
    def _walk(self) -> None:
        pos = len(MCAP_MAGIC)
        crc: Optional[int] = zlib.crc32(MCAP_MAGIC)     # None once a region was skipped
        while pos < self.limit:
            header = self.source.read(pos, _RECORD_HEADER.size)
            opcode, length = _RECORD_HEADER.unpack_from(header.ljust(_RECORD_HEADER.size,
                                                                     b'\0'))
            end = pos + _RECORD_HEADER.size + length
            if len(header) < _RECORD_HEADER.size or end > self.limit or not _is_opcode(opcode):
                pos, crc = self._skip_region(pos, opcode, end), None
                continue
            if opcode == Opcode.DATA_END:
                self._data_end(pos, length, crc)
                return
            if opcode == Opcode.FOOTER:
                return
            content = self.source.read(pos + _RECORD_HEADER.size, length)
            if crc is not None:
                crc = zlib.crc32(content, zlib.crc32(header, crc))
            try:
                self._record(pos, opcode, content)
            except _Unreadable as exc:
                if not self._boundary(end):
                    # its length cannot be trusted either: on from the next provable record
                    end = self._resync(pos) or self.limit
                    crc = None
                self._record_damage(pos, opcode, str(exc), end if end != pos + _RECORD_HEADER.size
                                    + length else 0)
            pos = end
        if not self.closed:
            self._ends_early()

    def _ends_early(self) -> None:
        self.scan.incomplete = ('the file ends early: its writer did not close it (killed '
                                'run?); read up to its last complete record')

    def _skip_region(self, pos: int, opcode: int, end: int) -> int:
        """Where to go on from a record header that cannot be right; ``self.limit`` if
        nothing further can be read."""
        resume = self._resync(pos)
        if resume is not None:
            self._damage(pos, 'bytes', 'hold no readable record',
                         self._lost_between(pos, resume), resume)
            return resume
        if not self.closed and _is_opcode(opcode) and end > self.source.size:
            self._ends_early()     # a killed writer: its last record was being written
        else:
            self._damage(pos, 'bytes', 'hold no readable record',
                         self._lost_between(pos, self.limit), self.limit)
        return self.limit

    def _data_end(self, pos: int, length: int, crc: Optional[int]) -> None:
        content = self.source.read(pos + _RECORD_HEADER.size, length)
        stored = struct.unpack_from('<I', content)[0] if len(content) >= 4 else 0
        if not stored:
            self.scan.data_crc = 'none'
        elif crc is None or crc != stored:
            self.scan.data_crc = 'failed'
            # a damaged record or skipped bytes were reported already: the CRC failing
            # follows from them
            if crc is not None and not any(d.offset < pos for d in self.scan.damage):
                # every message is in a chunk whose own CRC matched: none of them is lost
                intact = self.scan.crc_chunks == len(self.scan.chunks) and not self.scan._loose
                self._damage(pos, 'data section', 'fails its CRC', {} if intact else None)
        else:
            self.scan.data_crc = 'checked'
        if not self.closed:
            self.scan.incomplete = ('the file ends after its data: its writer did not write '
                                    'the summary (killed while closing?)')

    def _record(self, pos: int, opcode: int, content: bytes) -> None:
        if opcode == Opcode.HEADER:
            header = _parse(Header, content)
            self.scan.profile, self.scan.library = header.profile, header.library
        elif opcode == Opcode.SCHEMA:
            schema = _parse(Schema, content)
            self._schemas.setdefault(schema.id, (schema, False, pos))
        elif opcode == Opcode.CHANNEL:
            channel = _parse(Channel, content)
            self._channels.setdefault(channel.id, (channel, False, pos))
        elif opcode == Opcode.MESSAGE:
            if len(content) < _MESSAGE_HEAD.size:
                raise _Unreadable('is shorter than a message header')
            channel_id, _, log, _ = _MESSAGE_HEAD.unpack_from(content)
            self.scan._loose.append(_Loose(pos, len(content), channel_id, log))
        elif opcode == Opcode.CHUNK:
            self._chunk(pos, content)
        elif opcode == Opcode.MESSAGE_INDEX:
            self._message_index(pos, content)
        elif opcode == Opcode.METADATA:
            self.scan.metadata.append(_parse(Metadata, content))
        elif opcode == Opcode.ATTACHMENT:
            _check_attachment(content)

    def _record_damage(self, pos: int, opcode: int, reason: str, resumed: int) -> None:
        names = {Opcode.SCHEMA: 'schema record', Opcode.CHANNEL: 'channel record',
                 Opcode.MESSAGE: 'message record', Opcode.CHUNK: 'chunk',
                 Opcode.METADATA: 'metadata record', Opcode.ATTACHMENT: 'attachment',
                 Opcode.MESSAGE_INDEX: 'message index', Opcode.HEADER: 'header'}
        what = names.get(opcode, f'record 0x{opcode:02x}')
        lost: Optional[dict[int, int]]
        if opcode == Opcode.CHUNK:
            self._last_chunk = (pos, None, {})
            lost = self._lost_between(pos, resumed) if resumed else self._indexed_lost(pos)
        elif opcode == Opcode.MESSAGE or resumed:
            lost = self._lost_between(pos, resumed) if resumed else None
            reason = f'cannot be read ({reason})'
        else:
            # what a lost schema or channel costs is counted once every channel is known
            lost, reason = {}, f'cannot be read ({reason})'
            if opcode == Opcode.MESSAGE_INDEX and self._last_chunk is not None \
                    and self._last_chunk[1] is None:
                # an index of a damaged chunk: how many of its messages were lost is unknown
                self._unknown_loss(self._last_chunk[0])
        self._damage(pos, what, reason, lost, resumed)

    def _unknown_loss(self, chunk_at: int) -> None:
        """Mark the damaged chunk at ``chunk_at`` as having lost an unknown number of
        messages (its other indexes, read after, would otherwise tell only part)."""
        self._uncertain.add(chunk_at)

    def _chunk(self, pos: int, content: bytes) -> None:
        records = _chunk_records(content)
        chunk = _parse_chunk_records(records)
        _, _, _, crc, compression, _, _ = _chunk_head(content)
        for schema in chunk.schemas:
            self._schemas.setdefault(schema.id, (schema, bool(crc), pos))
        for channel in chunk.channels:
            self._channels.setdefault(channel.id, (channel, bool(crc), pos))
        counts: dict[int, int] = {}
        indexed: dict[int, list[tuple[int, int]]] = {}
        for offset, channel_id, _, log, _, _, _ in chunk.messages:
            counts[channel_id] = counts.get(channel_id, 0) + 1
            indexed.setdefault(channel_id, []).append((log, offset))
        times = [m[3] for m in chunk.messages]
        span = ChunkSpan(pos, _RECORD_HEADER.size + len(content), compression,
                         min(times, default=0), max(times, default=0), counts, bool(crc))
        self.scan.chunks.append(span)
        self.scan.crc_chunks += bool(crc)
        self._last_chunk = (pos, span, indexed)

    def _message_index(self, pos: int, content: bytes) -> None:
        index = _message_index(content)
        if self._last_chunk is None:
            return
        chunk_at, span, indexed = self._last_chunk
        if span is not None:
            if sorted(index.records) != sorted(indexed.get(index.channel_id, [])):
                self._damage(pos, 'message index',
                             f'disagrees with its chunk at byte {chunk_at}', {})
            return
        # the damaged chunk's messages, as its index tells them
        for k in range(len(self.scan.damage) - 1, -1, -1):
            damage = self.scan.damage[k]
            if damage.offset == chunk_at and damage.what == 'chunk':
                if damage.lost is None or index.channel_id not in damage.lost:
                    lost = {**(damage.lost or {}), index.channel_id: len(index.records)}
                    self.scan.damage[k] = Damage(damage.offset, damage.what, damage.reason,
                                                 lost, damage.end)
                return

    def _indexed_lost(self, chunk_at: int) -> Optional[dict[int, int]]:
        """Messages per channel of the chunk at ``chunk_at``, from the message index records
        the summary points to; ``None`` if it cannot tell."""
        if self.summary is None or chunk_at not in self.summary.chunk_index:
            return None
        lost = {}
        for channel_id, offset in self.summary.chunk_index[chunk_at].items():
            header = self.source.read(offset, _RECORD_HEADER.size)
            if len(header) < _RECORD_HEADER.size:
                return None
            opcode, length = _RECORD_HEADER.unpack_from(header)
            if opcode != Opcode.MESSAGE_INDEX or offset + length > self.limit:
                return None
            try:
                index = _message_index(self.source.read(offset + _RECORD_HEADER.size, length))
            except _Unreadable:
                return None
            lost[channel_id] = len(index.records)
        return lost

    def _lost_between(self, start: int, end: int) -> Optional[dict[int, int]]:
        """Messages of the summary-indexed chunks in ``[start, end)``; ``None`` if unknown."""
        if self.summary is None:
            return None
        lost: dict[int, int] = {}
        for offset in self.summary.chunk_index:
            if start <= offset < end:
                counts = self._indexed_lost(offset)
                if counts is None:
                    return None
                for channel_id, n in counts.items():
                    lost[channel_id] = lost.get(channel_id, 0) + n
        return lost

    # ----------------------------------------------------------------------- resynchronising
    def _boundary(self, offset: int) -> bool:
        """Whether ``offset`` can start the record after a damaged one: the data end, or a
        defined record whose length fits (a killed writer's file may end anywhere)."""
        if offset == self.limit:
            return True
        header = self.source.read(offset, _RECORD_HEADER.size)
        if len(header) < _RECORD_HEADER.size:
            return not self.closed
        opcode, length = _RECORD_HEADER.unpack_from(header)
        return opcode in _DEFINED and (not self.closed or
                                       offset + _RECORD_HEADER.size + length <= self.limit)

    def _resync(self, damaged_at: int) -> Optional[int]:
        """The first offset after ``damaged_at`` that provably starts a record, ``None`` if
        there is none before the data section ends.

        Provably: a chunk whose CRC matches; a chunk the summary indexes, whose records
        parse; in a file whose chunks carry no CRC, a chunk whose records parse and after
        which a record starts; a data end record just before the summary.
        """
        indexed = sorted(o for o in (self.summary.chunk_index if self.summary else ())
                         if o > damaged_at)
        bound = next((o for o in indexed if self._chunk_at(o, without_crc=True)), self.limit)
        without_crc = self.scan.crc_chunks == 0
        start = damaged_at + 1
        while start < bound:
            block = self.source.read(start, min(_SEARCH_BLOCK, bound - start))
            if not block:
                break
            for candidate in _candidates(block):
                offset = start + candidate
                if self._chunk_at(offset, without_crc) or self._data_end_at(offset):
                    return offset
            start += len(block)
        return bound if bound < self.limit else None

    def _data_end_at(self, offset: int) -> bool:
        """A data end record at ``offset`` that the summary (or the file's end) follows."""
        header = self.source.read(offset, _RECORD_HEADER.size)
        if len(header) < _RECORD_HEADER.size or header[0] != Opcode.DATA_END:
            return False
        (length,) = struct.unpack_from('<Q', header, 1)
        after = offset + _RECORD_HEADER.size + length
        return length == 4 and (after == self.limit or (not self.closed
                                                         and after <= self.source.size))

    def _chunk_at(self, offset: int, without_crc: bool) -> bool:
        """Whether an intact chunk record starts at ``offset``: its CRC matches, or it has
        none, ``without_crc`` allows that and its records parse (see :meth:`_resync`)."""
        header = self.source.read(offset, _RECORD_HEADER.size)
        if len(header) < _RECORD_HEADER.size or header[0] != Opcode.CHUNK:
            return False
        (length,) = struct.unpack_from('<Q', header, 1)
        end = offset + _RECORD_HEADER.size + length
        if end > self.limit:
            return False
        try:   # the fixed fields first: random bytes almost never pass them
            crc = _chunk_head(self.source.read(offset + _RECORD_HEADER.size,
                                               min(length, 64)), length)[3]
            if not (crc or without_crc):
                return False
            _parse_chunk_records(_chunk_records(
                self.source.read(offset + _RECORD_HEADER.size, length)))
        except _Unreadable:
            return False
        return bool(crc) or self._boundary(end)

    # ------------------------------------------------------------------------------ settle
    def _settle(self) -> None:
        """Definitions, counts and the comparisons with the summary, once the walk is done."""
        scan, summary = self.scan, self.summary
        declared = {*self._channels, *scan._unchecked_topics,
                    *(summary.channels if summary is not None else ())}

        def uncertain(d: Damage) -> bool:
            # a damaged chunk's loss comes from its message indexes, which carry no CRC: one
            # of them damaged, or naming a channel the file never declares, leaves it unknown
            return d.what == 'chunk' and (d.offset in self._uncertain or bool(
                declared and d.lost and set(d.lost) - declared))
        scan.damage = [Damage(d.offset, d.what, d.reason, None, d.end) if uncertain(d) else d
                       for d in scan.damage]
        for found, kind, target in ((self._schemas, 'schema', scan.schemas),
                                    (self._channels, 'channel', scan.channels)):
            stated = getattr(summary, kind + 's') if summary is not None else {}
            for record_id, (record, checked, offset) in found.items():
                copy = stated.get(record_id)
                if copy is not None and copy != record and not checked and summary.checked:
                    self._damage(offset, f'{kind} record',
                                 'differs from its checked copy in the summary (used instead)',
                                 {})
                    record = copy
                target[record_id] = record
            for record_id, copy in stated.items():
                target.setdefault(record_id, copy)
        times = []
        for span in scan.chunks:
            for channel_id, n in span.counts.items():
                scan.counts[channel_id] = scan.counts.get(channel_id, 0) + n
        for m in scan._loose:
            scan.counts[m.channel_id] = scan.counts.get(m.channel_id, 0) + 1
        orphans = {c: n for c, n in scan.counts.items()
                   if c not in scan.channels or not _readable(scan.channels[c], scan.schemas)}
        for channel_id, n in orphans.items():
            del scan.counts[channel_id]
            channel = scan.channels.get(channel_id)
            why = (f'on channel {channel_id}, whose channel record was lost' if channel is None
                   else f'on {channel.topic}, whose schema {channel.schema_id} was lost')
            self._damage(self.limit, 'messages', f'{n} messages {why}', {channel_id: n})
        for span in scan.chunks:
            if set(span.counts) - set(orphans):
                times += [span.start_ns, span.end_ns]
        times += [m.log_time for m in scan._loose if m.channel_id not in orphans]
        scan._times = times
        if summary is not None and summary.counts is not None:
            scan.expected = dict(summary.counts)
            damaged_data = any(d.what not in ('summary', 'footer', 'end magic')
                               for d in scan.damage)
            readable = {c: n for c, n in scan.counts.items() if n}
            stated = {c: n for c, n in summary.counts.items() if n}
            if not damaged_data and not scan.incomplete and readable != stated:
                self._damage(self.limit, 'summary',
                             f'disagrees with the data (its statistics count '
                             f'{sum(stated.values())} messages, the chunks hold '
                             f'{sum(readable.values())})', {})
        scan.damage.sort(key=lambda d: d.offset)


def _summary_record(summary: _Summary, opcode: int, body: bytes) -> None:
    """Keep what a summary record tells (schemas, channels, statistics, chunk indexes)."""
    if opcode == Opcode.SCHEMA:
        schema = _parse(Schema, body)
        summary.schemas[schema.id] = schema
    elif opcode == Opcode.CHANNEL:
        channel = _parse(Channel, body)
        summary.channels[channel.id] = channel
    elif opcode == Opcode.STATISTICS:
        summary.counts = dict(_parse(Statistics, body).channel_message_counts)
    elif opcode == Opcode.CHUNK_INDEX:
        index = _parse(ChunkIndex, body)
        summary.chunk_index[index.chunk_start_offset] = dict(index.message_index_offsets)


def _channel_names(blob: bytes) -> dict[int, str]:
    """Topics by channel id of the channel records that parse in a summary's bytes, up to
    the first record that does not."""
    names: dict[int, str] = {}
    at = 0
    while at + _RECORD_HEADER.size <= len(blob):
        opcode, length = _RECORD_HEADER.unpack_from(blob, at)
        body = blob[at + _RECORD_HEADER.size:at + _RECORD_HEADER.size + length]
        if len(body) < length:
            break
        if opcode == Opcode.CHANNEL:
            try:
                channel = _parse(Channel, body)
            except _Unreadable:
                break
            names.setdefault(channel.id, channel.topic)
        at += _RECORD_HEADER.size + length
    return names


def _message_index(content: bytes) -> MessageIndex:
    """A message index record (what the mcap library parses, without its per-field reads)."""
    if len(content) < 6:
        raise _Unreadable('is shorter than its header')
    channel_id, length = struct.unpack_from('<HI', content)
    if length % 16 or 6 + length > len(content):
        raise _Unreadable('states more entries than it holds')
    return MessageIndex(channel_id, list(struct.iter_unpack('<QQ', content[6:6 + length])))


def _is_opcode(opcode: int) -> bool:
    return opcode in _DEFINED or opcode >= _PRIVATE


def _candidates(block: bytes) -> Iterator[int]:
    """Positions in ``block`` of a chunk or data-end opcode, in order."""
    chunk, end = block.find(bytes([Opcode.CHUNK])), block.find(bytes([Opcode.DATA_END]))
    while chunk >= 0 or end >= 0:
        if end < 0 or 0 <= chunk < end:
            yield chunk
            chunk = block.find(bytes([Opcode.CHUNK]), chunk + 1)
        else:
            yield end
            end = block.find(bytes([Opcode.DATA_END]), end + 1)


def _check_attachment(content: bytes) -> None:
    """An attachment's CRC (over its fields before the CRC), when it has one."""
    _parse(Attachment, content)
    (crc,) = struct.unpack_from('<I', content, len(content) - 4)
    if crc and zlib.crc32(content[:-4]) != crc:
        raise _Unreadable('fails its CRC')


def scan_file(path: str | os.PathLike[str]) -> FileScan:
    """Read an MCAP file record by record and say what of it is intact.

    Parameters
    ----------
    path : str or os.PathLike
        An MCAP file, complete or left by a killed writer.

    Returns
    -------
    FileScan
        Its intact schemas, channels and chunks, readable message counts, damage and whether
        it ends early.

    Raises
    ------
    NotMcapError
        If the file does not begin with the MCAP magic.
    OSError
        If it cannot be opened.

    See Also
    --------
    FileScan.messages : the readable messages, in log-time order.
    """
    path = Path(path)
    data, problem = path, ''
    if path.name.endswith(COMPRESSED_SUFFIX) or is_zstd_file(path):
        data, problem = decompressed(path)      # rosbag2's file compression
    with open(data, 'rb') as stream:
        scan = _Scanner(path, _Source(stream.fileno(), os.fstat(stream.fileno()).st_size)).run()
    if data != path:
        scan.data_path, scan.size = data, path.stat().st_size
        if 'damaged' in problem:
            scan.damage.insert(0, Damage(0, 'zstd-compressed file', problem, None))
        elif problem:
            scan.incomplete = scan.incomplete or problem
    return scan
