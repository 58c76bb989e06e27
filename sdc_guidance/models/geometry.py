"""Planar geometry shared by models, simulator and nodes (REP 103: x forward, z up, CCW > 0)."""
from __future__ import annotations

import numpy as np


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi), rad."""
    return np.mod(np.asarray(angle) + np.pi, 2.0 * np.pi) - np.pi


def relative_state(vehicle_x, vehicle_y, heading, target_x, target_y) -> tuple[np.ndarray, np.ndarray]:
    """Distance r (m) and viewing angle phi = atan2(dy, dx) - theta (rad, in [-pi, pi)) of the
    target seen from the vehicle, seed §4.2; (dx, dy) = target - vehicle.  Array-in, array-out."""
    dx = np.asarray(target_x) - vehicle_x
    dy = np.asarray(target_y) - vehicle_y
    return np.hypot(dx, dy), wrap_angle(np.arctan2(dy, dx) - heading)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rotation about z) of a unit quaternion, rad."""
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a pure rotation about z."""
    return 0.0, 0.0, float(np.sin(yaw / 2.0)), float(np.cos(yaw / 2.0))
