"""Snapshot mode: keep the last N seconds of a recording in memory, write them on demand.

The counterpart of ``ros2 bag record --snapshot-mode``: nothing reaches the disk until a
snapshot is asked for (the recorder's ``~/snapshot`` service), then the buffered window is
appended to the bag and the buffer starts empty again.

This module never imports rclpy.
"""
from __future__ import annotations

from collections import deque
from typing import NamedTuple

from sdc_guidance.stamps import seconds_to_ns

__all__ = ['BufferedMessage', 'SnapshotBuffer']


class BufferedMessage(NamedTuple):
    """One message held for a snapshot."""

    topic: str
    data: bytes
    log_time_ns: int


class SnapshotBuffer:
    """The messages of the last ``duration`` seconds of log time.

    Parameters
    ----------
    duration : float
        Window kept, s of log time (> 0): a message older than the newest one by more than
        this is dropped.

    Raises
    ------
    ValueError
        If ``duration`` is not positive.
    """

    def __init__(self, duration: float) -> None:
        if not duration > 0:
            raise ValueError(f'snapshot duration must be > 0 s, got {duration}')
        self._window_ns = seconds_to_ns(duration)
        self._messages: deque[BufferedMessage] = deque()
        #: Messages dropped from the window since the start, for reporting.
        self.dropped = 0

    def __len__(self) -> int:
        return len(self._messages)

    def add(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Hold one message and drop those that fell out of the window."""
        self._messages.append(BufferedMessage(topic, bytes(data), log_time_ns))
        oldest_kept = log_time_ns - self._window_ns
        while self._messages[0].log_time_ns < oldest_kept:
            self._messages.popleft()
            self.dropped += 1

    def take(self) -> list[BufferedMessage]:
        """Every held message in arrival order; the buffer is empty afterwards."""
        taken = list(self._messages)
        self._messages.clear()
        return taken
