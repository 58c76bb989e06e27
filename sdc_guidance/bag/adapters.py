"""Message adapters: convert a replayed type into the one a consumer expects, without rclpy.

``replay --adapt TOPIC=NAME`` publishes each message of ``TOPIC`` converted by
:data:`ADAPTERS` ``[NAME]``, e.g. a ``PoseStamped`` target as the ``PointStamped`` the
tracker reads.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from sdc_guidance.errors import PlaybackError

__all__ = ['ADAPTERS', 'Adapter', 'parse_adapt_entries']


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
