"""``sdc-guidance bag info``: what ``ros2 bag info`` prints about a bag, from the files
themselves, for any rosbag2 MCAP bag -- a bag folder, one ``.mcap`` file, or a folder of split
files without ``metadata.yaml`` -- plus what is incomplete or corrupt in it, and where.

Counts are of the messages that can be read (intact chunks); what damage cost is listed under
the problems.  ``metadata.yaml``, when there is one, adds what the files may not carry: the
offered QoS profiles, the ROS distro, rosbag2's own compression settings.

This module never imports rclpy.
"""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Optional

import yaml

from sdc_guidance.bag.integrity import verify_bag
from sdc_guidance.bag.mcap_scan import describe_lost
from sdc_guidance.bag.reader import TopicInfo, file_topic_info

__all__ = ['bag_info', 'format_bag_info']

#: rosbag2's service event topics (``<service>/_service_event``, type ``<srv>_Event``): listed
#: apart, as ``ros2 bag info`` does.
_SERVICE_EVENT = '/_service_event'

#: rmw QoS enumerations as rosbag2 metadata (version <= 8) stores them, by policy.
_QOS_NAMES = {
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                    4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                   4: 'best_available'},
    'liveliness': {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
                   5: 'best_available'},
}


def _metadata(directory: Path) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` of the folder's ``metadata.yaml``, ``{}`` without one."""
    try:
        info = yaml.safe_load((directory / 'metadata.yaml').read_text(encoding='utf-8'))
        info = info['rosbag2_bagfile_information']
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError):
        return {}
    return info if isinstance(info, dict) else {}


def _record_metadata(scans) -> dict[str, Any]:
    """The ``rosbag2`` metadata record of the first file that has one (rosbag2 >= Iron keeps
    the bag's metadata there too), ``{}`` otherwise."""
    for scan in scans:
        for record in scan.metadata:
            if record.name == 'rosbag2':
                try:
                    info = yaml.safe_load(record.metadata.get('serialized_metadata', ''))
                except yaml.YAMLError:
                    continue
                if isinstance(info, dict):
                    info = info.get('rosbag2_bagfile_information', info)
                    if isinstance(info, dict):
                        return info
    return {}


def _qos_list(offered: Any) -> list[dict[str, Any]]:
    """Offered QoS profiles as a list of dicts, whatever the metadata version stored."""
    if isinstance(offered, str):
        try:
            offered = yaml.safe_load(offered) if offered.strip() else []
        except yaml.YAMLError:
            return []
    return [p for p in offered if isinstance(p, dict)] if isinstance(offered, list) else []


def describe_qos(offered: Any) -> str:
    """``'reliable, volatile, keep_last 10'`` per offered profile (``' / '`` between several
    publishers), ``'none stored'`` when the writer stored none."""
    profiles = _qos_list(offered)
    if not profiles:
        return 'none stored'
    shown = []
    for profile in profiles:
        names = {}
        for policy, table in _QOS_NAMES.items():
            value = profile.get(policy)
            names[policy] = table.get(value, str(value)) if isinstance(value, int) \
                else str(value)
        history = names['history']
        history = f"keep_last {profile.get('depth')}" if history == 'keep_last' \
            else f'history {history}'
        shown.append(f"{names['reliability']}, {names['durability']}, {history}")
    return ' / '.join(dict.fromkeys(shown))


def _merge_topics(scans) -> dict[str, TopicInfo]:
    merged: dict[str, TopicInfo] = {}
    for scan in scans:
        for name, entry in file_topic_info(scan).items():
            before = merged.get(name)
            merged[name] = entry if before is None else before._replace(
                message_count=entry.message_count + before.message_count)
    return merged


def bag_info(bag_path: str | os.PathLike[str]) -> dict[str, Any]:
    """What ``ros2 bag info`` tells about a bag, and what is wrong with it.

    Parameters
    ----------
    bag_path : str or os.PathLike
        A bag folder (with or without ``metadata.yaml``) or one ``.mcap`` file.

    Returns
    -------
    dict
        ``bag``; ``files`` (each: ``path``, ``size`` in bytes, ``message_count``,
        ``start_ns``, ``end_ns``, ``compression``, ``incomplete`` and ``damage`` one-liners);
        ``bag_size`` (bytes); ``storage_identifier``; ``ros_distro``; ``start_ns``,
        ``end_ns``, ``duration_ns`` (log times of the first and last readable message, ns;
        ``None`` without messages); ``message_count`` (readable, service events excluded);
        ``compression`` (chunk compressions in use; rosbag2's ``compression_format`` and
        ``compression_mode``); ``topics`` and ``services`` (each: ``name``, ``type``,
        ``message_count``, ``serialization_format``, ``offered_qos_profiles`` as stored);
        ``incomplete`` and ``corrupt`` (one line per file); ``missing_files``;
        ``messages_lost`` (per topic, ``None``: unknown, ``{}``: none).

    Raises
    ------
    FileNotFoundError
        If there is no bag at ``bag_path``.
    ValueError
        If a file is not an MCAP file.
    """
    path = Path(bag_path)
    integrity = verify_bag(path)
    scans = integrity.scans
    stated = _metadata(path) if path.is_dir() else {}
    recorded = _record_metadata(scans)
    topics = _merge_topics(scans)
    stated_topics = {}
    for entry in stated.get('topics_with_message_count') or []:
        meta = entry.get('topic_metadata') if isinstance(entry, dict) else None
        if isinstance(meta, dict) and 'name' in meta:
            stated_topics[meta['name']] = meta
    entries, services = [], []
    for name in sorted(topics):
        topic = topics[name]
        offered = topic.offered_qos_profiles or \
            stated_topics.get(name, {}).get('offered_qos_profiles', '')
        entry = {'name': name, 'type': topic.type_name, 'message_count': topic.message_count,
                 'serialization_format': topic.message_encoding,
                 'offered_qos_profiles': offered}
        is_service = name.endswith(_SERVICE_EVENT) and topic.type_name.endswith('_Event')
        (services if is_service else entries).append(entry)
    starts = [s.start_ns for s in scans if s.start_ns is not None]
    ends = [s.end_ns for s in scans if s.end_ns is not None]
    start, end = (min(starts), max(ends)) if starts else (None, None)
    files = [{'path': s.path.name, 'size': s.size, 'message_count': s.message_count,
              'start_ns': s.start_ns, 'end_ns': s.end_ns,
              'compression': s.compressions or ['none'],
              'incomplete': s.incomplete} for s in scans]
    distro = stated.get('ros_distro') or recorded.get('ros_distro') or 'unknown'
    return {
        'bag': str(path),
        'files': files,
        'bag_size': sum(s.size for s in scans),
        'storage_identifier': 'mcap',
        'ros_distro': str(distro),
        'start_ns': start, 'end_ns': end,
        'duration_ns': None if start is None else end - start,
        'message_count': sum(e['message_count'] for e in entries),
        'compression': {
            'chunks': list(dict.fromkeys(c for f in files for c in f['compression'])),
            'format': str(stated.get('compression_format') or
                          recorded.get('compression_format') or ''),
            'mode': str(stated.get('compression_mode') or recorded.get('compression_mode')
                        or '')},
        'topics': entries,
        'services': services,
        'incomplete': [f'{s.path.name}: {s.incomplete}' for s in integrity.incomplete],
        'corrupt': integrity.problems(),
        'missing_files': list(integrity.missing),
        'messages_lost': integrity.lost() if integrity.corrupt else {},
    }


def _size(n: int) -> str:
    """Bytes as ``ros2 bag info`` prints them: ``'10.4 KiB'``."""
    value, unit = float(n), 0
    units = ('B', 'KiB', 'MiB', 'GiB', 'TiB')
    while value >= 1024 and unit < len(units) - 1:
        value, unit = value / 1024, unit + 1
    return f'{value:.0f} B' if unit == 0 else f'{value:.1f} {units[unit]}'


def _seconds(ns: int) -> str:
    return f'{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}'


def _time_point(ns: Optional[int]) -> str:
    """``'Apr  9 2020 06:27:36.763032325 (1586406456.763032325)'`` in local time."""
    if ns is None:
        return 'no message'
    local = time.localtime(ns // 1_000_000_000)
    day = time.strftime('%b', local) + f' {local.tm_mday:2d} ' + time.strftime('%Y', local)
    clock = time.strftime('%H:%M:%S', local) + f'.{ns % 1_000_000_000:09d}'
    return f'{day} {clock} ({_seconds(ns)})'


def format_bag_info(info: dict[str, Any]) -> str:
    """:func:`bag_info` as ``ros2 bag info`` lays it out (fields 19 characters wide), with
    compression, offered QoS per topic, and the problems found."""
    pad = ' ' * 19
    lines = ['', 'Files:             ' + (f'\n{pad}'.join(f['path'] for f in info['files']))]
    lines.append(f"Bag size:          {_size(info['bag_size'])}")
    lines.append(f"Storage id:        {info['storage_identifier']}")
    lines.append(f"ROS Distro:        {info['ros_distro']}")
    duration = info['duration_ns']
    lines.append(f"Duration:          {_seconds(duration) if duration is not None else '0'}s")
    lines.append(f"Start:             {_time_point(info['start_ns'])}")
    lines.append(f"End:               {_time_point(info['end_ns'])}")
    lines.append(f"Messages:          {info['message_count']}")
    compression = info['compression']
    rosbag2 = (f"; rosbag2 {compression['format']} ({compression['mode'] or 'mode unknown'})"
               if compression['format'] else '')
    lines.append(f"Compression:       chunks {', '.join(compression['chunks'])}{rosbag2}")

    def topic_line(entry: dict[str, Any], label: str, count: str) -> str:
        return (f"{label}: {entry['name']} | Type: {entry['type'] or '(no schema)'} | "
                f"{count}: {entry['message_count']} | Serialization Format: "
                f"{entry['serialization_format']} | Offered QoS: "
                f"{describe_qos(entry['offered_qos_profiles'])}")

    topics = [topic_line(e, 'Topic', 'Count') for e in info['topics']]
    lines.append('Topic information: ' + f'\n{pad}'.join(topics))
    lines.append(f"Service:           {len(info['services'])}")
    services = [topic_line({**e, 'name': e['name'][:-len(_SERVICE_EVENT)],
                            'type': e['type'][:-len('_Event')].replace('/msg/', '/srv/')},
                           'Service', 'Event Count') for e in info['services']]
    lines.append('Service information: ' + f'\n{pad}  '.join(services))
    problems = info['incomplete'] + info['corrupt']
    if problems:
        lines.append('Problems:          ' + f'\n{pad}'.join(problems))
        if info['corrupt']:
            lines.append(f"Lost:              {describe_lost(info['messages_lost'])}")
    return '\n'.join(lines) + '\n'
