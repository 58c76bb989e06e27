"""What a bag playback plays and how: :class:`PlaybackOptions`, checked at construction.

Names follow the ``replay`` node's parameters (``ros2 bag play``'s options); times are s
unless a name ends in ``_ns``.
"""
from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Optional

from sdc_guidance.bag.qos import parse_qos_overrides
from sdc_guidance.errors import PlaybackError

__all__ = ['PlaybackOptions', 'parse_remap_entries']


def parse_remap_entries(entries: Iterable[str], parameter: str = 'remap') -> dict[str, str]:
    """``['/a:=/b', ...]`` -> ``{'/a': '/b'}``; a malformed entry names ``parameter``."""
    remap: dict[str, str] = {}
    for entry in entries:
        old, sep, new = (part.strip() for part in str(entry).partition(':='))
        if not sep or not old or not new:
            raise PlaybackError(f"parameter '{parameter}': entry {entry!r} is not 'from:=to'")
        remap[old] = new
    return remap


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
