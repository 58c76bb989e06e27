"""Collision-free reference law (ω_R, a_R) for unicycle formations (dissertation §6.2, ref. [252]).

The dissertation omits these equations ("for brevity, we omit details [252]"); this is our design,
in the spirit of Tanner, Jadbabaie & Pappas, *Flocking in teams of nonholonomic agents*
(2003), with the dissertation's potential V(r) = δ²/r² + 2 log r.

Derivation
----------
Write p_i = v_i e(θ_i), e(θ) = (cos θ, sin θ), for agent i's velocity vector.  For the
noise-free unicycle (6.1), ṗ_i = a_i e(θ_i) + v_i ω_i e⊥(θ_i), so choosing

    a_i = u_i · e(θ_i),        ω_i = u_i · e⊥(θ_i) / v_i                                  (1)

makes every agent a double integrator q̈_i = u_i for any desired acceleration u_i.  We take

    u_i = − Σ_j [ k_v (p_i − p_j) + k_p ∇_{q_i} V(‖q_i − q_j‖; δ_ij) ],                  (2)
    ∇_{q_i} V = V'(r) (q_i − q_j)/r,  V'(r) = 2/r − 2δ²/r³,

over the links (i, j) (symmetric graph).  Then the energy

    H = Σ_{links} k_p V(r_ij) + ½ Σ_i ‖p_i − p̄‖²,   p̄ = mean velocity (conserved),

obeys dH/dt = −(k_v/2) Σ_i Σ_j ‖p_i − p_j‖² ≤ 0.  So H(t) ≤ H(0); since V(r) → ∞ as r → 0
and V ≥ V(δ) = 1 + 2 log δ, every linked distance stays above the r_min solving
k_p V(r_min) = H(0) − Σ_{other links} k_p V(δ): no collisions (strictly positive distances).
By LaSalle, velocities converge to the common p̄, i.e. speeds and headings align (headings
only when p̄ ≠ 0), and the team settles at a critical point of Σ V — r_ij = δ_ij at the
minimum, which is what formation needs; other critical points and slow oscillation are
possible (the dissertation reports oscillation), and the optimal correction addresses exactly that.

The one approximation is ω at low speed: (1) is singular at v = 0, so we use the smooth
ω = (u · e⊥) v / (v² + v₀²), whose relative error against (1) is v₀²/(v² + v₀²) — for
v₀ = 0.05 m/s and speeds ≥ 0.5 m/s under 1 %.  The properties above hold
exactly as long as speeds stay well above v₀, which the property tests check.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FlockingGains:
    """Gains of the reference law (2).

    Attributes
    ----------
    k_p : float
        Potential gain, m²/s² per unit of V.
    k_v : float
        Velocity-alignment gain, 1/s.
    v0 : float
        Speed regularising the turn rate at v → 0, m/s.
    fixed_speed : bool
        Zero accelerations (speeds held), as in the dissertation's Fig. 6.3 comparison.
    """

    k_p: float = 1.0
    k_v: float = 1.0
    v0: float = 0.05
    #: Hold every speed fixed (a = 0, the two-agent comparison of Fig. 6.3).
    fixed_speed: bool = False


def potential(r, delta):
    """V(r) = δ²/r² + 2 log r (dissertation §6.2); minimum 1 + 2 log δ at r = δ."""
    r = np.asarray(r, float)
    return delta ** 2 / r ** 2 + 2.0 * np.log(r)


def potential_slope(r, delta):
    """V'(r) = 2/r − 2δ²/r³, 1/m."""
    r = np.asarray(r, float)
    return 2.0 / r - 2.0 * delta ** 2 / r ** 3


def pair_acceleration(p_i, p_j, d_ij, delta, gains: FlockingGains):
    """One link's term of (2): −k_v (p_i − p_j) − k_p V'(r) d/r, with d = q_i − q_j.

    Parameters
    ----------
    p_i, p_j : ndarray, shape (..., 2)
        Velocity vectors, m/s (broadcast).
    d_ij : ndarray, shape (..., 2)
        q_i − q_j, m.
    delta : ndarray, shape (...,)
        Nominal distance δ_ij, m.

    Returns
    -------
    ndarray, shape (..., 2)
        Desired acceleration contribution, m/s².
    """
    r2 = np.sum(d_ij * d_ij, -1)
    delta = np.asarray(delta, float)
    # V'(r)/r = 2/r² − 2δ²/r⁴, written without a square root
    slope_over_r = 2.0 / r2 - 2.0 * delta ** 2 / (r2 * r2)
    return -gains.k_v * (p_i - p_j) - gains.k_p * slope_over_r[..., None] * d_ij


def unicycle_inputs(acc, theta, v, gains: FlockingGains):
    """Map a desired acceleration vector to unicycle inputs by (1).

    Parameters
    ----------
    acc : ndarray, shape (..., 2)
        Desired acceleration u_i, m/s².
    theta, v : ndarray, shape (...,)
        Heading (rad) and speed (m/s).

    Returns
    -------
    omega : ndarray, shape (...,)
        Turn rate ω_R, rad/s.
    a : ndarray, shape (...,)
        Acceleration a_R, m/s².
    """
    c, s = np.cos(theta), np.sin(theta)
    along = acc[..., 0] * c + acc[..., 1] * s
    across = -acc[..., 0] * s + acc[..., 1] * c
    return across * v / (v * v + gains.v0 ** 2), along
