"""Compiled (numba) URTS of the formation problem: one kernel per pass, loops over the batch.

The same algorithm, step for step, as :mod:`sdc_guidance.smoothing.urts` with the model of
:mod:`sdc_guidance.models.team` (drift (6.12) + Euler step, measurement (6.15)): for the
tiny arrays of one agent (2n + 1 = 37 sigma points × n = 18 states at M = 4) NumPy's per-call
overhead, not arithmetic, is the cost of the NumPy path, so here every step of every problem
of a batch runs in one compiled loop.

* :func:`drift_into` / :func:`measurement_into` are the model on one state; the tests pin
  them to :func:`sdc_guidance.models.team.drift` / ``measurement`` (≤ 1e-12), so the model has
  one definition.
* The forward pass, the RTS gains and the backward passes (IH: one interval; CUF: all
  horizons from one forward pass) are the NumPy path's, including its square root of
  positive semi-definite covariances: Cholesky where the matrix is numerically definite (the
  same pivot test, :data:`urts.DEFINITE_TOL`), the symmetric eigen-square-root otherwise — the
  initial state is exact, so the first covariances are singular.  Rearranged only to save
  work: covariances are computed as symmetric matrices, and cross-covariances with the sigma
  points use σ − x = ±U_r (the square root's rows) directly, so the two paths differ by
  round-off (~1e-13; the tests bound it by 1e-10, 1e-9 for six agents).

Compilation happens on first use (~17 s for every kernel on a 2-core machine) and is cached
on disk (``cache=True``):
next to this file in ``__pycache__`` when that is writable, else numba's user-wide cache
(``$NUMBA_CACHE_DIR`` if set, else ``~/.cache/numba``); when no cache location is writable at
all the kernels still compile, once per process.  :func:`warm_up` compiles (or loads) every
kernel for the argument types the controls use.

Importing this module needs numba; :mod:`sdc_guidance.smoothing.path_integral` falls back
to the NumPy path without it.
"""
from __future__ import annotations

import contextlib
import math
import os
import time

# without numba this import fails, and smoothing.path_integral takes the NumPy path
import numba  # noqa: F401
import numpy as np

from sdc_guidance.jit import CachedJit
from sdc_guidance.smoothing.urts import DEFINITE_TOL, ForwardPass, SigmaWeights

#: ``numba.njit`` for the smoother's kernels (:class:`sdc_guidance.jit.CachedJit`).
_jit = CachedJit('the compiled smoother')


def disk_cached() -> bool:
    """Whether the kernels are cached on disk (False if no cache location is writable)."""
    return _jit.cached


# ---------------------------------------------------------------------------------- the model
@_jit
def drift_into(x, delta, k_p, k_v, v0, fixed_speed, out):
    """f(x) of one state (n,) into ``out`` (n,): :func:`sdc_guidance.models.team.drift`."""
    theta = x[0]
    v = x[1]
    c = math.cos(theta)
    s = math.sin(theta)
    v02 = v0 ** 2
    axs = 0.0
    ays = 0.0
    for j in range(delta.shape[0]):
        i = 2 + 4 * j
        dx = x[i]
        dy = x[i + 1]
        vm = x[i + 3]
        cm = math.cos(x[i + 2])
        sm = math.sin(x[i + 2])
        dpx = v * c - vm * cm
        dpy = v * s - vm * sm
        r2 = dx * dx + dy * dy
        g = k_p * (2.0 / r2 - 2.0 * (delta[j] * delta[j]) / (r2 * r2))
        ax = -k_v * dpx - g * dx
        ay = -k_v * dpy - g * dy
        axs += ax
        ays += ay
        out[i] = dpx
        out[i + 1] = dpy
        out[i + 2] = (ax * sm - ay * cm) * vm / (vm * vm + v02)
        out[i + 3] = 0.0 if fixed_speed else -(ax * cm + ay * sm)
    out[0] = (ays * c - axs * s) * v / (v * v + v02)
    out[1] = 0.0 if fixed_speed else axs * c + ays * s


@_jit
def measurement_into(x, out):
    """h(x) of one state (n,) into ``out`` (3M,): :func:`sdc_guidance.models.team.measurement`."""
    m = (x.shape[0] - 2) // 4
    for j in range(m):
        i = 2 + 4 * j
        out[j] = math.hypot(x[i], x[i + 1])
        out[m + j] = x[0] - x[i + 2]
        out[2 * m + j] = x[1] - x[i + 3]


@_jit
def drift_batch(X, delta, k_p, k_v, v0, fixed_speed):
    """f of each row of X (N, n) with δ (N, M) -> (N, n) (for tests and callers of the model)."""
    out = np.empty_like(X)
    for r in range(X.shape[0]):
        drift_into(X[r], delta[r], k_p, k_v, v0, fixed_speed, out[r])
    return out


@_jit
def measurement_batch(X):
    """h of each row of X (N, n) -> (N, 3M)."""
    out = np.empty((X.shape[0], 3 * ((X.shape[1] - 2) // 4)))
    for r in range(X.shape[0]):
        measurement_into(X[r], out[r])
    return out


# ---------------------------------------------------------------------------- linear algebra
# (explicit loops throughout: numba compiles slice assignments between arrays slowly, ~seconds
# each, and the matrices are small enough that loops are as fast as BLAS calls)
@_jit
def _copy1(dst, src):
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@_jit
def _copy2(dst, src):
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = src[i, j]


@_jit
def _fill2(dst, value):
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            dst[i, j] = value


@_jit
def _cholesky_upper(A, U):
    """U upper triangular with Uᵀ U = A, from A's upper triangle (strict lower part of U
    zeroed); False where a pivot is ≤ 0 or NaN — the failure test of LAPACK's dpotrf.  Rows
    are updated right-looking, so every inner loop runs along a contiguous row."""
    n = A.shape[0]
    for i in range(n):
        for j in range(n):
            U[i, j] = A[i, j] if j >= i else 0.0
    for j in range(n):
        d = U[j, j]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        U[j, j] = d
        for k in range(j + 1, n):
            U[j, k] /= d
        for k in range(j + 1, n):
            a = U[j, k]
            for i in range(k, n):
                U[k, i] -= a * U[j, i]
    return True


@_jit
def _psd_sqrt_into(P, W, U):
    """:func:`urts.psd_sqrt`: U with Uᵀ U = P, rows = sigma directions.  The upper Cholesky
    factor where P is numerically definite (the smallest squared pivot above
    :data:`urts.DEFINITE_TOL` times the largest diagonal entry), else the symmetric
    eigen-square-root.  ``W`` (n, n) is workspace."""
    n = P.shape[0]
    if _cholesky_upper(P, U):
        pmin = np.inf
        dmax = -np.inf
        for i in range(n):
            pmin = min(pmin, U[i, i] * U[i, i])
            dmax = max(dmax, P[i, i])
        if pmin > DEFINITE_TOL * dmax:
            return
    for i in range(n):
        for j in range(n):
            if not np.isfinite(P[i, j]):
                _fill2(U, np.nan)           # NumPy propagates NaN; numba's eigh would raise
                return
            W[i, j] = 0.5 * (P[i, j] + P[j, i])
    w, V = np.linalg.eigh(W)
    for k in range(n):
        r = math.sqrt(w[k]) if w[k] > 0.0 else 0.0
        for i in range(n):
            W[i, k] = V[i, k] * r
    for i in range(n):
        for j in range(n):
            t = 0.0
            for k in range(n):
                t += W[i, k] * V[j, k]
            U[i, j] = t


@_jit
def _weighted_sym(A, w, out):
    """out = Σ_s w_s A[s]ᵀ A[s] (the unscented covariance): the upper triangle, four entries
    of a row at a time (independent sums, so they pipeline), mirrored."""
    S, m = A.shape
    for i in range(m):
        j = i
        while j + 4 <= m:
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            a3 = 0.0
            for s in range(S):
                t = A[s, i] * w[s]
                a0 += t * A[s, j]
                a1 += t * A[s, j + 1]
                a2 += t * A[s, j + 2]
                a3 += t * A[s, j + 3]
            out[i, j] = a0
            out[i, j + 1] = a1
            out[i, j + 2] = a2
            out[i, j + 3] = a3
            j += 4
        while j < m:
            a0 = 0.0
            for s in range(S):
                a0 += A[s, i] * w[s] * A[s, j]
            out[i, j] = a0
            j += 1
    for i in range(m):
        for j in range(i):
            out[i, j] = out[j, i]


@_jit
def _sigma_cross(U, dev, w, diff, out):
    """Σ_s w_s (σ_s − x)ᵀ dev_s for the sigma points σ = x, x + U_r, x − U_r of
    :func:`_sigma_points` and equal weights w on all but the centre (whose σ − x is 0):
    w Σ_r U_rᵀ (dev_{1+r} − dev_{1+n+r}).  ``diff`` (m,) is workspace."""
    n = U.shape[0]
    m = dev.shape[1]
    _fill2(out, 0.0)
    for r in range(n):
        for j in range(m):
            diff[j] = dev[1 + r, j] - dev[1 + n + r, j]
        for i in range(n):
            a = U[r, i] * w
            if a != 0.0:                     # U is triangular on the Cholesky branch
                for j in range(m):
                    out[i, j] += a * diff[j]


@_jit
def _matmul(A, B, out):
    """out = A B."""
    _fill2(out, 0.0)
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            a = A[i, k]
            for j in range(B.shape[1]):
                out[i, j] += a * B[k, j]


@_jit
def _matvec_add(y, A, x, out):
    """out = y + A x."""
    for i in range(A.shape[0]):
        t = 0.0
        for j in range(A.shape[1]):
            t += A[i, j] * x[j]
        out[i] = y[i] + t


@_jit
def _sub_abt(C, A, B, Bt, out):
    """out = C − A Bᵀ; ``Bt`` (k, m) is workspace."""
    for i in range(B.shape[0]):
        for k in range(B.shape[1]):
            Bt[k, i] = B[i, k]
    for i in range(A.shape[0]):
        for j in range(B.shape[0]):
            out[i, j] = C[i, j]
        for k in range(A.shape[1]):
            a = A[i, k]
            for j in range(B.shape[0]):
                out[i, j] -= a * Bt[k, j]


@_jit
def _upper_solve_transposed(U, Y, X, p, n):
    """Back substitution U Y = Y in place, U upper triangular in ``U[:p, :p]`` (its upper
    triangle is read) and Y in ``Y[:p, :n]``, then ``X[:n, :p]`` = Yᵀ: the last step of both
    solves below (workspace arrays may be larger than p, n)."""
    for i in range(p - 1, -1, -1):
        for k in range(i + 1, p):
            f = U[i, k]
            for c in range(n):
                Y[i, c] -= f * Y[k, c]
        d = U[i, i]
        for c in range(n):
            Y[i, c] /= d
    for c in range(n):
        for i in range(p):
            X[c, i] = Y[i, c]


@_jit
def _solve_t(A, C, X, W, piv, Y, transpose_a):
    """X = solve(A, Cᵀ)ᵀ (A Xᵀ = Cᵀ; with ``transpose_a`` Aᵀ Xᵀ = Cᵀ, i.e. X = C A⁻¹) by LU
    with partial pivoting, as ``np.linalg.solve`` does, for A (p, p), C (n, p).  ``W``
    (p, p), ``piv`` (p,) and ``Y`` (p, n) are workspace; X is NaN if A is singular."""
    p = A.shape[0]
    n = C.shape[0]
    for i in range(p):
        piv[i] = i
        for j in range(p):
            W[i, j] = A[j, i] if transpose_a else A[i, j]
    for j in range(p):
        r = j
        big = abs(W[j, j])
        for i in range(j + 1, p):
            if abs(W[i, j]) > big:
                big = abs(W[i, j])
                r = i
        if big == 0.0 or not np.isfinite(big):
            _fill2(X, np.nan)
            return
        if r != j:
            for k in range(p):
                W[j, k], W[r, k] = W[r, k], W[j, k]
            piv[j], piv[r] = piv[r], piv[j]
        for i in range(j + 1, p):
            W[i, j] /= W[j, j]
            f = W[i, j]
            for k in range(j + 1, p):
                W[i, k] -= f * W[j, k]
    # P A = L U: L Z = P Cᵀ, then U Y = Z, all right-hand sides (columns of Y) at once
    for i in range(p):
        for c in range(n):
            Y[i, c] = C[c, piv[i]]
        for k in range(i):
            f = W[i, k]
            for c in range(n):
                Y[i, c] -= f * Y[k, c]
    _upper_solve_transposed(W, Y, X, p, n)


@_jit
def _spd_solve_right(S, C, X, W, piv, Y):
    """X = C S⁻¹ for S symmetric positive definite by Cholesky (as LAPACK's dposv, the NumPy
    path's one-agent case), from S's upper triangle; LU where Cholesky fails.  ``W`` (p, p),
    ``piv`` (p,), ``Y`` (p, n) are workspace."""
    if not _cholesky_upper(S, W):
        _solve_t(S, C, X, W, piv, Y, False)
        return
    p = S.shape[0]
    n = C.shape[0]
    for i in range(p):                  # Uᵀ Z = Cᵀ
        for c in range(n):
            Y[i, c] = C[c, i]
        for k in range(i):
            f = W[k, i]
            for c in range(n):
                Y[i, c] -= f * Y[k, c]
        d = W[i, i]
        for c in range(n):
            Y[i, c] /= d
    _upper_solve_transposed(W, Y, X, p, n)             # U Y = Z


# ----------------------------------------------------------------------------------- passes
@_jit
def _sigma_points(x, P, scale, Ps, W, U, sig):
    """x, x + U_i, x − U_i of N(x, P) into sig (2n + 1, n) (filterpy's order); U (n, n) the
    square root of scale · P."""
    n = x.shape[0]
    for i in range(n):
        for j in range(n):
            Ps[i, j] = scale * P[i, j]
    _psd_sqrt_into(Ps, W, U)
    for j in range(n):
        sig[0, j] = x[j]
    for i in range(n):
        for j in range(n):
            sig[1 + i, j] = x[j] + U[i, j]
            sig[1 + n + i, j] = x[j] - U[i, j]


@_jit
def _mean_dev(X, wm, mean, dev):
    """Unscented mean of the rows of X and their deviations from it."""
    for j in range(X.shape[1]):
        mean[j] = 0.0
    for s in range(X.shape[0]):
        for j in range(X.shape[1]):
            mean[j] += wm[s] * X[s, j]
    for s in range(X.shape[0]):
        for j in range(X.shape[1]):
            dev[s, j] = X[s, j] - mean[j]


@_jit
def forward_pass(x0, delta, k_p, k_v, v0, fixed_speed, dt, Q, R, z, wm, wc, scale,
                 update_last):
    """:func:`urts.forward_pass` of the formation model for each problem of a batch.

    x0 (B, n), δ (B, M), Q (K, n, n), R (K, p, p), z (B, p) -> the arrays of
    :class:`urts.ForwardPass`: xf, Pf, xp, Pp, D, zp, Sh, Pxz.
    """
    B, n = x0.shape
    K = Q.shape[0]
    p = R.shape[1]
    S = 2 * n + 1
    xf = np.empty((B, K + 1, n))
    Pf = np.empty((B, K + 1, n, n))
    xp = np.empty((B, K + 1, n))
    Pp = np.empty((B, K + 1, n, n))
    D = np.empty((B, K, n, n))
    zp = np.zeros((B, K + 1, p))
    Sh = np.zeros((B, K + 1, p, p))
    Pxz = np.zeros((B, K + 1, n, p))
    w = wc[1]                            # the weight of every sigma point but the centre
    sig = np.empty((S, n))
    img = np.empty((S, n))
    dev = np.empty((S, n))
    zs = np.empty((S, p))
    zdev = np.empty((S, p))
    f = np.empty(n)
    m = np.empty(n)
    zm = np.empty(p)
    innov = np.empty(p)
    diff = np.empty(n)
    cov = np.empty((n, n))
    Ps = np.empty((n, n))
    Wn = np.empty((n, n))
    U = np.empty((n, n))
    Wp = np.empty((p, p))
    Yp = np.empty((p, n))
    piv = np.empty(p, dtype=np.int64)
    Sk = np.empty((p, p))
    cross = np.empty((n, p))
    gain = np.empty((n, p))
    gs = np.empty((n, p))
    for b in range(B):
        _copy1(xf[b, 0], x0[b])
        _copy1(xp[b, 0], x0[b])
        _fill2(Pf[b, 0], 0.0)
        _fill2(Pp[b, 0], 0.0)
        for k in range(K):
            x = xf[b, k]
            # predict k -> k+1 from the filtered sigma points; keep D_k for the RTS gain
            _sigma_points(x, Pf[b, k], scale, Ps, Wn, U, sig)
            for s in range(S):
                drift_into(sig[s], delta[b], k_p, k_v, v0, fixed_speed, f)
                for j in range(n):
                    img[s, j] = sig[s, j] + dt * f[j]
            _mean_dev(img, wm, m, dev)
            _weighted_sym(dev, wc, cov)
            for i in range(n):
                for j in range(n):
                    cov[i, j] += Q[k, i, j]
            _sigma_cross(U, dev, w, diff, D[b, k])
            _copy1(xp[b, k + 1], m)
            _copy2(Pp[b, k + 1], cov)
            # update at k+1 with sigma points redrawn from the prior (as filterpy 2.0 does)
            _sigma_points(m, cov, scale, Ps, Wn, U, sig)
            for s in range(S):
                measurement_into(sig[s], zs[s])
            _mean_dev(zs, wm, zm, zdev)
            _weighted_sym(zdev, wc, Sh[b, k + 1])
            _sigma_cross(U, zdev, w, diff, cross)
            _copy1(zp[b, k + 1], zm)
            _copy2(Pxz[b, k + 1], cross)
            if k == K - 1 and not update_last:
                _copy1(xf[b, k + 1], m)
                _copy2(Pf[b, k + 1], cov)
            else:
                for i in range(p):
                    innov[i] = z[b, i] - zm[i]
                    for j in range(p):
                        Sk[i, j] = Sh[b, k + 1, i, j] + R[k, i, j]
                _spd_solve_right(Sk, cross, gain, Wp, piv, Yp)
                _matvec_add(m, gain, innov, xf[b, k + 1])
                _matmul(gain, Sk, gs)
                _sub_abt(cov, gs, gain, Yp, Pf[b, k + 1])
    return xf, Pf, xp, Pp, D, zp, Sh, Pxz


@_jit
def rts_gains(D, Pp):
    """:meth:`urts.ForwardPass.gains`: G_k = D_k (P⁻_{k+1})⁻¹, G_0 = 0; (B, K, n, n)."""
    B, K, n, _ = D.shape
    G = np.zeros_like(D)
    W = np.empty((n, n))
    Y = np.empty((n, n))
    piv = np.empty(n, dtype=np.int64)
    for b in range(B):
        for k in range(1, K):
            _solve_t(Pp[b, k + 1], D[b, k], G[b, k], W, piv, Y, True)
    return G


@_jit
def smooth(xf, xp, Pf, Pp, G, with_covariance):
    """:func:`urts.smooth`: smoothed means (B, K + 1, n) and, if ``with_covariance``,
    covariances (B, K + 1, n, n) (else an empty array)."""
    B, K1, n = xf.shape
    xs = xf.copy()
    Ps = Pf.copy() if with_covariance else np.empty((0, 0, n, n))
    e = np.empty(n)
    E = np.empty((n, n))
    GE = np.empty((n, n))
    Gt = np.empty((n, n))
    for b in range(B):
        for k in range(K1 - 2, 0, -1):
            Gk = G[b, k]
            for j in range(n):
                e[j] = xs[b, k + 1, j] - xp[b, k + 1, j]
            _matvec_add(xf[b, k], Gk, e, xs[b, k])
            if with_covariance:
                for i in range(n):
                    for j in range(n):
                        E[i, j] = Pp[b, k + 1, i, j] - Ps[b, k + 1, i, j]
                _matmul(Gk, E, GE)
                _sub_abt(Pf[b, k], GE, Gk, Gt, Ps[b, k])
    return xs, Ps


@_jit
def smooth_horizons(xf, xp, zp, Sh, Pxz, z, G, steps, trajectories):
    """:func:`urts.smooth_horizons` (with :func:`urts.terminal_updates`, η_N = 0): first
    smoothed states (B, H, n) and, if ``trajectories``, the smoothed means (B, H, K + 1, n)
    (else an empty array)."""
    B, n = xf.shape[0], xf.shape[2]
    p = zp.shape[2]
    H = steps.shape[0]
    K = 0
    for h in range(H):
        K = max(K, steps[h])
    state = np.empty((B, H, n))
    traj = np.empty((B, H, K + 1, n)) if trajectories else np.empty((0, 0, 0, n))
    e = np.empty(n)
    innov = np.empty(p)
    gain = np.empty((n, p))
    W = np.empty((p, p))
    Y = np.empty((p, n))
    piv = np.empty(p, dtype=np.int64)
    for b in range(B):
        for h in range(H):
            N = steps[h]
            _solve_t(Sh[b, N], Pxz[b, N], gain, W, piv, Y, False)
            for i in range(p):
                innov[i] = z[b, i] - zp[b, N, i]
            _matvec_add(xp[b, N], gain, innov, state[b, h])
            if trajectories:
                for k in range(K + 1):
                    _copy1(traj[b, h, k], state[b, h])
        for k in range(K - 1, 0, -1):
            Gk = G[b, k]
            for h in range(H):
                if steps[h] <= k:
                    continue
                for j in range(n):
                    e[j] = state[b, h, j] - xp[b, k + 1, j]
                _matvec_add(xf[b, k], Gk, e, state[b, h])
                if trajectories:
                    _copy1(traj[b, h, k], state[b, h])
        if trajectories:
            for h in range(H):
                _copy1(traj[b, h, 0], xf[b, 0])
    return state, traj


# ------------------------------------------------------------------------- Python interface
def _f64(a) -> np.ndarray:
    """A fresh C-contiguous, writable float64 copy: the one array type the kernels are
    compiled (and cached) for, whatever view the caller passed."""
    return np.array(a, dtype=np.float64, order='C')


def model_args(delta, gains):
    """(δ, k_p, k_v, v0, fixed_speed) in the kernels' argument types."""
    return (_f64(delta), float(gains.k_p), float(gains.k_v), float(gains.v0),
            bool(gains.fixed_speed))


def weight_args(weights: SigmaWeights):
    wm, wc = weights.weights()
    return _f64(wm), _f64(wc), float(weights.scale)


def formation_forward_pass(x0, delta, gains, dt, Q, R, z, weights: SigmaWeights,
                           update_last: bool = True) -> ForwardPass:
    """:func:`urts.forward_pass` of the formation model (Euler step of
    :func:`sdc_guidance.models.team.drift`, measurement (6.15)), compiled.

    x0 (B, n), δ (B, M), Q (K, n, n), R (K, p, p), z (p,) or (B, p); the result is a
    :class:`urts.ForwardPass`, so the NumPy backward passes accept it too.
    """
    x0 = _f64(np.atleast_2d(x0))
    z = _f64(np.broadcast_to(z, (x0.shape[0], np.shape(R)[-1])))
    arrays = forward_pass(x0, *model_args(delta, gains), float(dt), _f64(Q), _f64(R), z,
                          *weight_args(weights), bool(update_last))
    return ForwardPass(*arrays, z)


def gains(fp: ForwardPass) -> np.ndarray:
    """:meth:`urts.ForwardPass.gains`, compiled."""
    return rts_gains(fp.D, fp.Pp)


def smooth_pass(fp: ForwardPass, with_covariance: bool = False):
    """:func:`urts.smooth`, compiled."""
    xs, Ps = smooth(fp.xf, fp.xp, fp.Pf, fp.Pp, gains(fp), bool(with_covariance))
    return (xs, Ps) if with_covariance else xs


def smooth_all_horizons(fp: ForwardPass, steps, trajectories: bool = False):
    """:func:`urts.smooth_horizons`, compiled."""
    first, traj = smooth_horizons(fp.xf, fp.xp, fp.zp, fp.Sh, fp.Pxz, fp.z, gains(fp),
                                  np.array(steps, dtype=np.int64), bool(trajectories))
    return (first, traj) if trajectories else first


def cache_dir():
    """Directory numba caches the kernels in, or None (not cached)."""
    if not _jit.cached:
        return None
    return getattr(getattr(forward_pass, '_cache', None), '_cache_path', None)


@contextlib.contextmanager
def _compile_lock():
    """Exclusive lock on the cache directory while compiling: agent processes started together
    compile once (the first) and load the cache (the others) instead of all compiling at once
    on the same cores.  No lock where the directory or ``fcntl`` is unavailable."""
    fd = None
    try:
        import fcntl
        fd = os.open(os.path.join(cache_dir(), 'sdc_guidance_compile.lock'),
                     os.O_CREAT | os.O_RDWR, 0o666)
        fcntl.flock(fd, fcntl.LOCK_EX)
    except (ImportError, OSError, TypeError):
        if fd is not None:
            os.close(fd)
        fd = None
    try:
        yield
    finally:
        if fd is not None:
            os.close(fd)                    # closing releases the lock


def warm_up() -> float:
    """Compile (or load from the cache) every kernel for the argument types the controls use,
    on a tiny problem; returns the seconds it took."""
    from sdc_guidance.laws.flocking import FlockingGains
    start = time.perf_counter()
    n, p, K = 6, 3, 3
    x0 = [[0.1, 1.0, 3.0, 1.0, 0.2, 1.2]]
    Q = np.broadcast_to(0.01 * np.eye(n), (K, n, n))
    R = np.broadcast_to(np.eye(p), (K, p, p))
    z = [4.0, 0.0, 0.0]
    with _compile_lock():
        for update_last in (True, False):
            fp = formation_forward_pass(x0, [[4.0]], FlockingGains(), 0.1, Q, R, z,
                                        SigmaWeights(n), update_last)
            for with_covariance in (False, True):
                smooth_pass(fp, with_covariance)
                smooth_all_horizons(fp, [1, K], with_covariance)
        drift_batch(_f64(x0), *model_args([[4.0]], FlockingGains()))
        measurement_batch(_f64(x0))
    return time.perf_counter() - start
