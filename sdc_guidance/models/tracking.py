"""Dubins vehicle tracking a Brownian target, continuous observation (dissertation §4.2, eqs.
4.4-4.5).

State (r, phi): distance to the target and viewing angle phi = atan2(dy, dx) - theta, with
(dx, dy) = target - vehicle.  Control u is the turning rate (positive = counter-clockwise).

    dr   = (-v cos phi + sigma^2 / (2 r)) dt + sigma dw_0
    dphi = ((v / r) sin phi - u) dt + (sigma / r) dw_perp

Cost k = (r - d)^2 + epsilon u^2, discounted at rate beta, r in [r_min, r_max] reflective,
phi periodic, |u| <= u_max = v / r_min.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from sdc_guidance.mca.grid import Axis, Boundary, Grid
from sdc_guidance.mca.problem import ControlledDiffusion


@dataclass(frozen=True)
class TrackingParameters:
    """Parameters of the tracking problem (defaults: the dissertation's §4.3.2).

    Attributes
    ----------
    speed : float
        Vehicle speed v, m/s.
    target_noise : float
        Target noise intensity sigma, m/sqrt(s).
    nominal_distance : float
        Standoff distance d, m.
    r_min, r_max : float
        Computational domain in r, m.
    discount : float
        beta, 1/s.
    control_penalty : float
        epsilon, s^2 (weight of u^2 against (r - d)^2).
    n_r, n_phi, n_controls : int
        Grid and control-set resolution.
    """

    speed: float = 10.0
    target_noise: float = 5.0
    nominal_distance: float = 50.0
    r_min: float = 10.0
    r_max: float = 90.0
    discount: float = 1.0
    control_penalty: float = 0.0
    n_r: int = 161
    n_phi: int = 128
    n_controls: int = 21

    def __post_init__(self) -> None:
        positive = {'speed': self.speed, 'r_min': self.r_min, 'discount': self.discount}
        for name, value in positive.items():
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {value}')
        if not (self.target_noise >= 0 and self.control_penalty >= 0):
            raise ValueError('target_noise and control_penalty must be >= 0')
        if not (self.r_min < self.nominal_distance < self.r_max):
            raise ValueError('need r_min < nominal_distance < r_max, got '
                             f'{self.r_min}, {self.nominal_distance}, {self.r_max}')
        if self.n_controls < 2:
            raise ValueError('n_controls must be >= 2')

    @property
    def max_turn_rate(self) -> float:
        """u_max = v / r_min, rad/s (dissertation §4.2)."""
        return self.speed / self.r_min

    def to_dict(self) -> dict:
        data = asdict(self)
        data['max_turn_rate'] = self.max_turn_rate
        return data


def tracking_grid(p: TrackingParameters) -> Grid:
    """(r, phi) grid: r reflective on [r_min, r_max], phi periodic on [-pi, pi)."""
    return Grid([
        Axis('r', p.r_min, p.r_max, p.n_r, Boundary.REFLECTIVE, Boundary.REFLECTIVE, 'm'),
        Axis.periodic_angle('phi', p.n_phi),
    ])


def tracking_drift(states: np.ndarray, u: np.ndarray, speed: float,
                   target_noise: float) -> np.ndarray:
    """Drift of (r, phi), eqs. 4.4-4.5; shape (2, n_controls, n_cells)."""
    r, phi = states
    dr = -speed * np.cos(phi) + target_noise ** 2 / (2.0 * r)
    dphi = speed / r * np.sin(phi) - u
    return np.stack(np.broadcast_arrays(dr, dphi))


def tracking_diffusion(states: np.ndarray, target_noise: float) -> np.ndarray:
    """Diagonal of g g^T for (r, phi): (sigma^2, sigma^2 / r^2); shape (2, 1, n_cells)."""
    r = states[0]
    return np.stack([np.full_like(r, target_noise ** 2), (target_noise / r) ** 2])[:, None, :]


def tracking_problem(p: TrackingParameters = TrackingParameters()) -> ControlledDiffusion:
    """The continuous-observation tracking problem (4.3)-(4.5) as a controlled diffusion."""
    controls = np.linspace(-p.max_turn_rate, p.max_turn_rate, p.n_controls)
    return ControlledDiffusion(
        grid=tracking_grid(p),
        controls=controls,
        drift=lambda x, u: tracking_drift(x, u, p.speed, p.target_noise),
        diffusion=lambda x, u: tracking_diffusion(x, p.target_noise),
        running_cost=lambda x, u: (x[0] - p.nominal_distance) ** 2 + p.control_penalty * u ** 2,
        discount=p.discount,
        name='tracking',
        parameters=p.to_dict(),
    )


def steady_viewing_angle(p: TrackingParameters) -> float:
    """Steady viewing angle acos(sigma^2 / (2 d v)) at r = d, rad (dissertation Fig. 4.3 [c])."""
    return float(np.arccos(p.target_noise ** 2 / (2.0 * p.nominal_distance * p.speed)))
