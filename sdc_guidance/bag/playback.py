"""Play a rosbag2 MCAP bag back in time, without rclpy: what to publish, where, and when.

:class:`BagPlayer` opens a bag directory (``metadata.yaml`` + ``.mcap``) or a bare ``.mcap``
file, selects and renames topics (:class:`~sdc_guidance.bag.playback_options.PlaybackOptions`),
cuts a time window and yields the stored (serialized) messages, looping if asked;
:class:`PlaybackCursor` walks them one at a time with the controls of ``ros2 bag play`` (play
next, burst, seek).  :class:`~sdc_guidance.bag.playback_clock.PlaybackClock` maps the playback
timeline to wall time.  The ``replay`` node (:mod:`sdc_guidance.nodes.replay`) only adds
publishers, ``/clock``, services and parameters.

Each played topic's QoS is adapted from the bag by :func:`sdc_guidance.bag.qos.replay_qos`.

Times are integer nanoseconds of the bag's clock (log time) unless a name ends in ``_s``.
"""
from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple, Optional

from sdc_guidance.bag.playback_options import PlaybackOptions
from sdc_guidance.bag.qos import QosSpec, parse_qos_overrides, replay_qos
from sdc_guidance.bag.reader import (RawBagMessage, TopicInfo, TruncatedBagWarning,
                                     read_raw_messages, topic_info)
from sdc_guidance.errors import BagWarning, CorruptBagWarning, PlaybackError
from sdc_guidance.stamps import seconds_to_ns

__all__ = [
    'BagPlayer',
    'PlaybackCursor',
    'PlayedTopic',
    'ScheduledMessage',
    'topics_summary',
]



@dataclass(frozen=True)
class PlayedTopic:
    """One recorded topic that is played, and under which name and QoS."""

    source: str
    output: str
    type_name: str
    message_encoding: str
    qos: QosSpec
    message_count: int


class ScheduledMessage(NamedTuple):
    """One message to publish."""

    #: Recorded topic name.
    source: str
    #: Published topic name (after remapping).
    topic: str
    #: Recorded log time, ns: the bag clock when it was received; ``/clock`` follows it.
    bag_time_ns: int
    #: Position on the playback timeline, ns from the window start, growing across loops.
    play_time_ns: int
    #: Loop pass, 0 for the first.
    loop: int
    #: Serialized message as recorded.
    data: bytes


class BagPlayer:
    """A bag's messages in playback order: topic selection, remapping, time window, loop.

    Parameters
    ----------
    bag_path : str or os.PathLike
        Bag directory or bare ``.mcap`` file.
    options : PlaybackOptions, optional

    Raises
    ------
    FileNotFoundError
        If there is no bag at ``bag_path``.
    PlaybackError
        If an option names a topic the bag does not have, or two topics would be
        published under one name.

    Notes
    -----
    A topic can be withdrawn before playback with :meth:`skip` (e.g. its type is not
    installed); :attr:`skipped` keeps the reasons.  Problems met while reading (a
    truncated file) are collected in :attr:`problems`; playback then ends at the last
    readable message.
    """

    def __init__(self, bag_path: str | os.PathLike[str], options: PlaybackOptions | None = None
                 ) -> None:
        self.path = Path(bag_path)
        self.options = options or PlaybackOptions()
        self.info: dict[str, TopicInfo] = self._read_info()
        self.skipped: dict[str, str] = {}
        self.problems: list[str] = list(self._notes)
        self.topics: dict[str, PlayedTopic] = self._select()
        self._start_ns: Optional[int] = None
        self.played: dict[str, int] = {}

    def _read_info(self) -> dict[str, TopicInfo]:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always', BagWarning)
            info = topic_info(self.path)
        self._truncated = [str(w.message) for w in caught
                           if issubclass(w.category, TruncatedBagWarning)]
        #: What is damaged in the bag (one line per file and kind); playback skips it.
        self.damaged = [str(w.message) for w in caught
                        if issubclass(w.category, CorruptBagWarning)]
        # the rest (an unreadable metadata.yaml) is reported with the read problems
        self._notes = list(dict.fromkeys(
            str(w.message) for w in caught if issubclass(w.category, BagWarning)
            and not issubclass(w.category, (TruncatedBagWarning, CorruptBagWarning))))
        self._damaged_files = list(dict.fromkeys(
            Path(w.message.path).name for w in caught
            if issubclass(w.category, CorruptBagWarning) and w.message.path))
        _pass_on([w for w in caught if not issubclass(w.category, BagWarning)])
        return info

    @property
    def truncated(self) -> bool:
        """Whether a file of the bag was not closed cleanly (killed recorder)."""
        return bool(self._truncated)

    def _select(self) -> dict[str, PlayedTopic]:
        o = self.options
        for name, parameter in [(t, 'topics') for t in o.topics] + \
                               [(t, 'remap') for t in o.remap]:
            if name not in self.info:
                raise PlaybackError(f"parameter '{parameter}': the bag has no topic {name!r} "
                                    f'(it has {", ".join(sorted(self.info)) or "none"})')
        wanted = [t for t in dict.fromkeys([*o.topics, *sorted(self.info)])
                  if t in self.info and o.selects(t)]
        played: dict[str, PlayedTopic] = {}
        outputs: dict[str, str] = {}
        for name in wanted:
            entry = self.info[name]
            output = o.remap.get(name, name)
            if output in outputs:
                raise PlaybackError(f"parameter 'remap': {name!r} and {outputs[output]!r} would "
                                    f'both be published as {output!r}')
            outputs[output] = name
            qos = replay_qos(entry.offered_qos_profiles, o.default_qos_depth)
            if name in o.qos_overrides:
                qos = parse_qos_overrides({name: o.qos_overrides[name]}, {name: qos})[name]
            played[name] = PlayedTopic(name, output, entry.type_name, entry.message_encoding,
                                       qos, entry.message_count)
        return played

    @property
    def unused_qos_overrides(self) -> list[str]:
        """Topics of the QoS override file that are not played (ignored, as by rosbag2)."""
        return sorted(set(self.options.qos_overrides) - set(self.topics))

    def skip(self, source: str, reason: str) -> None:
        """Withdraw a topic from playback, keeping ``reason`` for the report."""
        if self.topics.pop(source, None) is not None:
            self.skipped[source] = reason

    def set_output(self, source: str, output: str) -> None:
        """Publish ``source`` under another (e.g. namespace-resolved) name."""
        self.topics[source] = dataclasses.replace(self.topics[source], output=output)

    @property
    def start_ns(self) -> int:
        """Log time of the bag's first message (any topic), ns; reads the bag once."""
        if self._start_ns is None:
            messages = self._read()
            first = next(messages, None)
            messages.close()
            self._start_ns = first.log_time_ns if first is not None else 0
        return self._start_ns

    @property
    def window(self) -> tuple[int, Optional[int]]:
        """Played bag-time window ``[start, end]``, ns; ``end`` ``None`` plays to the end.

        ``end`` is ``start + duration``, or ``playback_until_ns``, or the later of the two
        when both are set (as ``ros2 bag play --playback-duration --playback-until-*``).
        """
        o = self.options
        start = self.start_ns + seconds_to_ns(o.start_offset)
        ends = []
        if o.duration > 0:
            ends.append(start + seconds_to_ns(o.duration))
        if o.playback_until_ns is not None:
            ends.append(o.playback_until_ns)
        return start, max(ends) if ends else None

    def _read(self) -> Iterator[RawBagMessage]:
        """Stored messages of every topic; truncation reported in :attr:`problems`."""
        with warnings.catch_warnings():
            # what listing the files warns (metadata.yaml) was collected by _read_info
            warnings.simplefilter('ignore', BagWarning)
            messages = read_raw_messages(self.path)
        while True:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter('always', BagWarning)
                message = next(messages, None)
            for w in caught:
                if issubclass(w.category, TruncatedBagWarning):
                    text = f'{w.message}; playback ends at the last readable message'
                elif issubclass(w.category, BagWarning):
                    if str(w.message) in self.damaged:
                        continue        # said once before playback (see report)
                    text = f'{w.message}; playback skips it'
                else:
                    continue
                if text not in self.problems:
                    self.problems.append(text)
            _pass_on([w for w in caught if not issubclass(w.category, BagWarning)])
            if message is None:
                return
            yield message

    def messages(self) -> Iterator[ScheduledMessage]:
        """Messages of the played topics within the window, in log-time order, looped.

        Yields
        ------
        ScheduledMessage
            ``play_time_ns`` counts from the window start; pass ``k`` of a loop adds
            ``k`` times the window's span (its start to its last message), so the last
            message of one pass is followed at once by the first of the next.

        Raises
        ------
        PlaybackError
            When looping over a window that holds no message.

        See Also
        --------
        cursor : the same sequence one message at a time, with seek and burst.
        """
        cursor = self.cursor()
        while (message := cursor.next()) is not None:
            yield message

    def cursor(self) -> PlaybackCursor:
        """A :class:`PlaybackCursor` at the window's start."""
        return PlaybackCursor(self)

    def report(self) -> str:
        """One line: messages played per topic, topics skipped and why, read problems."""
        played = ', '.join(f'{self.topics[s].output if s in self.topics else s}: {n}'
                           for s, n in self.played.items()) or 'nothing'
        parts = [f'played {sum(self.played.values())} messages ({played})']
        if self.skipped:
            parts.append('skipped ' + '; '.join(f'{t} ({why})' for t, why in self.skipped.items()))
        if self._damaged_files:     # what and where was warned before playback
            parts.append('skipped what is damaged in ' + ', '.join(self._damaged_files))
        parts += self.problems
        return '; '.join(parts)


def _pass_on(caught: list[warnings.WarningMessage]) -> None:
    """Warn again what a ``catch_warnings(record=True)`` caught that is not the player's."""
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


class PlaybackCursor:
    """Position in a :class:`BagPlayer`'s playback: the next message, seek, burst.

    The sequence is :meth:`BagPlayer.messages`'; :meth:`peek` shows the next message without
    playing it, :meth:`next` plays it (counted in :attr:`BagPlayer.played`), :meth:`take` plays
    several at once (``~/burst``) and :meth:`seek` moves to a bag time (``~/seek``).

    Parameters
    ----------
    player : BagPlayer

    Notes
    -----
    A seek reads the bag again from its first message, skipping what lies before the target
    (no index lookup): cheap for the bags this package writes, linear in the bag's size.
    """

    def __init__(self, player: BagPlayer) -> None:
        self.player = player
        self.start_ns, self.end_ns = player.window
        #: Loop pass of the next message, 0 for the first.
        self.loop = 0
        self._offset = 0
        self._last_ns: Optional[int] = None     # latest message of the window seen, ns
        self._pass_from = self.start_ns
        self._pass_played = False
        self._reader: Optional[Iterator[RawBagMessage]] = None
        self._next: Optional[ScheduledMessage] = None
        self._done = False

    def _open(self, from_ns: int) -> None:
        if self._reader is not None:
            self._reader.close()
        self._reader = self.player._read()
        self._pass_from = from_ns
        self._pass_played = False

    def _fetch(self) -> Optional[ScheduledMessage]:
        """The next message of the current pass from the reader, or ``None`` at its end."""
        topics, end = self.player.topics, self.end_ns
        for message in self._reader:
            if message.log_time_ns < self._pass_from:
                continue
            if end is not None and message.log_time_ns > end:
                break
            topic = topics.get(message.topic)
            if topic is None:
                continue
            if self._last_ns is None or message.log_time_ns > self._last_ns:
                self._last_ns = message.log_time_ns
            return ScheduledMessage(message.topic, topic.output, message.log_time_ns,
                                    self._offset + message.log_time_ns - self.start_ns,
                                    self.loop, message.data)
        return None

    def peek(self) -> Optional[ScheduledMessage]:
        """The next message to play, ``None`` when playback is over (never with ``loop``).

        Raises
        ------
        PlaybackError
            When looping over a window that holds no message.
        """
        if self._next is not None or self._done:
            return self._next
        if self._reader is None:
            self._open(self.start_ns)
        while True:
            self._next = self._fetch()
            if self._next is not None:
                self._pass_played = True
                return self._next
            if not self.player.options.loop:
                self._done = True
                return None
            if self._last_ns is None and self._pass_from <= self.start_ns:
                raise PlaybackError("parameter 'loop': the played window holds no message of "
                                    'the selected topics')
            # the next pass follows the last message of the window at once
            self._offset += max((self._last_ns or self.start_ns) - self.start_ns, 1)
            self.loop += 1
            self._open(self.start_ns)

    def next(self) -> Optional[ScheduledMessage]:
        """Play the next message: return it and count it, ``None`` when playback is over."""
        message = self.peek()
        if message is not None:
            self._next = None
            played = self.player.played
            played[message.source] = played.get(message.source, 0) + 1
        return message

    def take(self, count: int) -> list[ScheduledMessage]:
        """Play up to ``count`` messages at once; 0 plays to the end of the current pass.

        Parameters
        ----------
        count : int
            >= 0, as ``rosbag2_interfaces/srv/Burst.num_messages``.

        Returns
        -------
        list of ScheduledMessage
            Fewer than ``count`` when playback ends first; a burst never crosses into the
            next loop pass when ``count`` is 0.
        """
        if isinstance(count, bool) or not isinstance(count, int) or count < 0:
            raise PlaybackError(f'burst count must be an integer >= 0, got {count!r}')
        taken: list[ScheduledMessage] = []
        loop = self.loop if self.peek() is None else self.peek().loop
        while count == 0 or len(taken) < count:
            message = self.peek()
            if message is None or count == 0 and message.loop != loop:
                break
            taken.append(self.next())
        return taken

    def seek(self, bag_time_ns: int) -> int:
        """Continue with the first message recorded at or after ``bag_time_ns``.

        A time before the window's start means its start (as rosbag2 clamps to the bag's
        start); a time past its last message leaves nothing to play in this pass.

        Parameters
        ----------
        bag_time_ns : int
            Bag time (log time), ns.

        Returns
        -------
        int
            Playback time of ``bag_time_ns`` in the current pass, ns: where the
            :class:`~sdc_guidance.bag.playback_clock.PlaybackClock` must jump
            (:meth:`~sdc_guidance.bag.playback_clock.PlaybackClock.hold`).
        """
        target = max(int(bag_time_ns), self.start_ns)
        self._next = None
        self._done = False
        self._open(target)
        return self._offset + target - self.start_ns


def topics_summary(topics: Sequence[PlayedTopic]) -> str:
    """``'/odom -> /robot/odom [nav_msgs/msg/Odometry, reliable volatile 200]'`` lines."""
    lines = []
    for t in topics:
        where = t.source if t.output == t.source else f'{t.source} -> {t.output}'
        lines.append(f'{where} [{t.type_name}, {t.qos.reliability} {t.qos.durability} '
                     f'{t.qos.depth}{"" if t.qos.from_bag else ", default QoS"}]')
    return '\n'.join(lines)
