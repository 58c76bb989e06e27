"""Safe turning-rate laws for states outside a policy table's domain.

Both steer the viewing angle phi (target bearing relative to heading) to a set point with a
saturated proportional law.  With phi = atan2(dy, dx) - theta, dphi/dt = (v / r) sin phi - u,
so u = u_max * sat((phi - phi_ref) / band) drives phi toward phi_ref.
"""
from __future__ import annotations

import numpy as np

from sdc_guidance.models.geometry import wrap_to_pi

#: Angular error (rad) at which the fallback laws saturate at u_max.
SATURATION_BAND = 0.2


def bearing_law(phi: np.ndarray, phi_ref: float, max_turn_rate: float,
                band: float = SATURATION_BAND) -> np.ndarray:
    """Turn rate (rad/s) steering the viewing angle ``phi`` (rad) to ``phi_ref``."""
    error = wrap_to_pi(np.asarray(phi, dtype=float) - phi_ref)
    return max_turn_rate * np.clip(error / band, -1.0, 1.0)


def approach_law(phi: np.ndarray, max_turn_rate: float) -> np.ndarray:
    """Too far (r > r_max): head straight for the target (phi -> 0)."""
    return bearing_law(phi, 0.0, max_turn_rate)


def evade_law(phi: np.ndarray, max_turn_rate: float) -> np.ndarray:
    """Too close (r < r_min): put the target behind the vehicle (phi -> pi) to open the range."""
    return bearing_law(phi, np.pi, max_turn_rate)
