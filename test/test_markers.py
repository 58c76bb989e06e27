"""Marker builders: geometry and colours of what RViz/Foxglove will draw."""
import math

import pytest

from builtin_interfaces.msg import Time
from visualization_msgs.msg import Marker

from sdc_guidance.nodes.markers import CIRCLE_POINTS, LOST, SEEN, standoff_markers


def test_standoff_markers_circle_the_last_seen_position():
    array = standoff_markers(Time(sec=3), 'map', 10.0, -5.0, 50.0, lost=False)
    point, circle = array.markers
    assert (point.type, circle.type) == (Marker.SPHERE, Marker.LINE_STRIP)
    assert (point.pose.position.x, point.pose.position.y) == (10.0, -5.0)
    assert len(circle.points) == CIRCLE_POINTS + 1
    assert math.dist((circle.points[0].x, circle.points[0].y),
                     (circle.points[-1].x, circle.points[-1].y)) < 1e-9           # closed
    for p in circle.points:
        assert math.hypot(p.x - 10.0, p.y + 5.0) == pytest.approx(50.0)
    assert {m.header.frame_id for m in array.markers} == {'map'}
    assert (circle.color.r, circle.color.g) == (SEEN[0], SEEN[1])
    lost = standoff_markers(Time(sec=3), 'map', 0.0, 0.0, 50.0, lost=True)
    assert (lost.markers[1].color.r, lost.markers[1].color.g) == (LOST[0], LOST[1])
    assert [m.id for m in lost.markers] == [m.id for m in array.markers]  # replaces, not adds
