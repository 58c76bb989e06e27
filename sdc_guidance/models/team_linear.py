"""The team linearised about a moving formation: how far the model noise spreads the distances.

Why: the formation set (6.63) is a small ball, and under the noise (σ_θ, σ_v) of (6.8)–(6.9)
no law keeps a team *exactly* in formation.  This module predicts the spread of the distance
errors e_mn = r_mn − δ_mn that the noise produces about a rigidly translating formation
under the reference law of :mod:`sdc_guidance.laws.flocking`, so that a formation-error bound
(e.g. "IH keeps the pentagon", the dissertation's §6.5) is derived, not picked.

Linearisation
-------------
The reference law makes every agent a double integrator q̈_i = u_i (q_i position, p_i = v_i
e(θ_i) velocity), exactly but for the turn-rate regularisation v₀, which scales the lateral
part of u_i by c = v²/(v² + v₀²).  About a formation translating at velocity v e(θ₀)
(r_mn = δ_mn, so V'(δ) = 0 and only the radial stiffness V''(δ) = 4/δ² survives):

    u_i = − Σ_j [ k_v (δp_i − δp_j) + k_p V''(δ_ij) n_ij n_ijᵀ (δq_i − δq_j) ],

with n_ij the unit vector from j to i.  The noise of (6.8)–(6.9) enters the velocity as
dp_i = e σ_v dw_v + v e⊥ σ_θ dw_θ.  Stepped like :func:`sdc_guidance.sim.team_run.simulate_team`
(Euler, Δt), the deviation z = (δq, δp) obeys z_{k+1} = F z_k + G w_k, w_k ~ N(0, I), and its
covariance P_{k+1} = F P_k Fᵀ + G Gᵀ from P_0 = 0 (an exact start).  e_mn = n_mnᵀ(δq_m − δq_n)
to first order.  Translation, rotation and the common velocity are neutral modes of F; e is
blind to all three, so Var(e_mn) stays finite and grows monotonically to its stationary value.

The optimal corrections (CUF, IH) are not modelled: they only add stiffness and damping on
the same errors (they minimise a cost that penalises them), so the spread under them is at
most this one to first order — a check the Monte Carlo in the tests makes.
"""
from __future__ import annotations

import numpy as np
from scipy.special import ndtr

from sdc_guidance.laws.flocking import FlockingGains


def regular_polygon(n_agents: int, side: float) -> np.ndarray:
    """Vertices of a regular polygon of side ``side`` m, agents in index order, shape (N, 2)."""
    ang = 2.0 * np.pi * np.arange(n_agents) / n_agents
    radius = side / (2.0 * np.sin(np.pi / n_agents))
    return radius * np.column_stack([np.cos(ang), np.sin(ang)])


def linearised_step(positions: np.ndarray, distances: np.ndarray, heading: float, speed: float,
                    gains: FlockingGains, dt: float, sigma_theta: float, sigma_v: float):
    """F (4N, 4N) and G (4N, 2N) of one Euler step about the translating formation.

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
        Formation positions with r_mn = δ_mn, m.
    distances : ndarray, shape (N, N)
        δ_mn, m (every pair is a link, as in the simulations: complete graph).
    heading, speed : float
        Common heading θ₀ (rad) and speed v (m/s) of the formation.
    gains : FlockingGains
    dt : float
        Step, s.
    sigma_theta, sigma_v : float
        Noise intensities, rad/√s and m/s/√s.

    Returns
    -------
    F : ndarray, shape (4N, 4N)
        z = (δq_1, …, δq_N, δp_1, …, δp_N) ↦ z at the next step.
    G : ndarray, shape (4N, 2N)
        Noise input, w = (w_v,1, w_θ,1, …).
    """
    n = positions.shape[0]
    d = positions[:, None, :] - positions[None, :, :]
    r = np.linalg.norm(d, axis=-1)
    off = ~np.eye(n, dtype=bool)
    if not np.allclose(r[off], distances[off], atol=1e-9):
        raise ValueError('positions are not at the nominal distances')
    unit = np.where(off[..., None], d / np.where(off, r, 1.0)[..., None], 0.0)
    k = np.where(off, gains.k_p * 4.0 / np.where(off, distances, 1.0) ** 2, 0.0)   # k_p V''(δ)
    nn = unit[..., :, None] * unit[..., None, :]                                  # (N, N, 2, 2)
    stiff = np.zeros((n, 2, n, 2))
    for i in range(n):
        for j in range(n):
            if i != j:
                stiff[i, :, i, :] += k[i, j] * nn[i, j]
                stiff[i, :, j, :] -= k[i, j] * nn[i, j]
    stiff = stiff.reshape(2 * n, 2 * n)
    laplacian = np.kron(n * np.eye(n) - np.ones((n, n)), np.eye(2))
    e = np.array([np.cos(heading), np.sin(heading)])
    e_perp = np.array([-np.sin(heading), np.cos(heading)])
    c = speed ** 2 / (speed ** 2 + gains.v0 ** 2)
    realise = np.kron(np.eye(n), np.outer(e, e) + c * np.outer(e_perp, e_perp))
    acc_q = -realise @ stiff
    acc_p = -realise @ (gains.k_v * laplacian)
    eye = np.eye(2 * n)
    F = np.block([[eye, dt * eye], [dt * acc_q, eye + dt * acc_p]])
    per_agent = np.column_stack([sigma_v * e, speed * sigma_theta * e_perp]) * np.sqrt(dt)
    G = np.vstack([np.zeros((2 * n, 2 * n)), np.kron(np.eye(n), per_agent)])
    return F, G


def distance_error_std(positions: np.ndarray, distances: np.ndarray, heading: float,
                       speed: float, gains: FlockingGains, dt: float, sigma_theta: float,
                       sigma_v: float, steps: int) -> np.ndarray:
    """Standard deviation of e_mn = r_mn − δ_mn after ``steps`` steps from an exact start.

    Returns
    -------
    ndarray, shape (N, N)
        s_mn, m (zero diagonal).
    """
    F, G = linearised_step(positions, distances, heading, speed, gains, dt, sigma_theta,
                           sigma_v)
    n = positions.shape[0]
    P = np.zeros_like(F)
    GG = G @ G.T
    for _ in range(steps):
        P = F @ P @ F.T + GG
    Pq = P[:2 * n, :2 * n].reshape(n, 2, n, 2)
    d = positions[:, None, :] - positions[None, :, :]
    r = np.linalg.norm(d, axis=-1)
    out = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if i != j:
                u = d[i, j] / r[i, j]
                cov = Pq[i, :, i, :] + Pq[j, :, j, :] - Pq[i, :, j, :] - Pq[j, :, i, :]
                out[i, j] = np.sqrt(u @ cov @ u)
    return out


def union_bound(std: np.ndarray, alpha: float) -> float:
    """Smallest b with Σ_{m<n} P(|e_mn| > b) ≤ α for Gaussian e_mn of std ``std`` (N, N):
    P(max_mn |e_mn| > b) ≤ α whatever the correlations, m."""
    s = std[np.triu_indices(std.shape[0], 1)]
    lo, hi = 0.0, 20.0 * s.max()
    for _ in range(100):                      # bisection on a decreasing function of b
        mid = 0.5 * (lo + hi)
        if np.sum(2.0 * ndtr(-mid / s)) > alpha:
            lo = mid
        else:
            hi = mid
    return hi
