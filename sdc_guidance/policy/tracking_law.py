"""The tracker's feedback law: policy-table lookup with safe behaviour outside the table.

This is the library object the ``tracker`` node wraps (as Nav2 controllers wrap their
algorithms): array-in, array-out, no ROS.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from sdc_guidance.laws.fallback import approach_law, evade_law
from sdc_guidance.mca.interpolation import METHODS
from sdc_guidance.models.geometry import relative_state
from sdc_guidance.policy.table import PolicyTable, PolicyTableError


class Regime(IntEnum):
    """Which law produced a command."""

    TABLE = 0     # inside the table's domain
    APPROACH = 1  # r > r_max: head for the target
    EVADE = 2     # r < r_min: open the range


@dataclass
class TrackingLaw:
    """u(r, phi) from a tracking policy table.

    Parameters
    ----------
    table : PolicyTable
        A ``tracking`` table over axes (r, phi).
    interpolation : {'nearest', 'linear'}
        How the control is read from the table (seed §3.4).
    max_turn_rate : float, optional
        Command bound in rad/s; defaults to the table's u_max.  Commands are clipped to it.
    """

    table: PolicyTable
    interpolation: str = 'linear'
    max_turn_rate: float | None = None

    def __post_init__(self) -> None:
        if self.interpolation not in METHODS:
            raise ValueError(f'interpolation must be one of {METHODS}, got {self.interpolation!r}')
        if self.table.grid.names[:2] != ('r', 'phi'):
            raise PolicyTableError(f'a tracking table needs axes (r, phi), got {self.table.grid.names}')
        if self.max_turn_rate is None:
            self.max_turn_rate = float(self.table.parameters['max_turn_rate'])
        r_axis = self.table.grid.axes[0]
        self.r_min, self.r_max = r_axis.lower, r_axis.upper

    def command(self, r: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Turning rate (rad/s) and :class:`Regime` for distance ``r`` (m) and viewing angle
        ``phi`` (rad); arrays of any common shape."""
        r, phi = np.broadcast_arrays(np.asarray(r, dtype=float), np.asarray(phi, dtype=float))
        u = self.table.control_at(np.stack([r, phi]), self.interpolation)
        regime = np.full(r.shape, Regime.TABLE, dtype=np.int8)
        far, near = r > self.r_max, r < self.r_min
        if np.any(far):
            u = np.where(far, approach_law(phi, self.max_turn_rate), u)
            regime[far] = Regime.APPROACH
        if np.any(near):
            u = np.where(near, evade_law(phi, self.max_turn_rate), u)
            regime[near] = Regime.EVADE
        return np.clip(u, -self.max_turn_rate, self.max_turn_rate), regime

    def command_from_positions(self, vehicle_x, vehicle_y, heading, target_x, target_y):
        """Same as :meth:`command`, from world-frame positions (m) and heading (rad)."""
        r, phi = relative_state(vehicle_x, vehicle_y, heading, target_x, target_y)
        return self.command(r, phi)
