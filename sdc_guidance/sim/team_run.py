"""Vectorised Monte Carlo of a unicycle team under the formation law (dissertation §6.5).

All runs and all agents step together: the global state is one array (runs, N, 4) of
(x, y, θ, v), every agent's view of it one array (runs·N, 2 + 4M), and each step solves every
agent's smoother in one batched call.  The truth integrates (6.1) by Euler–Maruyama with the
model's noise (σ_θ, σ_v) at Δt; the agents' corrections are held for the step (Algorithms 1–2:
apply, observe, repeat).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from sdc_guidance.models.geometry import wrap_to_pi
from sdc_guidance.models.team import (FormationParameters, agent_views, complete_neighbours,
                                      in_formation, state_cost, team_distances,
                                      team_in_formation, team_reference, formation_error)
from sdc_guidance.smoothing.path_integral import control


def random_starts(n_runs: int, n_agents: int, rng: np.random.Generator, speed: float,
                  half_width: float = 10.0, min_separation: float = 2.0,
                  heading_spread: float = np.pi / 4) -> np.ndarray:
    """Seeded initial team states (runs, N, 4): positions uniform in a square of half-width
    ``half_width`` m (redrawn until every pair is ≥ ``min_separation`` m apart), headings
    uniform within ±``heading_spread`` rad of a random common direction, common speed
    ``speed`` m/s.

    The dissertation gives random positions and a common speed only.  Headings are not fully random
    because velocity alignment converges to the mean velocity vector, whose length for five
    uniformly random headings is often near 0: speeds would decay and headings lose meaning.
    """
    team = np.empty((n_runs, n_agents, 4))
    todo = np.arange(n_runs)
    while todo.size:
        team[todo, :, :2] = rng.uniform(-half_width, half_width, (todo.size, n_agents, 2))
        r = team_distances(team[todo]) + np.eye(n_agents) * 1e9
        todo = todo[r.min(axis=(1, 2)) < min_separation]
    team[..., 2] = (rng.uniform(-np.pi, np.pi, (n_runs, 1))
                    + rng.uniform(-heading_spread, heading_spread, (n_runs, n_agents)))
    team[..., 3] = speed
    return team


def label_around_centroid(team: np.ndarray) -> np.ndarray:
    """Relabel each run's agents (runs, N, 4) in counter-clockwise order about their centroid.

    A regular polygon's δ_mn say *who* neighbours whom; with labels drawn at random the
    nominal ring order differs from the agents' actual one in most runs and reaching it means
    agents crossing through each other — a local minimum of Σ V that neither law leaves in
    60 s.  The dissertation does not say how its agents were labelled; labelling by the initial
    angular order (the same for every law compared) is the assignment a designer would make.
    """
    c = team[..., :2].mean(-2, keepdims=True)
    ang = np.arctan2(team[..., 1] - c[..., 1], team[..., 0] - c[..., 0])
    order = np.argsort(ang, axis=-1)
    return np.take_along_axis(team, order[..., None], axis=-2)


def settled_start(positions: np.ndarray, speed: float, n_runs: int = 1,
                  heading: float = 0.0) -> np.ndarray:
    """A formation already reached: agents at ``positions`` (N, 2) m, common heading (rad)
    and speed (m/s); ``n_runs`` copies, shape (runs, N, 4).  The start of "keeping" a
    formation and of a morph (Figs. 6.6, 6.9)."""
    one = np.column_stack([positions, np.full(len(positions), heading),
                           np.full(len(positions), speed)])
    return np.repeat(one[None], n_runs, 0)


@dataclass
class TeamRun:
    """Result of :func:`simulate_team`.

    Attributes
    ----------
    t : ndarray, shape (K + 1,)
        Times, s.
    states : ndarray, shape (runs, K + 1, N, 4)
        (x, y, θ, v) of every agent.
    corrections : ndarray, shape (runs, K, N, 2)
        Applied (ω, a) corrections.
    formation : ndarray of bool, shape (runs, K + 1)
        Team inside the formation set (6.63), every pair.
    cost : ndarray, shape (runs,)
        Realised discounted cost (6.17) summed over agents (each agent's k(x) and its own
        applied correction's uᵀRu).  Every link enters two agents' k(x), so relative to
        :attr:`link_cost` this weights the state cost twice.
    distances : ndarray, shape (N, N)
        Nominal δ_mn in force at the end (after any schedule), m.
    nominal : ndarray, shape (K, N, N)
        δ_mn in force at each step, m.
    params : FormationParameters
        The parameters of the run (discount, weights).
    """

    t: np.ndarray
    states: np.ndarray
    corrections: np.ndarray
    formation: np.ndarray
    cost: np.ndarray
    distances: np.ndarray
    nominal: np.ndarray
    params: FormationParameters

    @property
    def reach_time(self) -> np.ndarray:
        """First time in formation per run, s (inf if never)."""
        hit = self.formation.any(axis=1)
        first = np.argmax(self.formation, axis=1)
        return np.where(hit, self.t[first], np.inf)

    @property
    def min_distance(self) -> np.ndarray:
        """Closest approach of any pair over the run, m, shape (runs,)."""
        r = team_distances(self.states)
        n = r.shape[-1]
        return np.where(np.eye(n, dtype=bool), np.inf, r).min(axis=(1, 2, 3))

    def select(self, runs) -> 'TeamRun':
        """The result restricted to ``runs`` (an index array or slice over the run axis)."""
        return TeamRun(self.t, self.states[runs], self.corrections[runs], self.formation[runs],
                       self.cost[runs], self.distances, self.nominal, self.params)

    @property
    def link_cost(self) -> np.ndarray:
        """Realised discounted cost with every link counted once, shape (runs,):

            ½ ∫ e^{−βt} ( Σ_{m<n} k_mn + Σ_n u_nᵀ R u_n ) dt,
            k_mn = q [ (r_mn − δ_mn)² + wrap(θ_m − θ_n)² + (v_m − v_n)² ],

        (left Riemann sum at Δt).  For two agents this is *each* agent's (6.17) exactly (its
        k(x) is the one link's, its u holds both agents' corrections).  For more agents it is
        the team analogue, each link's cost and each agent's effort once: an agent models a
        neighbour's control through their link only (Fig. 6.1), so both ends of a link
        correct it as one pair would.  Under it the best uniform scale of the applied IH
        correction is 1, under :attr:`cost` 2 (bench/formation_ih_gain.py).
        """
        p = self.params
        st = self.states[:, :-1]
        n = st.shape[-2]
        iu = np.triu_indices(n, 1)
        dr = team_distances(st)[..., iu[0], iu[1]] - self.nominal[:, iu[0], iu[1]]
        dth = wrap_to_pi(st[..., iu[0], 2] - st[..., iu[1], 2])
        dv = st[..., iu[0], 3] - st[..., iu[1], 3]
        k = p.q * np.sum(dr * dr + dth * dth + dv * dv, -1)
        uu = np.sum(p.control_weights(0) * self.corrections ** 2, axis=(-1, -2))
        disc = np.exp(-p.beta * self.t[:-1])
        return np.sum(disc * 0.5 * p.dt * (k + uu), -1)

    def error(self) -> np.ndarray:
        """Largest |r_mn − δ_mn| per run and time, shape (runs, K + 1)."""
        return formation_error(self.states, self.distances)


def simulate_team(mode: str, start: np.ndarray, distances: np.ndarray, duration: float,
                  params: Optional[FormationParameters] = None, seed: int = 0,
                  noise: bool = True, stop_correcting_in_formation: bool = True,
                  schedule: Sequence[tuple[float, np.ndarray]] = (),
                  progress: bool = False) -> TeamRun:
    """Run the team from ``start`` (runs, N, 4) for ``duration`` s.

    Parameters
    ----------
    mode : {'reference', 'cuf', 'ih'}
    distances : ndarray, shape (N, N)
        Nominal δ_mn, m.
    stop_correcting_in_formation : bool
        CUF only: an agent whose own view is in F applies no correction (Algorithm 1 ends).
    schedule : sequence of (time, distances)
        Change the nominal distances at these times (morphing, Fig. 6.9).
    """
    p = params or FormationParameters()
    rng = np.random.default_rng(seed)
    team = np.array(start, float)
    runs, n_agents = team.shape[:2]
    nb = complete_neighbours(n_agents)
    steps = int(round(duration / p.dt))
    states = np.empty((runs, steps + 1, n_agents, 4))
    corr = np.zeros((runs, steps, n_agents, 2))
    nominal = np.empty((steps, n_agents, n_agents))
    states[:, 0] = team
    cost = np.zeros(runs)
    weights = p.control_weights(0)            # λ/σ² of (ω, a)
    noise_scale = np.array([p.sigma_theta, p.sigma_v]) * np.sqrt(p.dt) * float(noise)
    dist = np.asarray(distances, float)
    pending = sorted(schedule, key=lambda e: e[0])
    iterator = range(steps)
    if progress:
        from tqdm import tqdm
        iterator = tqdm(iterator, desc=f'{mode} x{runs}', leave=False)
    for k in iterator:
        t = k * p.dt
        while pending and pending[0][0] <= t + 1e-9:
            dist = np.asarray(pending.pop(0)[1], float)
        nominal[k] = dist
        delta = dist[np.arange(n_agents)[:, None], nb]                     # (N, M)
        views = agent_views(team, nb).reshape(runs * n_agents, -1)
        deltas = np.broadcast_to(delta, (runs, n_agents, delta.shape[1])).reshape(
            runs * n_agents, -1)
        u = np.zeros((runs * n_agents, 2))
        active = np.ones(runs * n_agents, bool)
        if mode == 'cuf' and stop_correcting_in_formation:
            active = ~in_formation(views, deltas, p)
        if mode != 'reference' and active.any():
            u[active] = control(mode, views[active], deltas[active], p).u[:, :2]
        u = u.reshape(runs, n_agents, 2)
        corr[:, k] = u
        cost += np.exp(-p.beta * t) * 0.5 * p.dt * (
            state_cost(views, deltas, p.q).reshape(runs, n_agents)
            + np.sum(weights * u * u, -1)).sum(-1)
        omega_r, a_r = team_reference(team, dist, p.gains)
        w = rng.standard_normal((runs, n_agents, 2)) * noise_scale
        x, y, th, v = (team[..., i].copy() for i in range(4))
        team[..., 0] = x + p.dt * v * np.cos(th)
        team[..., 1] = y + p.dt * v * np.sin(th)
        team[..., 2] = th + p.dt * (omega_r + u[..., 0]) + w[..., 0]
        team[..., 3] = v + p.dt * (a_r + u[..., 1]) + w[..., 1]
        states[:, k + 1] = team
    t_axis = p.dt * np.arange(steps + 1)
    formation = team_in_formation(states, dist, p)
    return TeamRun(t_axis, states, corr, formation, cost, dist, nominal, p)
