"""Target motion models, vectorised over independent runs.

Each model advances arrays of positions (one entry per run) by ``dt`` seconds.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BrownianTarget:
    """2-D Brownian motion dx = sigma dw_x, dy = sigma dw_y (dissertation eq. 4.2); exact
    increments."""

    noise: float = 5.0  # sigma, m/sqrt(s)

    def step(self, x, y, t: float, dt: float, rng: np.random.Generator):
        scale = self.noise * np.sqrt(dt)
        return (x + scale * rng.standard_normal(np.shape(x)),
                y + scale * rng.standard_normal(np.shape(y)))


@dataclass(frozen=True)
class PiecewiseBrownianTarget:
    """2-D Brownian motion whose intensity changes at given times: ``pieces`` are
    (from_time s, sigma m/sqrt(s)), the first from 0 or earlier; a step from t uses the sigma
    in force at t.  With one piece it draws exactly what :class:`BrownianTarget` draws."""

    pieces: tuple = ((0.0, 5.0),)

    def __post_init__(self) -> None:
        times = [t for t, _ in self.pieces]
        if not self.pieces or times != sorted(times) or times[0] > 0 or \
                any(not (s >= 0 and np.isfinite(s)) for _, s in self.pieces):
            raise ValueError('pieces must be (from_time, sigma >= 0) in time order, the '
                             f'first from 0: {self.pieces!r}')

    def noise_at(self, t: float) -> float:
        """sigma in force at ``t`` s."""
        sigma = self.pieces[0][1]
        for start, value in self.pieces:
            if t >= start:
                sigma = value
        return float(sigma)

    def step(self, x, y, t: float, dt: float, rng: np.random.Generator):
        return BrownianTarget(self.noise_at(t)).step(x, y, t, dt, rng)


@dataclass(frozen=True)
class StationaryTarget:
    """A target that does not move."""

    def step(self, x, y, t: float, dt: float, rng: np.random.Generator):
        return x, y


@dataclass(frozen=True)
class SinusoidalTarget:
    """Smooth weaving path at constant speed (dissertation Fig. 4.9 used 4 m/s).

    The heading is a sum of two sinusoids, psi(t) = base + a1 sin(2 pi t / T1) + a2 sin(2 pi t /
    T2),
    so the path meanders like the dissertation's "complex sinusoidal path"; speed is exactly
    constant.
    Integrated with the midpoint rule (error O(dt^3) per step).
    """

    speed: float = 4.0              # m/s
    base_heading: float = 0.0       # rad
    amplitude_1: float = 1.0        # rad
    period_1: float = 60.0          # s
    amplitude_2: float = 0.6        # rad
    period_2: float = 17.0          # s

    def heading(self, t):
        return (self.base_heading + self.amplitude_1 * np.sin(2.0 * np.pi * t / self.period_1)
                + self.amplitude_2 * np.sin(2.0 * np.pi * t / self.period_2))

    def step(self, x, y, t: float, dt: float, rng: np.random.Generator):
        psi = self.heading(t + 0.5 * dt)
        return x + self.speed * dt * np.cos(psi), y + self.speed * dt * np.sin(psi)


TARGET_MODELS = {'brownian': BrownianTarget, 'stationary': StationaryTarget,
                 'sinusoidal': SinusoidalTarget}
