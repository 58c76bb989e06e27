"""Play a rosbag2 MCAP bag back in time, without rclpy: what to publish, where, and when.

:class:`BagPlayer` opens a bag directory (``metadata.yaml`` + ``.mcap``) or a bare ``.mcap``
file, selects and renames topics, cuts a time window and yields the stored (serialized)
messages, looping if asked.  :class:`PlaybackClock` maps bag time to wall time for a rate
factor with pause and resume.  Both take the current monotonic time as an argument, so the
timing is tested without ROS and without sleeping; the ``replay`` node
(:mod:`sdc_guidance.nodes.replay`) only adds publishers, ``/clock`` and services.

Other helpers: :func:`replay_qos` turns rosbag2 ``offered_qos_profiles`` into the profile to
publish with, and :data:`ADAPTERS` convert a message type into another one the consumer
expects (e.g. a ``PoseStamped`` target into the ``PointStamped`` the tracker reads).

Times are integer nanoseconds of the bag's clock (log time) unless a name ends in ``_s``.
"""
from __future__ import annotations

import dataclasses
import math
import os
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, Optional

import yaml

from sdc_guidance.bag.reader import (RawBagMessage, TopicInfo, TruncatedBagWarning,
                                     read_raw_messages, topic_info)

__all__ = [
    'ADAPTERS',
    'Adapter',
    'BagPlayer',
    'PlaybackClock',
    'PlaybackError',
    'PlaybackOptions',
    'PlayedTopic',
    'QosSpec',
    'ScheduledMessage',
    'cdr_stamp_ns',
    'parse_adapt_entries',
    'parse_count_entries',
    'parse_remap_entries',
    'replay_qos',
    'topics_summary',
]

NS_PER_S = 1_000_000_000


class PlaybackError(ValueError):
    """A playback option is invalid; the message names the option (parameter)."""


# ----------------------------------------------------------------------------------- QoS

_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                4: 'best_available'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
               4: 'best_available'}
_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}


@dataclass(frozen=True)
class QosSpec:
    """Publisher QoS for one replayed topic, in ROS words.

    Attributes
    ----------
    reliability : {'reliable', 'best_effort'}
    durability : {'volatile', 'transient_local'}
    depth : int
        Keep-last depth, >= 1.
    from_bag : bool
        Whether the bag's offered profiles decided it (else the default was used).
    note : str
        Why the profile differs from what was offered, ``''`` when it does not.
    """

    reliability: str = 'reliable'
    durability: str = 'volatile'
    depth: int = 100
    from_bag: bool = False
    note: str = ''


def _policy(value: Any, names: Mapping[int, str]) -> str:
    """A QoS policy as stored by rosbag2: an integer (version <= 8) or a name (version 9)."""
    if isinstance(value, bool):
        return 'unknown'
    if isinstance(value, int):
        return names.get(value, 'unknown')
    return str(value).strip().lower()


def _offered_profiles(offered: Any) -> list[dict]:
    """The stored ``offered_qos_profiles`` as a list of dicts (``[]`` if none or unreadable)."""
    if isinstance(offered, str):
        if not offered.strip():
            return []
        try:
            offered = yaml.safe_load(offered)
        except yaml.YAMLError:
            return []
    if not isinstance(offered, list):
        return []
    return [p for p in offered if isinstance(p, dict)]


def replay_qos(offered: Any, default_depth: int = 100) -> QosSpec:
    """Profile to replay a topic with, from what its recorded publishers offered.

    Follows rosbag2's player: reliable only if every recorded publisher was reliable,
    transient local only if every one was; the depth is the largest keep-last depth offered
    (``default_depth`` for keep-all or system-default history).  Without stored profiles
    (e.g. a bag from another writer) the default is reliable, volatile, ``default_depth``.

    Parameters
    ----------
    offered : str or list
        ``offered_qos_profiles`` as :func:`sdc_guidance.bag.reader.topic_info` returns it.
    default_depth : int
        Keep-last depth when the bag does not tell one, >= 1.

    Returns
    -------
    QosSpec
    """
    profiles = _offered_profiles(offered)
    if not profiles:
        return QosSpec(depth=default_depth)
    reliabilities = {_policy(p.get('reliability'), _RELIABILITY) for p in profiles}
    durabilities = {_policy(p.get('durability'), _DURABILITY) for p in profiles}
    notes = []
    reliability = 'best_effort' if 'best_effort' in reliabilities else 'reliable'
    if reliability == 'best_effort' and len(reliabilities) > 1:
        notes.append('publishers offered mixed reliability: replaying best effort')
    durability = 'transient_local' if durabilities == {'transient_local'} else 'volatile'
    if 'transient_local' in durabilities and durability == 'volatile':
        notes.append('publishers offered mixed durability: replaying volatile')
    depths = []
    for p in profiles:
        depth = p.get('depth')
        if _policy(p.get('history'), _HISTORY) == 'keep_last' and isinstance(depth, int) \
                and not isinstance(depth, bool) and depth > 0:
            depths.append(depth)
    return QosSpec(reliability, durability, max(depths) if depths else default_depth,
                   True, '; '.join(notes))


# ------------------------------------------------------------------------------ adapters

def _pose_to_point(msg: Any, point_stamped: Any) -> Any:
    out = point_stamped()
    out.header = msg.header
    p = msg.pose.position
    out.point.x, out.point.y, out.point.z = p.x, p.y, p.z
    return out


def _odometry_to_point(msg: Any, point_stamped: Any) -> Any:
    out = point_stamped()
    out.header = msg.header
    p = msg.pose.pose.position
    out.point.x, out.point.y, out.point.z = p.x, p.y, p.z
    return out


@dataclass(frozen=True)
class Adapter:
    """Converts each message of ``input_type`` into one of ``output_type``.

    ``convert(msg, output_class)`` gets a deserialized message and the class to build;
    it only reads and writes fields, so it works with any message implementation.
    """

    name: str
    input_type: str
    output_type: str
    convert: Callable[[Any, Any], Any]
    description: str


#: Message adapters by name, for ``replay --adapt TOPIC=NAME``.
ADAPTERS: dict[str, Adapter] = {
    a.name: a for a in (
        Adapter('pose_to_point', 'geometry_msgs/msg/PoseStamped',
                'geometry_msgs/msg/PointStamped', _pose_to_point,
                'position of a PoseStamped, same header (orientation dropped)'),
        Adapter('odometry_to_point', 'nav_msgs/msg/Odometry', 'geometry_msgs/msg/PointStamped',
                _odometry_to_point,
                'pose.pose.position of an Odometry, same header (e.g. a target robot\'s odom)'),
    )
}


# ------------------------------------------------------------------------ option parsing

def parse_remap_entries(entries: Iterable[str], parameter: str = 'remap') -> dict[str, str]:
    """``['/a:=/b', ...]`` -> ``{'/a': '/b'}``; a malformed entry names ``parameter``."""
    remap: dict[str, str] = {}
    for entry in entries:
        old, sep, new = (part.strip() for part in str(entry).partition(':='))
        if not sep or not old or not new:
            raise PlaybackError(f"parameter '{parameter}': entry {entry!r} is not 'from:=to'")
        remap[old] = new
    return remap


def parse_count_entries(entries: Iterable[str], parameter: str) -> dict[str, int]:
    """``['odom=2', ...]`` -> ``{'odom': 2}``; a malformed entry names ``parameter``."""
    counts: dict[str, int] = {}
    for entry in entries:
        topic, _, count = (part.strip() for part in str(entry).partition('='))
        if not topic or not count.isdigit():
            raise PlaybackError(f"parameter '{parameter}': entry {entry!r} is not 'topic=count'")
        counts[topic] = int(count)
    return counts


def parse_adapt_entries(entries: Iterable[str], parameter: str = 'adapt') -> dict[str, Adapter]:
    """``['/target_pose=pose_to_point']`` -> ``{'/target_pose': ADAPTERS['pose_to_point']}``."""
    adapt: dict[str, Adapter] = {}
    for entry in entries:
        topic, _, name = (part.strip() for part in str(entry).partition('='))
        if not topic or not name:
            raise PlaybackError(f"parameter '{parameter}': entry {entry!r} is not "
                                "'topic=adapter'")
        if name not in ADAPTERS:
            raise PlaybackError(f"parameter '{parameter}': unknown adapter {name!r} "
                                f'(known: {", ".join(sorted(ADAPTERS))})')
        adapt[topic] = ADAPTERS[name]
    return adapt


def cdr_stamp_ns(data: bytes) -> int:
    """Time stored first in a CDR message, ns: ``header.stamp`` of stamped messages.

    Valid for types whose first field is a ``std_msgs/Header`` or a
    ``builtin_interfaces/Time`` (``rosgraph_msgs/Clock``, ``PointStamped``, ``Odometry``, ...).

    Parameters
    ----------
    data : bytes
        Serialized message with its 4-byte encapsulation header.

    Raises
    ------
    ValueError
        If ``data`` is too short or not plain CDR.
    """
    if len(data) < 12:
        raise ValueError(f'serialized message of {len(data)} bytes is too short to hold a stamp')
    kind = data[1]
    if data[0] != 0 or kind not in (0, 1):
        raise ValueError(f'not a plain CDR message (encapsulation {data[:2].hex()})')
    order = 'little' if kind == 1 else 'big'
    sec = int.from_bytes(data[4:8], order, signed=True)
    nanosec = int.from_bytes(data[8:12], order, signed=False)
    return sec * NS_PER_S + nanosec


# ------------------------------------------------------------------------------- player

@dataclass(frozen=True)
class PlaybackOptions:
    """What to play and how (names as the ``replay`` node's parameters).

    Attributes
    ----------
    rate : float
        Bag seconds per wall second, > 0.
    start_offset : float
        Start this many s after the bag's first message, >= 0.
    duration : float
        Play this many s of bag time from there; 0 plays to the end.
    topics : tuple of str
        Recorded topic names to play; empty plays every topic.
    remap : mapping of str to str
        Recorded name -> published name.
    loop : bool
        Start over at the window's start after its last message.
    default_qos_depth : int
        Keep-last depth for topics without stored QoS profiles.
    """

    rate: float = 1.0
    start_offset: float = 0.0
    duration: float = 0.0
    topics: tuple[str, ...] = ()
    remap: Mapping[str, str] = field(default_factory=dict)
    loop: bool = False
    default_qos_depth: int = 100

    def __post_init__(self) -> None:
        if not (isinstance(self.rate, (int, float)) and math.isfinite(self.rate)
                and self.rate > 0):
            raise PlaybackError(f"parameter 'rate' must be a finite number > 0, got {self.rate!r}")
        for name in ('start_offset', 'duration'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise PlaybackError(f"parameter '{name}' must be a finite number >= 0, "
                                    f'got {value!r}')
        if not isinstance(self.default_qos_depth, int) or self.default_qos_depth < 1:
            raise PlaybackError("parameter 'default_qos_depth' must be an integer >= 1, "
                                f'got {self.default_qos_depth!r}')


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
        self.problems: list[str] = []
        self.topics: dict[str, PlayedTopic] = self._select()
        self._start_ns: Optional[int] = None
        self.played: dict[str, int] = {}

    def _read_info(self) -> dict[str, TopicInfo]:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always', TruncatedBagWarning)
            info = topic_info(self.path)
        self._truncated = [str(w.message) for w in caught
                           if issubclass(w.category, TruncatedBagWarning)]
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
        wanted = list(dict.fromkeys(o.topics)) if o.topics else sorted(self.info)
        played: dict[str, PlayedTopic] = {}
        outputs: dict[str, str] = {}
        for name in wanted:
            entry = self.info[name]
            output = o.remap.get(name, name)
            if output in outputs:
                raise PlaybackError(f"parameter 'remap': {name!r} and {outputs[output]!r} would "
                                    f'both be published as {output!r}')
            outputs[output] = name
            played[name] = PlayedTopic(name, output, entry.type_name, entry.message_encoding,
                                       replay_qos(entry.offered_qos_profiles,
                                                  o.default_qos_depth),
                                       entry.message_count)
        return played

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
        """Played bag-time window ``[start, end]``, ns; ``end`` ``None`` plays to the end."""
        start = self.start_ns + int(round(self.options.start_offset * NS_PER_S))
        if self.options.duration > 0:
            return start, start + int(round(self.options.duration * NS_PER_S))
        return start, None

    def _read(self) -> Iterator[RawBagMessage]:
        """Stored messages of every topic; truncation reported in :attr:`problems`."""
        messages = read_raw_messages(self.path)
        while True:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter('always', TruncatedBagWarning)
                message = next(messages, None)
            for w in caught:
                if issubclass(w.category, TruncatedBagWarning):
                    text = f'{w.message}; playback ends at the last readable message'
                    if text not in self.problems:
                        self.problems.append(text)
                else:
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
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
        """
        start, end = self.window
        loop, offset = 0, 0
        while True:
            last = None
            for message in self._read():
                if message.log_time_ns < start:
                    continue
                if end is not None and message.log_time_ns > end:
                    break
                topic = self.topics.get(message.topic)
                if topic is None:
                    continue
                last = message.log_time_ns
                self.played[message.topic] = self.played.get(message.topic, 0) + 1
                yield ScheduledMessage(message.topic, topic.output, message.log_time_ns,
                                       offset + message.log_time_ns - start, loop, message.data)
            if not self.options.loop:
                return
            if last is None:
                raise PlaybackError("parameter 'loop': the played window holds no message of "
                                    'the selected topics')
            loop += 1
            offset += max(last - start, 1)

    def report(self) -> str:
        """One line: messages played per topic, topics skipped and why, read problems."""
        played = ', '.join(f'{self.topics[s].output if s in self.topics else s}: {n}'
                           for s, n in self.played.items()) or 'nothing'
        parts = [f'played {sum(self.played.values())} messages ({played})']
        if self.skipped:
            parts.append('skipped ' + '; '.join(f'{t} ({why})' for t, why in self.skipped.items()))
        parts += self.problems
        return '; '.join(parts)


# -------------------------------------------------------------------------------- clock

class PlaybackClock:
    """Maps the playback timeline to wall time at a rate factor, with pause and resume.

    Parameters
    ----------
    rate : float
        Playback seconds per wall second, > 0.
    now_s : float
        Current monotonic wall time, s; playback time 0 is now.
    paused : bool
        Start paused.

    Notes
    -----
    Playback time is in ns (:attr:`ScheduledMessage.play_time_ns`); wall times are in s
    of a monotonic clock supplied by the caller on every call, so nothing here sleeps.
    """

    def __init__(self, rate: float, now_s: float, paused: bool = False) -> None:
        if not (math.isfinite(rate) and rate > 0):
            raise PlaybackError(f"parameter 'rate' must be a finite number > 0, got {rate!r}")
        self.rate = float(rate)
        self._anchor_wall_s = now_s
        self._anchor_play_ns = 0
        self.paused = paused

    def play_time_ns(self, now_s: float) -> int:
        """Playback time reached at wall time ``now_s``, ns."""
        if self.paused:
            return self._anchor_play_ns
        return self._anchor_play_ns + int((now_s - self._anchor_wall_s) * self.rate * NS_PER_S)

    def wait_s(self, play_time_ns: int, now_s: float) -> float:
        """Wall seconds until ``play_time_ns`` is due: <= 0 when due, ``inf`` while paused."""
        if self.paused:
            return math.inf
        due = self._anchor_wall_s + (play_time_ns - self._anchor_play_ns) / (self.rate * NS_PER_S)
        return due - now_s

    def pause(self, now_s: float) -> bool:
        """Freeze playback time; ``False`` if it was already paused."""
        if self.paused:
            return False
        self._anchor_play_ns = self.play_time_ns(now_s)
        self._anchor_wall_s = now_s
        self.paused = True
        return True

    def resume(self, now_s: float) -> bool:
        """Let playback time run again from where it stopped; ``False`` if it was running."""
        if not self.paused:
            return False
        self._anchor_wall_s = now_s
        self.paused = False
        return True

    def hold(self, play_time_ns: int, now_s: float) -> None:
        """Re-anchor so that ``play_time_ns`` is reached now (after a lockstep wait or a
        publication that ran late), keeping later messages' spacing."""
        self._anchor_play_ns = play_time_ns
        self._anchor_wall_s = now_s


def topics_summary(topics: Sequence[PlayedTopic]) -> str:
    """``'/odom -> /robot/odom [nav_msgs/msg/Odometry, reliable volatile 200]'`` lines."""
    lines = []
    for t in topics:
        where = t.source if t.output == t.source else f'{t.source} -> {t.output}'
        lines.append(f'{where} [{t.type_name}, {t.qos.reliability} {t.qos.durability} '
                     f'{t.qos.depth}{"" if t.qos.from_bag else ", default QoS"}]')
    return '\n'.join(lines)
