"""Whether the target is seen: always, exponential seen/unseen periods, or fixed alternation.

Vectorised over runs: ``seen`` is a bool array, one entry per run.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class AlwaysObserved:
    """Continuous observation (dissertation §4.3.2)."""

    def step(self, seen, t: float, dt: float, rng: np.random.Generator):
        return np.ones(np.shape(seen), dtype=bool)


@dataclass(frozen=True)
class ExponentialObservation:
    """Two-state Markov process: seen -> unseen at rate ``loss_rate`` (lambda_12, 1/s),
    unseen -> seen at rate ``recovery_rate`` (lambda_21, 1/s), the dissertation's §4.2."""

    loss_rate: float
    recovery_rate: float

    def __post_init__(self) -> None:
        if not (self.loss_rate >= 0 and self.recovery_rate > 0):
            raise ValueError('need loss_rate >= 0 and recovery_rate > 0')

    def step(self, seen, t: float, dt: float, rng: np.random.Generator):
        seen = np.asarray(seen, dtype=bool)
        switch = rng.random(seen.shape) < np.where(
            seen, -np.expm1(-self.loss_rate * dt), -np.expm1(-self.recovery_rate * dt))
        return seen ^ switch


@dataclass(frozen=True)
class AlternatingObservation:
    """Fixed alternation, e.g. 10 s seen then 5 s unseen (dissertation Fig. 4.10); starts seen."""

    seen_duration: float
    unseen_duration: float

    def __post_init__(self) -> None:
        if not (self.seen_duration > 0 and self.unseen_duration >= 0):
            raise ValueError('need seen_duration > 0 and unseen_duration >= 0')

    def step(self, seen, t: float, dt: float, rng: np.random.Generator):
        phase = np.mod(t + dt, self.seen_duration + self.unseen_duration)
        return np.full(np.shape(seen), phase < self.seen_duration - 1e-9)


@dataclass(frozen=True)
class ObservedOnlyAtStart:
    """Seen at t = 0 and never again (dissertation Fig. 4.7)."""

    def step(self, seen, t: float, dt: float, rng: np.random.Generator):
        return np.zeros(np.shape(seen), dtype=bool)


#: Names of the observation processes (the simulator's ``observation`` parameter).
OBSERVATION_PROCESSES = ('always', 'exponential', 'alternating', 'once')


def observation_process(name: str, loss_rate: float = 0.01, recovery_rate: float = 0.1,
                        seen_duration: float = 10.0, unseen_duration: float = 5.0):
    """The observation process called ``name`` (one of :data:`OBSERVATION_PROCESSES`).

    Parameters
    ----------
    loss_rate, recovery_rate : float
        ``exponential``: lambda_12 and lambda_21, 1/s.
    seen_duration, unseen_duration : float
        ``alternating``: the periods, s.
    """
    if name == 'exponential':
        return ExponentialObservation(loss_rate, recovery_rate)
    if name == 'alternating':
        return AlternatingObservation(seen_duration, unseen_duration)
    return {'always': AlwaysObserved, 'once': ObservedOnlyAtStart}[name]()
