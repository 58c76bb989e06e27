"""The fast URTS against filterpy's UnscentedKalmanFilter + rts_smoother, on random problems.

Both run the same algorithm in the same floating-point arithmetic, rearranged (batched sigma
points, shared forward pass, solve instead of inv), so they differ by round-off amplified by
the conditioning of the covariances (~1e-13 observed); 1e-8 is the issue's bound.  Every
control test runs both implementations (:data:`path_integral.BACKENDS`: the compiled numba
kernels and the NumPy fallback); test_compiled_smoother.py compares the two pass by pass.
"""
import numpy as np
import pytest

from sdc_guidance.models.team import FormationParameters, agent_views, complete_neighbours
from sdc_guidance.smoothing import path_integral as pi
from sdc_guidance.smoothing import urts
from sdc_guidance.smoothing.reference import reference_smooth

# short horizons keep filterpy (pure-Python loops over sigma points) quick
SHORT = FormationParameters(horizon=3.0, cuf_horizons=(1.0, 2.0, 3.0))


def _random_problem(rng, m):
    team = np.column_stack([rng.uniform(-10, 10, m + 1), rng.uniform(-10, 10, m + 1),
                            rng.uniform(-np.pi, np.pi, m + 1), rng.uniform(0.5, 3.0, m + 1)])
    view = agent_views(team, complete_neighbours(m + 1))[0]
    delta = rng.uniform(2.0, 8.0, m)
    return view, delta


@pytest.mark.parametrize('backend', pi.BACKENDS)
@pytest.mark.parametrize('seed, m', [(0, 1), (1, 2), (2, 3)])
def test_ih_fast_matches_filterpy(seed, m, backend):
    rng = np.random.default_rng(seed)
    x0, delta = _random_problem(rng, m)
    prob = pi.FormationProblem(SHORT, delta[None])
    K = int(round(SHORT.horizon / SHORT.dt))
    Q, R = prob.noise(K, SHORT.beta)
    fp = prob.forward_pass(x0[None], Q, R, True, backend)
    xs, Ps = urts.smooth(fp, with_covariance=True)
    fx = lambda x: prob.fx(x[None, None])[0, 0]   # noqa: E731
    hx = lambda x: prob.hx(x[None, None])[0, 0]   # noqa: E731
    ref_x, ref_P = reference_smooth(fx, hx, x0, Q, R, prob.z()[0], prob.weights)
    np.testing.assert_allclose(xs[0], ref_x, rtol=0, atol=1e-8)
    np.testing.assert_allclose(Ps[0], ref_P, rtol=0, atol=1e-8)
    u = pi.ih_control(x0[None], delta[None], SHORT, backend=backend).u[0]
    np.testing.assert_allclose(u, pi.reference_ih_control(x0, delta, SHORT), rtol=0, atol=1e-8)


@pytest.mark.parametrize('backend', pi.BACKENDS)
@pytest.mark.parametrize('seed, m', [(3, 1), (4, 2)])
def test_cuf_shared_forward_pass_matches_separate_filterpy_smoothers(seed, m, backend):
    rng = np.random.default_rng(seed)
    x0, delta = _random_problem(rng, m)
    fast = pi.cuf_control(x0[None], delta[None], SHORT, backend=backend).u[0]
    ref = pi.reference_cuf_control(x0, delta, SHORT)
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-8)
    assert np.abs(fast).max() > 1e-3   # a real correction, not a trivial zero


@pytest.mark.parametrize('backend', pi.BACKENDS)
def test_batch_equals_one_by_one(backend):
    rng = np.random.default_rng(5)
    problems = [_random_problem(rng, 2) for _ in range(4)]
    x0 = np.stack([p[0] for p in problems])
    delta = np.stack([p[1] for p in problems])
    batch = pi.cuf_control(x0, delta, SHORT, backend=backend).u
    single = np.stack([pi.cuf_control(x[None], d[None], SHORT, backend=backend).u[0]
                       for x, d in problems])
    np.testing.assert_allclose(batch, single, rtol=0, atol=1e-10)


@pytest.mark.parametrize('backend', pi.BACKENDS)
def test_singular_covariances_need_no_jitter(backend):
    # P0 = 0 and noise only on θ, v: the first prior and posterior are exactly singular
    rng = np.random.default_rng(6)
    x0, delta = _random_problem(rng, 2)
    prob = pi.FormationProblem(SHORT, delta[None])
    Q, R = prob.noise(10, 0.0)
    fp = prob.forward_pass(x0[None], Q, R, True, backend)
    pos = np.r_[2, 3, 6, 7]
    assert np.abs(fp.Pf[0, 1][np.ix_(pos, pos)]).max() < 1e-25    # Δx, Δy known at t_1
    assert np.all(np.linalg.eigvalsh(fp.Pf[0, 1]) > -1e-15)
    assert np.all(np.isfinite(fp.xf)) and np.all(np.isfinite(fp.gains()))


def test_psd_sqrt_of_singular_and_definite_matrices():
    rng = np.random.default_rng(7)
    A = rng.standard_normal((6, 3))
    singular = A @ A.T                          # rank 3
    definite = singular + np.eye(6)
    for P in (singular, definite, np.zeros((6, 6))):
        U = urts.psd_sqrt(P)
        np.testing.assert_allclose(U.T @ U, P, atol=1e-12)
    np.testing.assert_allclose(urts.psd_sqrt(definite), np.linalg.cholesky(definite).T)
    stack = np.stack([singular, definite, np.zeros((6, 6))])
    for U, P in zip(urts.psd_sqrt_batch(stack), stack):
        np.testing.assert_allclose(U, urts.psd_sqrt(P), atol=1e-12)
