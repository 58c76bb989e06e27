"""MPC baseline for the formation cost (dissertation §6.5, Fig. 6.8): CasADi + IPOPT vs the
smoother.

    pip install -r requirements-bench.txt      # casadi (bench only: an ~90 MB wheel)
    python bench/formation_mpc.py [--duration 10] [--seed 1]

Each agent, every Δt_MPC = 0.5 s, minimises the discounted finite-horizon cost (6.43) over
T = 10 s of its own noise-free view (6.12 with Γ = 0, Euler at 0.5 s): 20 steps × (2 + 2M) = 200
decision variables for M = 4, as in the seed, and applies u_0 for 0.5 s.  The IH smoother
agent solves every 0.1 s.  Same noise-free team, same start; printed: realised cost (6.17)
summed over agents, final largest distance error, and median time per solve of each.
"""
from __future__ import annotations

import argparse
import json
import os
import time

import casadi as ca
import numpy as np

from sdc_guidance.models.team import (FormationParameters, agent_views, complete_neighbours,
                                      pentagon_distances, state_cost, team_reference,
                                      formation_error)
from sdc_guidance.sim.team_run import label_around_centroid, random_starts
from sdc_guidance.smoothing.path_integral import ih_control


def casadi_drift(x, delta, g):
    """models.team.drift in CasADi arithmetic (same equations)."""
    m = len(delta)
    th, v = x[0], x[1]
    c, s = ca.cos(th), ca.sin(th)
    out = [None] * (2 + 4 * m)
    axs = ays = 0
    for j in range(m):
        dx, dy, thm, vm = x[2 + 4 * j], x[3 + 4 * j], x[4 + 4 * j], x[5 + 4 * j]
        cm, sm = ca.cos(thm), ca.sin(thm)
        dpx, dpy = v * c - vm * cm, v * s - vm * sm
        r2 = dx * dx + dy * dy
        gg = g.k_p * (2.0 / r2 - 2.0 * delta[j] ** 2 / (r2 * r2))
        ax, ay = -g.k_v * dpx - gg * dx, -g.k_v * dpy - gg * dy
        axs, ays = axs + ax, ays + ay
        out[2 + 4 * j], out[3 + 4 * j] = dpx, dpy
        out[4 + 4 * j] = (ax * sm - ay * cm) * vm / (vm * vm + g.v0 ** 2)
        out[5 + 4 * j] = -(ax * cm + ay * sm)
    out[0] = (ays * c - axs * s) * v / (v * v + g.v0 ** 2)
    out[1] = axs * c + ays * s
    return ca.vertcat(*out)


class MpcAgent:
    """One agent's MPC over its view, built once per neighbour count and reused (warm start)."""

    def __init__(self, delta, p: FormationParameters, dt=0.5, horizon=10.0):
        m = len(delta)
        n, nu = 2 + 4 * m, 2 + 2 * m
        self.N = N = int(round(horizon / dt))
        opti = ca.Opti()
        X = opti.variable(n, N + 1)
        U = opti.variable(nu, N)
        x0 = opti.parameter(n)
        ctrl = [0, 1] + [k for j in range(m) for k in (4 + 4 * j, 5 + 4 * j)]
        w = p.control_weights(m)
        cost = 0
        opti.subject_to(X[:, 0] == x0)
        for k in range(N):
            f = casadi_drift(X[:, k], delta, p.gains)
            Bu = ca.vertcat(*[U[ctrl.index(i), k] if i in ctrl else 0 for i in range(n)])
            opti.subject_to(X[:, k + 1] == X[:, k] + dt * (f + Bu))
            xk = X[:, k + 1]
            r = [ca.sqrt(xk[2 + 4 * j] ** 2 + xk[3 + 4 * j] ** 2) for j in range(m)]
            e = [r[j] - delta[j] for j in range(m)] + \
                [xk[0] - xk[4 + 4 * j] for j in range(m)] + \
                [xk[1] - xk[5 + 4 * j] for j in range(m)]
            kx = p.q * ca.sumsqr(ca.vertcat(*e))
            cost += np.exp(-p.beta * k * dt) * 0.5 * dt * (kx + ca.dot(w, U[:, k] ** 2))
        opti.minimize(cost)
        opti.solver('ipopt', {'print_time': False}, {'print_level': 0, 'max_iter': 500,
                                                      'sb': 'yes'})
        self.opti, self.X, self.U, self.x0, self.n = opti, X, U, x0, n

    def solve(self, x):
        self.opti.set_value(self.x0, x)
        self.opti.set_initial(self.X, np.repeat(x[:, None], self.N + 1, 1))
        sol = self.opti.solve()
        return np.array(sol.value(self.U))[:2, 0]


def closed_loop(controller, start, D, p, duration, every):
    team = start.copy()
    nb = complete_neighbours(5)
    delta = D[np.arange(5)[:, None], nb]
    w = p.control_weights(0)
    cost, times, u = 0.0, [], np.zeros((5, 2))
    steps = int(round(duration / p.dt))
    for k in range(steps):
        views = agent_views(team, nb)
        if k % every == 0:
            t0 = time.perf_counter()
            u = controller(views, delta)
            times.append((time.perf_counter() - t0) / 5)
        cost += np.exp(-p.beta * k * p.dt) * 0.5 * p.dt * (
            state_cost(views, delta, p.q).sum() + np.sum(w * u * u))
        om, a = team_reference(team, D, p.gains)
        x, y, th, v = (team[:, i].copy() for i in range(4))
        team[:, 0] += p.dt * v * np.cos(th)
        team[:, 1] += p.dt * v * np.sin(th)
        team[:, 2] += p.dt * (om + u[:, 0])
        team[:, 3] += p.dt * (a + u[:, 1])
    return cost, float(formation_error(team, D)), float(np.median(times))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--out', default=os.path.join(os.path.dirname(__file__), 'results'))
    a = ap.parse_args()
    p = FormationParameters()
    D = pentagon_distances()
    start = label_around_centroid(random_starts(1, 5, np.random.default_rng(a.seed), 1.0))[0]
    nb = complete_neighbours(5)
    agents = [MpcAgent(D[i, nb[i]], p) for i in range(5)]

    def mpc(views, delta):
        return np.stack([ag.solve(v) for ag, v in zip(agents, views)])

    def smoother(views, delta):
        return ih_control(views, delta, p).u[:, :2]

    def reference(views, delta):
        return np.zeros((5, 2))
    res = {}
    for name, ctl, every in (('reference', reference, 1), ('ih_smoother', smoother, 1),
                             ('mpc_ipopt_dt0.5', mpc, 5)):
        cost, err, tps = closed_loop(ctl, start, D, p, a.duration, every)
        res[name] = {'cost_6_17': cost, 'final_error_m': err, 'time_per_agent_solve_s': tps}
        print(f'{name}: cost {cost:.0f}, final max |r - δ| {err:.2f} m, '
              f'{1e3 * tps:.1f} ms per agent solve')
    res['mpc_over_smoother_time'] = res['mpc_ipopt_dt0.5']['time_per_agent_solve_s'] / \
        res['ih_smoother']['time_per_agent_solve_s']
    print(f"MPC takes {res['mpc_over_smoother_time']:.1f}x the smoother's time per solve")
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, 'formation_mpc.json'), 'w') as f:
        json.dump(res, f, indent=2)


if __name__ == '__main__':
    main()
