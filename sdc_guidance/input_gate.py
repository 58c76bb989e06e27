"""Admission of timestamped inputs: drop NaN/inf, stale, out-of-order or wrongly framed data.

ROS-free, so the rules are testable on their own; the nodes count and report every rejection.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from enum import Enum
from typing import Iterable, Optional


#: A clock this many s behind the last accepted sample of an input went back: a simulator
#: reset, a looped bag, a second scenario, which starts a new run.  Samples cannot be stamped
#: more than ``max_future`` (1 s) ahead of the clock, so a run never looks like this by itself;
#: a single late sample is out of order or stale and never resets anything.
BACKWARD_JUMP = 1.0


class Rejection(str, Enum):
    NOT_FINITE = 'not_finite'
    STALE = 'stale'
    OUT_OF_ORDER = 'out_of_order'
    WRONG_FRAME = 'wrong_frame'
    FUTURE = 'future'


@dataclass
class InputGate:
    """Accepts a stream of stamped samples of one input.

    Parameters
    ----------
    name : str
        Input name for reports (e.g. ``'odom'``).
    max_age : float
        A sample older than ``now - max_age`` s is stale.  ``math.inf`` disables the check.
    frame_id : str, optional
        Required ``header.frame_id``; ``None`` accepts any.
    max_future : float
        A sample stamped more than this many s after ``now`` is rejected (clock mismatch).
    """

    name: str
    max_age: float = math.inf
    frame_id: Optional[str] = None
    max_future: float = 1.0
    last_stamp: Optional[float] = None
    accepted: int = 0
    rejected: Counter = field(default_factory=Counter)

    def ahead_of(self, now: float) -> bool:
        """Whether the last accepted sample is stamped more than :data:`BACKWARD_JUMP` after
        ``now`` (s): the clock jumped back behind this input's run."""
        return self.last_stamp is not None and self.last_stamp > now + BACKWARD_JUMP

    def reset(self) -> None:
        """Start a new run: forget the last stamp (the counts stay, they are the node's)."""
        self.last_stamp = None

    def check(self, stamp: float, values: Iterable[float], now: float,
              frame_id: Optional[str] = None) -> Optional[Rejection]:
        """Return ``None`` and record the sample if it is admissible, else the reason."""
        reason = None
        if not all(math.isfinite(v) for v in values) or not math.isfinite(stamp):
            reason = Rejection.NOT_FINITE
        elif self.frame_id is not None and frame_id != self.frame_id:
            reason = Rejection.WRONG_FRAME
        elif now - stamp > self.max_age:
            reason = Rejection.STALE
        elif self.last_stamp is not None and stamp <= self.last_stamp:
            reason = Rejection.OUT_OF_ORDER
        elif stamp - now > self.max_future:
            reason = Rejection.FUTURE
        if reason is None:
            self.last_stamp = stamp
            self.accepted += 1
        else:
            self.rejected[reason] += 1
        return reason

    def report(self) -> dict[str, int]:
        """Counts for diagnostics: accepted and each rejection reason (zeros included)."""
        out = {f'{self.name}_accepted': self.accepted}
        out.update({f'{self.name}_dropped_{r.value}': self.rejected[r] for r in Rejection})
        return out
