"""Dubins vehicle kinematics (the dissertation's eq. 4.1), integrated exactly under a
zero-order-hold turn rate."""
from __future__ import annotations

import numpy as np

from sdc_guidance.models.geometry import wrap_to_pi
from sdc_guidance.sim.elementary import chord_ratio, sincos


def step_dubins(x: np.ndarray, y: np.ndarray, heading: np.ndarray, speed: float,
                turn_rate: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advance the vehicle over ``dt`` s holding ``turn_rate`` (rad/s) constant.

    The arc is integrated in closed form, so the step is exact for any ``dt``; this keeps
    results independent of the simulator's step size.  Positions in m, heading in rad.  The
    sines and cosines are :func:`sdc_guidance.sim.elementary.sincos`, so the compiled tracking
    kernel, which repeats this step operation for operation, moves the vehicle to the same bits.
    """
    turn_rate = np.asarray(turn_rate, dtype=float)
    dtheta = turn_rate * dt
    half = 0.5 * dtheta
    # sin(a + b) - sin(a) = 2 cos(a + b/2) sin(b/2): the chord is v dt sin(half) / half, the
    # arc length for a straight step
    chord = speed * dt * chord_ratio(half)
    sine, cosine = sincos(heading + half)
    return x + chord * cosine, y + chord * sine, wrap_to_pi(heading + dtheta)
