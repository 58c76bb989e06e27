"""visualization_msgs/MarkerArray builders for RViz and Foxglove (issue 7's markers).

Each node publishes its markers on ``~/markers`` (latched is not needed: they are refreshed at
the diagnostics rate).  Marker ids are fixed per node, so a new array replaces the old one.
"""
from __future__ import annotations

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

#: colours (r, g, b, a)
SEEN = (0.1, 0.7, 0.2, 0.9)
LOST = (0.9, 0.5, 0.1, 0.9)
CIRCLE_POINTS = 72


def _marker(stamp: Time, frame_id: str, ns: str, marker_id: int, kind: int, color) -> Marker:
    m = Marker()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.ns, m.id, m.type, m.action = ns, marker_id, kind, Marker.ADD
    m.pose.orientation.w = 1.0
    m.color = ColorRGBA(r=color[0], g=color[1], b=color[2], a=color[3])
    return m


def circle_marker(stamp: Time, frame_id: str, ns: str, marker_id: int, x: float, y: float,
                  radius: float, color, width: float = 0.5) -> Marker:
    """A closed LINE_STRIP of ``radius`` m around (x, y) m in the z = 0 plane."""
    m = _marker(stamp, frame_id, ns, marker_id, Marker.LINE_STRIP, color)
    m.scale.x = width
    m.points = [Point(x=x + radius * math.cos(a), y=y + radius * math.sin(a), z=0.0)
                for a in (2.0 * math.pi * k / CIRCLE_POINTS for k in range(CIRCLE_POINTS + 1))]
    return m


def point_marker(stamp: Time, frame_id: str, ns: str, marker_id: int, x: float, y: float,
                 diameter: float, color) -> Marker:
    """A SPHERE of ``diameter`` m at (x, y) m."""
    m = _marker(stamp, frame_id, ns, marker_id, Marker.SPHERE, color)
    m.pose.position.x, m.pose.position.y = x, y
    m.scale.x = m.scale.y = m.scale.z = diameter
    return m


def standoff_markers(stamp: Time, frame_id: str, target_x: float, target_y: float,
                     nominal_distance: float, lost: bool) -> MarkerArray:
    """The tracker's picture: the last-seen target position and the standoff circle of
    radius d around it, green while the target is seen, orange while it is lost."""
    color = LOST if lost else SEEN
    return MarkerArray(markers=[
        point_marker(stamp, frame_id, 'last_seen_target', 0, target_x, target_y, 3.0, color),
        circle_marker(stamp, frame_id, 'standoff_circle', 1, target_x, target_y,
                      nominal_distance, color)])
