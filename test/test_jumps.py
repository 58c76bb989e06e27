"""Tests of the recovery-jump expectation (the dissertation's Appendix A, eq. A.1) in
sdc_guidance.mca.jumps.

The reference for (a) is a dense midpoint quadrature of density_a1 over the annulus (test-only),
against which the raster implementation of RecoveryJump is compared on a coarse polar grid.
"""
from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy import ndimage

from sdc_guidance.mca.grid import Axis, Boundary, Grid
from sdc_guidance.mca.interpolation import interpolate
from sdc_guidance.mca.jumps import RecoveryJump, density_a1, gaussian_smooth

SIGMA = 5.0
R_MIN, R_MAX = 10.0, 90.0
R = Boundary.REFLECTIVE


def _grid(n_r: int = 41, n_phi: int = 32) -> Grid:
    return Grid([Axis('r', R_MIN, R_MAX, n_r, R, R, 'm'), Axis.periodic_angle('phi', n_phi)])


# Smooth test fields V(r, phi) with their second derivatives' bounds (for the tolerances).
FIELDS = {
    'constant': lambda r, p: np.full(np.broadcast(r, p).shape, 7.0),
    'r': lambda r, p: r + 0.0 * p,
    '(r-50)^2': lambda r, p: (r - 50.0) ** 2 + 0.0 * p,
    'cos(phi)': lambda r, p: np.cos(p) + 0.0 * r,
    'asymmetric': lambda r, p: (100.0 * np.exp(-((r * np.cos(p) - 30.0) ** 2
                                                 + (r * np.sin(p) + 20.0) ** 2) / (2 * 15.0 ** 2))
                                + 0.5 * r * np.sin(p + 0.3)),
}


def _fine_mesh(n_r: int = 800, n_phi: int = 720):
    """Midpoint mesh over the annulus: r (n_r, 1), phi (1, n_phi), cell area weights dr dphi."""
    dr = (R_MAX - R_MIN) / n_r
    dphi = 2 * np.pi / n_phi
    r = (R_MIN + dr * (np.arange(n_r) + 0.5))[:, None]
    phi = (-np.pi + dphi * (np.arange(n_phi) + 0.5))[None, :]
    return r, phi, dr * dphi


def _reference(values: dict, r0: float, phi0: float, tau: float, mesh) -> dict:
    """Exact truncated-renormalised expectation of each field by dense quadrature of (A.1)."""
    r, phi, w = mesh
    p = density_a1(r, phi, r0, phi0, tau, SIGMA) * w
    total = p.sum()
    return {name: float((v * p).sum() / total) for name, v in values.items()}


def _interp_bound(grid: Grid, f) -> float:
    """Bilinear interpolation error bound of f on the polar grid: (h_r^2 max|f_rr| +
    h_phi^2 max|f_phiphi|) / 8, the second derivatives estimated on a fine mesh."""
    r, phi, _ = _fine_mesh(400, 360)
    v = f(r, phi)
    dr, dp = r[1, 0] - r[0, 0], phi[0, 1] - phi[0, 0]
    frr = np.abs(np.diff(v, 2, axis=0)).max() / dr ** 2
    fpp = np.abs(np.diff(v, 2, axis=1)).max() / dp ** 2
    hr, hp = grid.spacing
    return (hr ** 2 * frr + hp ** 2 * fpp) / 8.0


@functools.lru_cache(maxsize=None)
def _cartesian_derivatives(f) -> tuple[float, float]:
    """max |grad f| and max (|f_xx| + |f_yy|) over the annulus, by finite differences."""
    d = 0.1
    x = np.arange(-R_MAX, R_MAX + d / 2, d)
    cx, cy = np.meshgrid(x, x, indexing='ij')
    rc = np.hypot(cx, cy)
    inside = (rc >= R_MIN) & (rc <= R_MAX)
    v = f(np.maximum(rc, 1e-9), np.arctan2(cy, cx))
    gx, gy = np.gradient(v, d)
    grad = np.hypot(gx, gy)[inside].max()
    ok = inside[1:-1, 1:-1] & inside[2:, 1:-1] & inside[:-2, 1:-1] & inside[1:-1, 2:] \
        & inside[1:-1, :-2]
    fxx = np.abs(v[2:, 1:-1] - 2 * v[1:-1, 1:-1] + v[:-2, 1:-1]) / d ** 2
    fyy = np.abs(v[1:-1, 2:] - 2 * v[1:-1, 1:-1] + v[1:-1, :-2]) / d ** 2
    return float(grad), float((fxx + fyy)[ok].max())


def _error_model(grid: Grid, h_c: float, f) -> tuple[float, float, float]:
    """(bilinear bound on the polar grid, bilinear bound on the raster, max |grad f|)."""
    grad, curv = _cartesian_derivatives(f)
    return _interp_bound(grid, f), h_c ** 2 * curv / 8.0, grad


# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def coarse():
    grid = _grid()
    taus = np.array([0.0, 1.0, 5.0, 20.0, 60.0])
    return grid, taus, RecoveryJump(grid, SIGMA, taus)


def _on_grid(grid: Grid, f) -> np.ndarray:
    r, phi = grid.states()
    return f(r, phi).reshape(grid.shape)


# (a) ------------------------------------------------------------------------------------------
def _tolerance(model, h_c: float, tau: float) -> float:
    """Error budget of RecoveryJump for a field with error model (b_polar, b_raster, grad).

    b_polar: bilinear resampling from the polar grid (a Gaussian average cannot increase it);
    b_raster: bilinear interpolation on the raster, h_c^2 max(|V_xx| + |V_yy|) / 8;
    edge: near the annulus edge the smoothed numerator and mask vary on the kernel scale
    s = sigma sqrt(tau), so their bilinear back-interpolation costs h_c^2 |grad V| / (8 s).
    """
    b_polar, b_raster, grad = model
    return b_polar + b_raster + h_c ** 2 * grad / (8.0 * SIGMA * np.sqrt(tau)) + 1e-12


def test_matches_dense_quadrature_of_a1(coarse):
    """At grid points (r0, phi0) on the coarse 41 x 32 grid (h_r = 2 m, h_phi = 0.196 rad,
    raster 2 m), the raster result agrees with the dense quadrature of the truncated (A.1)
    within the error budget of :func:`_tolerance` (measured errors are 2-100x below it;
    printed with -s)."""
    grid, taus, jump = coarse
    mesh = _fine_mesh()
    fields = {name: f(mesh[0], mesh[1]) for name, f in FIELDS.items()}
    results = {name: jump.expectation(_on_grid(grid, f)) for name, f in FIELDS.items()}
    models = {name: _error_model(grid, jump.spacing, f) for name, f in FIELDS.items()}
    worst = {name: 0.0 for name in FIELDS}
    r_axis, p_axis = grid.axes[0].points, grid.axes[1].points
    cases = [(0, 3), (1, 0), (10, 5), (20, 16), (30, 27), (39, 9), (40, 20)]   # incl. both edges
    for k, tau in enumerate(taus):
        if tau == 0:
            continue
        for i, j in cases:
            ref = _reference(fields, r_axis[i], p_axis[j], tau, mesh)
            for name in FIELDS:
                err = abs(results[name][k, i, j] - ref[name])
                worst[name] = max(worst[name], err)
                tol = _tolerance(models[name], jump.spacing, tau)
                assert err <= tol, (name, tau, r_axis[i], p_axis[j], err, tol)
    print('max |error| vs quadrature:', {n: f'{e:.2e}' for n, e in worst.items()})


# (b) ------------------------------------------------------------------------------------------
def test_constant_is_reproduced_exactly():
    grid = _grid(21, 16)
    taus = np.array([0.0, 1e-4, 0.3, 1.0, 7.0, 60.0, 1e3, 1e6])
    jump = RecoveryJump(grid, SIGMA, taus)
    for c in (1.0, -3.25, 1234.5):
        out = jump.expectation(np.full(grid.shape, c))
        assert out.shape == (taus.size,) + grid.shape
        np.testing.assert_allclose(out, c, rtol=1e-12, atol=0)


# (c) ------------------------------------------------------------------------------------------
def test_small_tau_returns_v(coarse):
    """tau = 0 is V exactly; for tau -> 0 only the polar -> raster -> polar round trip is left:
    two bilinear steps in the interior, plus up to one raster cell of edge smearing
    (h_c max|grad V|) within two raster cells of the annulus edge."""
    grid, _, _ = coarse
    jump = RecoveryJump(grid, SIGMA, [0.0, 1e-6, 1e-3])
    r = grid.axes[0].points
    edge = np.minimum(r - R_MIN, R_MAX - r) < 2.0 * jump.spacing
    for name, f in FIELDS.items():
        v = _on_grid(grid, f)
        out = jump.expectation(v)
        np.testing.assert_array_equal(out[0], v)
        b_polar, b_raster, grad = _error_model(grid, jump.spacing, f)
        for k in (1, 2):
            err = np.abs(out[k] - v).max(axis=1)
            assert np.all(err[~edge] <= b_polar + b_raster + 1e-9), (name, err[~edge].max())
            assert np.all(err[edge] <= b_polar + b_raster + jump.spacing * grad + 1e-9), \
                (name, err[edge].max())


def test_zero_noise_is_identity():
    grid = _grid(21, 16)
    v = _on_grid(grid, FIELDS['asymmetric'])
    out = RecoveryJump(grid, 0.0, [0.0, 5.0]).expectation(v)
    np.testing.assert_array_equal(out, np.stack([v, v]))


# (d) ------------------------------------------------------------------------------------------
def test_large_tau_flattens_to_annulus_average(coarse):
    grid, _, _ = coarse
    taus = np.array([60.0, 600.0, 1e4, 1e7])
    jump = RecoveryJump(grid, SIGMA, taus)
    r, phi, w = _fine_mesh()
    for name in ('r', '(r-50)^2', 'asymmetric'):
        f = FIELDS[name]
        weight = np.broadcast_to(r * w, (r.size, phi.size))
        area_avg = float((f(r, phi) * weight).sum() / weight.sum())
        out = jump.expectation(_on_grid(grid, f))
        dist = np.abs(out - area_avg).reshape(taus.size, -1).max(axis=1)
        assert np.all(np.diff(dist) < 0), (name, dist)
        # at sigma sqrt(tau) = 15.8 km the kernel is flat over the 180 m disc to 7e-5 (times
        # the spread of V); what is left is the raster quadrature of the resampled V
        span = float(np.ptp(f(r, phi)))
        b_polar, b_raster, _ = _error_model(grid, jump.spacing, f)
        tol = b_polar + b_raster + 1e-4 * span
        assert dist[-1] <= tol, (name, dist[-1], tol)
        assert np.ptp(out[-1]) <= 1e-3 * span, (name, np.ptp(out[-1]))


# (e) ------------------------------------------------------------------------------------------
def test_rotational_equivariance():
    """A radial V gives a result independent of phi0, and rotating V by one phi step rotates
    the result, both up to twice the error budget (the raster is not rotation invariant)."""
    grid = _grid(41, 32)
    taus = [1.0, 10.0, 60.0]
    jump = RecoveryJump(grid, SIGMA, taus)
    f = FIELDS['(r-50)^2']
    out = jump.expectation(_on_grid(grid, f))
    model = _error_model(grid, jump.spacing, f)
    for k, tau in enumerate(taus):
        spread = np.ptp(out[k], axis=1)              # over phi0 at every r0
        assert spread.max() <= 2.0 * _tolerance(model, jump.spacing, tau), (tau, spread.max())
    f = FIELDS['asymmetric']
    v = _on_grid(grid, f)
    model = _error_model(grid, jump.spacing, f)
    a = np.roll(jump.expectation(v), 1, axis=2)
    b = jump.expectation(np.roll(v, 1, axis=1))
    for k, tau in enumerate(taus):
        diff = np.abs(a[k] - b[k]).max()
        assert diff <= 2.0 * _tolerance(model, jump.spacing, tau), (tau, diff)
        assert diff > 0                              # the check is not vacuous


# (f) ------------------------------------------------------------------------------------------
@pytest.mark.parametrize('r0, phi0, tau', [(0.0, 0.0, 1.0), (10.0, 1.0, 0.5), (50.0, -2.5, 20.0),
                                           (90.0, 3.0, 60.0), (30.0, 0.2, 400.0)])
def test_density_a1_integrates_to_one_on_the_plane(r0, phi0, tau):
    s = SIGMA * np.sqrt(tau)
    r_hi = r0 + 12.0 * s
    n_r, n_phi = 4000, 512
    dr, dphi = r_hi / n_r, 2 * np.pi / n_phi
    r = (dr * (np.arange(n_r) + 0.5))[:, None]
    phi = (-np.pi + dphi * np.arange(n_phi))[None, :]
    total = density_a1(r, phi, r0, phi0, tau, SIGMA).sum() * dr * dphi
    assert total == pytest.approx(1.0, abs=1e-5)


def test_density_a1_matches_cartesian_gaussian():
    rng = np.random.default_rng(3)
    r, phi = rng.uniform(0, 100, 50), rng.uniform(-np.pi, np.pi, 50)
    r0, phi0, tau = 40.0, 0.7, 3.0
    x, y = r * np.cos(phi), r * np.sin(phi)
    x0, y0 = r0 * np.cos(phi0), r0 * np.sin(phi0)
    var = SIGMA ** 2 * tau
    cart = np.exp(-((x - x0) ** 2 + (y - y0) ** 2) / (2 * var)) / (2 * np.pi * var)
    np.testing.assert_allclose(density_a1(r, phi, r0, phi0, tau, SIGMA), r * cart, rtol=1e-12)
    with pytest.raises(ValueError):
        density_a1(r, phi, r0, phi0, 0.0, SIGMA)


# building blocks ----------------------------------------------------------------------------
@pytest.mark.parametrize('sigma_px', [0.4, 2.0, 3.4, 8.0, 30.0, 150.0])
def test_gaussian_smooth_matches_ndimage(sigma_px):
    """Both branches (dense kernel, low-rank factor) equal scipy's zero-padded Gaussian filter
    (untruncated in practice: truncate = 12 sigma) times the kernel sum squared."""
    raster = np.random.default_rng(1).normal(size=(121, 121))
    k = np.arange(-3000, 3001)
    scale = np.exp(-k ** 2 / (2 * sigma_px ** 2)).sum() ** 2
    expected = ndimage.gaussian_filter(raster, sigma_px, mode='constant', cval=0.0,
                                       truncate=12.0) * scale
    np.testing.assert_allclose(gaussian_smooth(raster, sigma_px), expected,
                               atol=1e-13 * np.abs(expected).max())


# resampling maps ----------------------------------------------------------------------------
def test_resampling_maps_match_reference_interpolators(coarse):
    grid, _, jump = coarse
    v = _on_grid(grid, FIELDS['asymmetric'])
    # polar -> raster agrees with sdc_guidance.mca.interpolation.interpolate at cell centres
    raster = jump.cartesian(v)
    cx, cy = np.meshgrid(jump.coords, jump.coords, indexing='ij')
    rc = np.hypot(cx, cy)
    full = (jump.area_fraction == 1.0)
    expected = interpolate(grid, v, np.stack([rc[full], np.arctan2(cy[full], cx[full])]))
    np.testing.assert_allclose(raster[full], expected, rtol=1e-12, atol=1e-12)
    assert np.all(raster[jump.area_fraction == 0] == 0)
    # area fractions add up to the annulus area (to the sub-sampling accuracy)
    area = jump.area_fraction.sum() * jump.spacing ** 2
    assert area == pytest.approx(np.pi * (R_MAX ** 2 - R_MIN ** 2), rel=1e-4)
    # raster -> polar agrees with scipy.ndimage.map_coordinates(order=1)
    test_raster = np.random.default_rng(0).normal(size=raster.shape)
    r, phi = grid.states()
    h = jump.spacing
    idx = np.stack([(r * np.cos(phi) - jump.coords[0]) / h, (r * np.sin(phi) - jump.coords[0]) / h])
    np.testing.assert_allclose(jump._to_polar @ test_raster.ravel(),
                               ndimage.map_coordinates(test_raster, idx, order=1), atol=1e-12)


def test_input_validation():
    grid = _grid(21, 16)
    with pytest.raises(ValueError):
        RecoveryJump(grid, SIGMA, [-1.0])
    with pytest.raises(ValueError):
        RecoveryJump(Grid([Axis.periodic_angle('phi', 16), grid.axes[0]]), SIGMA, [1.0])
    with pytest.raises(ValueError):
        RecoveryJump(grid, SIGMA, [1.0]).expectation(np.zeros((3, 3)))
