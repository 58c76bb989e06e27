"""Properties of the reference law (ω_R, a_R) of sdc_guidance.laws.flocking (noise-free).

The law makes each unicycle a double integrator, so the energy H = k_p Σ V(r_ij) +
½ Σ ‖p_i − p̄‖² cannot grow: distances stay above the bound H(0) implies, velocities align.
The simulations integrate by Euler at 0.01 s, whose per-step energy error is O(Δt²); the
tolerances below allow 1e-3 relative growth of H over a run, ~100× what we observe.
"""
import numpy as np
import pytest

from sdc_guidance.laws.flocking import FlockingGains, pair_acceleration, potential, unicycle_inputs
from sdc_guidance.models.team import (FormationParameters, agent_views, complete_neighbours,
                                      drift, pentagon_distances, team_distances, team_reference)
from sdc_guidance.sim.team_run import random_starts, simulate_team

GAINS = FlockingGains()


def energy(states, distances, gains=GAINS):
    """H per run and time: states (..., N, 4)."""
    r = team_distances(states)
    n = r.shape[-1]
    iu = np.triu_indices(n, 1)
    pot = potential(r[..., iu[0], iu[1]], distances[iu]).sum(-1)
    p = states[..., 3:4] * np.stack([np.cos(states[..., 2]), np.sin(states[..., 2])], -1)
    dev = p - p.mean(-2, keepdims=True)
    return gains.k_p * pot + 0.5 * np.sum(dev * dev, axis=(-1, -2))


def test_potential_minimum_at_nominal_distance():
    r = np.linspace(0.5, 20, 4001)
    assert r[np.argmin(potential(r, 5.0))] == pytest.approx(5.0, abs=0.005)
    assert potential(1e-3, 5.0) > 1e6            # barrier: infinite energy at contact


def test_fused_drift_matches_law_and_team_reference():
    rng = np.random.default_rng(0)
    team = random_starts(3, 5, rng, 2.5, heading_spread=np.pi)
    D = pentagon_distances()
    nb = complete_neighbours(5)
    views = agent_views(team, nb)
    delta = D[np.arange(5)[:, None], nb]
    f = drift(views, delta, GAINS)
    omega_r, a_r = team_reference(team, D, GAINS)
    np.testing.assert_allclose(f[..., 0], omega_r, atol=1e-12)
    np.testing.assert_allclose(f[..., 1], a_r, atol=1e-12)
    # a neighbour's modelled reference uses only its link to the agent (Fig. 6.1)
    x, y, th, v = (team[0, :, i] for i in range(4))
    p = v[:, None] * np.stack([np.cos(th), np.sin(th)], -1)
    q = np.stack([x, y], -1)
    acc = pair_acceleration(p[1], p[0], q[1] - q[0], D[0, 1], GAINS)
    w1, a1 = unicycle_inputs(acc, th[1], v[1], GAINS)
    assert f[0, 0, 4] == pytest.approx(w1, abs=1e-12)
    assert f[0, 0, 5] == pytest.approx(a1, abs=1e-12)


def test_noise_free_team_never_collides_energy_decreases_velocities_align():
    # 16 seeded teams with fully random headings and positions 2 m apart or more
    p = FormationParameters(dt=0.01)
    start = random_starts(16, 5, np.random.default_rng(1), 2.5, heading_spread=np.pi / 4)
    D = pentagon_distances()
    run = simulate_team('reference', start, D, 40.0, p, noise=False)
    H = energy(run.states, D)
    assert np.all(H <= H[:, :1] + 1e-3 * np.abs(H[:, :1]))
    # bound from H(0): one link's k_p V(r) ≤ H(0) − the other links at their minimum
    iu = np.triu_indices(5, 1)
    floor = GAINS.k_p * (1 + 2 * np.log(D[iu]))
    worst_rest = floor.sum() - floor.min()
    r = np.linspace(1e-3, 5, 50000)
    bound = np.array([r[np.argmax(GAINS.k_p * potential(r, D[iu].min()) <= h - worst_rest)]
                      for h in H[:, 0]])
    assert np.all(run.min_distance >= bound - 1e-6)
    assert np.all(run.min_distance > 0.5)
    pv = run.states[..., 3:4] * np.stack([np.cos(run.states[..., 2]),
                                          np.sin(run.states[..., 2])], -1)
    spread = np.linalg.norm(pv - pv.mean(-2, keepdims=True), axis=-1).max(-1)
    # velocity vectors align (LaSalle: asymptotically; the potential still rings slowly at 40 s)
    assert np.all(spread[:, -1] < 0.1)
    th = run.states[:, -1, :, 2]
    dth = np.angle(np.exp(1j * (th[:, :, None] - th[:, None, :])))
    assert np.abs(dth).max() < np.radians(10)               # so headings too (speeds > 0)
    assert run.states[:, -1, :, 3].min() > 0.5


def test_head_on_pair_turns_away():
    p = FormationParameters(dt=0.01)
    start = np.array([[[-10.0, 0.0, 0.0, 2.5], [10.0, 0.05, np.pi, 2.5]]])
    run = simulate_team('reference', start, np.array([[0, 5.0], [5.0, 0]]), 20.0, p,
                        noise=False)
    assert run.min_distance[0] > 0.5
