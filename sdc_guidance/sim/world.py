"""One simulated tracking scenario, stepped by an external controller (the ROS simulator node).

Wraps the same vectorised models the Monte Carlo uses, with a single run.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sdc_guidance.sim.observation import AlwaysObserved
from sdc_guidance.sim.vehicle import step_dubins


class FixedStepClock:
    """Simulated time of a world stepped by a fixed step: a step count (the world's ``steps``)
    times the step, which the first step fixes, so the time never drifts."""

    _dt = None      # s; set by the first step

    @property
    def time(self) -> float:
        """Simulated time, s."""
        return 0.0 if self._dt is None else self.steps * self._dt

    def _fix_step(self, dt: float) -> None:
        if self._dt is None:
            self._dt = float(dt)
        elif dt != self._dt:
            raise ValueError(f'step must stay {self._dt} s, got {dt}')


@dataclass
class TrackingWorld(FixedStepClock):
    """Dubins vehicle and target, advanced by :meth:`step` under a held turn rate.

    Positions in m (world frame, REP 103), heading in rad, time in s.
    """

    speed: float
    max_turn_rate: float
    target_model: object
    observation: object = field(default_factory=AlwaysObserved)
    seed: int = 0
    vehicle_x: float = -80.0
    vehicle_y: float = 0.0
    heading: float = np.pi / 2
    target_x: float = 0.0
    target_y: float = 0.0
    seen: bool = True
    steps: int = 0

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def step(self, turn_rate: float, dt: float) -> None:
        """Advance ``dt`` s holding ``turn_rate`` (clipped to the bound); ``dt`` is fixed
        by the first call."""
        self._fix_step(dt)
        u = float(np.clip(turn_rate, -self.max_turn_rate, self.max_turn_rate))
        x, y, h = step_dubins(np.array([self.vehicle_x]), np.array([self.vehicle_y]),
                              np.array([self.heading]), self.speed, u, dt)
        tx, ty = self.target_model.step(np.array([self.target_x]), np.array([self.target_y]),
                                        self.time, dt, self._rng)
        seen = self.observation.step(np.array([self.seen]), self.time, dt, self._rng)
        self.vehicle_x, self.vehicle_y, self.heading = float(x[0]), float(y[0]), float(h[0])
        self.target_x, self.target_y, self.seen = float(tx[0]), float(ty[0]), bool(seen[0])
        self.steps += 1
