"""Closed-loop Monte Carlo of a Dubins vehicle tracking a target, vectorised over runs.

Every run is one entry of the state arrays, so one time step advances all runs at once.
The command is held for ``control_period`` (zero-order hold), as on a sampled controller.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from sdc_guidance.models.geometry import wrap_to_pi
from sdc_guidance.sim.backend import compile_failed, resolve
from sdc_guidance.sim.elementary import arctan2, hypot
from sdc_guidance.sim.observation import (AlternatingObservation, AlwaysObserved,
                                          ExponentialObservation, ObservedOnlyAtStart)
from sdc_guidance.sim.targets import BrownianTarget, SinusoidalTarget, StationaryTarget
from sdc_guidance.sim.vehicle import step_dubins

#: ``controller(r, phi, tau) -> turn rate`` on arrays (one entry per run).
Controller = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass
class TrackingRuns:
    """Recorded closed-loop trajectories, time along axis 0, runs along axis 1.

    ``distance`` is the true vehicle-target distance; ``distance_to_last_seen`` is measured to
    the last observed target position (what the controller sees); ``seen`` marks observation.
    """

    time: np.ndarray
    vehicle_x: np.ndarray
    vehicle_y: np.ndarray
    heading: np.ndarray
    target_x: np.ndarray
    target_y: np.ndarray
    distance: np.ndarray
    distance_to_last_seen: np.ndarray
    seen: np.ndarray
    turn_rate: np.ndarray

    def steady(self, start_time: float) -> np.ndarray:
        """Boolean mask over time of the steady phase ``t >= start_time``."""
        return self.time >= start_time


def initial_states_at_distance(n_runs: int, distance: float, rng: np.random.Generator,
                               heading: Optional[float] = None):
    """Vehicle positions on a circle of ``distance`` m around a target at the origin, random
    bearing and (unless given) random heading."""
    bearing = rng.uniform(-np.pi, np.pi, n_runs)
    theta = rng.uniform(-np.pi, np.pi, n_runs) if heading is None else np.full(n_runs, heading)
    return distance * np.cos(bearing), distance * np.sin(bearing), theta


def simulate_tracking(controller: Controller, target_model, n_runs: int, duration: float,
                      speed: float, max_turn_rate: float, control_period: float = 0.05,
                      initial_distance: float = 80.0, initial_heading: Optional[float] = None,
                      observation=None, seed: int = 0, record_every: int = 1,
                      backend: str = 'auto') -> TrackingRuns:
    """Simulate ``n_runs`` independent closed loops for ``duration`` s.

    Parameters
    ----------
    controller : callable
        Turn rate from (r, phi, tau) arrays, with r, phi measured to the last-seen target
        position and tau the time since that sighting (s).
    target_model : object with ``step(x, y, t, dt, rng)``
        See :mod:`sdc_guidance.sim.targets`.
    speed, max_turn_rate : float
        Vehicle speed (m/s) and turn-rate bound (rad/s); commands are clipped to the bound.
    control_period : float
        Zero-order-hold period of the command, s.
    initial_distance : float
        Initial distance to the target (m); bearing and heading random per run.
    observation : object with ``step(seen, t, dt, rng)``, optional
        Observation process; default: always seen.
    seed : int
        Seed of the NumPy generator; the whole experiment is reproducible from it.
    record_every : int
        Keep one sample every ``record_every`` steps.
    backend : {'auto', 'compiled', 'numpy'}
        'compiled': the step kernel of :mod:`sdc_guidance.sim.tracking_kernel` (needs numba
        and a :func:`table_controller` of a :class:`~sdc_guidance.policy.tracking_law.TrackingLaw`,
        a target and an observation process of :mod:`sdc_guidance.sim.targets` and
        :mod:`sdc_guidance.sim.observation`); 'numpy': the vectorised reference loop; 'auto':
        the kernel where it applies (see :mod:`sdc_guidance.sim.backend`).  Both draw the same
        random numbers and give the same bits.

    Returns
    -------
    TrackingRuns
        ``n_samples = steps // record_every + 1`` samples of every run.

    See Also
    --------
    table_controller, sdc_guidance.sim.backend
    """
    rng = np.random.default_rng(seed)
    observation = observation or AlwaysObserved()
    steps = int(round(duration / control_period))
    kernel = resolve(backend, lambda: _unsupported(controller, target_model, observation),
                     _kernel)
    xa, ya, theta = initial_states_at_distance(n_runs, initial_distance, rng, initial_heading)
    if kernel is not None:
        start = rng.bit_generator.state
        try:
            return _simulate_compiled(kernel, controller.law, target_model, observation, rng,
                                      (xa, ya, theta), steps, control_period, speed,
                                      max_turn_rate, record_every)
        except Exception as exc:  # noqa: BLE001 -- numba's compile errors, re-raised otherwise
            if backend == 'compiled' or not compile_failed(exc):
                raise
        rng.bit_generator.state = start     # the NumPy path from the same noise
    xt, yt = np.zeros(n_runs), np.zeros(n_runs)
    seen = np.ones(n_runs, dtype=bool)
    last_x, last_y, last_seen_time = xt.copy(), yt.copy(), np.zeros(n_runs)
    records = {k: [] for k in ('time', 'vehicle_x', 'vehicle_y', 'heading', 'target_x',
                               'target_y', 'distance', 'distance_to_last_seen', 'seen',
                               'turn_rate')}
    t = 0.0
    for k in range(steps + 1):
        last_x = np.where(seen, xt, last_x)
        last_y = np.where(seen, yt, last_y)
        last_seen_time = np.where(seen, t, last_seen_time)
        # relative_state with the arctan2 and hypot that the compiled kernel rounds alike
        dx, dy = last_x - xa, last_y - ya
        r_seen, phi_seen = hypot(dx, dy), wrap_to_pi(arctan2(dy, dx) - theta)
        u = np.clip(controller(r_seen, phi_seen, t - last_seen_time), -max_turn_rate,
                    max_turn_rate)
        if k % record_every == 0:
            for name, value in (('time', t), ('vehicle_x', xa), ('vehicle_y', ya),
                                ('heading', theta), ('target_x', xt), ('target_y', yt),
                                ('distance', hypot(xt - xa, yt - ya)),
                                ('distance_to_last_seen', r_seen), ('seen', seen),
                                ('turn_rate', u)):
                records[name].append(np.copy(value))
        if k == steps:
            break
        xa, ya, theta = step_dubins(xa, ya, theta, speed, u, control_period)
        xt, yt = target_model.step(xt, yt, t, control_period, rng)
        seen = observation.step(seen, t, control_period, rng)
        t = (k + 1) * control_period
    return TrackingRuns(**{k: np.asarray(v) for k, v in records.items()})


def _unsupported(controller, target_model, observation) -> Optional[str]:
    """Why the step kernel cannot run these arguments, or None: it knows the law, targets and
    observation processes of this package, not arbitrary callables."""
    from sdc_guidance.policy.tracking_law import TrackingLaw
    if not (isinstance(controller, TableController) and type(controller.law) is TrackingLaw):
        return 'the controller is not table_controller(TrackingLaw)'
    if type(target_model) not in (BrownianTarget, StationaryTarget, SinusoidalTarget):
        return f'unknown target model {type(target_model).__name__}'
    if type(observation) not in (AlwaysObserved, ExponentialObservation,
                                 AlternatingObservation, ObservedOnlyAtStart):
        return f'unknown observation process {type(observation).__name__}'
    return None


def _kernel():
    from sdc_guidance.sim import tracking_kernel
    return tracking_kernel


def _simulate_compiled(kernel, law, target_model, observation, rng, vehicle, steps, dt, speed,
                       max_turn_rate, record_every) -> TrackingRuns:
    """:func:`simulate_tracking` by the step kernel, from the drawn initial vehicle states."""
    xa, ya, theta = vehicle
    n = xa.size
    # vehicle x, y, heading; target x, y (at the origin); last-seen x, y, time
    state = np.zeros((8, n))
    state[0], state[1], state[2] = xa, ya, theta
    seen = np.ones(n, dtype=bool)
    records, seen_record = kernel.simulate(law, target_model, observation, rng, state=state,
                                           seen=seen, steps=steps, dt=dt, speed=speed,
                                           max_turn_rate=max_turn_rate,
                                           record_every=record_every)
    fields = dict(zip(kernel.RECORDED, records))
    return TrackingRuns(time=np.array([k * dt for k in range(0, steps + 1, record_every)]),
                        seen=seen_record, **fields)


class TableController:
    """A :class:`~sdc_guidance.policy.tracking_law.TrackingLaw` as a :data:`Controller`; made by
    :func:`table_controller`, and recognised by :func:`simulate_tracking`, which then runs the
    law inside its compiled kernel."""

    def __init__(self, law) -> None:
        self.law = law

    def __call__(self, r, phi, tau):
        return self.law.command(r, phi, tau)[0]


def table_controller(law) -> Controller:
    """Adapt a :class:`~sdc_guidance.policy.tracking_law.TrackingLaw` to
    :func:`simulate_tracking`.  A continuous-observation table ignores tau and acts on the last
    observation; an observation-loss table reads u(r, phi, tau)."""
    return TableController(law)
