"""The playback timeline against wall time: rate, pause, resume, delay, with time passed in.

Playback time is integer ns (``ScheduledMessage.play_time_ns`` of
:mod:`sdc_guidance.bag.playback`); wall time is s of a monotonic clock the caller passes on
every call, so the timing is tested without ROS and without sleeping.
"""
from __future__ import annotations

import math

from sdc_guidance.errors import PlaybackError
from sdc_guidance.stamps import NS_PER_S

__all__ = ['PlaybackClock']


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
    Playback time is in ns
    (:attr:`~sdc_guidance.bag.playback.ScheduledMessage.play_time_ns`); wall times are in s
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
