"""One tracker's decisions, sample by sample: last sighting, tau, law, self-trigger schedule.

:class:`~sdc_guidance.policy.tracking_law.TrackingLaw` maps (r, phi, tau) to a turn rate;
this object keeps what a running tracker remembers between samples (the last-seen target
position and when it was seen, the held command, the update schedule) and applies the law in
the order the ``tracker`` node does.  The node wraps it for ROS; the off-line twin
(:mod:`sdc_guidance.sim.tracking_twin`) drives the same object, so the two cannot drift
apart.  Scalar in, scalar out: one vehicle, one sample at a time.
"""
from __future__ import annotations

import math

from sdc_guidance.models.geometry import relative_state
from sdc_guidance.policy.tracking_law import Regime, TrackingLaw
from sdc_guidance.trigger.schedule import UpdateSchedule

__all__ = ['TrackingController']


class TrackingController:
    """The tracker between two samples.

    Parameters
    ----------
    law : TrackingLaw
        The feedback law (table, interpolation, turn-rate bound).
    trigger : TableTrigger or None
        The dissertation's §3.4 rule (:class:`~sdc_guidance.trigger.table_rule.TableTrigger`) for a
        self-triggered loop, or ``None`` to recompute the command at every sample.
    waiting_turn_rate : float
        Turn rate before the first sighting, rad/s: the node holds a circle of radius d
        (speed / d) rather than flying off straight.
    max_update_interval : float
        Longest hold of a self-triggered command, s.

    Attributes
    ----------
    target : tuple of float or None
        Last-seen target position (x, y), m; ``None`` before the first sighting.
    regime : Regime or None
        Law that produced the last recomputed command (``None``: no sighting yet).
    last_state : tuple of float
        (r, phi, tau) of the last recomputed command (m, rad, s); nan before a sighting.
    held : float
        The command in force, rad/s.
    schedule : UpdateSchedule
        Updates and samples so far, and the next scheduled update.
    """

    def __init__(self, law: TrackingLaw, trigger=None, waiting_turn_rate: float = 0.0,
                 max_update_interval: float = 1.0):
        self.law, self.trigger = law, trigger
        self.waiting_turn_rate = float(waiting_turn_rate)
        self.max_update_interval = float(max_update_interval)
        self.reset()

    def reset(self) -> None:
        """Start a new run (time went back): no sighting, no command held, a fresh schedule
        (its counts are per run), as a newly built controller."""
        self.schedule = UpdateSchedule()
        self.target = None
        self.seen_at = math.nan
        self.regime = None
        self.last_state = (math.nan, math.nan, math.nan)
        self.held = 0.0

    def observe(self, x: float, y: float, seen_at: float) -> None:
        """Record a sighting of the target at (x, y) m, made at ``seen_at`` s (tau clock)."""
        self.target = (float(x), float(y))
        self.seen_at = float(seen_at)

    def sample(self, stamp: float) -> bool:
        """Count the vehicle sample stamped ``stamp`` s; whether its command is recomputed
        (always for the fixed-rate loop; at the scheduled times when self-triggered)."""
        return self.schedule.due(stamp)

    def command(self, stamp: float, x: float, y: float, heading: float, now: float,
                recompute: bool) -> float:
        """Turn rate answering the vehicle pose (x, y m, heading rad) sampled at ``stamp`` s.

        Parameters
        ----------
        now : float
            The time on the tau clock at this sample, s (tau = now - time of the sighting).
        recompute : bool
            What :meth:`sample` returned for this sample; False holds the command in force.

        Returns
        -------
        float
            rad/s.  Non-finite only for non-finite inputs; the caller must not actuate it.
        """
        if not recompute:
            return self.held
        interval = 0.0   # recompute at the next sample unless the rule schedules later
        if self.target is None:
            u = self.waiting_turn_rate
        else:
            r, phi = relative_state(x, y, heading, *self.target)
            tau = max(0.0, now - self.seen_at)
            command, regime = self.law.command(r, phi, tau)
            u, self.regime = float(command), Regime(int(regime))
            self.last_state = (float(r), float(phi), tau)
            if self.trigger is not None and self.regime == Regime.TABLE and math.isfinite(u):
                interval = min(self.trigger.interval((float(r), float(phi)), u),
                               self.max_update_interval)
        if math.isfinite(u):
            self.schedule.scheduled(stamp, interval)
            self.held = u
        return u
