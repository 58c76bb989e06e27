"""Dubins vehicle guided to a target disc in a stochastic wind (dissertation ch. 5, appendix B).

The vehicle moves at speed v relative to the air, turns at rate u v / rho_min with |u| <= 1
(eq. 5.3; the dissertation writes u / rho_min with v = 1 m/s, which is the same number there and
keeps
rho_min the minimum turning radius for any v), and must reach the disc of radius delta (the
target set) around the origin in minimum expected time: k = 1, beta = 0, V = 0 on the disc.

Relative state, in the dissertation's convention (other sign than ch. 4):

* r = sqrt(x^2 + y^2), distance to the target, m;
* phi = theta - atan2(y, x) + pi, in (-pi, pi]: heading minus line-of-sight angle (phi = 0 is
  pointing at the target, phi > 0 means the target is to the right);
* gamma = theta - theta_w (model W2 only): heading minus wind direction (gamma = 0 tailwind,
  gamma = pi headwind).

Model W1 (Brownian wind of intensity sigma_W, eqs. 5.9-5.10)::

    dr   = (-v cos phi + sigma_W^2 / (2 r)) dt + sigma_W dW_par
    dphi = ((v / r) sin phi + u v / rho_min) dt + (sigma_W / r) dW_perp

Model W2 (wind of known speed v_w whose direction diffuses with intensity sigma_theta), derived
here from the Cartesian model (W2) rather than copied from eq. 5.16::

    dr     = -(v cos phi + v_w cos(phi - gamma)) dt
    dphi   = ((v sin phi + v_w sin(phi - gamma)) / r + u v / rho_min) dt
    dgamma = u v / rho_min dt - sigma_theta dW_theta

The wind's angle to the line of sight is theta_w - (theta - phi) = phi - gamma.  Eq. 5.16 prints
phi + gamma, which matches its own dgamma only if gamma were theta_w - theta; both forms agree
on the slices gamma = 0 and gamma = pi that the dissertation plots (Figs. 5.6, 5.9, 5.13), and
``test/test_wind_model.py`` checks the form above against the Cartesian SDE.  Only gamma is
noisy and r, phi do not depend on theta_w, so Ito's rule adds no drift and the noise is
diagonal in (r, phi, gamma): the generic upwind builder of :mod:`sdc_guidance.mca.transitions`
gives exactly appendix B's transition probabilities (B.6) with the typos of its Delta t^u
corrected (the vehicle term is v sin(phi), not v sin(phi + gamma), and the r-rate uses |.|).

Grids: r in [delta, r_max], absorbing at r = delta (the target circle, V = 0) and reflective at
r_max (B.8); phi and gamma periodic.  The choice r_max = 5 m is justified next to
:data:`R_MAX_NOTE` and checked by ``bench/wind_solve.py --r-max-check``.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from sdc_guidance.mca.grid import Axis, Boundary, Grid
from sdc_guidance.mca.problem import ControlledDiffusion
from sdc_guidance.models.geometry import wrap_to_pi_inclusive

#: Why r_max = 5 m (with rho_min = 1 m).  Every difference between the laws lies within
# : r <= 2 rho_min (C+-) and the dissertation plots r <= 3 m.  An optimal still-air path from r <= 2
# rho
#: stays within sqrt(r^2 + rho^2) + rho <= 3.24 rho of the target, and a W2 manoeuvre drifts at
#: most 2 pi rho v_w / v = 3.1 m more in the one turn it takes, so the reflection at 5 m is
#: outside the region that decides the policy there.  Measured with
#: ``bench/wind_solve.py --r-max-check`` (r_max 5 m against 8 m, cells with r <= 3 m): the policy
#: agrees on 99.85 % (W1, sigma_W = 0.1), 99.90 % (sigma_W = 0.5) and 99.91 % (W2) of cells,
#: the value changes by 0.00 %, 0.03 % and 0.02 % on average (at most 0.00 %, 1.5 % and 4.2 %).
R_MAX_NOTE = 'r_max = 5 m: see the comment above R_MAX_NOTE in sdc_guidance/models/wind.py'


def _periodic_count(step: float) -> int:
    """Even number of cells closest to 2 pi / step: even so that phi = 0 is a grid point (the
    singular arc S_0 of the deterministic laws)."""
    return max(4, 2 * int(round(np.pi / step)))


def _radial_count(lower: float, upper: float, step: float) -> int:
    """Points on [delta, r_max] with the spacing closest to ``step`` (both ends on the grid)."""
    return max(3, int(round((upper - lower) / step)) + 1)


class _VehicleGrid:
    """What W1 and W2 share: the Dubins vehicle's turn rate and the (r, phi) grid size."""

    @property
    def max_turn_rate(self) -> float:
        """v / rho_min, rad/s."""
        return self.speed / self.min_turn_radius

    @property
    def n_r(self) -> int:
        return _radial_count(self.target_radius, self.r_max, self.r_step)

    @property
    def n_phi(self) -> int:
        return _periodic_count(self.phi_step)


@dataclass(frozen=True)
class WindW1Parameters(_VehicleGrid):
    """Model W1: Brownian wind (dissertation §5.3.2).  Defaults: the dissertation's sigma_W = 0.1
    case.

    Attributes
    ----------
    speed : float
        Vehicle airspeed v, m/s.
    min_turn_radius : float
        rho_min, m; the largest turn rate is v / rho_min rad/s.
    wind_intensity : float
        sigma_W, m/sqrt(s): each Cartesian wind component is sigma_W times a Wiener process.
    target_radius : float
        delta, m: radius of the target disc.
    r_max : float
        Reflective outer radius of the computational domain, m.
    r_step : float
        Requested grid step Delta r, m (seed: 0.02); the grid uses the point count on
        [delta, r_max] whose spacing is closest to it.
    phi_step : float
        Requested grid step Delta phi, rad (seed: 0.025); the grid uses the even cell count
        closest to 2 pi / phi_step.
    n_controls : int
        Size of the control set, evenly spaced on [-1, 1] (odd, so that u = 0 is in it).
    """

    speed: float = 1.0
    min_turn_radius: float = 1.0
    wind_intensity: float = 0.1
    target_radius: float = 0.1
    r_max: float = 5.0
    r_step: float = 0.02
    phi_step: float = 0.025
    n_controls: int = 21

    def __post_init__(self) -> None:
        _check_common(self)
        if not (np.isfinite(self.wind_intensity) and self.wind_intensity > 0):
            # sigma_W = 0 is the deterministic problem: its chain moves only downwind and many
            # cells then never reach the target under some controls; use the analytic laws
            raise ValueError(f'wind_intensity must be > 0, got {self.wind_intensity}')

    def to_dict(self) -> dict:
        data = asdict(self)
        data.update(max_turn_rate=self.max_turn_rate, wind_speed=0.0, model='W1')
        return data


@dataclass(frozen=True)
class WindW2Parameters(_VehicleGrid):
    """Model W2: wind of known speed, stochastically varying direction (dissertation §5.4.2).

    Attributes
    ----------
    speed, min_turn_radius, target_radius, r_max, r_step, phi_step, n_controls
        As in :class:`WindW1Parameters` (the dissertation's grid: Delta r = 0.1, Delta phi = 0.08;
        21
        controls, Delta u = 0.1, as for W1).
    wind_speed : float
        v_w, m/s, with 0 <= v_w < v.
    direction_intensity : float
        sigma_theta, rad/sqrt(s): d theta_w = sigma_theta dW_theta.
    gamma_step : float
        Requested Delta gamma, rad (seed: 0.12).
    """

    speed: float = 1.0
    min_turn_radius: float = 1.0
    wind_speed: float = 0.5
    direction_intensity: float = 0.1
    target_radius: float = 0.1
    r_max: float = 5.0
    r_step: float = 0.1
    phi_step: float = 0.08
    gamma_step: float = 0.12
    n_controls: int = 21

    def __post_init__(self) -> None:
        _check_common(self)
        if not (0.0 <= self.wind_speed < self.speed):
            raise ValueError(f'need 0 <= wind_speed < speed, got {self.wind_speed} and '
                             f'{self.speed}')
        if not (np.isfinite(self.direction_intensity) and self.direction_intensity >= 0):
            raise ValueError(f'direction_intensity must be >= 0, got {self.direction_intensity}')
        if not self.gamma_step > 0:
            raise ValueError(f'gamma_step must be > 0, got {self.gamma_step}')

    @property
    def n_gamma(self) -> int:
        return _periodic_count(self.gamma_step)

    def to_dict(self) -> dict:
        data = asdict(self)
        data.update(max_turn_rate=self.max_turn_rate, model='W2')
        return data


def _check_common(p) -> None:
    positive = {'speed': p.speed, 'min_turn_radius': p.min_turn_radius,
                'target_radius': p.target_radius, 'r_step': p.r_step, 'phi_step': p.phi_step}
    for name, value in positive.items():
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f'{name} must be a finite number > 0, got {value}')
    if not (p.r_max > p.target_radius + 2 * p.r_step):
        raise ValueError(f'r_max = {p.r_max} must exceed target_radius + 2 r_step')
    if int(p.n_controls) != p.n_controls or p.n_controls < 3 or p.n_controls % 2 == 0:
        raise ValueError(f'n_controls must be an odd integer >= 3 (so that u = 0 is a control), '
                         f'got {p.n_controls}')


# ---- W1 -----------------------------------------------------------------------------------------
def w1_grid(p: WindW1Parameters) -> Grid:
    """(r, phi): r absorbing at delta, reflective at r_max; phi periodic on [-pi, pi)."""
    return Grid([
        Axis('r', p.target_radius, p.r_max, p.n_r, Boundary.ABSORBING, Boundary.REFLECTIVE, 'm'),
        Axis.periodic_angle('phi', p.n_phi),
    ])


def w1_drift(states: np.ndarray, u: np.ndarray, speed: float, min_turn_radius: float,
             wind_intensity: float) -> np.ndarray:
    """Drift of (r, phi) under W1, eqs. 5.9-5.10.

    Parameters
    ----------
    states : ndarray (2, n_cells)
        r (m) and phi (rad).
    u : ndarray (n_controls, 1)
        Normalised control in [-1, 1].

    Returns
    -------
    ndarray (2, n_controls, n_cells)
        dr/dt (m/s) and dphi/dt (rad/s).
    """
    r, phi = states
    dr = -speed * np.cos(phi) + wind_intensity ** 2 / (2.0 * r)   # Ito drift of |position|
    dphi = speed / r * np.sin(phi) + u * speed / min_turn_radius
    return np.stack(np.broadcast_arrays(dr, dphi))


def w1_diffusion(states: np.ndarray, wind_intensity: float) -> np.ndarray:
    """Diagonal of g g^T for (r, phi) under W1: (sigma_W^2, sigma_W^2 / r^2); (2, 1, n_cells).

    The wind increment, split along and across the line of sight, gives independent noises
    on r and on r phi (B.1-B.2 after a rotation), so there is no cross term."""
    r = states[0]
    return np.stack([np.full_like(r, wind_intensity ** 2), (wind_intensity / r) ** 2])[:, None, :]


def w1_problem(p: WindW1Parameters = WindW1Parameters()) -> ControlledDiffusion:
    """Minimum expected time to the target disc under W1 as a first-exit problem."""
    return ControlledDiffusion(
        grid=w1_grid(p),
        controls=np.linspace(-1.0, 1.0, p.n_controls),
        drift=lambda x, u: w1_drift(x, u, p.speed, p.min_turn_radius, p.wind_intensity),
        diffusion=lambda x, u: w1_diffusion(x, p.wind_intensity),
        running_cost=lambda x, u: np.ones(np.broadcast_shapes(np.shape(u), x[0].shape)),
        discount=0.0,
        name='wind_w1',
        parameters=p.to_dict(),
    )


# ---- W2 -----------------------------------------------------------------------------------------
def w2_grid(p: WindW2Parameters) -> Grid:
    """(r, phi, gamma): r absorbing at delta, reflective at r_max; both angles periodic."""
    return Grid([
        Axis('r', p.target_radius, p.r_max, p.n_r, Boundary.ABSORBING, Boundary.REFLECTIVE, 'm'),
        Axis.periodic_angle('phi', p.n_phi),
        Axis.periodic_angle('gamma', p.n_gamma),
    ])


def w2_drift(states: np.ndarray, u: np.ndarray, speed: float, min_turn_radius: float,
             wind_speed: float) -> np.ndarray:
    """Drift of (r, phi, gamma) under W2 (eq. 5.16 with the wind at phi - gamma to the LOS).

    Parameters
    ----------
    states : ndarray (3, n_cells)
        r (m), phi (rad), gamma (rad).
    u : ndarray (n_controls, 1)
        Normalised control in [-1, 1].

    Returns
    -------
    ndarray (3, n_controls, n_cells)
    """
    r, phi, gamma = states
    wind_to_los = phi - gamma
    dr = -(speed * np.cos(phi) + wind_speed * np.cos(wind_to_los))
    turn = u * speed / min_turn_radius
    dphi = (speed * np.sin(phi) + wind_speed * np.sin(wind_to_los)) / r + turn
    dgamma = turn + 0.0 * r
    return np.stack(np.broadcast_arrays(dr, dphi, dgamma))


def w2_diffusion(states: np.ndarray, direction_intensity: float) -> np.ndarray:
    """Diagonal of g g^T for (r, phi, gamma) under W2: (0, 0, sigma_theta^2); (3, 1, n_cells)."""
    r = states[0]
    zero = np.zeros_like(r)
    return np.stack([zero, zero, np.full_like(r, direction_intensity ** 2)])[:, None, :]


def w2_problem(p: WindW2Parameters = WindW2Parameters()) -> ControlledDiffusion:
    """Minimum expected time to the target disc under W2 as a first-exit problem."""
    return ControlledDiffusion(
        grid=w2_grid(p),
        controls=np.linspace(-1.0, 1.0, p.n_controls),
        drift=lambda x, u: w2_drift(x, u, p.speed, p.min_turn_radius, p.wind_speed),
        diffusion=lambda x, u: w2_diffusion(x, p.direction_intensity),
        running_cost=lambda x, u: np.ones(np.broadcast_shapes(np.shape(u), x[0].shape)),
        discount=0.0,
        name='wind_w2',
        parameters=p.to_dict(),
    )


# ---- Cartesian <-> relative state ----------------------------------------------------------------
def relative_state(x: np.ndarray, y: np.ndarray, heading: np.ndarray,
                   wind_direction: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """(r, phi) or (r, phi, gamma) of a vehicle at (x, y) (m) with heading theta (rad), the
    target at the origin and, for W2, the wind blowing toward ``wind_direction`` theta_w (rad).

    phi = theta - atan2(y, x) + pi and gamma = theta - theta_w, both wrapped to (-pi, pi].
    """
    x, y, heading = (np.asarray(a, dtype=float) for a in (x, y, heading))
    r = np.hypot(x, y)
    phi = wrap_to_pi_inclusive(heading - np.arctan2(y, x) + np.pi)
    if wind_direction is None:
        return r, phi
    return r, phi, wrap_to_pi_inclusive(heading - np.asarray(wind_direction, dtype=float))


def cartesian_state(r: np.ndarray, phi: np.ndarray, heading: np.ndarray | float = 0.0):
    """A vehicle position (x, y) (m) with the given relative state and heading (rad): the
    inverse of :func:`relative_state` for the position (the problem is rotation invariant)."""
    line_of_sight = np.asarray(heading, dtype=float) - np.asarray(phi, dtype=float)
    return -r * np.cos(line_of_sight), -r * np.sin(line_of_sight)


def wind_problem(parameters) -> ControlledDiffusion:
    """The problem of a :class:`WindW1Parameters` or :class:`WindW2Parameters`."""
    if isinstance(parameters, WindW1Parameters):
        return w1_problem(parameters)
    if isinstance(parameters, WindW2Parameters):
        return w2_problem(parameters)
    raise TypeError(f'not a wind parameter set: {type(parameters).__name__}')


#: Parameters a node must match before using a table (names as stored in its metadata).
CHECKED_PARAMETERS = {
    'wind_w1': ('speed', 'min_turn_radius', 'wind_intensity', 'target_radius'),
    'wind_w2': ('speed', 'min_turn_radius', 'wind_speed', 'direction_intensity',
                'target_radius'),
}
