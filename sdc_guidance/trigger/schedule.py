"""When a sampled controller recomputes its command: a fixed rate or a self-trigger (ROS-free).

A controller that receives samples at some rate (odometry at 20 Hz, say) but may only *need*
to recompute its command at scheduled times holds the last command in between.  The schedule
is conservative: the command is recomputed at the last sample that arrives no later than the
scheduled time, i.e. when the next sample (one sample period later) would be too late.

:class:`UpdateSchedule` serves one loop (the tracker node); :func:`self_triggered_tracking`
wraps a tracking law and the §3.4 rule into a controller for the vectorised Monte Carlo
:func:`sdc_guidance.sim.tracking_run.simulate_tracking`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ['UPDATE_RULES', 'UpdateSchedule', 'self_triggered_tracking']

#: ``every_sample``: recompute at each sample (the fixed-rate loop); ``self_triggered``: only
#: at the times the self-trigger rule schedules.
UPDATE_RULES = ('every_sample', 'self_triggered')

#: Slack when comparing sample times with the scheduled time, s (stamps are integer ns).
_SLACK = 1e-9


@dataclass
class UpdateSchedule:
    """Next update time of one sampled loop, and counts.

    Attributes
    ----------
    next_update : float
        Time by which the loop must next recompute its command, s (-inf: at the next sample).
    updates : int
        Commands computed so far.
    samples : int
        Samples seen so far (computed or held).
    last_interval : float
        The interval scheduled at the last update, s (nan before the first).
    """

    next_update: float = -math.inf
    updates: int = 0
    samples: int = 0
    last_interval: float = math.nan
    first_sample: float = math.nan
    last_sample: float = math.nan
    _period: float = field(default=0.0, repr=False)

    def due(self, stamp: float) -> bool:
        """Whether the sample at ``stamp`` (s) must recompute the command.

        True when the next sample, expected one measured sample period later, would come after
        :attr:`next_update`.  Counts the sample.
        """
        if math.isfinite(self.last_sample) and stamp > self.last_sample:
            self._period = stamp - self.last_sample
        if not math.isfinite(self.first_sample):
            self.first_sample = stamp
        self.last_sample = stamp
        self.samples += 1
        return stamp + self._period > self.next_update + _SLACK

    def scheduled(self, stamp: float, interval: float) -> None:
        """Record an update at ``stamp`` (s) and the interval until the next one (s, >= 0)."""
        self.updates += 1
        self.last_interval = float(interval)
        self.next_update = stamp + float(interval)

    @property
    def updates_per_second(self) -> float:
        """Updates per second of sample time (nan before two samples)."""
        span = self.last_sample - self.first_sample
        return self.updates / span if span > 0 else math.nan


def self_triggered_tracking(law, trigger, sample_period: float, max_interval: float = 1.0):
    """Controller for :func:`~sdc_guidance.sim.tracking_run.simulate_tracking` that holds the
    command of ``law`` between the times scheduled by ``trigger``.

    Parameters
    ----------
    law : TrackingLaw
        Computes the command and its regime; outside the table (approach, evade) the command is
        recomputed at every sample.
    trigger : TableTrigger or None
        The §3.4 rule for the law's table; ``None`` gives the fixed-rate loop.
    sample_period : float
        The simulation's control period, s (the controller is called once per period).
    max_interval : float
        Cap on a scheduled interval, s.

    Returns
    -------
    controller : callable
        ``controller(r, phi, tau) -> turn rate`` on arrays (one entry per run).
    counts : dict
        ``updates`` (array per run) and ``intervals`` (list of scheduled intervals), filled in
        as the simulation runs.
    """
    from sdc_guidance.policy.tracking_law import Regime

    state = {'k': 0, 'deadline': None, 'held': None}
    counts = {'updates': None, 'intervals': []}

    def controller(r, phi, tau):
        r, phi, tau = (np.asarray(v, dtype=float) for v in (r, phi, tau))
        if state['deadline'] is None:
            state['deadline'] = np.full(r.shape, -np.inf)
            state['held'] = np.zeros(r.shape)
            counts['updates'] = np.zeros(r.shape, dtype=np.int64)
        t = state['k'] * sample_period
        state['k'] += 1
        due = t + sample_period > state['deadline'] + _SLACK
        if not due.any():
            return state['held'].copy()
        u, regime = law.command(r[due], phi[due], tau[due])
        runs = np.flatnonzero(due)
        state['held'][runs] = u
        counts['updates'][runs] += 1
        for j, i in enumerate(runs):
            interval = 0.0
            if trigger is not None and regime[j] == Regime.TABLE:
                interval = min(trigger.interval((r[i], phi[i]), float(u[j])), max_interval)
                counts['intervals'].append(interval)
            state['deadline'][i] = t + interval
        return state['held'].copy()

    return controller, counts
