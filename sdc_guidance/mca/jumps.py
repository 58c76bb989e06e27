"""Expected value after a target-recovery jump (dissertation §4.2, Appendix A, eq. A.1).

While the target is unobserved the last-seen relative position is frozen, but the target keeps
diffusing (isotropic 2-D Brownian motion, intensity sigma).  When it is found again after tau
seconds the true relative position is the last-seen one plus a Gaussian displacement of
covariance sigma^2 tau I.  In the polar state (r, phi) that is the density (A.1)

    p(r, phi | r0, phi0, tau) = r / (2 pi sigma^2 tau)
                                * exp(-(r^2 + r0^2 - 2 r r0 cos(phi - phi0)) / (2 sigma^2 tau)),

truncated to the computational annulus r in [r_min, r_max] and renormalised.  The expectation

    E[V | r0, phi0, tau] = int_A V(r, phi) p dr dphi / int_A p dr dphi

is a ratio of two Gaussian smoothings in Cartesian coordinates (x, y) = (r cos phi, r sin phi):
of V 1_A and of 1_A.  :class:`RecoveryJump` computes it on a square Cartesian raster:

1. V is resampled from the polar grid to the raster (bilinear in (r, phi), phi periodic);
   the annulus indicator 1_A is replaced by the area fraction of each raster cell inside the
   annulus (16 x 16 sub-samples on cells that the boundary crosses), and V in a cut cell is
   taken at the centroid of its covered part;
2. both rasters are filtered with the sampled Gaussian kernel of standard deviation
   s = sigma sqrt(tau) / h pixels, with zero outside the raster (the equivalent of
   ``scipy.ndimage.gaussian_filter(mode='constant', cval=0)`` with an untruncated kernel).
   The filter is separable, G F G with the N x N matrix G_ij = exp(-(i - j)^2 / (2 s^2));
   :func:`gaussian_smooth` applies it through an exact-to-rounding non-negative low-rank
   factor G = U U^T, which makes wide kernels (large tau) cheap;
3. both results are interpolated bilinearly back to the polar grid points (the same weights
   as ``scipy.ndimage.map_coordinates(order=1)``, stored as a sparse matrix) and divided.

Every output value is therefore a convex combination of the resampled values of V with
non-negative weights: a constant field is reproduced to rounding, and the result stays within
[min V, max V].  The kernel normalisation cancels in the ratio.

Choice of raster spacing: the default is the r-grid step h_r.  The polar grid samples the
radial direction at h_r and the angular direction at arc length r h_phi >= r_min h_phi; on the
shipped grid (161 x 128 on [10, 90] m) that is 0.5 m and 0.49-4.4 m, so a 0.5 m raster
resolves V about as finely as the polar grid does (the resampling error is then dominated by
the polar grid's own bilinear interpolation error) and resolves the narrowest kernel used in
practice (sigma sqrt(0.5 s) = 3.5 m = 7 pixels).  The cost per tau is O(N^2 k) with
k ~ 3 N / s + 30 factor nodes (O(N^3) for s below ~3 pixels), N = 2 ceil(r_max / h) + 3.

Measured (2-core machine): shipped grid 161 x 128, 120 tau values in [0.5, 60] s, raster
363 x 363: construction ~0.3 s, :meth:`RecoveryJump.expectation` ~0.25 s per call.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
from scipy import sparse

from sdc_guidance.mca.grid import Grid

_SUBSAMPLES = 16        # sub-samples per raster axis in cells cut by the annulus boundary
_TINY = 1e-300          # smoothed mask below this is treated as "no mass" (falls back to V)
_NODES_PER_SIGMA = 3.0  # factor nodes per kernel standard deviation (see gaussian_smooth)
_NODE_MARGIN = 5.0      # factor nodes extend this many sigma beyond the raster


def density_a1(r, phi, r0, phi0, tau, noise):
    """Polar density (A.1) of the recovered relative position, before truncation.

    Includes the Jacobian r and the whole-plane normalisation 1 / (2 pi sigma^2 tau), so it
    integrates to one over r in [0, inf), phi over one turn.  All arguments broadcast.

    Parameters
    ----------
    r : array_like
        Distance after recovery, m (>= 0).
    phi : array_like
        Viewing angle after recovery, rad.
    r0, phi0 : array_like
        Last-seen distance (m) and viewing angle (rad), i.e. (r(t^-), phi(t^-)).
    tau : array_like
        Time since the last sighting, s (> 0).
    noise : float
        Target noise intensity sigma, m/sqrt(s) (> 0).

    Returns
    -------
    ndarray
        p(r, phi | r0, phi0, tau), 1/(m rad), broadcast shape of the inputs.
    """
    r, phi, r0, phi0, tau = (np.asarray(a, dtype=float) for a in (r, phi, r0, phi0, tau))
    variance = float(noise) ** 2 * tau
    if np.any(variance <= 0):
        raise ValueError('density_a1 needs noise > 0 and tau > 0')
    squared = r ** 2 + r0 ** 2 - 2.0 * r * r0 * np.cos(phi - phi0)
    return r * np.exp(-0.5 * squared / variance) / (2.0 * np.pi * variance)


def gaussian_smooth(raster: np.ndarray, sigma_px: float) -> np.ndarray:
    """Separable Gaussian filter of a square raster with zero outside it (unnormalised kernel).

    ``out[i, j] = sum_{a, b} g(i - a) g(j - b) raster[a, b]`` with g(k) = exp(-k^2 / (2 s^2)),
    the kernel untruncated: ``scipy.ndimage.gaussian_filter(raster, s, mode='constant')``
    times (sum_k g(k))^2, without the truncation.

    With G the N x N matrix g(i - a) this is G raster G.  For a kernel wider than about a
    pixel G is factored as U U^T with U_iz = exp(-(i - z)^2 / s^2) on nodes z spaced
    s / 3 apart and reaching 5 s beyond the raster: sum_z U_iz U_jz is the trapezoidal
    rule for int exp(-(i - z)^2 / s^2 - (j - z)^2 / s^2) dz = s sqrt(pi / 2) g(i - j), whose
    integrand is a Gaussian in z of standard deviation s / 2, so the rule is exact to
    2 exp(-2 pi^2 (1.5)^2) ~ 1e-19 relative (and the cut-off tails to exp(-50)).  The
    factor has non-negative entries, so smoothing stays a positive operator, and costs
    O(N^2 k) with k ~ 3 N / s + 30 nodes instead of O(N^3).  Narrow kernels use G directly.

    Parameters
    ----------
    raster : ndarray, shape (N, N)
    sigma_px : float
        Kernel standard deviation s in pixels (> 0).

    Returns
    -------
    ndarray, shape (N, N)
        The filtered raster.
    """
    n = raster.shape[0]
    if raster.shape != (n, n):
        raise ValueError(f'raster must be square, got {raster.shape}')
    s = max(float(sigma_px), 1e-6)        # below 1e-6 px the kernel is the identity anyway
    pixels = np.arange(n, dtype=float)
    step = s / _NODES_PER_SIGMA
    n_nodes = int(np.ceil((n - 1 + 2.0 * _NODE_MARGIN * s) / step)) + 1
    if n_nodes >= n:
        kernel = np.exp(-(pixels[:, None] - pixels[None, :]) ** 2 / (2.0 * s * s))
        return kernel @ raster @ kernel
    nodes = (n - 1) / 2.0 + step * (np.arange(n_nodes) - (n_nodes - 1) / 2.0)
    weight = np.sqrt(step / (s * np.sqrt(np.pi / 2.0)))     # makes U U^T = G, not a multiple
    factor = weight * np.exp(-(pixels[:, None] - nodes[None, :]) ** 2 / (s * s))
    core = factor.T @ raster @ factor
    return (factor @ core) @ factor.T


def _bilinear_polar_matrix(grid: Grid, r: np.ndarray, phi: np.ndarray) -> sparse.csr_matrix:
    """Sparse (len(r), grid.size) matrix of bilinear weights on the (r, phi) grid.

    r is clamped to the axis, phi wraps (the same rule as :func:`interpolation.interpolate`).
    """
    ar, ap = grid.axes
    sr = np.clip((r - ar.lower) / ar.spacing, 0.0, ar.n - 1)
    i0 = np.clip(np.floor(sr).astype(np.int64), 0, ar.n - 2)
    tr = sr - i0
    sp = np.mod((phi - ap.lower) / ap.spacing, ap.n)
    j0 = np.floor(sp).astype(np.int64)
    tp = sp - j0
    j0 = np.mod(j0, ap.n)
    j1 = np.mod(j0 + 1, ap.n)
    rows = np.repeat(np.arange(r.size), 4)
    cols = np.stack([i0 * ap.n + j0, i0 * ap.n + j1, (i0 + 1) * ap.n + j0,
                     (i0 + 1) * ap.n + j1], axis=1).ravel()
    vals = np.stack([(1 - tr) * (1 - tp), (1 - tr) * tp, tr * (1 - tp), tr * tp], axis=1).ravel()
    return sparse.csr_matrix((vals, (rows, cols)), shape=(r.size, grid.size))


def _bilinear_raster_matrix(coords: np.ndarray, x: np.ndarray, y: np.ndarray) -> sparse.csr_matrix:
    """Sparse (len(x), N * N) bilinear weights on the square raster ``coords`` x ``coords``.

    Equivalent to ``scipy.ndimage.map_coordinates(raster, [ix, iy], order=1)`` with
    fractional indices ix = (x - coords[0]) / h; the points must lie inside the raster.
    """
    n = coords.size
    h = coords[1] - coords[0]
    sx = (x - coords[0]) / h
    sy = (y - coords[0]) / h
    if sx.min() < 0 or sy.min() < 0 or sx.max() > n - 1 or sy.max() > n - 1:
        raise ValueError('points outside the Cartesian raster')
    i0 = np.clip(np.floor(sx).astype(np.int64), 0, n - 2)
    j0 = np.clip(np.floor(sy).astype(np.int64), 0, n - 2)
    tx, ty = sx - i0, sy - j0
    rows = np.repeat(np.arange(x.size), 4)
    cols = np.stack([i0 * n + j0, i0 * n + j0 + 1, (i0 + 1) * n + j0, (i0 + 1) * n + j0 + 1],
                    axis=1).ravel()
    vals = np.stack([(1 - tx) * (1 - ty), (1 - tx) * ty, tx * (1 - ty), tx * ty], axis=1).ravel()
    return sparse.csr_matrix((vals, (rows, cols)), shape=(x.size, n * n))


class RecoveryJump:
    """E[V(r, phi) | r0, phi0, tau] under the truncated, renormalised density (A.1).

    Everything that does not depend on V is computed once here: the raster, the annulus
    area fractions, the polar -> raster and raster -> polar interpolation matrices and the
    smoothed annulus mask at every polar grid point for every tau.

    Parameters
    ----------
    grid : Grid
        Two axes, (r, phi): a non-periodic r axis [r_min, r_max] with r_min >= 0, m, and a
        periodic phi axis covering one turn, rad.
    noise : float
        Target noise intensity sigma, m/sqrt(s) (>= 0; 0 makes every jump the identity).
    taus : sequence of float, shape (n_tau,)
        Times since the last sighting, s (>= 0).  tau = 0 returns V itself.
    cartesian_spacing : float, optional
        Raster step h, m.  Default: the r-grid step (see the module docstring).

    Attributes
    ----------
    taus : ndarray, shape (n_tau,)
    spacing : float
        Raster step h, m.
    coords : ndarray, shape (N,)
        Raster cell centres along x and along y, m (symmetric about 0, covering
        [-r_max, r_max] with one cell of margin).
    area_fraction : ndarray, shape (N, N)
        Fraction of each raster cell inside the annulus, indexed [ix, iy].
    smoothed_mask : ndarray, shape (n_tau, n_r, n_phi)
        Gaussian smoothing of ``area_fraction`` at the polar grid points (kernel not
        normalised; only ratios are meaningful).
    """

    def __init__(self, grid: Grid, noise: float, taus: Sequence[float],
                 cartesian_spacing: Optional[float] = None):
        if grid.ndim != 2 or grid.axes[0].periodic or not grid.axes[1].periodic:
            raise ValueError('RecoveryJump needs a 2-D (r, phi) grid: r non-periodic, phi '
                             'periodic')
        ar, ap = grid.axes
        if ar.lower < 0:
            raise ValueError(f'r axis must start at r_min >= 0, got {ar.lower}')
        if not np.isclose(ap.upper - ap.lower, 2.0 * np.pi):
            raise ValueError('phi axis must cover one full turn')
        if not (np.isfinite(noise) and noise >= 0):
            raise ValueError(f'noise must be finite and >= 0, got {noise}')
        taus = np.atleast_1d(np.asarray(taus, dtype=float))
        if taus.ndim != 1 or taus.size == 0 or not np.all(np.isfinite(taus)) or np.any(taus < 0):
            raise ValueError('taus must be a non-empty 1-D sequence of finite values >= 0')
        h = float(ar.spacing if cartesian_spacing is None else cartesian_spacing)
        if not (np.isfinite(h) and h > 0):
            raise ValueError(f'cartesian_spacing must be > 0, got {cartesian_spacing}')

        self.grid = grid
        self.noise = float(noise)
        self.taus = taus
        self.spacing = h
        r_min, r_max = ar.lower, ar.upper
        half = int(np.ceil(r_max / h)) + 1
        self.coords = h * np.arange(-half, half + 1)
        n = self.coords.size

        # --- annulus area fractions and the point at which V represents each cell ----------
        cx, cy = np.meshgrid(self.coords, self.coords, indexing='ij')
        rc = np.hypot(cx, cy)
        reach = h / np.sqrt(2.0)                     # half diagonal of a cell
        fraction = ((rc >= r_min) & (rc <= r_max)).astype(float)
        px, py = cx.copy(), cy.copy()                # representative point of each cell
        cut = (np.abs(rc - r_min) <= reach) | (np.abs(rc - r_max) <= reach)
        offsets = (np.arange(_SUBSAMPLES) + 0.5) / _SUBSAMPLES - 0.5
        sub_x = cx[cut][:, None, None] + h * offsets[None, :, None]
        sub_y = cy[cut][:, None, None] + h * offsets[None, None, :]
        sub_x, sub_y = np.broadcast_arrays(sub_x, sub_y)
        sub_r = np.hypot(sub_x, sub_y)
        inside = (sub_r >= r_min) & (sub_r <= r_max)
        count = inside.sum(axis=(1, 2))
        fraction[cut] = count / _SUBSAMPLES ** 2
        with np.errstate(invalid='ignore', divide='ignore'):
            centroid_x = np.where(inside, sub_x, 0.0).sum(axis=(1, 2)) / count
            centroid_y = np.where(inside, sub_y, 0.0).sum(axis=(1, 2)) / count
        has = count > 0
        px[cut] = np.where(has, centroid_x, px[cut])
        py[cut] = np.where(has, centroid_y, py[cut])
        self.area_fraction = fraction

        # --- polar -> raster (only cells with area inside the annulus) ----------------------
        self._support = np.flatnonzero(fraction.ravel() > 0)
        sx, sy = px.ravel()[self._support], py.ravel()[self._support]
        self._to_raster = _bilinear_polar_matrix(grid, np.hypot(sx, sy), np.arctan2(sy, sx))
        self._support_fraction = fraction.ravel()[self._support]

        # --- raster -> polar --------------------------------------------------------------
        states = grid.states()
        self._to_polar = _bilinear_raster_matrix(self.coords, states[0] * np.cos(states[1]),
                                                 states[0] * np.sin(states[1]))
        self._shape = (n, n)
        self._sigma_px = self.noise * np.sqrt(taus) / h
        self.smoothed_mask = self._smooth_to_polar(fraction)

    # -----------------------------------------------------------------------------------------
    def _smooth_to_polar(self, raster: np.ndarray) -> np.ndarray:
        """Gaussian smoothing of a (N, N) raster for every tau, at the polar grid points.

        Returns shape (n_tau, n_r, n_phi).  Entries with sigma_px == 0 are left at zero.
        """
        out = np.zeros((self.taus.size, self.grid.size))
        for k in np.flatnonzero(self._sigma_px > 0):
            smoothed = gaussian_smooth(raster, self._sigma_px[k])
            out[k] = self._to_polar @ smoothed.ravel()
        return out.reshape((self.taus.size,) + self.grid.shape)

    def cartesian(self, value: np.ndarray) -> np.ndarray:
        """V resampled to the raster, zero outside the annulus; shape (N, N), indexed [ix, iy].

        Parameters
        ----------
        value : ndarray, shape ``grid.shape`` (n_r, n_phi)
        """
        value = np.asarray(value, dtype=float)
        if value.shape != self.grid.shape:
            raise ValueError(f'value must have shape {self.grid.shape}, got {value.shape}')
        raster = np.zeros(self._shape[0] * self._shape[1])
        raster[self._support] = self._to_raster @ value.ravel()
        return raster.reshape(self._shape)

    def expectation(self, value: np.ndarray) -> np.ndarray:
        """Expected value after a recovery jump, for every tau and every pre-jump state.

        Parameters
        ----------
        value : ndarray, shape (n_r, n_phi)
            V(r, phi, tau = 0) on the polar grid.

        Returns
        -------
        ndarray, shape (n_tau, n_r, n_phi)
            ``out[k, i, j]`` = E[V(r, phi) | r0 = r_i, phi0 = phi_j, tau = taus[k]], with
            (r, phi) distributed as (A.1) truncated to the annulus.  Rows with tau = 0 (or
            noise = 0) are V itself.
        """
        value = np.asarray(value, dtype=float)
        raster = np.zeros(self._shape[0] * self._shape[1])
        if value.shape != self.grid.shape:
            raise ValueError(f'value must have shape {self.grid.shape}, got {value.shape}')
        raster[self._support] = (self._to_raster @ value.ravel()) * self._support_fraction
        numerator = self._smooth_to_polar(raster.reshape(self._shape))
        result = np.broadcast_to(value, numerator.shape).copy()
        ok = self.smoothed_mask > _TINY
        result[ok] = numerator[ok] / self.smoothed_mask[ok]
        return result


class DenseRecoveryJump:
    """The same expectation by a dense kernel over the polar grid points: the direct method.

    ``K_tau[i, j] = p(r_j, phi_j | r_i, phi_i, tau) w_j``, rows renormalised over the grid
    (the truncation to the annulus), with w_j the trapezoidal cell weight in r.  Memory and
    time are O(n_tau n^2) for n grid points -- 4e8 entries per tau on the shipped 161 x 128
    grid -- which is why :class:`RecoveryJump` exists.  Kept as the baseline that
    ``bench/observation_loss_solve.py`` times on a coarse grid, and as an independent check.

    Parameters
    ----------
    grid, noise, taus
        As for :class:`RecoveryJump` (noise > 0, every tau > 0).
    """

    def __init__(self, grid: Grid, noise: float, taus: Sequence[float]):
        taus = np.atleast_1d(np.asarray(taus, dtype=float))
        if noise <= 0 or np.any(taus <= 0):
            raise ValueError('DenseRecoveryJump needs noise > 0 and every tau > 0')
        self.grid = grid
        self.taus = taus
        r, phi = grid.states()
        weight = np.full(grid.axes[0].n, grid.axes[0].spacing)
        weight[[0, -1]] *= 0.5                      # trapezoid in r; phi is periodic
        w = np.repeat(weight, grid.axes[1].n)
        self.kernels = np.empty((taus.size, grid.size, grid.size))
        for k, tau in enumerate(taus):             # one (n, n) block per tau
            block = density_a1(r[None, :], phi[None, :], r[:, None], phi[:, None], tau,
                               noise) * w[None, :]
            self.kernels[k] = block / block.sum(axis=1, keepdims=True)

    def expectation(self, value: np.ndarray) -> np.ndarray:
        """Same contract as :meth:`RecoveryJump.expectation`; shape (n_tau, n_r, n_phi)."""
        flat = np.asarray(value, dtype=float).reshape(-1)
        return (self.kernels @ flat).reshape((self.taus.size,) + self.grid.shape)
