"""Admission of timestamped inputs: drop NaN/inf, stale, out-of-order or wrongly framed data.

ROS-free, so the rules are testable on their own; the nodes count and report every rejection
(/diagnostics) and say why in their log (:class:`DropLog`).
"""
from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, field
from enum import Enum
from typing import Callable, Iterable, Optional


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
    log : callable, optional
        ``log(name, reason, detail)`` for every rejection, ``detail`` saying what was wrong
        with the sample (a :class:`DropLog`, which throttles).
    """

    name: str
    max_age: float = math.inf
    frame_id: Optional[str] = None
    max_future: float = 1.0
    last_stamp: Optional[float] = None
    accepted: int = 0
    rejected: Counter = field(default_factory=Counter)
    log: Optional[Callable[[str, Rejection, str], None]] = field(default=None, repr=False,
                                                                 compare=False)

    def ahead_of(self, now: float) -> bool:
        """Whether the last accepted sample is stamped more than :data:`BACKWARD_JUMP` after
        ``now`` (s): the clock jumped back behind this input's run."""
        return self.last_stamp is not None and self.last_stamp > now + BACKWARD_JUMP

    def reset(self) -> None:
        """Start a new run: forget the last stamp (the counts stay, they are the node's)."""
        self.last_stamp = None

    def check(self, stamp: float, values: Iterable[float], now: float,
              frame_id: Optional[str] = None) -> Optional[Rejection]:
        """Return ``None`` and record the sample if it is admissible, else the reason.

        Parameters
        ----------
        stamp : float
            The sample's stamp, s.
        values : iterable of float
            Its values (all must be finite).
        now : float
            The node clock, s.
        frame_id : str, optional
            Its ``header.frame_id``.
        """
        if self.log is not None:
            values = tuple(values)       # read twice when it is rejected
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
            if self.log is not None:
                self.log(self.name, reason, self.explain(reason, stamp, values, now, frame_id))
        return reason

    def explain(self, reason: Rejection, stamp: float, values: Iterable[float], now: float,
                frame_id: Optional[str] = None) -> str:
        """What made the sample (as given to :meth:`check`) a ``reason`` rejection, in a few
        words with the numbers (s): the frame got and expected, how old or how far ahead."""
        if reason is Rejection.NOT_FINITE:
            shown = ', '.join(f'{v:g}' for v in values)
            return f'not finite: stamp {stamp:g} s, values ({shown})'
        if reason is Rejection.WRONG_FRAME:
            return f'frame {frame_id!r}, expected {self.frame_id!r} (parameter frame_id)'
        if reason is Rejection.STALE:
            return (f'stale: {now - stamp:.3f} s old on arrival, older than {self.max_age:g} s '
                    f'(stamp {stamp:.3f} s, clock {now:.3f} s)')
        if reason is Rejection.OUT_OF_ORDER:
            return (f'out of order: stamp {stamp:.3f} s is not after the last accepted '
                    f'{self.last_stamp:.3f} s')
        return (f'in the future: stamped {stamp - now:.3f} s ahead of the clock ({now:.3f} s), '
                f'more than {self.max_future:g} s (a clock mismatch: use_sim_time?)')

    def report(self) -> dict[str, int]:
        """Counts for diagnostics: accepted and each rejection reason (zeros included)."""
        out = {f'{self.name}_accepted': self.accepted}
        out.update({f'{self.name}_dropped_{r.value}': self.rejected[r] for r in Rejection})
        return out


#: After the first drop of a kind on an input, s between two log lines about that kind there.
DROP_LOG_PERIOD = 10.0


class DropLog:
    """Says in the log why inputs are dropped: the first drop of each kind on each input at
    once, then at most one line per ``period`` s for that kind and input, with the number
    dropped since (the /diagnostics counters have every one).

    Parameters
    ----------
    warn : callable
        ``warn(line)``: a node logger's ``warn``.
    period : float
        s between two lines of one kind and input after the first.
    clock : callable
        ``clock() -> float``, s: the monotonic wall clock by default.  It paces log lines
        only; nothing waits on it.

    See Also
    --------
    InputGate : calls it (its ``log``) for every rejection.
    """

    def __init__(self, warn: Callable[[str], None], period: float = DROP_LOG_PERIOD,
                 clock: Callable[[], float] = time.monotonic):
        self._warn, self.period, self._clock = warn, period, clock
        self._since: dict[tuple[str, Rejection], list] = {}  # -> [time of last line, drops]

    def __call__(self, name: str, reason: Rejection, detail: str) -> None:
        now = self._clock()
        since = self._since.get((name, reason))
        if since is None:
            self._since[(name, reason)] = [now, 0]
            self._warn(f'dropped {name}: {detail} (the first {reason.value} drop on {name}; '
                       f'more are logged at most every {self.period:g} s, all are counted '
                       'on /diagnostics)')
            return
        since[1] += 1
        if now - since[0] >= self.period:
            self._warn(f'dropped {since[1]} more {name} as {reason.value} in '
                       f'{now - since[0]:.0f} s; the last: {detail}')
            since[:] = [now, 0]
