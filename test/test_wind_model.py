"""Wind models W1 and W2 (dissertation §5.2-5.4, appendix B): parameters, grids, the relative SDEs
against the Cartesian ones, and local consistency of their Markov chains.

The W2 relative dynamics are derived here from the Cartesian model (W2) with
gamma = theta - theta_w: the wind makes the angle phi - gamma with the line of sight, not the
phi + gamma printed in eq. 5.16 (which needs gamma = theta_w - theta, contradicting its own
dgamma).  The two agree on the plotted slices gamma = 0, pi; the tests pin the derived form.
"""
from __future__ import annotations

import numpy as np
import pytest

from sdc_guidance.mca.grid import Boundary
from sdc_guidance.mca.transitions import build_chain, local_moments
from sdc_guidance.models.geometry import wrap_to_pi_inclusive
from sdc_guidance.models.wind import (WindW1Parameters, WindW2Parameters, cartesian_state,
                                      relative_state, w1_drift, w1_problem, w2_drift,
                                      w2_problem)


# ---- parameters and grids ------------------------------------------------------------------------
def test_seed_grids():
    """Seed grids: W1 Delta r = 0.02, Delta phi = 0.025; W2 Delta r = 0.1, Delta phi = 0.08,
    Delta gamma = 0.12.  Periodic axes get the even cell count nearest 2 pi / step, so phi = 0
    (the singular arc) and gamma = 0 (tailwind), gamma = -pi (headwind) are grid points."""
    g1 = w1_problem(WindW1Parameters()).grid
    assert g1.names == ('r', 'phi') and g1.shape == (246, 252)
    r, phi = g1.axes
    assert r.spacing == pytest.approx(0.02) and phi.spacing == pytest.approx(0.02493, abs=1e-5)
    assert (r.lower, r.upper) == (0.1, 5.0)
    assert (r.lower_boundary, r.upper_boundary) == (Boundary.ABSORBING, Boundary.REFLECTIVE)
    assert phi.periodic and np.any(phi.points == 0.0)
    g2 = w2_problem(WindW2Parameters()).grid
    assert g2.names == ('r', 'phi', 'gamma') and g2.shape == (50, 78, 52)
    assert g2.spacing == pytest.approx([0.1, 0.0806, 0.1208], abs=1e-4)
    assert np.any(g2.axes[2].points == 0.0) and g2.axes[2].points[0] == -np.pi


@pytest.mark.parametrize('bad', [dict(wind_intensity=0.0), dict(speed=-1.0),
                                 dict(n_controls=4), dict(r_max=0.1)])
def test_w1_parameters_rejected(bad):
    with pytest.raises(ValueError):
        WindW1Parameters(**bad)


@pytest.mark.parametrize('bad', [dict(wind_speed=1.0), dict(wind_speed=-0.1),
                                 dict(direction_intensity=-0.1), dict(gamma_step=0.0)])
def test_w2_parameters_rejected(bad):
    with pytest.raises(ValueError):
        WindW2Parameters(**bad)


def test_parameters_go_into_metadata():
    """A node needs v, rho_min, the wind parameters and delta to refuse a mismatching table."""
    w1 = WindW1Parameters().to_dict()
    w2 = WindW2Parameters().to_dict()
    for key in ('speed', 'min_turn_radius', 'wind_intensity', 'target_radius', 'r_max'):
        assert key in w1
    for key in ('speed', 'min_turn_radius', 'wind_speed', 'direction_intensity',
                'target_radius', 'r_max'):
        assert key in w2
    assert w1['max_turn_rate'] == 1.0 and w1['model'] == 'W1' and w2['model'] == 'W2'


# ---- the relative state -------------------------------------------------------------------------
def test_relative_state_convention():
    """phi = theta - atan2(y, x) + pi in (-pi, pi]: 0 pointing at the target, > 0 with the
    target to the right; cartesian_state inverts it."""
    r, phi = relative_state(-2.0, 0.0, 0.0)          # behind the target, facing it
    assert r == 2.0 and phi == 0.0
    _, phi = relative_state(-2.0, 0.0, 0.3)          # heading left of the line of sight
    assert phi == pytest.approx(0.3)
    _, phi = relative_state(-2.0, 0.0, np.pi)        # facing away: +pi, never -pi
    assert phi == pytest.approx(np.pi)
    assert wrap_to_pi_inclusive(-np.pi) == np.pi
    rng = np.random.default_rng(0)
    r0, phi0, heading = rng.uniform(0.1, 5, 50), rng.uniform(-3, 3, 50), rng.uniform(-3, 3, 50)
    x, y = cartesian_state(r0, phi0, heading)
    r1, phi1 = relative_state(x, y, heading)
    np.testing.assert_allclose(r1, r0)
    np.testing.assert_allclose(wrap_to_pi_inclusive(phi1 - phi0), 0.0, atol=1e-12)
    _, _, gamma = relative_state(x, y, heading, heading - 0.7)
    np.testing.assert_allclose(gamma, 0.7)


# ---- relative SDEs against the Cartesian SDEs ----------------------------------------------------
def test_w2_drift_is_the_cartesian_model():
    """d/dt of (r, phi, gamma) along the Cartesian (W2) motion equals w2_drift at random states;
    the dissertation's printed phi + gamma form does not (except at gamma = 0, pi)."""
    rng = np.random.default_rng(1)
    n, h = 400, 1e-6
    x, y = rng.uniform(-3, 3, (2, n))
    theta, theta_w = rng.uniform(-np.pi, np.pi, (2, n))
    u = rng.uniform(-1, 1, n)
    v, vw = 1.0, 0.5

    def state(t):
        th = theta + u * t
        # the wind direction is frozen in this check: its noise has no drift
        return np.array(relative_state(x + (v * np.cos(theta) + vw * np.cos(theta_w)) * t,
                                       y + (v * np.sin(theta) + vw * np.sin(theta_w)) * t,
                                       th, theta_w))

    rate = (state(h) - state(-h)) / (2 * h)       # central difference, error O(h^2)
    rate[1:] = wrap_to_pi_inclusive(rate[1:] * 2 * h) / (2 * h)
    s0 = state(0.0)
    model = np.stack([w2_drift(s0[:, i:i + 1], u[i:i + 1, None], v, 1.0, vw)[:, 0, 0]
                      for i in range(n)], axis=1)
    np.testing.assert_allclose(rate, model, rtol=1e-6, atol=1e-6)
    r, phi, gamma = s0
    printed_r = -(v * np.cos(phi) + vw * np.cos(phi + gamma))
    generic = np.abs(np.sin(gamma)) > 0.3
    assert np.all(np.abs(printed_r - model[0])[generic & (np.abs(np.sin(phi)) > 0.3)] > 1e-3)


def test_w1_moments_match_the_cartesian_sde():
    """Short-time Monte Carlo of the Cartesian W1 model from one state: the mean increment of r
    carries the Ito drift sigma_W^2 / (2 r) of eq. 5.9, and the covariance of (r, phi) is
    diag(sigma_W^2, sigma_W^2 / r^2) dt (eqs. 5.9-5.10: the noise is diagonal).

    Size: 2e6 increments over dt = 4 ms with sigma_W = 0.5 at r = 0.5: the Ito drift is
    0.25 m/s, i.e. 1e-3 m per step, against a standard error of the mean of
    sigma sqrt(dt) / sqrt(n) = 2.2e-5 m.  The tolerance is 5 standard errors plus the O(dt^2)
    Ito-Taylor remainder (bounded by (v^2 / r + sigma^4 / r^3) dt^2 = 8e-5 m).
    """
    rng = np.random.default_rng(2)
    n, dt, sigma, v, r0, phi0, u = 2_000_000, 4e-3, 0.5, 1.0, 0.5, 0.7, -0.4
    x0, y0 = cartesian_state(r0, phi0, 0.0)
    # exact Cartesian step: constant-rate arc plus a Brownian increment
    turn = u * dt
    chord = v * dt * np.sinc(turn / (2 * np.pi))
    gust = sigma * np.sqrt(dt) * rng.standard_normal((2, n))
    r1, phi1 = relative_state(x0 + chord * np.cos(turn / 2) + gust[0],
                              y0 + chord * np.sin(turn / 2) + gust[1], turn)
    dr, dphi = r1 - r0, wrap_to_pi_inclusive(phi1 - phi0)
    drift = w1_drift(np.array([[r0], [phi0]]), np.array([[u]]), v, 1.0, sigma)[:, 0, 0]
    standard_error = sigma * np.sqrt(dt / n) * np.array([1.0, 1.0 / r0])
    remainder = (v ** 2 / r0 + sigma ** 4 / r0 ** 3) * dt ** 2 * np.array([1.0, 1.0 / r0])
    tolerance = 5 * standard_error + remainder
    np.testing.assert_array_less(np.abs([dr.mean(), dphi.mean()] - drift * dt), tolerance)
    # the Ito term matters: without it the mean is off by 1e-3 m, about 7 tolerances
    assert abs(dr.mean() - (drift[0] - sigma ** 2 / (2 * r0)) * dt) > 5 * tolerance[0]
    cov = np.cov(np.stack([dr, dphi]))
    expected = np.diag([sigma ** 2, sigma ** 2 / r0 ** 2]) * dt
    # sampling error of a variance ~ sqrt(2 / n) = 1e-3 relative; O(sigma^2 dt / r^2) = 4 %
    # curvature terms remain on the phi variance and the cross term at this step
    np.testing.assert_allclose(np.diag(cov), np.diag(expected), rtol=0.06)
    assert abs(cov[0, 1]) < 0.06 * np.sqrt(expected[0, 0] * expected[1, 1])


# ---- local consistency of the chains ------------------------------------------------------------
@pytest.mark.parametrize('model', ['w1', 'w2'])
def test_chain_is_locally_consistent(model):
    """E[dxi] = f dt exactly; Cov[dxi] = a dt + O(h dt): the diagonal exceeds a dt by the upwind
    term h |f| dt - f^2 dt^2 in [0, h |f| dt], and the off-diagonal is -f_i f_j dt^2."""
    if model == 'w1':
        problem = w1_problem(WindW1Parameters(r_step=0.1, phi_step=0.1, n_controls=5))
    else:
        problem = w2_problem(WindW2Parameters(r_step=0.2, phi_step=0.2, gamma_step=0.25,
                                              n_controls=5))
    chain = build_chain(problem)
    x = problem.grid.states()[:, chain.active]
    u = problem.controls[:, None]
    f = np.moveaxis(problem.drift(x, u), 0, -1)
    a = np.moveaxis(np.broadcast_to(problem.diffusion(x, u), problem.drift(x, u).shape), 0, -1)
    dt = chain.interval[..., None]
    h = problem.grid.spacing
    mean, cov = local_moments(chain)
    np.testing.assert_allclose(mean, f * dt, rtol=1e-12, atol=1e-14)
    excess = np.diagonal(cov, axis1=-2, axis2=-1) - a * dt
    assert np.all(excess >= -1e-13) and np.all(excess <= h * np.abs(f) * dt + 1e-13)
    off = cov * (1 - np.eye(x.shape[0]))
    np.testing.assert_allclose(off, -np.einsum('uai,uaj->uaij', f * dt, f * dt)
                               * (1 - np.eye(x.shape[0])), atol=1e-13)
    np.testing.assert_allclose(chain.probability.sum(axis=-1), 1.0, atol=1e-12)
    assert np.all(chain.probability >= 0)


def test_w2_chain_is_appendix_b_corrected():
    """The generic upwind chain gives appendix B's (B.6) with its Delta t^u corrected: the phi
    rate uses v sin(phi) (not v sin(phi + gamma)), the r rate an absolute value, and the wind
    angle phi - gamma (see the module docstring)."""
    p = WindW2Parameters(r_step=0.2, phi_step=0.2, gamma_step=0.25, n_controls=5)
    problem = w2_problem(p)
    chain = build_chain(problem)
    r, phi, gamma = problem.grid.states()[:, chain.active]
    dr_, dphi_, dgamma_ = problem.grid.spacing
    s2 = p.direction_intensity ** 2
    for k, u in enumerate(problem.controls):
        fr = -(np.cos(phi) + p.wind_speed * np.cos(phi - gamma))
        fphi = (np.sin(phi) + p.wind_speed * np.sin(phi - gamma)) / r + u
        rate = np.abs(fr) / dr_ + np.abs(fphi) / dphi_ + abs(u) / dgamma_ + s2 / dgamma_ ** 2
        dt = 1.0 / np.maximum(rate, 1.0 / problem.max_interval)
        gamma_up = np.full_like(r, max(u, 0) / dgamma_ + s2 / (2 * dgamma_ ** 2))
        gamma_down = np.full_like(r, max(-u, 0) / dgamma_ + s2 / (2 * dgamma_ ** 2))
        expected = np.stack([np.maximum(fr, 0) / dr_, np.maximum(-fr, 0) / dr_,
                             np.maximum(fphi, 0) / dphi_, np.maximum(-fphi, 0) / dphi_,
                             gamma_up, gamma_down], axis=1) * dt[:, None]
        np.testing.assert_allclose(chain.interval[k], dt, rtol=1e-12)
        np.testing.assert_allclose(chain.probability[k, :, :6], expected, rtol=1e-12,
                                   atol=1e-15)


def test_target_and_outer_boundary():
    """V = 0 on the target circle r = delta (absorbing); r_max reflects (copies r_max - dr)."""
    problem = w1_problem(WindW1Parameters(r_step=0.1, phi_step=0.1, n_controls=3))
    chain = build_chain(problem)
    n_phi = problem.grid.shape[1]
    np.testing.assert_array_equal(chain.absorbing, np.arange(n_phi))
    np.testing.assert_array_equal(chain.absorbing_value, 0.0)
    top = chain.value_source.reshape(problem.grid.shape)[-1]
    below = chain.value_source.reshape(problem.grid.shape)[-2]
    np.testing.assert_array_equal(top, below)
