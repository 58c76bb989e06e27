"""One Dubins vehicle flying to a goal in stochastic wind, stepped by an external controller.

The ROS simulator's wind scenario (dissertation ch. 5, eqs. 5.1-5.3 with W1 or W2):

* W1: dx = v cos(theta) dt + sigma_W dW_x,  dy = v sin(theta) dt + sigma_W dW_y;
* W2: dx = (v cos(theta) + v_w cos(theta_w)) dt,  dy = (v sin(theta) + v_w sin(theta_w)) dt,
  d theta_w = sigma_theta dW;
* d theta = u_rate dt with |u_rate| <= v / rho_min.

The vehicle's own motion over a step is the exact constant-turn arc
(:func:`~sdc_guidance.sim.vehicle.step_dubins`); the wind displacement is added as in
:mod:`sdc_guidance.sim.wind_run` (exact Gaussian for W1, trapezoidal in theta_w for W2), so the
ROS simulator and the Monte Carlo move the vehicle alike.  Positions in m (world frame,
REP 103), angles in rad, time in s.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdc_guidance.sim.vehicle import step_dubins
from sdc_guidance.sim.world import FixedStepClock

WIND_MODELS = ('w1', 'w2')


@dataclass
class WindWorld(FixedStepClock):
    """Vehicle, goal and wind, advanced by :meth:`step` under a held turn rate.

    Parameters
    ----------
    wind_model : {'w1', 'w2'}
    speed : float
        Air speed v, m/s.
    max_turn_rate : float
        v / rho_min, rad/s; commands are clipped to it.
    goal_x, goal_y : float
        Centre of the target disc, m.
    target_radius : float
        delta, m.
    wind_intensity : float
        W1 sigma_W, m/sqrt(s).
    wind_speed : float
        W2 v_w, m/s.
    direction_intensity : float
        W2 sigma_theta, rad/sqrt(s).
    wind_direction : float
        W2 initial theta_w, rad (the direction the wind blows toward).
    seed : int
        Seed of the wind's random numbers.
    """

    wind_model: str
    speed: float = 1.0
    max_turn_rate: float = 1.0
    goal_x: float = 0.0
    goal_y: float = 0.0
    target_radius: float = 0.1
    wind_intensity: float = 0.1
    wind_speed: float = 0.5
    direction_intensity: float = 0.1
    wind_direction: float = 0.0
    seed: int = 0
    vehicle_x: float = -3.0
    vehicle_y: float = 0.0
    heading: float = 0.0
    steps: int = 0
    arrival_time: float | None = None

    def __post_init__(self) -> None:
        if self.wind_model not in WIND_MODELS:
            raise ValueError(f'wind_model must be one of {WIND_MODELS}, got {self.wind_model!r}')
        self._rng = np.random.default_rng(self.seed)
        self.seen = True                 # the goal is always known (diagnostics compatibility)
        self._check_arrival()

    @property
    def distance_to_goal(self) -> float:
        return float(np.hypot(self.vehicle_x - self.goal_x, self.vehicle_y - self.goal_y))

    @property
    def arrived(self) -> bool:
        return self.arrival_time is not None

    @property
    def wind_velocity(self) -> tuple[float, float]:
        """Mean wind velocity (m/s): v_w (cos theta_w, sin theta_w) for W2, zero for W1
        (whose wind is pure Brownian motion, no velocity to report)."""
        if self.wind_model == 'w1':
            return 0.0, 0.0
        return (self.wind_speed * np.cos(self.wind_direction),
                self.wind_speed * np.sin(self.wind_direction))

    def step(self, turn_rate: float, dt: float) -> None:
        """Advance ``dt`` s holding ``turn_rate`` (rad/s, clipped); ``dt`` is fixed by the
        first call."""
        self._fix_step(dt)
        u = float(np.clip(turn_rate, -self.max_turn_rate, self.max_turn_rate))
        x, y, h = step_dubins(np.array([self.vehicle_x]), np.array([self.vehicle_y]),
                              np.array([self.heading]), self.speed, u, dt)
        x, y = float(x[0]), float(y[0])
        if self.wind_model == 'w1':
            gust = self.wind_intensity * np.sqrt(dt) * self._rng.standard_normal(2)
            x, y = x + gust[0], y + gust[1]
        else:
            new_direction = self.wind_direction + \
                self.direction_intensity * np.sqrt(dt) * self._rng.standard_normal()
            half = 0.5 * self.wind_speed * dt
            x += half * (np.cos(self.wind_direction) + np.cos(new_direction))
            y += half * (np.sin(self.wind_direction) + np.sin(new_direction))
            self.wind_direction = float(new_direction)
        self.vehicle_x, self.vehicle_y, self.heading = x, y, float(h[0])
        self.steps += 1
        self._check_arrival()

    def _check_arrival(self) -> None:
        if self.arrival_time is None and self.distance_to_goal <= self.target_radius:
            self.arrival_time = self.time
