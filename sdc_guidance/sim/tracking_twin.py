"""The lockstep tracking run of the DDS demo, computed off-line (ROS-free).

Over DDS (:func:`sdc_guidance.app.demo.run_demo`) the simulator publishes the state at t_k, the
tracker answers with the command stamped t_k and the simulator steps.  Lockstep makes that run
a function of the seed alone, so it can be computed here with the same pieces, in the same
order and through the same message round trips (stamps in integer ns, heading through a
quaternion):

* the world: :class:`sdc_guidance.sim.world.TrackingWorld`, built by the simulator's own
  :func:`sdc_guidance.nodes.simulator.build_world` parameters (always observed, or an
  observation process of :mod:`sdc_guidance.sim.observation` when the tracker takes the
  simulator's per-step PoseArray reports: ``test/test_dds_observation_loss_twin.py``);
* the tracker: the node's own
  :class:`~sdc_guidance.policy.tracking_controller.TrackingController` (law, update schedule
  and, for ``self_triggered``, the §3.4 rule
  :class:`~sdc_guidance.trigger.table_rule.TableTrigger`), fed as the node feeds it.

``test/test_dds_self_trigger.py`` checks that a DDS run equals its twin command for command;
the twin then gives the fixed-rate loop on the same seed (common random numbers: the same
target path) without a second DDS run, and runs many seeds for the spread of the difference.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdc_guidance.models.geometry import quaternion_from_yaw, yaw_from_quaternion
from sdc_guidance.policy.tracking_controller import TrackingController
from sdc_guidance.sim.observation import AlwaysObserved, observation_process
from sdc_guidance.sim.targets import BrownianTarget
from sdc_guidance.sim.world import TrackingWorld
from sdc_guidance.stamps import seconds_on_stamp, seconds_to_ns
from sdc_guidance.trigger.schedule import UPDATE_RULES

__all__ = ['TwinRun', 'tracking_twin_run', 'twin_of_demo']

@dataclass
class TwinRun:
    """One lockstep run: samples at t_k = k * step, k = 0 .. N (arrays (N + 1,)).

    Attributes
    ----------
    time : ndarray
        t_k, s.
    distance : ndarray
        Vehicle-target distance at t_k, m.
    turn_rate : ndarray
        Command answering the state at t_k, rad/s (before the simulator's clip).
    updated : ndarray of bool
        Whether that command was recomputed (False: held).
    """

    time: np.ndarray
    distance: np.ndarray
    turn_rate: np.ndarray
    updated: np.ndarray

    @property
    def mean_distance(self) -> float:
        """Whole-run mean distance, m (the demo summary's ``mean_distance``)."""
        return float(self.distance.mean())

    @property
    def updates(self) -> int:
        """Commands recomputed (the tracker's ``command updates``)."""
        return int(np.count_nonzero(self.updated))

    @property
    def updates_per_second(self) -> float:
        """Updates per second of run time (as the demo summary reports it)."""
        return self.updates / float(self.time[-1] - self.time[0])


def tracking_twin_run(law, trigger=None, duration: float = 100.0, seed: int = 1,
                      step: float = 0.05, speed: float = 10.0, max_turn_rate: float = 1.0,
                      target_noise: float = 5.0,
                      vehicle_x: float = -80.0, vehicle_y: float = 0.0,
                      vehicle_heading: float = 1.5707963,
                      max_update_interval: float = 1.0, observation=None,
                      swaps=()) -> TwinRun:
    """The demo's lockstep run (Brownian target) without ROS.

    Parameters
    ----------
    law : TrackingLaw
        The tracker's law (its table and interpolation).
    trigger : TableTrigger or None
        ``None``: the fixed-rate loop (``update_rule: every_sample``); else the §3.4 rule of
        ``update_rule: self_triggered`` (its ``tolerance`` is ``trigger_tolerance``).
    duration, step : float
        Simulated time and simulator step, s (the simulator's ``duration``, ``step``).
    seed : int
        The simulator's ``seed`` (target path).
    speed, max_turn_rate, target_noise : float
        Simulator parameters (m/s, rad/s, m/sqrt(s)); defaults as shipped.
    vehicle_x, vehicle_y, vehicle_heading : float
        Initial pose (m, m, rad); defaults as in the shipped ``config/simulator.yaml`` (its
        heading is pi/2 rounded to 1.5707963, which a bit-exact twin must use too).
    max_update_interval : float
        The tracker's longest hold, s.
    observation : observation process, optional
        When the target is seen (:mod:`sdc_guidance.sim.observation`); default always.  A
        DDS run with losses equals this only with ``observation_type: pose_array`` on both
        nodes (the tracker then learns at every step whether the target was seen).
    swaps : sequence of (int, TrackingLaw, TableTrigger or None)
        Re-solved tables (:mod:`sdc_guidance.nodes.table_resolve`): from the step whose
        stamp, ns, is at or after the first (the node's ``table_since_ns``) the law and
        rule are the other two.

    Returns
    -------
    TwinRun
    """
    world = TrackingWorld(speed=speed, max_turn_rate=max_turn_rate,
                          target_model=BrownianTarget(target_noise), seed=seed,
                          vehicle_x=vehicle_x, vehicle_y=vehicle_y, heading=vehicle_heading,
                          observation=observation if observation is not None
                          else AlwaysObserved())
    tracker = TrackingController(law, trigger, max_update_interval=max_update_interval)
    steps = round(duration / step)
    time, turn_rate, positions = np.empty(steps + 1), np.empty(steps + 1), np.empty((steps + 1, 4))
    updated = np.zeros(steps + 1, dtype=bool)
    pending = sorted(swaps, key=lambda swap: swap[0])
    for k in range(steps + 1):
        stamp = seconds_on_stamp(world.time)
        # the node's LiveTable.take, at the odometry stamped (exactly, in ns) as reported
        while pending and seconds_to_ns(world.time) >= pending[0][0]:
            _, tracker.law, tracker.trigger = pending.pop(0)
            tracker.schedule.next_update = -np.inf
        # the observation precedes the odometry of its stamp (the node waits for it)
        if world.seen:
            tracker.observe(world.target_x, world.target_y, stamp)
        yaw = yaw_from_quaternion(*quaternion_from_yaw(world.heading))
        updated[k] = tracker.sample(stamp)
        u = tracker.command(stamp, world.vehicle_x, world.vehicle_y, yaw, stamp, updated[k])
        time[k] = world.time
        positions[k] = world.vehicle_x, world.vehicle_y, world.target_x, world.target_y
        turn_rate[k] = u
        if k < steps:
            world.step(u, step)
    # as TrackingSeries.distance computes it from a bag, so the means agree to the last bit
    distance = np.hypot(positions[:, 2] - positions[:, 0], positions[:, 3] - positions[:, 1])
    return TwinRun(time, distance, turn_rate, updated)


def twin_of_demo(summary: dict, update_rule: str | None = None) -> TwinRun:
    """The twin of a demo run from its summary (:func:`sdc_guidance.app.demo.run_demo`): the same
    table, interpolation, seed, pose, step and self-trigger parameters.

    Parameters
    ----------
    summary : dict
        The demo's summary (its ``simulator_parameters`` and ``tracker_parameters``).
    update_rule : {'every_sample', 'self_triggered'}, optional
        Default: the run's own; the other one gives the other loop on the same seed.
    """
    from sdc_guidance.policy.defaults import load_table
    from sdc_guidance.policy.tracking_law import TrackingLaw
    from sdc_guidance.trigger.table_rule import TableTrigger, problem_for_table

    sim, trk = summary['simulator_parameters'], summary['tracker_parameters']
    if sim.get('target_model') != 'brownian' or sim.get('wind_model', 'none') != 'none':
        raise ValueError('the twin covers the Brownian-target tracking scenario')
    observation = sim.get('observation', 'always')
    if observation != 'always' and (sim.get('observation_type') != 'pose_array' or
                                    trk.get('observation_type') != 'pose_array'):
        raise ValueError("a run with observation losses has a twin only with "
                         "observation_type 'pose_array' on simulator and tracker")
    rule = update_rule or trk.get('update_rule', UPDATE_RULES[0])
    if rule not in UPDATE_RULES:
        raise ValueError(f'update_rule must be one of {UPDATE_RULES}, got {rule!r}')
    table, _ = load_table(trk['policy_table'], lambda *_: None)
    law = TrackingLaw(table, trk['interpolation'], trk['max_turn_rate'])
    trigger = None
    if rule == 'self_triggered':
        trigger = TableTrigger(problem_for_table(table), table,
                               tolerance=trk['trigger_tolerance'],
                               horizon=trk['max_update_interval'])
    return tracking_twin_run(law, trigger, sim['duration'], sim['seed'], sim['step'],
                             sim['speed'], sim['max_turn_rate'], sim['target_noise'],
                             sim['vehicle_x'], sim['vehicle_y'], sim['vehicle_heading'],
                             trk['max_update_interval'],
                             observation_process(observation, sim.get('loss_rate', 0.01),
                                                 sim.get('recovery_rate', 0.1),
                                                 sim.get('seen_duration', 10.0),
                                                 sim.get('unseen_duration', 5.0)))
