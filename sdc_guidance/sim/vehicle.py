"""Dubins vehicle kinematics (seed eq. 4.1), integrated exactly under a zero-order-hold turn rate."""
from __future__ import annotations

import numpy as np

from sdc_guidance.models.geometry import wrap_to_pi


def step_dubins(x: np.ndarray, y: np.ndarray, heading: np.ndarray, speed: float,
                turn_rate: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advance the vehicle over ``dt`` s holding ``turn_rate`` (rad/s) constant.

    The arc is integrated in closed form, so the step is exact for any ``dt``; this keeps
    results independent of the simulator's step size.  Positions in m, heading in rad.
    """
    turn_rate = np.asarray(turn_rate, dtype=float)
    dtheta = turn_rate * dt
    # sin(a + b) - sin(a) = 2 cos(a + b/2) sin(b/2); sinc form keeps the u -> 0 limit exact
    chord = speed * dt * np.sinc(dtheta / (2.0 * np.pi))
    mid = heading + 0.5 * dtheta
    return x + chord * np.cos(mid), y + chord * np.sin(mid), wrap_to_pi(heading + dtheta)
