"""QoS of recorded topics in rosbag2's words, without rclpy.

rosbag2 stores the profiles a topic's publishers offered (``offered_qos_profiles`` in
``metadata.yaml``: integer policy codes up to metadata version 8, names in version 9) and
``ros2 bag play --qos-profile-overrides-path`` reads profiles by topic from a YAML file.
:class:`QosSpec` is one such profile; :func:`replay_qos` adapts the offered ones to the
profile to replay with, :func:`parse_qos_overrides` reads an override file, and
:func:`offered_qos_yaml` writes profiles in the metadata form.  The conversions to and from
rclpy's ``QoSProfile`` are :mod:`sdc_guidance.nodes.qos`.

Durations are integer nanoseconds.
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Optional

import yaml

from sdc_guidance.errors import PlaybackError
from sdc_guidance.stamps import NS_PER_S, ns_to_sec_nanosec

__all__ = [
    'QosSpec',
    'offered_qos_yaml',
    'parse_qos_overrides',
    'policy_code',
    'policy_name',
    'read_qos_override_file',
    'replay_qos',
]


# rosbag2's integer codes of each policy (rmw's enums), by metadata version <= 8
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


def policy_name(policy: str, value: Any) -> str:
    """A QoS policy's value by name: rosbag2's integer code (rmw's enum) or a name.

    Parameters
    ----------
    policy : {'history', 'reliability', 'durability', 'liveliness'}
    value : int or str
        As stored by rosbag2 (integer up to metadata version 8, name in version 9).

    Returns
    -------
    str
        ``'unknown'`` for a code rosbag2 does not know.
    """
    return _policy(value, _OVERRIDE_POLICIES[policy])


def policy_code(policy: str, name: str) -> int:
    """rosbag2's integer code of a policy value named as :func:`policy_name` gives it (the
    value of rmw's, and rclpy's, enum)."""
    return {v: k for k, v in _OVERRIDE_POLICIES[policy].items()}[name]


def _sec_nsec(ns: int) -> dict[str, int]:
    sec, nsec = ns_to_sec_nanosec(ns)
    return {'sec': sec, 'nsec': nsec}


def offered_qos_yaml(profiles: Sequence[QosSpec]) -> str:
    """Publisher QoS profiles as rosbag2 metadata version 8 stores ``offered_qos_profiles``.

    Parameters
    ----------
    profiles : sequence of QosSpec
        Offered profiles, one per publisher
        (:func:`sdc_guidance.nodes.qos.qos_profiles_to_yaml` converts rclpy's).

    Returns
    -------
    str
        YAML list with integer policy codes and ``{sec, nsec}`` durations, ``''`` when there
        are none.
    """
    if not profiles:
        return ''
    entries = [
        {
            'history': policy_code('history', q.history),
            'depth': int(q.depth),
            'reliability': policy_code('reliability', q.reliability),
            'durability': policy_code('durability', q.durability),
            'deadline': _sec_nsec(q.deadline_ns),
            'lifespan': _sec_nsec(q.lifespan_ns),
            'liveliness': policy_code('liveliness', q.liveliness),
            'liveliness_lease_duration': _sec_nsec(q.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': bool(q.avoid_ros_namespace_conventions),
        }
        for q in profiles
    ]
    return yaml.safe_dump(entries, sort_keys=False, default_flow_style=False).strip()
