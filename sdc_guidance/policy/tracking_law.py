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
    """u(r, phi) or u(r, phi, tau) from a tracking policy table.

    Parameters
    ----------
    table : PolicyTable
        A continuous-observation table over axes (r, phi), or an observation-loss table over
        (r, phi, tau) (:func:`~sdc_guidance.policy.solve.compute_observation_loss_table`).
    interpolation : {'nearest', 'linear'}
        How the control is read from the table (dissertation §3.4).
    max_turn_rate : float, optional
        Command bound in rad/s; defaults to the table's u_max.  Commands are clipped to it.
    """

    table: PolicyTable
    interpolation: str = 'linear'
    max_turn_rate: float | None = None

    def __post_init__(self) -> None:
        if self.interpolation not in METHODS:
            raise ValueError(f'interpolation must be one of {METHODS}, got {self.interpolation!r}')
        names = self.table.grid.names
        if names not in (('r', 'phi'), ('r', 'phi', 'tau')):
            raise PolicyTableError(f'a tracking table needs axes (r, phi) or (r, phi, tau), '
                                   f'got {names}')
        if self.max_turn_rate is None:
            self.max_turn_rate = float(self.table.parameters['max_turn_rate'])
        r_axis = self.table.grid.axes[0]
        self.r_min, self.r_max = r_axis.lower, r_axis.upper

    @property
    def anticipates_loss(self) -> bool:
        """True for an observation-loss table: the command depends on tau."""
        return self.table.grid.ndim == 3

    @property
    def tau_max(self) -> float:
        """Largest tau in the table, s (0 for a continuous-observation table); beyond it the
        tau_max slice applies, as the reflective boundary of the solve implies."""
        return float(self.table.grid.axes[2].upper) if self.anticipates_loss else 0.0

    def command(self, r: np.ndarray, phi: np.ndarray,
                tau: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Turning rate (rad/s) and :class:`Regime`.

        Parameters
        ----------
        r, phi : array_like
            Distance (m) and viewing angle (rad) to the last-seen target position.
        tau : array_like
            Time since that sighting, s (>= 0).  Ignored by a continuous-observation table,
            which acts on the last observation as if it were current (the dissertation's baseline).

        All arguments broadcast; the outputs have their common shape.
        """
        r, phi, tau = np.broadcast_arrays(np.asarray(r, dtype=float),
                                          np.asarray(phi, dtype=float),
                                          np.asarray(tau, dtype=float))
        states = np.stack([r, phi, tau] if self.anticipates_loss else [r, phi])
        u = self.table.control_at(states, self.interpolation)
        regime = np.full(r.shape, Regime.TABLE, dtype=np.int8)
        far, near = r > self.r_max, r < self.r_min
        if np.any(far):
            u = np.where(far, approach_law(phi, self.max_turn_rate), u)
            regime[far] = Regime.APPROACH
        if np.any(near):
            u = np.where(near, evade_law(phi, self.max_turn_rate), u)
            regime[near] = Regime.EVADE
        return np.clip(u, -self.max_turn_rate, self.max_turn_rate), regime

    def command_from_positions(self, vehicle_x, vehicle_y, heading, target_x, target_y,
                               tau=0.0):
        """Same as :meth:`command`, from world-frame positions (m) and heading (rad)."""
        r, phi = relative_state(vehicle_x, vehicle_y, heading, target_x, target_y)
        return self.command(r, phi, tau)
