"""Planar geometry shared by models, simulator and nodes (REP 103: x forward, z up, CCW > 0)."""
from __future__ import annotations

import numpy as np


#: One full turn, rad.
TWO_PI = 2.0 * np.pi


# ---- angle wraps ---------------------------------------------------------------------------------
# The package's only angle wraps.  Each keeps the arithmetic its callers had: the two (-pi, pi]
# and [-pi, pi) formulas round differently away from the boundary too, and DDS runs, their
# off-line twins and the compiled Monte Carlo kernels are compared bit for bit.  The kernels'
# scalar twins (:mod:`sdc_guidance.sim.tracking_kernel`) repeat these formulas operation for
# operation; test/test_geometry.py checks them bit for bit.
def wrap_to_pi(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi): ``pi`` maps to ``-pi``.

    Parameters
    ----------
    angle : float or array_like
        Angles, rad, any range.

    Returns
    -------
    ndarray or float64
        ``mod(angle + pi, 2 pi) - pi``, rad, the shape of ``angle``.  Round-off can give
        ``pi`` for an angle within an ulp below ``-pi`` (the float below ``-pi`` does).

    See Also
    --------
    wrap_to_pi_inclusive : the same interval closed at ``+pi`` instead (the wind chapter's phi).
    wrap_to_2pi : [0, 2 pi).
    """
    return np.mod(np.asarray(angle) + np.pi, TWO_PI) - np.pi


def wrap_to_pi_inclusive(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to (-pi, pi]: ``-pi`` maps to ``pi``, the dissertation's range for the wind
    chapter's phi and gamma (ch. 5).

    Parameters
    ----------
    angle : float or array_like
        Angles, rad, any range.

    Returns
    -------
    ndarray or float64
        ``pi - mod(pi - angle, 2 pi)``, rad, the shape of ``angle``.  Round-off can give
        ``-pi`` for an angle within an ulp above ``pi`` (the float above ``pi`` does).

    See Also
    --------
    wrap_to_pi : [-pi, pi), the tracking and formation chapters' range.
    """
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), TWO_PI)


def wrap_to_2pi(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to [0, 2 pi) (arc lengths of a turn, counted in one direction).

    Parameters
    ----------
    angle : float or array_like
        Angles, rad, any range.

    Returns
    -------
    ndarray or float64
        ``mod(angle, 2 pi)``, rad, the shape of ``angle``.  Round-off can give ``2 pi`` for
        an angle a tiny bit below 0 (``-1e-300`` does).

    See Also
    --------
    wrap_to_pi, wrap_to_pi_inclusive
    """
    return np.mod(angle, TWO_PI)


def relative_state(vehicle_x, vehicle_y, heading, target_x,
                   target_y) -> tuple[np.ndarray, np.ndarray]:
    """Distance r (m) and viewing angle phi = atan2(dy, dx) - theta (rad, in [-pi, pi)) of the
    target seen from the vehicle, the dissertation's §4.2; (dx, dy) = target - vehicle.
    Array-in, array-out."""
    dx = np.asarray(target_x) - vehicle_x
    dy = np.asarray(target_y) - vehicle_y
    return np.hypot(dx, dy), wrap_to_pi(np.arctan2(dy, dx) - heading)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about z) of a unit quaternion, rad."""
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a pure rotation about z."""
    return 0.0, 0.0, float(np.sin(yaw / 2.0)), float(np.cos(yaw / 2.0))
