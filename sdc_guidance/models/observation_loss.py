"""Tracking under observation loss: the (r, phi, tau) problem of the dissertation's §4.2-4.3.1.

tau is the time since the last observation of the target, and (r, phi) are measured to the
last-observed target position.

* Observed (tau = 0): eqs. 4.4-4.5 with cost (r - d)^2 + epsilon u^2; the target is lost at
  rate lambda_12 (``loss_rate``).
* Unobserved (0 < tau <= tau_max): eqs. 4.7-4.8, i.e. the same kinematics with sigma = 0,
  because the last-seen position does not move; no cost accrues; the target is found at rate
  lambda_21 (``recovery_rate``) and the state jumps to tau = 0 with density (A.1) around the
  last-seen position, variance sigma^2 tau, truncated to the annulus and renormalised
  (:class:`~sdc_guidance.mca.jumps.RecoveryJump`).
* tau_max = 60 s is reflective (dissertation §4.3.1: by then the jump is practically uniform).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from typing import Mapping

import numpy as np

from sdc_guidance.mca.grid import Axis, Boundary, Grid
from sdc_guidance.mca.jumps import RecoveryJump
from sdc_guidance.mca.problem import ControlledDiffusion
from sdc_guidance.models.tracking import TrackingParameters, tracking_grid, tracking_problem

#: Problem name stored in observation-loss policy tables.
PROBLEM_NAME = 'tracking_observation_loss'


@dataclass(frozen=True)
class ObservationLossParameters:
    """Parameters of the observation-loss tracking problem (defaults: the dissertation's §4.3.3,
    case 1).

    Attributes
    ----------
    tracking : TrackingParameters
        Vehicle, target, cost and (r, phi) grid.
    loss_rate : float
        lambda_12, rate of losing an observed target, 1/s.
    recovery_rate : float
        lambda_21, rate of finding a lost target, 1/s.
    tau_max : float
        Largest time since the last observation represented, s (reflective).
    tau_step : float
        Clock step dtau, s; tau_max must be a whole number of steps.
    """

    tracking: TrackingParameters = field(default_factory=TrackingParameters)
    loss_rate: float = 0.01
    recovery_rate: float = 0.1
    tau_max: float = 60.0
    tau_step: float = 1.0

    def __post_init__(self) -> None:
        for name in ('loss_rate', 'recovery_rate'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f'{name} must be a finite number >= 0, got {value}')
        for name in ('tau_max', 'tau_step'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {value}')
        steps = self.tau_max / self.tau_step
        if abs(steps - round(steps)) > 1e-9 * steps or round(steps) < 1:
            raise ValueError(f'tau_max ({self.tau_max}) must be a whole number >= 1 of '
                             f'tau_step ({self.tau_step})')
        if self.tracking.target_noise <= 0:
            raise ValueError('target_noise must be > 0: with a still target loss changes nothing')

    @property
    def n_tau(self) -> int:
        """Clock points tau_0 = 0 .. tau_K = tau_max."""
        return int(round(self.tau_max / self.tau_step)) + 1

    @property
    def taus(self) -> np.ndarray:
        """Clock points, s, shape (n_tau,)."""
        return self.tau_step * np.arange(self.n_tau)

    @classmethod
    def from_flat(cls, values: Mapping) -> 'ObservationLossParameters':
        """From one flat mapping of tracking and loss parameters (as in a config file).

        Raises
        ------
        TypeError
            For a name that is neither a tracking nor a loss parameter.
        """
        own = {f.name for f in fields(cls)} - {'tracking'}
        tracking_names = {f.name for f in fields(TrackingParameters)}
        unknown = set(values) - own - tracking_names
        if unknown:
            raise TypeError(f'unknown parameter(s): {", ".join(sorted(unknown))}')
        tracking = TrackingParameters(**{k: v for k, v in values.items() if k in tracking_names})
        return cls(tracking=tracking, **{k: v for k, v in values.items() if k in own})

    def to_dict(self) -> dict:
        """Flat dict as stored in policy tables (tracking parameters plus the loss model)."""
        data = self.tracking.to_dict()
        data.update({k: v for k, v in asdict(self).items() if k != 'tracking'})
        return data


def observation_loss_grid(p: ObservationLossParameters) -> Grid:
    """(r, phi, tau) grid; tau reflective on [0, tau_max]."""
    r_axis, phi_axis = tracking_grid(p.tracking).axes
    return Grid([r_axis, phi_axis, Axis('tau', 0.0, p.tau_max, p.n_tau, Boundary.REFLECTIVE,
                                        Boundary.REFLECTIVE, 's')])


def observed_problem(p: ObservationLossParameters) -> ControlledDiffusion:
    """The tau = 0 plane: eqs. 4.4-4.5 and the tracking cost."""
    return tracking_problem(p.tracking)


def unobserved_problem(p: ObservationLossParameters) -> ControlledDiffusion:
    """The tau > 0 planes: eqs. 4.7-4.8 (sigma = 0) without running cost."""
    still = tracking_problem(replace(p.tracking, target_noise=0.0))
    return replace(still, running_cost=lambda x, u: np.zeros(np.broadcast(x[0], u).shape),
                   diffusion=lambda x, u: np.zeros((2, 1, x.shape[1])),
                   max_interval=p.tau_step, name='tracking_unobserved')


def recovery_jump(p: ObservationLossParameters) -> RecoveryJump:
    """Jump expectation operator for tau_1 .. tau_max (the dissertation's Appendix A)."""
    return RecoveryJump(tracking_grid(p.tracking), p.tracking.target_noise, p.taus[1:])
