"""Unicycle team kinematics from one agent's point of view (dissertation §6.2, eqs. 6.1–6.17).

State of one agent that observes ``M`` neighbours (the dissertation's x of (6.12)), length
``n = 2 + 4 M``::

    x = [θ, v, Δx_1, Δy_1, θ_1, v_1, ..., Δx_M, Δy_M, θ_M, v_M]

with Δx_m = x − x_m, Δy_m = y − y_m (m), headings θ (rad) and speeds v (m/s).  Neighbour
headings are stored *unwrapped relative to the agent's own*, θ_m = θ + wrap(θ_m − θ), so the
smoother works in continuous coordinates and h(x) needs no wrapping.

Controls (6.12): u = [ω, a, ω_1, a_1, ..., ω_M, a_M] act on the noisy components only
(θ, v, θ_m, v_m); ``CONTROLLED`` lists their indices.  Everything here is ROS-free and
vectorised over any leading batch axes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sdc_guidance.laws.flocking import FlockingGains, pair_acceleration, unicycle_inputs
from sdc_guidance.models.geometry import wrap_to_pi

#: Golden ratio: a regular pentagon of side s has diagonal φ s.
PHI = (1.0 + math.sqrt(5.0)) / 2.0


def state_size(m: int) -> int:
    """Length of one agent's state with ``m`` neighbours: 2 + 4 m."""
    return 2 + 4 * m


def controlled_indices(m: int) -> np.ndarray:
    """Indices of the noisy, controlled components (θ, v, θ_1, v_1, ...), shape (2 + 2 m,)."""
    return np.concatenate([[0, 1], (2 + 4 * np.arange(m)[:, None] + [2, 3]).ravel()])


@dataclass(frozen=True)
class FormationParameters:
    """Parameters of the formation problem (dissertation §6.5 values as defaults).

    Attributes
    ----------
    dt : float
        Smoother and control step Δt, s.
    lam : float
        λ of the log transform J = −λ log Ψ (6.22).
    sigma_theta, sigma_v : float
        Noise intensities σ_θ (rad/√s) and σ_v (m/s/√s), own and neighbours' (6.24).
    q : float
        State-cost weight, Q = q I (6.14).
    beta : float
        Discount rate β of (6.17), 1/s.
    horizon : float
        IH smoothing horizon T, s.
    cuf_horizons : tuple of float
        CUF hitting times τ_i, s (uniform prior, Algorithm 1).
    eps_r, eps_theta, eps_v : float
        Formation-set tolerances of (6.63): m, rad, m/s.
    gains : FlockingGains
        Reference-law gains.
    """

    dt: float = 0.1
    lam: float = 100.0
    sigma_theta: float = 0.1
    sigma_v: float = 0.1
    q: float = 100.0
    beta: float = 0.5
    horizon: float = 10.0
    cuf_horizons: tuple = tuple(float(t) for t in range(1, 11))
    eps_r: float = 0.1
    eps_theta: float = math.radians(10.0)
    eps_v: float = 0.1
    gains: FlockingGains = field(default_factory=FlockingGains)

    def control_weights(self, m: int) -> np.ndarray:
        """Diagonal of R (6.24): λ / σ² for (ω, a, ω_1, a_1, ...), shape (2 + 2 m,)."""
        s2 = np.tile([self.sigma_theta ** 2, self.sigma_v ** 2], m + 1)
        return self.lam / s2

    def noise_diagonal(self, m: int) -> np.ndarray:
        """Diagonal of Σ = ΓΓᵀ = λ B R⁻¹ Bᵀ (6.23) over the full state, shape (n,):
        σ² on θ, v, θ_m, v_m and exactly 0 on Δx_m, Δy_m."""
        d = np.zeros(state_size(m))
        d[controlled_indices(m)] = np.tile([self.sigma_theta ** 2, self.sigma_v ** 2], m + 1)
        return d


def split(x: np.ndarray, m: int):
    """Views of a state array (..., n): own θ, v (...,), neighbour block (..., m, 4)."""
    return x[..., 0], x[..., 1], x[..., 2:].reshape(x.shape[:-1] + (m, 4))


def drift(x: np.ndarray, delta: np.ndarray, gains: FlockingGains) -> np.ndarray:
    """f(x) of (6.12): kinematics (6.6)–(6.11) with the reference controls, no correction.

    The agent's reference (ω_R, a_R) uses all of its neighbours; each neighbour's (ω_R,m,
    a_R,m) uses only its link to this agent (the only link the agent knows, Fig. 6.1).  This
    is :func:`sdc_guidance.laws.flocking.pair_acceleration` and ``unicycle_inputs`` fused
    into component arithmetic (it runs once per smoother step on every sigma point, so the
    number of NumPy calls, not flops, is its cost); the tests check both agree.

    Parameters
    ----------
    x : ndarray, shape (..., n)
        States.
    delta : ndarray, shape (m,) or broadcastable to (..., m)
        Nominal distances δ_m, m.
    gains : FlockingGains

    Returns
    -------
    ndarray, shape (..., n)
        dx/dt.
    """
    theta, v = x[..., 0:1], x[..., 1:2]
    dx, dy, th_m, v_m = x[..., 2::4], x[..., 3::4], x[..., 4::4], x[..., 5::4]
    c, s = np.cos(theta), np.sin(theta)
    cm, sm = np.cos(th_m), np.sin(th_m)
    dpx = v * c - v_m * cm                     # p − p_m, (..., m)
    dpy = v * s - v_m * sm
    r2 = dx * dx + dy * dy
    g = gains.k_p * (2.0 / r2 - 2.0 * (delta * delta) / (r2 * r2))   # k_p V'(r)/r
    ax = -gains.k_v * dpx - g * dx             # the link's pull on the agent; −(it) on m
    ay = -gains.k_v * dpy - g * dy
    axs, ays = ax.sum(-1, keepdims=True), ay.sum(-1, keepdims=True)
    out = np.empty(np.broadcast_shapes(x.shape, g.shape[:-1] + (x.shape[-1],)))
    out[..., 0:1] = (ays * c - axs * s) * v / (v * v + gains.v0 ** 2)
    out[..., 1:2] = axs * c + ays * s
    out[..., 2::4] = dpx
    out[..., 3::4] = dpy
    out[..., 4::4] = (ax * sm - ay * cm) * v_m / (v_m * v_m + gains.v0 ** 2)
    out[..., 5::4] = -(ax * cm + ay * sm)
    if gains.fixed_speed:
        out[..., 1::4] = 0.0
    return out


def measurement(x: np.ndarray) -> np.ndarray:
    """h(x) of (6.15): [r_1..r_M, θ − θ_1.., v − v_1..], shape (..., 3 m)."""
    m = (x.shape[-1] - 2) // 4
    theta, v, nb = split(x, m)
    r = np.hypot(nb[..., 0], nb[..., 1])
    return np.concatenate([r, theta[..., None] - nb[..., 2], v[..., None] - nb[..., 3]], -1)


def goal(delta: np.ndarray) -> np.ndarray:
    """μ of (6.16): [δ_1..δ_M, 0.., 0..], shape (..., 3 m)."""
    delta = np.asarray(delta, float)
    z = np.zeros_like(delta)
    return np.concatenate([delta, z, z], -1)


def state_cost(x: np.ndarray, delta: np.ndarray, q: float) -> np.ndarray:
    """k(x) = (h − μ)ᵀ Q (h − μ) of (6.14) with Q = q I, shape (...,)."""
    e = measurement(x) - goal(delta)
    return q * np.sum(e * e, -1)


def in_formation(x: np.ndarray, delta: np.ndarray, p: FormationParameters) -> np.ndarray:
    """Membership of the formation set F (6.63) from one agent's view, shape (...,) bool."""
    m = (x.shape[-1] - 2) // 4
    h = measurement(x)
    return (np.all(np.abs(h[..., :m] - delta) <= p.eps_r, -1)
            & np.all(np.abs(wrap_to_pi(h[..., m:2 * m])) <= p.eps_theta, -1)
            & np.all(np.abs(h[..., 2 * m:]) <= p.eps_v, -1))


# ---------------------------------------------------------------------------- team (global) view
def agent_views(team: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
    """Each agent's state x from the global team state.

    Parameters
    ----------
    team : ndarray, shape (..., N, 4)
        Global (x, y, θ, v) of every agent (m, m, rad, m/s).
    neighbours : ndarray of int, shape (N, M)
        Neighbour indices of each agent, in the order the agent labels them m = 1..M.

    Returns
    -------
    ndarray, shape (..., N, 2 + 4 M)
    """
    nb = team[..., neighbours, :]                          # (..., N, M, 4)
    own = team[..., :, None, :]
    theta = wrap_to_pi(team[..., 2])
    block = np.empty(nb.shape)
    block[..., 0] = own[..., 0] - nb[..., 0]
    block[..., 1] = own[..., 1] - nb[..., 1]
    block[..., 2] = theta[..., None] + wrap_to_pi(nb[..., 2] - theta[..., None])
    block[..., 3] = nb[..., 3]
    out = np.empty(team.shape[:-1] + (2 + 4 * neighbours.shape[1],))
    out[..., 0] = theta
    out[..., 1] = team[..., 3]
    out[..., 2:] = block.reshape(block.shape[:-2] + (-1,))
    return out


def complete_neighbours(n_agents: int) -> np.ndarray:
    """Every agent observes all others, in index order: shape (N, N − 1)."""
    idx = np.arange(n_agents)
    return np.stack([np.delete(idx, i) for i in idx])


def pentagon_distances(side: float = 5.0) -> np.ndarray:
    """Nominal distances δ_mn of a regular pentagon with agents in index order around it:
    side for |m − n| ∈ {1, 4}, diagonal φ·side otherwise; shape (5, 5), zero diagonal."""
    i = np.arange(5)
    k = np.abs(i[:, None] - i[None, :])
    out = np.where((k == 1) | (k == 4), side, PHI * side)
    np.fill_diagonal(out, 0.0)
    return out


def line_distances(n_agents: int = 5, spacing: float = 5.0) -> np.ndarray:
    """δ_mn = spacing·|m − n| (the line of Fig. 6.9), shape (N, N)."""
    i = np.arange(n_agents)
    return spacing * np.abs(i[:, None] - i[None, :]).astype(float)


def team_reference(team: np.ndarray, distances: np.ndarray, gains: FlockingGains,
                   adjacency: np.ndarray | None = None):
    """Reference controls (ω_R, a_R) of every agent in the global frame (all links known).

    Parameters
    ----------
    team : ndarray, shape (..., N, 4)
    distances : ndarray, shape (N, N)
        δ_mn, m.
    adjacency : ndarray of bool, shape (N, N), optional
        Which links each agent uses; default all but itself.

    Returns
    -------
    omega, a : ndarray, shape (..., N)
    """
    n = team.shape[-2]
    if adjacency is None:
        adjacency = ~np.eye(n, dtype=bool)
    pos, theta, v = team[..., :2], team[..., 2], team[..., 3]
    p = v[..., None] * np.stack([np.cos(theta), np.sin(theta)], -1)
    d = pos[..., :, None, :] - pos[..., None, :, :]              # (..., N, N, 2)
    safe = np.where(np.eye(n, dtype=bool), 1.0, distances)
    d = np.where(np.eye(n, dtype=bool)[..., None], 1.0, d)       # avoid 0/0 on the diagonal
    acc = pair_acceleration(p[..., :, None, :], p[..., None, :, :], d, safe, gains)
    acc = np.where(adjacency[..., None], acc, 0.0).sum(-2)
    return unicycle_inputs(acc, theta, v, gains)


def team_distances(team: np.ndarray) -> np.ndarray:
    """Inter-agent distances r_mn, shape (..., N, N)."""
    pos = team[..., :2]
    return np.linalg.norm(pos[..., :, None, :] - pos[..., None, :, :], axis=-1)


def team_in_formation(team: np.ndarray, distances: np.ndarray, p: FormationParameters):
    """Every pair inside the tolerances of (6.63): shape (...,) bool."""
    n = team.shape[-2]
    off = ~np.eye(n, dtype=bool)
    r_ok = np.abs(team_distances(team) - distances) <= p.eps_r
    th = team[..., 2]
    th_ok = np.abs(wrap_to_pi(th[..., :, None] - th[..., None, :])) <= p.eps_theta
    v = team[..., 3]
    v_ok = np.abs(v[..., :, None] - v[..., None, :]) <= p.eps_v
    ok = (r_ok & th_ok & v_ok) | ~off
    return ok.all(axis=(-1, -2))


def formation_error(team: np.ndarray, distances: np.ndarray) -> np.ndarray:
    """Largest |r_mn − δ_mn| over pairs, m; shape (...,)."""
    n = team.shape[-2]
    off = ~np.eye(n, dtype=bool)
    return np.max(np.where(off, np.abs(team_distances(team) - distances), 0.0), axis=(-1, -2))
