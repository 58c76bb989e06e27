"""The dissertation's Fig. 4.3 claims about the tracking policy, at the shipped resolution.

TrackingParameters defaults (161 x 128 cells, 21 controls, sigma = 5, v = 10, d = 50, beta = 1):

* epsilon = 0: bang-bang, u in {-u_max, +u_max} except on the switching curves;
* epsilon = 1: the control penalty smooths the transitions (intermediate controls);
* the steady states [c] at (d, +-acos(sigma^2 / (2 d v))) lie on the switching curves;
* the problem is mirror-symmetric: u(r, -phi) = -u(r, phi).

Each table is solved once per module (about 0.7 s each).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import maximum_filter, minimum_filter

from sdc_guidance.mca.solver import solve_problem
from sdc_guidance.models.tracking import TrackingParameters, steady_viewing_angle, tracking_problem


def _solve(epsilon: float):
    params = TrackingParameters(control_penalty=epsilon)
    chain, solution = solve_problem(tracking_problem(params), tolerance=1e-6, coarse_levels=2)
    return params, chain, solution


@pytest.fixture(scope='module')
def bang_bang():
    return _solve(0.0)


@pytest.fixture(scope='module')
def smooth():
    return _solve(1.0)


@pytest.fixture(scope='module', params=[0.0, 1.0], ids=['eps0', 'eps1'])
def policy(request, bang_bang, smooth):
    return bang_bang if request.param == 0.0 else smooth


def _active_controls(chain, solution) -> np.ndarray:
    return chain.controls[solution.control_index]


def _intermediate_fraction(params, chain, solution) -> float:
    u = _active_controls(chain, solution)
    return float(np.mean(np.abs(u) < 0.95 * params.max_turn_rate))


def _zero_crossings(phi: np.ndarray, u: np.ndarray) -> list[tuple[float, int]]:
    """Linearly interpolated sign changes of u along phi: (angle, +1 for - to +, -1 for + to -)."""
    crossings = []
    for k in range(phi.size - 1):
        a, b = u[k], u[k + 1]
        if (a < 0.0 <= b) or (a > 0.0 >= b):
            crossings.append((phi[k] + (phi[k + 1] - phi[k]) * a / (a - b), 1 if b > a else -1))
    return crossings


def _mirror(field: np.ndarray) -> np.ndarray:
    """field(r, -phi) on the same grid: phi_k = -pi + k h maps to index (n - k) mod n."""
    n = field.shape[1]
    return field[:, (n - np.arange(n)) % n]


def test_shipped_resolution_and_convergence(policy):
    params, chain, solution = policy
    assert chain.grid.shape == (161, 128) and chain.controls.size == 21
    assert solution.converged and solution.residual <= 1e-6
    np.testing.assert_allclose(chain.controls[[0, -1]], [-1.0, 1.0])


def test_epsilon_zero_is_bang_bang(bang_bang):
    params, chain, solution = bang_bang
    u = _active_controls(chain, solution)
    at_bound = np.isclose(np.abs(u), params.max_turn_rate, rtol=0, atol=1e-12)
    assert at_bound.mean() >= 0.97, f'only {at_bound.mean():.2%} of the cells are at +-u_max'
    assert np.any(u > 0) and np.any(u < 0)


def test_epsilon_one_has_intermediate_controls(bang_bang, smooth):
    """The penalty smooths the transitions.  Measured at this resolution: 4.7 % of the cells
    strictly inside (-0.95, 0.95) u_max for epsilon = 1 against 0.5 % for epsilon = 0 (only the
    switching-curve cells); the bound 4 % leaves a margin, the factor 5 asks for far more than
    the bang-bang law's switching cells."""
    smooth_fraction = _intermediate_fraction(*smooth)
    bang_fraction = _intermediate_fraction(*bang_bang)
    assert smooth_fraction >= 0.04, smooth_fraction
    assert smooth_fraction >= 5.0 * bang_fraction, (smooth_fraction, bang_fraction)
    # and the smooth law uses the whole control set, not only its ends
    assert np.unique(_active_controls(*smooth[1:])).size == 21


def test_steady_viewing_angle_on_switching_curve(policy):
    """At r = d the control changes sign, from -u_max to +u_max as phi grows (an attracting
    sliding line), within two phi cells of -+acos(sigma^2 / (2 d v)) = -+1.5458 rad."""
    params, chain, solution = policy
    r = chain.grid.axes[0].points
    phi_axis = chain.grid.axes[1]
    phi = phi_axis.points
    row = int(np.argmin(np.abs(r - params.nominal_distance)))
    assert abs(r[row] - params.nominal_distance) < 1e-9     # d is a grid row at 161 points
    steady = steady_viewing_angle(params)
    assert steady == pytest.approx(1.5458, abs=1e-4)
    u = solution.control[row]
    for sign in (-1.0, 1.0):
        centre = sign * steady
        window = np.abs(phi - centre) <= 0.4
        crossings = _zero_crossings(phi[window], u[window])
        assert len(crossings) == 1, f'sign changes near {centre:+.3f}: {crossings}'
        angle, direction = crossings[0]
        assert direction == 1, 'the switching line at r = d must attract phi'
        assert abs(angle - centre) <= 2.0 * phi_axis.spacing, \
            f'switching angle {angle:+.4f} rad vs {centre:+.4f} rad ' \
            f'({abs(angle - centre) / phi_axis.spacing:.2f} cells)'


def test_mirror_symmetry(policy):
    """u(r, -phi) = -u(r, phi) and V(r, -phi) = V(r, phi): the discrete problem is symmetric,
    so this must hold away from the switching curves (where ties may break either way)."""
    params, chain, solution = policy
    u = solution.control
    mirrored = _mirror(u)
    # cells away from switching curves: the control is constant on their 3 x 3 neighbourhood
    footprint = dict(size=3, mode=('nearest', 'wrap'))
    away = (maximum_filter(u, **footprint) - minimum_filter(u, **footprint)) < 1e-12
    assert away.mean() > 0.8
    holds = np.isclose(mirrored, -u, rtol=0, atol=1e-9)
    assert holds[away].mean() >= 0.95, holds[away].mean()
    assert holds.mean() >= 0.95, holds.mean()
    v = solution.value
    np.testing.assert_allclose(_mirror(v), v, rtol=1e-6)
