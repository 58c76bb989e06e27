"""Fast unscented Rauch–Tung–Striebel smoother (URTS; Särkkä 2008, the dissertation's [218, 219]).

Same algorithm, step for step, as :mod:`sdc_guidance.smoothing.reference` (filterpy's
``UnscentedKalmanFilter`` + ``rts_smoother``), rearranged for speed:

* all sigma points of all problems in a batch are one array (B, 2n + 1, n); ``fx``/``hx``
  are evaluated once per step for the whole batch;
* the forward pass stores the cross-covariance D_k between the filtered sigma points at k and
  their images, so the backward pass needs no new sigma points: the RTS gains
  G_k = D_k (P⁻_{k+1})⁻¹ are one batched solve after the forward pass;
* fixed-interval smoothers over several horizons τ_i that share the same model (CUF,
  Algorithm 1) differ only in their last update, so they share one forward pass; their
  backward passes run together, one affine step per time step for all horizons.

Covariances start singular: the initial state is known exactly (P₀ = 0) and noise enters
only some components.  Sigma points therefore use :func:`psd_sqrt`, a square root defined for
every positive semi-definite matrix (Cholesky where the matrix is numerically definite, the
symmetric eigen-square-root otherwise) — the reference implementation passes the same
function to filterpy as ``sqrt_method``, so both take the same branch.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import numpy as np
from scipy.linalg.lapack import dposv, dpotrf

#: A matrix counts as numerically definite for Cholesky when its smallest pivot² exceeds this
#: fraction of its largest diagonal entry.  Exactly singular covariances (zero variance in
#: noise-free components) give ~1e-16; the smallest genuine variance ratio in the formation
#: problem is ~1e-2, so the branch is never ambiguous.
DEFINITE_TOL = 1e-10


@dataclass(frozen=True)
class SigmaWeights:
    """Van der Merwe's scaled sigma points (filterpy ``MerweScaledSigmaPoints``).

    Defaults α = 1, β = 2, κ = 0: every weight ≥ 0, so covariances stay positive
    semi-definite (small α gives a large negative centre weight for n ≈ 18).
    """

    n: int
    alpha: float = 1.0
    beta: float = 2.0
    kappa: float = 0.0

    @property
    def lambda_(self) -> float:
        return self.alpha ** 2 * (self.n + self.kappa) - self.n

    @property
    def scale(self) -> float:
        """n + λ: sigma points are x ± rows of sqrt(scale · P)."""
        return self.n + self.lambda_

    def weights(self) -> tuple[np.ndarray, np.ndarray]:
        """(Wm, Wc), each shape (2n + 1,)."""
        c = 0.5 / self.scale
        wm = np.full(2 * self.n + 1, c)
        wc = wm.copy()
        wm[0] = self.lambda_ / self.scale
        wc[0] = self.lambda_ / self.scale + (1.0 - self.alpha ** 2 + self.beta)
        return wm, wc


def _eigen_sqrt(P: np.ndarray) -> np.ndarray:
    """Symmetric square root S (S S = P) of PSD matrices (..., n, n); negative round-off
    eigenvalues are set to 0.  Unique, so any two computations agree to round-off where P is
    definite, and to the square root of round-off (~sqrt(eps |P|)) where it is singular.

    A matrix with a non-finite entry (a state the model maps to inf, e.g. a neighbour at
    distance 0) gets NaN, as every other step of the smoother would give, instead of
    LAPACK's "did not converge" error: the control comes out NaN and the caller decides."""
    finite = np.isfinite(P).all(axis=(-1, -2))
    if not np.all(finite):
        out = np.full(np.shape(P), np.nan)
        if np.any(finite):
            out[finite] = _eigen_sqrt(P[finite])
        return out
    w, V = np.linalg.eigh(0.5 * (P + np.swapaxes(P, -1, -2)))
    return (V * np.sqrt(np.clip(w, 0.0, None))[..., None, :]) @ np.swapaxes(V, -1, -2)


def _definite(L: np.ndarray, P: np.ndarray) -> np.ndarray:
    piv = np.diagonal(L, axis1=-2, axis2=-1)
    return (piv * piv).min(-1) > DEFINITE_TOL * np.diagonal(P, axis1=-2, axis2=-1).max(-1)


def psd_sqrt(P: np.ndarray) -> np.ndarray:
    """Square root U with Uᵀ U = P of one PSD matrix (n, n), rows = sigma directions.

    Upper Cholesky factor where P is numerically definite, else the symmetric eigen-root.
    Usable as filterpy's ``sqrt_method``.
    """
    P = np.asarray(P, float)
    try:
        L = np.linalg.cholesky(P)
        if _definite(L, P):
            return L.T
    except np.linalg.LinAlgError:
        pass
    return _eigen_sqrt(P)


def psd_sqrt_batch(P: np.ndarray) -> np.ndarray:
    """:func:`psd_sqrt` of each matrix of a stack (B, n, n), same branch per matrix."""
    if P.shape[0] == 1:
        # one agent online: LAPACK directly, numpy's wrapper costs more than the factorisation
        U, info = dpotrf(P[0], lower=0, clean=1)
        if info == 0 and _definite(U, P[0]):
            return U[None]
        return _eigen_sqrt(P)
    try:
        L = np.linalg.cholesky(P)
        ok = _definite(L, P)
        if ok.all():
            return np.swapaxes(L, -1, -2)
    except np.linalg.LinAlgError:
        # numpy fails the whole stack: decide matrix by matrix (only at the singular start)
        return np.stack([psd_sqrt(p) for p in P])
    U = np.swapaxes(L, -1, -2).copy()
    U[~ok] = _eigen_sqrt(P[~ok])
    return U


def _gain(S: np.ndarray, cross: np.ndarray) -> np.ndarray:
    """Kalman gain cross S⁻¹ for a batch: S (B, p, p) SPD, cross (B, n, p) -> (B, n, p)."""
    if S.shape[0] == 1:
        # one agent online: LAPACK's Cholesky solve directly (S = HPHᵀ + R is definite)
        _, sol, info = dposv(S[0], cross[0].T)
        if info == 0:
            return sol.T[None]
    return np.swapaxes(np.linalg.solve(S, np.swapaxes(cross, 1, 2)), 1, 2)


def sigma_points(x: np.ndarray, P: np.ndarray, w: SigmaWeights) -> np.ndarray:
    """Sigma points of N(x, P) for a batch: x (B, n), P (B, n, n) -> (B, 2n + 1, n),
    ordered x, x + U_k, x − U_k as filterpy does."""
    U = psd_sqrt_batch(w.scale * P)
    return np.concatenate([x[:, None, :], x[:, None, :] + U, x[:, None, :] - U], axis=1)


def _moments(X: np.ndarray, wm: np.ndarray, wc: np.ndarray):
    """Unscented mean (B, d) and deviations (B, S, d) and covariance (B, d, d)."""
    mean = np.matmul(wm, X)
    dev = X - mean[:, None, :]
    cov = np.matmul(np.swapaxes(dev, 1, 2) * wc, dev)
    return mean, dev, cov


@dataclass
class ForwardPass:
    """Everything the backward passes need, for a batch of B problems over K steps.

    Index k = 0 … K is time t_k; k = 0 is the known initial state.

    Attributes
    ----------
    xf, Pf : ndarray, shapes (B, K + 1, n), (B, K + 1, n, n)
        Filtered mean and covariance (k = 0: x₀, 0).
    xp, Pp : ndarray, same shapes
        Predicted (prior) mean and covariance at k (k = 0 unused, equal to x₀, 0).
    D : ndarray, shape (B, K, n, n)
        Cross-covariance of the filtered sigma points at k with their images (k → k + 1).
    zp, Sh, Pxz : ndarray, shapes (B, K + 1, p), (B, K + 1, p, p), (B, K + 1, n, p)
        Predicted measurement, its covariance without measurement noise, and the
        state–measurement cross-covariance at each k ≥ 1 (from the prior sigma points).
    z : ndarray, shape (B, p)
        The pseudo-measurement (μ).
    """

    xf: np.ndarray
    Pf: np.ndarray
    xp: np.ndarray
    Pp: np.ndarray
    D: np.ndarray
    zp: np.ndarray
    Sh: np.ndarray
    Pxz: np.ndarray
    z: np.ndarray

    def gains(self) -> np.ndarray:
        """RTS gains G_k = D_k (P⁻_{k+1})⁻¹ for k = 0 … K − 1, shape (B, K, n, n).

        G_0 is set to 0: x₀ is known, and P⁻_1 = Q_0 is singular (no noise on positions).
        """
        G = np.zeros_like(self.D)
        Pb = self.Pp[:, 2:]
        G[:, 1:] = np.swapaxes(np.linalg.solve(np.swapaxes(Pb, -1, -2),
                                               np.swapaxes(self.D[:, 1:], -1, -2)), -1, -2)
        return G


def forward_pass(fx: Callable[[np.ndarray], np.ndarray], hx: Callable[[np.ndarray], np.ndarray],
                 x0: np.ndarray, Q: np.ndarray, R: np.ndarray, z: np.ndarray,
                 weights: SigmaWeights, update_last: bool = True,
                 P0: Optional[np.ndarray] = None) -> ForwardPass:
    """Unscented Kalman filter over K steps with constant pseudo-measurement z.

    Parameters
    ----------
    fx : callable
        Discrete transition, (B, S, n) -> (B, S, n) (x_{k+1} = fx(x_k) + ε_k).
    hx : callable
        Measurement, (B, S, n) -> (B, S, p).
    x0 : ndarray, shape (B, n)
        Initial state, known exactly unless ``P0`` is given.
    Q : ndarray, shape (K, n, n)
        Covariance of ε_k, the noise of step k → k + 1 (shared by the batch).
    R : ndarray, shape (K, p, p)
        Covariance of η at step k + 1 (row k).
    z : ndarray, shape (p,) or (B, p)
        Measurement y_k at every step.
    update_last : bool
        Apply the update at the last step K (false for CUF, whose last update differs per
        horizon and is done by :func:`smooth_horizons`).
    """
    x0 = np.atleast_2d(np.asarray(x0, float))
    B, n = x0.shape
    K = Q.shape[0]
    z = np.broadcast_to(np.asarray(z, float), (B, R.shape[-1]))
    p = z.shape[-1]
    wm, wc = weights.weights()
    xf, Pf = np.empty((B, K + 1, n)), np.empty((B, K + 1, n, n))
    xp, Pp = np.empty((B, K + 1, n)), np.empty((B, K + 1, n, n))
    D = np.empty((B, K, n, n))
    zp, Sh = np.zeros((B, K + 1, p)), np.zeros((B, K + 1, p, p))
    Pxz = np.zeros((B, K + 1, n, p))
    xf[:, 0] = xp[:, 0] = x0
    Pf[:, 0] = Pp[:, 0] = 0.0 if P0 is None else P0
    x, P = xf[:, 0], Pf[:, 0]
    for k in range(K):
        # predict k -> k+1 from the filtered sigma points; keep D_k for the RTS gain
        sig = sigma_points(x, P, weights)
        img = fx(sig)
        m, dev, cov = _moments(img, wm, wc)
        cov = cov + Q[k]
        D[:, k] = np.matmul(np.swapaxes(sig - x[:, None, :], 1, 2) * wc, dev)
        xp[:, k + 1], Pp[:, k + 1] = m, cov
        # update at k+1 with sigma points redrawn from the prior (as filterpy 2.0 does)
        sig = sigma_points(m, cov, weights)
        zs = hx(sig)
        zm, zdev, zcov = _moments(zs, wm, wc)
        cross = np.matmul(np.swapaxes(sig - m[:, None, :], 1, 2) * wc, zdev)
        zp[:, k + 1], Sh[:, k + 1], Pxz[:, k + 1] = zm, zcov, cross
        if k == K - 1 and not update_last:
            x, P = m, cov
        else:
            S = zcov + R[k]
            gain = _gain(S, cross)
            x = m + np.matmul(gain, (z - zm)[:, :, None])[:, :, 0]
            P = cov - gain @ S @ np.swapaxes(gain, 1, 2)
        xf[:, k + 1], Pf[:, k + 1] = x, P
    return ForwardPass(xf, Pf, xp, Pp, D, zp, Sh, Pxz, z)


def smooth(fp: ForwardPass, with_covariance: bool = False):
    """Fixed-interval RTS smoothing of a whole forward pass (the IH case).

    Returns
    -------
    xs : ndarray, shape (B, K + 1, n)
        Smoothed means (k = 0 is x₀).
    Ps : ndarray, shape (B, K + 1, n, n), only if ``with_covariance``
    """
    G = fp.gains()
    K = G.shape[1]
    xs = fp.xf.copy()
    Ps = fp.Pf.copy() if with_covariance else None
    for k in range(K - 1, 0, -1):
        Gk = G[:, k]
        xs[:, k] += np.einsum('bij,bj->bi', Gk, xs[:, k + 1] - fp.xp[:, k + 1])
        if with_covariance:
            Ps[:, k] += Gk @ (Ps[:, k + 1] - fp.Pp[:, k + 1]) @ np.swapaxes(Gk, 1, 2)
    return (xs, Ps) if with_covariance else xs


def terminal_updates(fp: ForwardPass, steps: Sequence[int], R_last: Optional[np.ndarray] = None):
    """Filtered state at each horizon's last step N_i with that step's own measurement noise
    (CUF: η_N = 0, a hard constraint h(x_N) = μ, eq. 6.57): shape (B, H, n)."""
    steps = np.asarray(steps)
    S = fp.Sh[:, steps]
    if R_last is not None:
        S = S + R_last
    cross = fp.Pxz[:, steps]
    gain = np.swapaxes(np.linalg.solve(S, np.swapaxes(cross, -1, -2)), -1, -2)
    return fp.xp[:, steps] + np.einsum('bhnp,bhp->bhn', gain, fp.z[:, None, :] - fp.zp[:, steps])


def smooth_horizons(fp: ForwardPass, steps: Sequence[int], trajectories: bool = False):
    """Smoothed means of several fixed intervals [t_1, t_{N_i}] sharing one forward pass.

    Parameters
    ----------
    fp : ForwardPass
        Run with ``update_last=False`` over K = max N_i steps and the noise of the shorter
        horizons' interior steps.
    steps : sequence of int
        N_i, each in 1 … K.

    Returns
    -------
    first : ndarray, shape (B, H, n)
        E{x̃_1} of each horizon.
    traj : ndarray, shape (B, H, K + 1, n), only if ``trajectories``
        Smoothed means (entries after N_i repeat x̂_{N_i}).
    """
    steps = np.asarray(steps, int)
    G = fp.gains()
    state = terminal_updates(fp, steps)                        # (B, H, n)
    B, H, n = state.shape
    K = int(steps.max())
    traj = np.empty((B, H, K + 1, n)) if trajectories else None
    if trajectories:
        traj[:] = state[:, :, None, :]
    for k in range(K - 1, 0, -1):
        active = steps > k
        if not active.any():
            continue
        upd = fp.xf[:, None, k] + np.einsum('bij,bhj->bhi', G[:, k],
                                            state - fp.xp[:, None, k + 1])
        state = np.where(active[None, :, None], upd, state)
        if trajectories:
            traj[:, :, k] = np.where(active[None, :, None], state, traj[:, :, k])
    if trajectories:
        traj[:, :, 0] = fp.xf[:, None, 0]
    return (state, traj) if trajectories else state
