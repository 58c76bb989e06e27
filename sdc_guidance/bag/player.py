"""Play a rosbag2 MCAP bag back in time, without rclpy: what to publish, where, and when.

:class:`BagPlayer` opens a bag directory (``metadata.yaml`` + ``.mcap``) or a bare ``.mcap``
file, selects and renames topics, cuts a time window and yields the stored (serialized)
messages, looping if asked; :class:`PlaybackCursor` walks them one at a time with the
controls of ``ros2 bag play`` (play next, burst, seek).  :class:`PlaybackClock` maps bag time
to wall time for a rate factor with pause, resume, rate change and start delay.  Both take the
current monotonic time as an argument, so the timing is tested without ROS and without
sleeping; the ``replay`` node (:mod:`sdc_guidance.nodes.replay`) only adds publishers,
``/clock``, services and parameters.

Other helpers: :func:`replay_qos` turns rosbag2 ``offered_qos_profiles`` into the profile to
publish with, and :data:`ADAPTERS` convert a message type into another one the consumer
expects (e.g. a ``PoseStamped`` target into the ``PointStamped`` the tracker reads).

Times are integer nanoseconds of the bag's clock (log time) unless a name ends in ``_s``.
"""
from __future__ import annotations

import dataclasses
import math
import os
import re
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, Optional

import yaml

from sdc_guidance.bag.reader import (RawBagMessage, TopicInfo, TruncatedBagWarning,
                                     read_raw_messages, topic_info)
from sdc_guidance.errors import BagWarning, CorruptBagWarning
from sdc_guidance.errors import PlaybackError  # noqa: F401 (re-exported)
from sdc_guidance.stamps import NS_PER_S, seconds_to_ns

__all__ = [
    'ADAPTERS',
    'Adapter',
    'BagPlayer',
    'PlaybackClock',
    'PlaybackError',
    'PlaybackOptions',
    'PlaybackCursor',
    'PlayedTopic',
    'QosSpec',
    'ScheduledMessage',
    'cdr_stamp_ns',
    'parse_adapt_entries',
    'parse_count_entries',
    'parse_qos_overrides',
    'read_qos_override_file',
    'parse_remap_entries',
    'replay_qos',
    'topics_summary',
]



# ----------------------------------------------------------------------------------- QoS

_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                4: 'best_available'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
               4: 'best_available'}
_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_LIVELINESS = {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
               5: 'best_available'}


@dataclass(frozen=True)
class QosSpec:
    """Publisher QoS for one replayed topic, in ROS words.

    Attributes
    ----------
    reliability : {'reliable', 'best_effort', 'system_default', 'best_available'}
    durability : {'volatile', 'transient_local', 'system_default', 'best_available'}
    depth : int
        Keep-last depth, >= 1 (ignored with ``history='keep_all'``).
    from_bag : bool
        Whether the bag's offered profiles decided it (else the default was used).
    note : str
        Why the profile differs from what was offered, ``''`` when it does not.
    history : {'keep_last', 'keep_all', 'system_default'}
    deadline_ns, lifespan_ns, liveliness_lease_duration_ns : int
        Durations, ns; 0 leaves the middleware's default (infinite).
    liveliness : {'system_default', 'automatic', 'manual_by_topic', 'best_available'}
    avoid_ros_namespace_conventions : bool
    overridden : bool
        Whether a QoS override file (``qos_profile_overrides_path``) set it.
    """

    reliability: str = 'reliable'
    durability: str = 'volatile'
    depth: int = 100
    from_bag: bool = False
    note: str = ''
    history: str = 'keep_last'
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness: str = 'system_default'
    liveliness_lease_duration_ns: int = 0
    avoid_ros_namespace_conventions: bool = False
    overridden: bool = False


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


_OVERRIDE_POLICIES = {'history': _HISTORY, 'reliability': _RELIABILITY,
                      'durability': _DURABILITY, 'liveliness': _LIVELINESS}
_OVERRIDE_DURATIONS = {'deadline': 'deadline_ns', 'lifespan': 'lifespan_ns',
                       'liveliness_lease_duration': 'liveliness_lease_duration_ns'}


def _override_duration(value: Any, where: str) -> int:
    """``{sec: S, nsec: N}`` (rosbag2's YAML form) -> ns."""
    if not isinstance(value, Mapping) or set(value) - {'sec', 'nsec'} or not all(
            isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in value.values()):
        raise PlaybackError(f'{where} must be {{sec: S, nsec: N}} with integers >= 0, '
                            f'got {value!r}')
    return int(value.get('sec', 0)) * NS_PER_S + int(value.get('nsec', 0))


def read_qos_override_file(path: str | os.PathLike[str],
                           parameter: str = 'qos_profile_overrides_path') -> dict[str, Any]:
    """The content of a rosbag2 QoS override file, checked by :func:`parse_qos_overrides`.

    Raises
    ------
    PlaybackError
        Naming ``parameter`` if the file cannot be read, is not YAML or not valid.
    """
    where = f"parameter '{parameter}': {path}"
    try:
        with open(path) as stream:
            content = yaml.safe_load(stream) or {}
    except OSError as exc:
        raise PlaybackError(f'{where}: cannot read it ({exc.strerror})') from exc
    except yaml.YAMLError as exc:
        raise PlaybackError(f'{where}: not valid YAML ({exc})') from exc
    if not isinstance(content, Mapping):
        raise PlaybackError(f'{where}: expected a mapping of topic name to QoS profile')
    content = {str(k): v for k, v in content.items()}
    parse_qos_overrides(content, _where=where)
    return content


def parse_qos_overrides(source: str | os.PathLike[str] | Mapping[str, Any],
                        base: Optional[Mapping[str, QosSpec]] = None,
                        parameter: str = 'qos_profile_overrides_path', *, _where: str = ''
                        ) -> dict[str, QosSpec]:
    """QoS profiles by recorded topic name from a rosbag2 QoS override file.

    The file is the one ``ros2 bag play --qos-profile-overrides-path`` reads: a YAML mapping
    of topic name to a profile with any of ``history``, ``depth``, ``reliability``,
    ``durability``, ``deadline``, ``lifespan``, ``liveliness``, ``liveliness_lease_duration``
    (durations as ``{sec, nsec}``) and ``avoid_ros_namespace_conventions``; policies by name
    (``reliable``, ``transient_local``, ...) or by rosbag2's integer codes.

    Parameters
    ----------
    source : str, os.PathLike or mapping
        The file, or its already parsed content.
    base : mapping of str to QosSpec, optional
        Profile each topic would have without the override (from the bag); a policy the file
        leaves out keeps its value from there (rosbag2 requires every key instead).
    parameter : str
        Parameter named in error messages.

    Returns
    -------
    dict of str to QosSpec
        Marked ``overridden``.

    Raises
    ------
    PlaybackError
        If the file cannot be read or holds an unknown key or value.
    """
    if isinstance(source, Mapping):
        content: Any = source
        where = _where or f"parameter '{parameter}'"
    else:
        where = f"parameter '{parameter}': {source}"
        content = read_qos_override_file(source, parameter)
    if not isinstance(content, Mapping):
        raise PlaybackError(f'{where}: expected a mapping of topic name to QoS profile')
    known = set(_OVERRIDE_POLICIES) | set(_OVERRIDE_DURATIONS) | \
        {'depth', 'avoid_ros_namespace_conventions'}
    overrides: dict[str, QosSpec] = {}
    for topic, profile in content.items():
        here = f'{where}: topic {topic!r}'
        if not isinstance(profile, Mapping):
            raise PlaybackError(f'{here}: expected a mapping of QoS policies')
        unknown = set(profile) - known
        if unknown:
            raise PlaybackError(f'{here}: unknown key(s) {", ".join(sorted(map(str, unknown)))} '
                                f'(known: {", ".join(sorted(known))})')
        fields: dict[str, Any] = {'overridden': True, 'from_bag': False, 'note': ''}
        for key, names in _OVERRIDE_POLICIES.items():
            if key in profile:
                value = _policy(profile[key], names)
                if value not in set(names.values()) - {'unknown'}:
                    raise PlaybackError(f'{here}: {key} {profile[key]!r} is not one of '
                                        f'{sorted(set(names.values()) - {"unknown"})}')
                fields[key] = value
        if 'depth' in profile:
            depth = profile['depth']
            if isinstance(depth, bool) or not isinstance(depth, int) or depth < 0:
                raise PlaybackError(f'{here}: depth must be an integer >= 0, got {depth!r}')
            if depth == 0 and fields.get('history', 'keep_last') == 'keep_last':
                raise PlaybackError(f'{here}: depth 0 with keep_last history keeps nothing')
            fields['depth'] = depth
        for key, name in _OVERRIDE_DURATIONS.items():
            if key in profile:
                fields[name] = _override_duration(profile[key], f'{here}: {key}')
        if 'avoid_ros_namespace_conventions' in profile:
            flag = profile['avoid_ros_namespace_conventions']
            if not isinstance(flag, bool):
                raise PlaybackError(f'{here}: avoid_ros_namespace_conventions must be true or '
                                    f'false, got {flag!r}')
            fields['avoid_ros_namespace_conventions'] = flag
        start = (base or {}).get(str(topic), QosSpec())
        overrides[str(topic)] = dataclasses.replace(start, **fields)
    return overrides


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
                "pose.pose.position of an Odometry, same header (e.g. a target robot's odom)"),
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
        Recorded topic names to play.
    remap : mapping of str to str
        Recorded name -> published name.
    loop : bool
        Start over at the window's start after its last message.
    default_qos_depth : int
        Keep-last depth for topics without stored QoS profiles.
    regex : str
        Also play the recorded topics whose whole name matches this regular expression;
        with neither ``topics`` nor ``regex`` every topic is played.
    exclude_regex : str
        Do not play the topics whose whole name matches it (even if listed in ``topics``).
    playback_until_ns : int or None
        Stop before the first message recorded after this bag time, ns; with ``duration``
        the later of the two ends applies (as ``ros2 bag play``).  ``None``: no such limit.
    qos_overrides : mapping of str to mapping
        Recorded topic -> QoS profile in rosbag2's override-file form
        (:func:`parse_qos_overrides`), replacing the profile adapted from the bag.
    """

    rate: float = 1.0
    start_offset: float = 0.0
    duration: float = 0.0
    topics: tuple[str, ...] = ()
    remap: Mapping[str, str] = field(default_factory=dict)
    loop: bool = False
    default_qos_depth: int = 100
    regex: str = ''
    exclude_regex: str = ''
    playback_until_ns: Optional[int] = None
    qos_overrides: Mapping[str, Any] = field(default_factory=dict)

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
        for name in ('regex', 'exclude_regex'):
            try:
                re.compile(getattr(self, name))
            except re.error as exc:
                raise PlaybackError(f"parameter '{name}': {getattr(self, name)!r} is not a "
                                    f'regular expression ({exc})') from exc
        parse_qos_overrides(self.qos_overrides)

    def selects(self, topic: str) -> bool:
        """Whether a recorded topic is played: listed in ``topics`` or matching ``regex``
        (every topic when both are empty), and not matching ``exclude_regex``."""
        if self.exclude_regex and re.fullmatch(self.exclude_regex, topic):
            return False
        if not self.topics and not self.regex:
            return True
        return topic in self.topics or bool(self.regex and re.fullmatch(self.regex, topic))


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
            :class:`PlaybackClock` must jump (:meth:`PlaybackClock.hold`).
        """
        target = max(int(bag_time_ns), self.start_ns)
        self._next = None
        self._done = False
        self._open(target)
        return self._offset + target - self.start_ns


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

    def set_rate(self, rate: float, now_s: float) -> bool:
        """Play at ``rate`` from now on, keeping the playback time reached; ``False`` (and
        no change) unless ``rate`` is a finite number > 0, as rosbag2's ``~/set_rate``."""
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or \
                not (math.isfinite(rate) and rate > 0):
            return False
        if not self.paused:
            self._anchor_play_ns = self.play_time_ns(now_s)
            self._anchor_wall_s = now_s
        self.rate = float(rate)
        return True

    def postpone(self, delay_s: float) -> None:
        """Shift every later due time by ``delay_s`` wall seconds (``ros2 bag play --delay``:
        before each pass of the bag).  No effect while paused: resuming starts from then."""
        if not self.paused:
            self._anchor_wall_s += delay_s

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
