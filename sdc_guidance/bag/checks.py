"""Checks on the bag a user hands to ``summarize``, ``analyze``, ``rerun`` or ``replay``.

Each check answers a bad input with a :class:`BagInputError` whose message is one line that
says what is wrong and, for a bag of another scenario, which scenario it is and the command
that reads it; the CLI prints it and exits with 2.  The scenario of a bag is told from its
topics (:func:`bag_scenario`), so a bag from a user's own robot stack is recognised as well
as one of the package's demos.

This module never imports rclpy.
"""
from __future__ import annotations

import os
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Optional

from sdc_guidance import contract
from sdc_guidance.bag.file_compression import ZSTD_MAGIC
from sdc_guidance.bag.mcap_scan import MCAP_MAGIC
from sdc_guidance.bag.cdr import cdr_stamp_ns
from sdc_guidance.bag.reader import mcap_files_in, read_raw_messages, topic_info
from sdc_guidance.errors import BagInputError, CorruptBagError  # noqa: F401 (re-exported)

__all__ = ['BagInputError', 'CorruptBagError', 'SCENARIOS', 'SCORED_TYPES', 'bag_scenario',
           'check_bag', 'check_scored_bag', 'check_topic_types', 'require_scenario',
           'stamp_reversals']

#: Scenarios told apart by their topics: name -> (what it is, the command that reads it;
#: ``{bag}`` is replaced by the bag's path).
SCENARIOS = {
    'tracking': ('a target-tracking run (odom, target/ground_truth)',
                 'sdc-guidance summarize {bag}'),
    'tracking-observed': ('a target-tracking recording without ground truth '
                          '(odom, target/observation)', 'sdc-guidance summarize {bag}'),
    'wind': ('a wind-guidance run (odom, goal)', 'sdc-guidance analyze {bag}'),
    'formation': ('a formation run (agentN/odom)', 'sdc-guidance analyze {bag}'),
    'self-trigger': ('a self-triggered run (state, control)', 'sdc-guidance analyze {bag}'),
}


def bag_scenario(topics: Iterable[str], namespace: str = '') -> Optional[str]:
    """Which scenario of :data:`SCENARIOS` a bag's topics describe.

    Parameters
    ----------
    topics : iterable of str
        The bag's (fully qualified) topic names.
    namespace : str
        Namespace of the contract topics.

    Returns
    -------
    str or None
        A key of :data:`SCENARIOS`, ``None`` if the topics fit none.
    """
    present = set(topics)

    def has(*names: str) -> bool:
        return all(contract.absolute_topic(n, namespace) in present for n in names)

    if sum(1 for t in present if re.fullmatch(r'/agent\d+/odom', t)) >= 2:
        return 'formation'
    if has(contract.STATE, contract.CONTROL):
        return 'self-trigger'
    if has(contract.ODOM, contract.GOAL):
        return 'wind'
    if has(contract.ODOM, contract.GROUND_TRUTH):
        return 'tracking'
    if has(contract.ODOM, contract.OBSERVATION):
        return 'tracking-observed'
    return None


def _check_file(path: Path, given: str) -> None:
    size = path.stat().st_size
    if size == 0:
        raise BagInputError(f'{given}: {path.name} is empty (0 bytes), not a bag')
    with open(path, 'rb') as f:
        head = f.read(len(MCAP_MAGIC))
    if head.startswith(ZSTD_MAGIC):
        return          # rosbag2's file compression: the scan decompresses it
    if head != MCAP_MAGIC:
        if MCAP_MAGIC.startswith(head):
            raise BagInputError(f'{given}: {path.name} ends inside the MCAP header '
                                f'({size} bytes): its recorder was killed at start-up')
        hint = (' (an SQLite rosbag2 bag: convert it with `ros2 bag convert` to MCAP)'
                if head.startswith(b'SQLite f') else '')
        raise BagInputError(f'{given}: {path.name} is not an MCAP file{hint}')


def check_bag(path: str | os.PathLike[str]) -> Path:
    """The bag at ``path``, checked to be one: a ``.mcap`` file or a folder holding them.

    Parameters
    ----------
    path : str or os.PathLike
        A bag folder, a ``.mcap`` file, or a run folder holding ``bag/``.

    Returns
    -------
    pathlib.Path
        The bag folder or file (``<run>/bag`` for a run folder).

    Raises
    ------
    BagInputError
        If the path does not exist, is a folder without ``.mcap`` files, a file that is
        empty or not MCAP, or a bag without messages.
    """
    bag = _checked_files(path)
    if not any(entry.message_count for entry in topic_info(bag).values()):
        raise BagInputError(f'{os.fspath(path)}: the bag holds no message')
    return bag


#: The message types the scoring commands read a contract topic as (in any namespace).
SCORED_TYPES = {
    contract.ODOM: ('nav_msgs/msg/Odometry',),
    contract.GROUND_TRUTH: ('geometry_msgs/msg/PointStamped',),
    contract.OBSERVATION: ('geometry_msgs/msg/PointStamped', 'geometry_msgs/msg/PoseStamped',
                           'geometry_msgs/msg/PoseArray'),
    contract.CMD_VEL: ('geometry_msgs/msg/TwistStamped', 'geometry_msgs/msg/Twist'),
    contract.GOAL: ('geometry_msgs/msg/PointStamped',),
    contract.STATE: ('sensor_msgs/msg/JointState',),
    contract.CONTROL: ('sensor_msgs/msg/JointState',),
}


def check_topic_types(path: str | os.PathLike[str], types: dict[str, str],
                      namespace: str = '') -> None:
    """Refuse a bag whose contract topics (:data:`SCORED_TYPES`, in ``namespace`` or an
    ``agentN`` namespace) have other types than the scoring code reads them as.

    Raises
    ------
    BagInputError
        Naming the first such topic, its type and the types it must have.
    """
    for topic, type_name in sorted(types.items()):
        for name, accepted in SCORED_TYPES.items():
            if (topic == contract.absolute_topic(name, namespace)
                    or re.fullmatch(rf'/agent\d+/{name}', topic)) and type_name not in accepted:
                raise BagInputError(
                    f'{os.fspath(path)}: topic {topic} is {type_name or "without schema"}, '
                    f'not {" or ".join(accepted)} as it is read')


def check_scored_bag(path: str | os.PathLike[str], allow_corrupt: bool = False,
                     namespace: str = '') -> tuple[Path, Optional[dict]]:
    """:func:`check_bag` for a command that scores a bag: also every checksum of every file
    (:func:`sdc_guidance.bag.integrity.verify_bag`), before anything is read.

    Parameters
    ----------
    path : str or os.PathLike
        As :func:`check_bag`.
    allow_corrupt : bool
        Score what is intact of a corrupt bag instead of refusing it.
    namespace : str
        Namespace of the contract topics, whose types are checked (:func:`check_topic_types`).

    Returns
    -------
    (pathlib.Path, dict or None)
        The bag, and what of it is skipped
        (:meth:`~sdc_guidance.bag.integrity.BagIntegrity.skipped`; ``None``: nothing, the
        bag is intact) for the command's summary to record.

    Raises
    ------
    BagInputError
        As :func:`check_bag`; also if a split file is not MCAP, or no intact message is left.
    sdc_guidance.errors.CorruptBagError
        If the bag is corrupt and ``allow_corrupt`` is false: one line naming each damaged
        file, where, and the messages lost per topic.
    """
    from sdc_guidance.bag.integrity import verify_bag
    from sdc_guidance.bag.mcap_scan import NotMcapError

    bag = _checked_files(path)
    try:
        integrity = verify_bag(bag)
    except NotMcapError as exc:
        raise BagInputError(f'{os.fspath(path)}: {exc}') from None
    if integrity.corrupt and not allow_corrupt:
        raise CorruptBagError(f'{integrity.describe()}; not scored (--allow-corrupt scores '
                              'what is intact; sdc-guidance bag repair makes it a valid bag)')
    if not any(scan.message_count for scan in integrity.scans):
        intact = ' intact' if integrity.corrupt else ''
        raise BagInputError(f'{os.fspath(path)}: the bag holds no{intact} message')
    check_topic_types(path, {channel.topic: (scan.schemas[channel.schema_id].name
                                             if channel.schema_id in scan.schemas else '')
                             for scan in integrity.scans
                             for channel in scan.readable_channels().values()}, namespace)
    return bag, integrity.skipped() if integrity.corrupt else None


def _checked_files(path: str | os.PathLike[str]) -> Path:
    """The bag at ``path`` (``<run>/bag`` for a run folder), its files checked to be MCAP."""
    given = os.fspath(path)
    bag = Path(path)
    if not bag.exists():
        raise BagInputError(f'{given}: no such file or folder')
    if bag.is_dir():
        if not mcap_files_in(bag) and (bag / 'bag').is_dir():
            bag = bag / 'bag'   # a run folder
        files = mcap_files_in(bag)
        if not files:
            raise BagInputError(f'{given}: not a bag (a folder without .mcap files; a bag is a '
                                'folder holding <name>_0.mcap, or one .mcap file)')
    else:
        files = [bag]
    for file in files:
        _check_file(file, given)
    return bag


def require_scenario(bag: str | os.PathLike[str], accepted: Iterable[str], verb: str,
                     namespace: str = '') -> tuple[str, dict[str, str]]:
    """Check that a bag is one of the ``accepted`` scenarios, for the ``verb`` that reads it.

    Parameters
    ----------
    bag : str or os.PathLike
        A bag checked by :func:`check_bag`.
    accepted : iterable of str
        Keys of :data:`SCENARIOS` that ``verb`` reads.
    verb : str
        The command, for the message (``'summarize'``).
    namespace : str
        Namespace of the contract topics.

    Returns
    -------
    (str, dict of str to str)
        The scenario and the bag's topics with their types.

    Raises
    ------
    BagInputError
        If the bag's topics are another scenario's (the message names it and the command
        that reads it) or none of them.
    """
    topics = {name: entry.type_name for name, entry in topic_info(bag).items()}
    scenario = bag_scenario(topics, namespace)
    accepted = list(accepted)
    if scenario in accepted:
        return scenario, topics
    wanted = ' or '.join(SCENARIOS[a][0] for a in accepted)
    where = f" in namespace '{namespace}'" if namespace.strip('/') else ''
    if scenario is None:
        shown = ', '.join(sorted(topics)[:8]) + (', ...' if len(topics) > 8 else '')
        raise BagInputError(f'{os.fspath(bag)}: `{verb}` reads {wanted}; this bag has none of '
                            f'those topics{where} (it has {shown})')
    what, command = SCENARIOS[scenario]
    raise BagInputError(f'{os.fspath(bag)} is {what}, not {wanted} that `{verb}` reads; '
                        f'use `{command.format(bag=os.fspath(bag))}`')


def stamp_reversals(bag: str | os.PathLike[str],
                    topics: Optional[Iterable[str]] = None) -> dict[str, int]:
    """Messages whose stamp lies before the previous one's on the same topic.

    One simulator publishes ``/clock`` and odometry with increasing stamps, and a reliable
    topic keeps one publisher's order; a stamp going back means a second source on the
    topic (another run on the same ROS domain).

    Parameters
    ----------
    bag : str or os.PathLike
        Bag folder or ``.mcap`` file.
    topics : iterable of str, optional
        Topics to look at (their stamp must be the first field: a header, or
        ``rosgraph_msgs/Clock``); default ``/clock`` and every ``.../odom``.

    Returns
    -------
    dict of str to int
        Topic -> number of backward steps, only topics that have any.
    """
    if topics is None:
        topics = [t for t in topic_info(bag) if t == contract.CLOCK or t.endswith('/odom')]
    last: dict[str, int] = {}
    reversals: dict[str, int] = {}
    for message in read_raw_messages(bag, list(topics)):
        try:
            stamp = cdr_stamp_ns(message.data)
        except ValueError:
            continue    # not CDR: nothing to compare
        if stamp < last.get(message.topic, stamp):
            reversals[message.topic] = reversals.get(message.topic, 0) + 1
        last[message.topic] = stamp
    return reversals
