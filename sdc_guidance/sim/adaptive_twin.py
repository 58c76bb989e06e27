"""The lockstep run of a tracker with ``adapt_to_target: true``, computed off-line (ROS-free).

The node (:mod:`sdc_guidance.nodes.tracker`) feeds every accepted sighting to its
:class:`~sdc_guidance.policy.noise_adaptation.TargetWatch`; when the watch asks for another
``target_noise``, the table for it is made in the background and commands from the first
odometry stamped at or after the moment it was ready.  This twin runs the same watch on the
same sightings and the same table problem (:func:`~sdc_guidance.policy.table_problem.
tracking_problem_for` of the base table, from the table store, solved here if missing), and
models the one thing that depends on the machine, how long the table takes, as ``delay``
seconds of run time: the table commands from the first step stamped at or after the decision
plus ``delay`` (0: at the odometry of the decision's own step).  Everything else is
:func:`~sdc_guidance.sim.tracking_twin.tracking_twin_run`'s lockstep world.

A target whose intensity changes mid-run: ``target_noise`` as a list of (from_time_s, sigma)
pieces (:class:`~sdc_guidance.sim.targets.PiecewiseBrownianTarget`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from sdc_guidance.models.geometry import quaternion_from_yaw, yaw_from_quaternion
from sdc_guidance.policy.noise_adaptation import TargetWatch
from sdc_guidance.policy.tracking_controller import TrackingController
from sdc_guidance.sim.observation import AlwaysObserved
from sdc_guidance.sim.targets import PiecewiseBrownianTarget
from sdc_guidance.sim.world import TrackingWorld
from sdc_guidance.stamps import seconds_on_stamp, seconds_to_ns

__all__ = ['AdaptiveRun', 'MODES', 'TableSource', 'adaptive_twin_run']

#: What the tracker's table follows.
MODES = ('adaptive', 'fixed', 'matched')


class TableSource:
    """The laws of the base table's problem for each ``target_noise``, from the table store
    (solved in this process if missing), kept for the next run.

    Parameters
    ----------
    base_problem : str
        The base table's problem ('tracking').
    base_parameters : dict
        Its physical parameters.
    values : dict
        The tracker's identifying parameters (``speed``, ``nominal_distance``,
        ``max_turn_rate``, ``loss_rate``; ``target_noise`` is set per call).
    interpolation : str
    store : TableStore, optional
    """

    def __init__(self, base_problem: str, base_parameters: dict, values: dict,
                 interpolation: str = 'linear', store=None) -> None:
        from sdc_guidance.policy.store import TableStore
        self.base_problem, self.base_parameters = base_problem, dict(base_parameters)
        self.values, self.interpolation = dict(values), interpolation
        self.store = store or TableStore()
        self._laws: dict = {}

    @classmethod
    def shipped(cls, store=None) -> 'TableSource':
        """The shipped table's problem, with the tracker's default parameters."""
        from sdc_guidance.policy.defaults import load_default_tracking_table
        from sdc_guidance.policy.table_problem import identified_values
        table, _ = load_default_tracking_table()
        return cls(table.problem, table.parameters,
                   identified_values(table.problem, table.parameters), store=store)

    def law(self, sigma: float):
        """The TrackingLaw of the table solved for ``target_noise`` = ``sigma``."""
        from sdc_guidance.policy.table_problem import tracking_problem_for
        from sdc_guidance.policy.tracking_law import TrackingLaw
        key = float(sigma)
        if key not in self._laws:
            problem = tracking_problem_for(self.base_problem, self.base_parameters,
                                           {**self.values, 'target_noise': key})
            table, _ = self.store.get(problem)
            self._laws[key] = TrackingLaw(table, self.interpolation,
                                          self.values['max_turn_rate'])
        return self._laws[key]


@dataclass
class AdaptiveRun:
    """One adaptive lockstep run: samples at t_k = k * step (arrays (N + 1,)).

    Attributes
    ----------
    time, distance, turn_rate : ndarray
        t_k (s), vehicle-target distance (m), command (rad/s).
    estimate, low, high : ndarray
        The watch's target-noise estimate and its 95 % interval, m/sqrt(s), as of the last
        whole second of run time (and at the last step); NaN before the first triple.
    solved_for : ndarray
        ``target_noise`` of the table commanding at t_k, m/sqrt(s).
    swaps : list of (int, float)
        (stamp ns, sigma) of each table put in force.
    """

    time: np.ndarray
    distance: np.ndarray
    turn_rate: np.ndarray
    estimate: np.ndarray
    low: np.ndarray
    high: np.ndarray
    solved_for: np.ndarray
    swaps: list = field(default_factory=list)

    def rms_error(self, nominal_distance: float, steady_start: float = 30.0,
                  end: float = math.inf) -> float:
        """sqrt(mean (r - d)^2) over ``steady_start`` <= t < ``end``, m (NaN: no sample)."""
        d = self.distance[(self.time >= steady_start) & (self.time < end)]
        if d.size == 0:
            return math.nan
        return float(np.sqrt(np.mean((d - nominal_distance) ** 2)))


def adaptive_twin_run(tables: TableSource, target_noise, duration: float = 200.0,
                      seed: int = 1, step: float = 0.05, mode: str = 'adaptive',
                      start_sigma: Optional[float] = None, delay: float = 0.0,
                      noise_window: float = 30.0, adapt_band: float = 0.25,
                      speed: float = 10.0, max_turn_rate: float = 1.0,
                      vehicle_x: float = -80.0, vehicle_y: float = 0.0,
                      vehicle_heading: float = 1.5707963,
                      max_update_interval: float = 1.0) -> AdaptiveRun:
    """A lockstep run of the tracker on a Brownian target, adapting or not.

    Parameters
    ----------
    tables : TableSource
    target_noise : float or sequence of (float, float)
        The target's sigma, m/sqrt(s), or pieces (from_time s, sigma) (the first from 0).
    duration, step, seed
        As the simulator's, s, s, -.
    mode : {'adaptive', 'fixed', 'matched'}
        ``adapt_to_target: true``; the table of ``start_sigma`` throughout; or an oracle
        that has the table of the target's true sigma from the first step of each piece
        (no estimate, no delay: the bound adaptation can approach).
    start_sigma : float, optional
        ``target_noise`` of the table at the start (default: the base table's).
    delay : float
        Run time from a decision to the new table, s (see the module docstring).
    noise_window, adapt_band : float
        The tracker's parameters (s, -).
    speed, max_turn_rate, vehicle_x, vehicle_y, vehicle_heading, max_update_interval
        As :func:`~sdc_guidance.sim.tracking_twin.tracking_twin_run`.
    """
    if not (delay >= 0 and math.isfinite(delay)):
        raise ValueError(f'delay must be a finite number >= 0, got {delay!r}')
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    target = _target(target_noise)
    adapt = mode == 'adaptive'
    world = TrackingWorld(speed=speed, max_turn_rate=max_turn_rate, target_model=target,
                          seed=seed, vehicle_x=vehicle_x, vehicle_y=vehicle_y,
                          heading=vehicle_heading, observation=AlwaysObserved())
    solved = float(tables.values['target_noise'] if start_sigma is None else start_sigma)
    if mode == 'matched':
        solved = target.noise_at(0.0)
    tracker = TrackingController(tables.law(solved), None,
                                 max_update_interval=max_update_interval)
    watch = TargetWatch(noise_window, adapt_band)
    steps = round(duration / step)
    out = {k: np.empty(steps + 1) for k in ('time', 'turn_rate', 'estimate', 'low', 'high',
                                             'solved_for')}
    positions = np.empty((steps + 1, 4))
    pending: Optional[tuple] = None       # (ready at, s; sigma)
    swaps = []
    check_every = max(1, round(1.0 / step))     # the estimate is recorded once a second
    estimate = (math.nan, math.nan, math.nan)
    for k in range(steps + 1):
        stamp = seconds_on_stamp(world.time)
        # the sighting precedes the odometry of its stamp; the watch sees it after the law
        tracker.observe(world.target_x, world.target_y, stamp)
        sigma = watch.observe(stamp, world.target_x, world.target_y, solved,
                              pending is not None, adapt)
        if math.isfinite(sigma):
            pending = (stamp + delay, sigma)
        if mode == 'matched' and target.noise_at(world.time) != solved:
            pending = (stamp, target.noise_at(world.time))
        if pending is not None and stamp >= pending[0]:          # LiveTable.take
            solved = pending[1]
            tracker.law = tables.law(solved)
            tracker.schedule.next_update = -np.inf
            swaps.append((seconds_to_ns(world.time), solved))
            pending = None
        if k % check_every == 0 or k == steps:
            e = watch.estimator.estimate()
            estimate = (e.sigma[0], e.low[0], e.high[0])
        yaw = yaw_from_quaternion(*quaternion_from_yaw(world.heading))
        recompute = tracker.sample(stamp)
        u = tracker.command(stamp, world.vehicle_x, world.vehicle_y, yaw, stamp, recompute)
        out['time'][k], out['turn_rate'][k] = world.time, u
        out['estimate'][k], out['low'][k], out['high'][k] = estimate
        out['solved_for'][k] = solved
        positions[k] = world.vehicle_x, world.vehicle_y, world.target_x, world.target_y
        if k < steps:
            world.step(u, step)
    distance = np.hypot(positions[:, 2] - positions[:, 0], positions[:, 3] - positions[:, 1])
    return AdaptiveRun(out['time'], distance, out['turn_rate'], out['estimate'], out['low'],
                       out['high'], out['solved_for'], swaps)


def _target(target_noise) -> PiecewiseBrownianTarget:
    if isinstance(target_noise, (int, float)):
        return PiecewiseBrownianTarget(((0.0, float(target_noise)),))
    pieces: Sequence = [(float(t), float(s)) for t, s in target_noise]
    return PiecewiseBrownianTarget(tuple(pieces))
