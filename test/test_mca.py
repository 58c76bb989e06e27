"""Unit tests of the general Markov chain approximation (dissertation §3.3.3, eq. 3.19) and its
solvers.

Covers local consistency of the upwind chain, the three boundary kinds, 1-D problems with
closed-form answers, agreement of the two dynamic-programming solvers, and interpolation.
"""
from __future__ import annotations

import numpy as np
import pytest

from sdc_guidance.mca.grid import Axis, Boundary, Grid
from sdc_guidance.mca.interpolation import inside_domain, interpolate
from sdc_guidance.mca.problem import ControlledDiffusion
from sdc_guidance.mca.solver import (ConvergenceError, policy_iteration, solve, solve_problem,
                                     value_iteration)
from sdc_guidance.mca.transitions import build_chain, local_moments
from sdc_guidance.models.geometry import wrap_to_pi
from sdc_guidance.models.tracking import TrackingParameters, tracking_problem

R, A = Boundary.REFLECTIVE, Boundary.ABSORBING


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------
def _random_smooth_problem(ndim: int, seed: int) -> ControlledDiffusion:
    """A problem with a periodic axis, smooth control-dependent drift and diagonal diffusion."""
    rng = np.random.default_rng(seed)
    axes = [Axis('x0', -1.0, 2.0, 13, R, A), Axis.periodic_angle('th', 16)]
    if ndim == 3:
        axes.append(Axis('x2', 0.0, 1.0, 9, A, R))
    grid = Grid(axes)
    a = rng.normal(size=(ndim, ndim))
    b = rng.normal(size=ndim)
    c = rng.uniform(0.2, 1.0, size=ndim)
    w = rng.normal(size=(ndim, ndim))

    def drift(x, u):
        # (ndim, n_controls, n_cells): sin/cos of a linear map of the state plus a control term
        phase = np.einsum('ij,jn->in', a, x)
        return np.stack([np.sin(phase[i])[None, :] + b[i] * u * np.cos(x[1])[None, :]
                         for i in range(ndim)])

    def diffusion(x, u):
        # state- and control-dependent, strictly positive
        lin = np.einsum('ij,jn->in', w, x)
        return np.stack([c[i] * (1.0 + 0.5 * np.sin(lin[i]))[None, :] * (1.0 + 0.1 * u ** 2)
                         for i in range(ndim)])

    return ControlledDiffusion(
        grid=grid, controls=np.linspace(-1.0, 1.0, 5), drift=drift, diffusion=diffusion,
        running_cost=lambda x, u: x[0] ** 2 + u ** 2 + 0.0 * x[1], discount=0.5,
        name=f'random_{ndim}d')


def _one_dimensional(axis: Axis, controls, drift, noise: float, cost: float,
                     discount: float, terminal=None) -> ControlledDiffusion:
    return ControlledDiffusion(
        grid=Grid([axis]), controls=np.asarray(controls, dtype=float),
        drift=lambda x, u: (drift + u + 0.0 * x[0])[None],
        diffusion=lambda x, u: np.full((1, 1, x.shape[1]), noise ** 2),
        running_cost=lambda x, u: np.full((np.shape(u)[0], x.shape[1]), cost),
        discount=discount, terminal_value=terminal, name='one_d')


def _first_exit(n: int, length: float = 2.0, noise: float = 0.5,
                drift: float = 0.0) -> ControlledDiffusion:
    """dx = b dt + s dw on [0, L], absorbing ends (V = 0), k = 1, beta = 0: E[exit time]."""
    return _one_dimensional(Axis('x', 0.0, length, n, A, A), [0.0], drift, noise, 1.0, 0.0)


def _exit_time(x, length, noise, drift):
    """Expected exit time from [0, L] of dx = b dt + s dw."""
    if drift == 0.0:
        return x * (length - x) / noise ** 2
    k = 2.0 * drift / noise ** 2
    return (length * np.expm1(-k * x) / np.expm1(-k * length) - x) / drift


# ---------------------------------------------------------------------------------------------
# (a) local consistency
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize('ndim', [2, 3])
def test_local_moments_match_drift_and_diffusion(ndim):
    problem = _random_smooth_problem(ndim, seed=10 + ndim)
    chain = build_chain(problem)
    x = problem.grid.states()[:, chain.active]
    u = problem.controls[:, None]
    f = np.moveaxis(problem.drift(x, u), 0, -1)                      # (u, a, d)
    g2 = np.moveaxis(np.broadcast_to(problem.diffusion(x, u), problem.drift(x, u).shape), 0, -1)
    h = problem.grid.spacing
    dt = chain.interval[..., None]
    assert np.abs(f).max() > 0.5  # the drift is not trivially zero

    mean, cov = local_moments(chain)
    np.testing.assert_allclose(mean, f * dt, rtol=1e-12, atol=1e-14)

    diag = np.diagonal(cov, axis1=-2, axis2=-1)
    excess = diag - g2 * dt                    # = h |f| dt - f^2 dt^2, in [0, h |f| dt]
    assert np.all(excess >= -1e-13)
    assert np.all(excess <= h * np.abs(f) * dt + 1e-13)
    assert np.max(excess) > 0                  # the bound is exercised, not vacuous

    # off-diagonals: the moves are along axes, so only -E[dx_i] E[dx_j] = -f_i f_j dt^2 remains
    off = cov - np.einsum('uadd->uad', cov)[..., None] * np.eye(ndim)
    expected_off = -np.einsum('uai,uaj->uaij', f * dt, f * dt) * (1 - np.eye(ndim))
    np.testing.assert_allclose(off, expected_off, rtol=1e-10, atol=1e-14)
    bound = np.minimum(h[:, None] * np.abs(f)[..., None, :], h[None, :] * np.abs(f)[..., :, None])
    assert np.all(np.abs(off) <= bound * dt[..., None] + 1e-13)   # O(h dt)


@pytest.mark.parametrize('ndim', [2, 3])
def test_probabilities_are_a_distribution(ndim):
    chain = build_chain(_random_smooth_problem(ndim, seed=20 + ndim))
    p = chain.probability
    assert p.shape == (chain.controls.size, chain.n_active, 2 * ndim + 1)
    assert np.all(p >= 0.0) and np.all(p <= 1.0)
    np.testing.assert_allclose(p.sum(axis=-1), 1.0, atol=1e-13)
    assert np.all(chain.interval > 0)
    np.testing.assert_allclose(chain.discount_factor, np.exp(-0.5 * chain.interval))
    # targets index the extended vector [active, absorbing]
    assert chain.targets.min() >= 0
    assert chain.targets.max() < chain.n_active + chain.absorbing.size


def test_self_transition_when_chain_would_stand_still():
    """Zero drift and noise: the chain stays put for max_interval; with tiny drift and noise
    the interval is capped and the moments stay consistent."""
    grid = Grid([Axis('x', 0.0, 1.0, 11), Axis.periodic_angle('th', 8)])
    scale = np.array([0.0, 1e-3])  # control 0: frozen; control 1: very slow

    problem = ControlledDiffusion(
        grid=grid, controls=[0.0, 1.0],
        drift=lambda x, u: np.stack([scale[u.astype(int)] * np.ones_like(x[0]),
                                     -scale[u.astype(int)] * np.ones_like(x[0])]),
        diffusion=lambda x, u: np.stack([scale[u.astype(int)] ** 2 * np.ones_like(x[0])] * 2),
        running_cost=lambda x, u: np.ones((2, x.shape[1])), discount=1.0, max_interval=0.25)
    chain = build_chain(problem)
    np.testing.assert_allclose(chain.interval, 0.25)
    stay = chain.probability[..., -1]
    np.testing.assert_array_equal(stay[0], 1.0)
    assert np.all((stay[1] > 0.9) & (stay[1] < 1.0))
    np.testing.assert_allclose(chain.probability.sum(axis=-1), 1.0, atol=1e-14)
    mean, cov = local_moments(chain)
    np.testing.assert_array_equal(mean[0], 0.0)
    np.testing.assert_array_equal(cov[0], 0.0)
    np.testing.assert_allclose(mean[1], np.broadcast_to([1e-3 * 0.25, -1e-3 * 0.25],
                                                        mean[1].shape), rtol=1e-10)
    h = grid.spacing
    np.testing.assert_allclose(
        np.diagonal(cov[1], axis1=-2, axis2=-1),
        np.broadcast_to((1e-6 + h * 1e-3) * 0.25 - (1e-3 * 0.25) ** 2, mean[1].shape), rtol=1e-9)
    # constant cost 1, discount 1, dt = 0.25 for both controls: V = dt / (1 - exp(-dt))
    sol = solve(chain, 'policy_iteration', tolerance=1e-10)
    np.testing.assert_allclose(sol.value, 0.25 / -np.expm1(-0.25), rtol=1e-10)


# ---------------------------------------------------------------------------------------------
# (b) boundaries
# ---------------------------------------------------------------------------------------------
def _boundary_problem(x_axis: Axis, y_axis: Axis, terminal=None, absorbing=None):
    return ControlledDiffusion(
        grid=Grid([x_axis, y_axis]), controls=np.linspace(-1.0, 1.0, 3),
        drift=lambda x, u: np.stack(np.broadcast_arrays(np.sin(3 * x[1]) + 0.0 * u,
                                                        u + 0.5 * np.cos(x[0]))),
        diffusion=lambda x, u: np.stack([0.3 + 0.1 * x[0] ** 2, 0.2 + 0.0 * x[1]])[:, None],
        running_cost=lambda x, u: (x[0] - 0.3) ** 2 + np.cos(x[1]) + 0.1 * u ** 2,
        discount=1.0, terminal_value=terminal, absorbing=absorbing)


def test_reflective_boundary_copies_inward_neighbour():
    problem = _boundary_problem(Axis('x', -1.0, 1.0, 11, R, R), Axis('y', 0.0, 2.0, 9, R, R))
    chain, sol = solve_problem(problem, coarse_levels=0, tolerance=1e-10)
    v = sol.value
    assert np.ptp(v) > 0.1  # a non-trivial solution
    np.testing.assert_array_equal(v[0, 1:-1], v[1, 1:-1])
    np.testing.assert_array_equal(v[-1, 1:-1], v[-2, 1:-1])
    np.testing.assert_array_equal(v[1:-1, 0], v[1:-1, 1])
    np.testing.assert_array_equal(v[1:-1, -1], v[1:-1, -2])
    # a corner reflects along both axes: the diagonal inward neighbour
    assert v[0, 0] == v[1, 1] and v[-1, -1] == v[-2, -2] and v[0, -1] == v[1, -2]
    # controls spread the same way
    np.testing.assert_array_equal(sol.control[0, 1:-1], sol.control[1, 1:-1])
    assert chain.n_active == 9 * 7


def test_absorbing_boundary_holds_terminal_value():
    terminal = lambda x: 5.0 + x[0] + np.sin(x[1])  # noqa: E731
    extra = lambda x: (np.abs(x[0]) < 1e-9) & (np.abs(x[1] - 1.0) < 1e-9)  # noqa: E731
    problem = _boundary_problem(Axis('x', -1.0, 1.0, 11, A, R), Axis('y', 0.0, 2.0, 9, R, A),
                                terminal=terminal, absorbing=extra)
    chain, sol = solve_problem(problem, coarse_levels=0, tolerance=1e-10)
    grid = problem.grid
    states = grid.states()
    mask = np.zeros(grid.size, dtype=bool)
    mask[chain.absorbing] = True
    mask = mask.reshape(grid.shape)
    assert mask[0].all() and mask[:, -1].all() and mask[5, 4]  # x = 0, y = 1 is absorbing
    assert not mask[-1, 1:-1].any()
    np.testing.assert_allclose(sol.value[mask], terminal(states)[mask.ravel()], rtol=0, atol=0)
    assert np.all(np.isnan(sol.control[mask]))
    assert np.all(np.isfinite(sol.control[~mask]))
    # the reflective side still copies its neighbour, and the corner (reflective x absorbing)
    # counts as absorbing
    np.testing.assert_array_equal(sol.value[-1, :-1], sol.value[-2, :-1])
    assert sol.value[-1, -1] == terminal(np.array([[1.0], [2.0]]))[0]


def test_periodic_axis_wraps_neighbours():
    grid = Grid([Axis('x', 0.0, 1.0, 5), Axis.periodic_angle('th', 6)])
    nb = grid.neighbours().reshape(5, 6, 4)
    idx = np.arange(grid.size).reshape(grid.shape)
    np.testing.assert_array_equal(nb[:, 5, 2], idx[:, 0])   # +h from the last angle is the first
    np.testing.assert_array_equal(nb[:, 0, 3], idx[:, 5])   # -h from the first is the last
    np.testing.assert_array_equal(nb[:, 2, 2], idx[:, 3])
    np.testing.assert_array_equal(nb[4, :, 0], idx[4, :])   # non-periodic axis clips
    np.testing.assert_allclose(grid.axes[1].spacing, 2 * np.pi / 6)
    assert grid.axes[1].points[-1] < np.pi


def test_periodic_solution_is_shift_equivariant():
    """Rotating the cost by one cell rotates the value by one cell: only true if the chain
    wraps correctly at the seam."""
    n = 24
    h = 2 * np.pi / n

    def problem(shift):
        return ControlledDiffusion(
            grid=Grid([Axis.periodic_angle('th', n)]), controls=np.linspace(-1.0, 1.0, 5),
            drift=lambda x, u: (0.7 + u + 0.0 * x[0])[None],
            diffusion=lambda x, u: np.full((1, 1, x.shape[1]), 0.3),
            running_cost=lambda x, u: np.cos(x[0] - shift) + 0.5 * np.sin(2 * (x[0] - shift))
            + 0.2 * u ** 2, discount=1.0)

    _, base = solve_problem(problem(0.0), coarse_levels=0, tolerance=1e-11)
    _, shifted = solve_problem(problem(h), coarse_levels=0, tolerance=1e-11)
    assert np.ptp(base.value) > 0.1
    np.testing.assert_allclose(shifted.value, np.roll(base.value, 1), atol=1e-8)
    np.testing.assert_array_equal(shifted.control, np.roll(base.control, 1))


# ---------------------------------------------------------------------------------------------
# (c) closed-form 1-D answers
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize('solver', [value_iteration, policy_iteration])
@pytest.mark.parametrize('axis', [Axis.periodic_angle('th', 32), Axis('x', 0.0, 3.0, 31, R, R)],
                         ids=['periodic', 'reflective'])
def test_constant_cost_discounted_value(axis, solver):
    """dx = u dt + s dw, k = c, discount beta: V = c / beta in the limit.  On the chain the exact
    answer is V = c dt / (1 - exp(-beta dt)) with dt the smallest interval (largest |u|), the same
    in every cell, and it is within c dt / 2 of c / beta."""
    c, beta, s = 3.0, 0.5, 0.4
    problem = ControlledDiffusion(
        grid=Grid([axis]), controls=[-1.0, 0.0, 1.0],
        drift=lambda x, u: (u + 0.0 * x[0])[None],
        diffusion=lambda x, u: np.full((1, 1, x.shape[1]), s ** 2),
        running_cost=lambda x, u: np.full((3, x.shape[1]), c), discount=beta)
    chain = build_chain(problem)
    sol = solver(chain, tolerance=1e-11)
    assert sol.converged
    dt = chain.interval.min()
    discrete = c * dt / -np.expm1(-beta * dt)
    np.testing.assert_allclose(sol.value, discrete, rtol=1e-9)
    assert 0.0 < discrete - c / beta <= c * dt / 2 * 1.01   # O(h) with dt = O(h)


@pytest.mark.parametrize('solver', [value_iteration, policy_iteration])
def test_first_exit_pure_diffusion_is_exact(solver):
    """dx = s dw on [0, L]: E[exit time] = x (L - x) / s^2; the symmetric chain solves the
    discrete Poisson equation, which a quadratic satisfies exactly at the nodes."""
    length, s = 2.0, 0.5
    problem = _first_exit(21, length, s)
    chain = build_chain(problem)
    sol = solver(chain, tolerance=1e-11)
    x = problem.grid.axes[0].points
    exact = _exit_time(x, length, s, 0.0)
    assert sol.value.max() > 3.9
    np.testing.assert_allclose(sol.value, exact, atol=1e-7)
    assert sol.value[0] == 0.0 and sol.value[-1] == 0.0


def test_first_exit_with_drift_converges_first_order():
    """With drift the upwind chain is only O(h) accurate: the error must shrink about like h."""
    length, s, b = 2.0, 0.5, 0.4
    errors = []
    for n in (11, 21, 41, 81):
        problem = _first_exit(n, length, s, drift=b)
        _, sol = solve_problem(problem, coarse_levels=0, tolerance=1e-11)
        x = problem.grid.axes[0].points
        errors.append(np.max(np.abs(sol.value - _exit_time(x, length, s, b))))
    errors = np.array(errors)
    assert errors[-1] < 0.03 * _exit_time(problem.grid.axes[0].points, length, s, b).max()
    assert np.all(errors[1:] < errors[:-1])
    ratios = errors[:-1] / errors[1:]
    assert np.all(ratios > 1.6), ratios  # first order: halving h about halves the error


# ---------------------------------------------------------------------------------------------
# (d) solvers agree
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def coarse_tracking_chain():
    return build_chain(tracking_problem(TrackingParameters(n_r=41, n_phi=32)))


def test_value_and_policy_iteration_agree_on_tracking(coarse_tracking_chain):
    chain = coarse_tracking_chain
    vi = value_iteration(chain, tolerance=1e-9)
    pi = policy_iteration(chain, tolerance=1e-9)
    assert vi.converged and pi.converged
    assert pi.iterations < 30 < vi.iterations
    np.testing.assert_allclose(vi.value, pi.value, rtol=0, atol=1e-5)
    # the controls may differ only where two controls are (nearly) tied: policy iteration's
    # choice is greedy, to within 1e-9 of the value scale, for value iteration's value too
    q = chain.q_values(chain.extend(vi.value.ravel()[chain.active]))
    rows = np.arange(chain.n_active)
    assert np.max(q[pi.control_index, rows] - q.min(axis=0)) < 1e-9 * np.abs(vi.value).max()
    assert np.mean(vi.control == pi.control) > 0.9


def test_value_and_policy_iteration_agree_on_first_exit():
    chain = build_chain(_first_exit(31, drift=0.3))
    vi = value_iteration(chain, tolerance=1e-11)
    pi = policy_iteration(chain, tolerance=1e-11)
    np.testing.assert_allclose(vi.value, pi.value, rtol=0, atol=1e-5)


def test_coarse_to_fine_matches_single_level():
    problem = tracking_problem(TrackingParameters(n_r=41, n_phi=32))
    _, single = solve_problem(problem, coarse_levels=0, tolerance=1e-9)
    _, multi = solve_problem(problem, coarse_levels=2, tolerance=1e-9, min_cells=50)
    assert 'x3' in multi.method          # the coarse levels really ran
    assert single.method == 'policy_iteration'
    np.testing.assert_allclose(multi.value, single.value, rtol=0, atol=1e-6)
    assert multi.residual <= 1e-9


def test_solve_raises_when_iterations_run_out(coarse_tracking_chain):
    with pytest.raises(ConvergenceError, match='value_iteration stopped after 5 iterations'):
        solve(coarse_tracking_chain, 'value_iteration', tolerance=1e-6, max_iterations=5,
              require_convergence=True)
    sol = solve(coarse_tracking_chain, 'value_iteration', tolerance=1e-6, max_iterations=5,
                require_convergence=False)
    assert not sol.converged and sol.iterations == 5 and sol.residual > 1e-6
    # policy iteration stops when no control improves; an unreachable tolerance must raise
    with pytest.raises(ConvergenceError, match='tracking: policy_iteration stopped'):
        solve_problem(tracking_problem(TrackingParameters(n_r=41, n_phi=32)),
                      coarse_levels=0, tolerance=1e-300)
    with pytest.raises(ValueError, match='unknown solver'):
        solve(coarse_tracking_chain, 'gauss_seidel')


# ---------------------------------------------------------------------------------------------
# (e) interpolation
# ---------------------------------------------------------------------------------------------
@pytest.fixture
def mixed_grid():
    return Grid([Axis('x', -2.0, 3.0, 11), Axis('y', 0.0, 1.0, 6, A, R),
                 Axis.periodic_angle('th', 12)])


def test_linear_reproduces_affine_in_non_periodic_axes():
    grid = Grid([Axis('x', -2.0, 3.0, 11), Axis('y', 0.0, 1.0, 6, A, R)])
    x, y = np.meshgrid(*[a.points for a in grid.axes], indexing='ij')
    field = 1.5 - 2.0 * x + 0.7 * y
    rng = np.random.default_rng(3)
    q = np.stack([rng.uniform(-2, 3, 500), rng.uniform(0, 1, 500)])
    q[:, :2] = [[3.0, -2.0], [1.0, 0.0]]  # the upper corner and a lower corner exactly
    np.testing.assert_allclose(interpolate(grid, field, q), 1.5 - 2.0 * q[0] + 0.7 * q[1],
                               atol=1e-12)
    # any trailing query shape
    assert interpolate(grid, field, q.reshape(2, 20, 25)).shape == (20, 25)


def test_linear_wraps_periodic_axis(mixed_grid):
    rng = np.random.default_rng(4)
    field = rng.normal(size=mixed_grid.shape)
    th = mixed_grid.axes[2]
    q = np.array([[0.5] * 3, [0.4] * 3, [th.lower, th.lower + 2 * np.pi, th.lower - 4 * np.pi]])
    v = interpolate(mixed_grid, field, q)
    np.testing.assert_allclose(v[1], v[0], atol=1e-12)
    np.testing.assert_allclose(v[2], v[0], atol=1e-12)
    # between the last point and the seam: blend of the last and the first angle
    grid2 = Grid([Axis.periodic_angle('th', 12)])
    f2 = rng.normal(size=12)
    mid = grid2.axes[0].points[-1] + 0.25 * grid2.axes[0].spacing
    np.testing.assert_allclose(interpolate(grid2, f2, np.array([[mid]]))[0],
                               0.75 * f2[-1] + 0.25 * f2[0], atol=1e-12)


def test_nearest_picks_nearest_cell(mixed_grid):
    rng = np.random.default_rng(5)
    field = rng.normal(size=mixed_grid.shape)
    q = np.stack([rng.uniform(-2, 3, 300), rng.uniform(0, 1, 300),
                  rng.uniform(-3 * np.pi, 3 * np.pi, 300)])
    got = interpolate(mixed_grid, field, q, method='nearest')
    index = []
    for axis, x in zip(mixed_grid.axes, q):
        d = x[:, None] - axis.points[None, :]
        if axis.periodic:
            d = wrap_to_pi(d)
        index.append(np.argmin(np.abs(d), axis=1))
    np.testing.assert_array_equal(got, field[tuple(index)])


@pytest.mark.parametrize('method', ['linear', 'nearest'])
def test_states_outside_clamp_to_the_boundary(mixed_grid, method):
    rng = np.random.default_rng(6)
    field = rng.normal(size=mixed_grid.shape)
    th = mixed_grid.axes[2].points[3]
    q = np.array([[-10.0, 50.0, 0.5], [0.4, 0.4, -7.0], [th, th, th]])
    clamped = np.array([[-2.0, 3.0, 0.5], [0.4, 0.4, 0.0], [th, th, th]])
    np.testing.assert_allclose(interpolate(mixed_grid, field, q, method),
                               interpolate(mixed_grid, field, clamped, method), atol=1e-12)


def test_inside_domain(mixed_grid):
    q = np.array([[-2.0, 3.0, 3.0 + 1e-9, -2.1, 0.0, 0.0],
                  [0.0, 1.0, 0.5, 0.5, -0.01, 0.5],
                  [100.0, -100.0, 0.0, 0.0, 0.0, 9.0]])
    np.testing.assert_array_equal(inside_domain(mixed_grid, q),
                                  [True, True, False, False, False, True])


def test_interpolation_rejects_bad_arguments(mixed_grid):
    field = np.zeros(mixed_grid.shape)
    with pytest.raises(ValueError, match='interpolation must be one of'):
        interpolate(mixed_grid, field, np.zeros((3, 1)), method='cubic')
    with pytest.raises(ValueError, match='3 rows'):
        interpolate(mixed_grid, field, np.zeros((2, 1)))
