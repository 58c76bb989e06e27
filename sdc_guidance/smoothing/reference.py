"""Reference URTS built directly on filterpy's ``UnscentedKalmanFilter`` and ``rts_smoother``.

One problem at a time, Python loops over sigma points (filterpy's own): slow, but it is the
yardstick the fast :mod:`sdc_guidance.smoothing.urts` must match (to 1e-8) and be timed
against.  Two filterpy 2.0 details it works around, both without changing the algorithm:

* ``rts_smoother`` accepts ``Qs`` but adds ``self.Q`` in its unscented transform; the growing
  noise of the IH problem (6.58) is passed through its ``UT`` hook instead.
* Covariances start singular (P₀ = 0 and noise only on θ, v): the sigma points use
  :func:`sdc_guidance.smoothing.urts.psd_sqrt` as ``sqrt_method`` rather than scipy's Cholesky,
  which rejects semi-definite matrices.
"""
from __future__ import annotations

from typing import Callable, Optional

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter, unscented_transform

from sdc_guidance.smoothing.urts import SigmaWeights, psd_sqrt


def reference_smooth(fx: Callable[[np.ndarray], np.ndarray],
                     hx: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, Q: np.ndarray,
                     R: np.ndarray, z: np.ndarray, weights: SigmaWeights,
                     R_last: Optional[np.ndarray] = None, dt: float = 1.0):
    """Filter then smooth one problem over K = len(Q) steps.

    Parameters
    ----------
    fx, hx : callable
        Single-state transition (n,) -> (n,) and measurement (n,) -> (p,).
    x0 : ndarray, shape (n,)
        Known initial state (P₀ = 0).
    Q : ndarray, shape (K, n, n)
        Noise of step k → k + 1.
    R : ndarray, shape (K, p, p)
        Measurement noise at step k + 1.
    z : ndarray, shape (p,)
        Pseudo-measurement at every step.
    R_last : ndarray, shape (p, p), optional
        Replaces R[K − 1] for the last update (CUF: zeros).

    Returns
    -------
    xs : ndarray, shape (K + 1, n)
        Smoothed means, xs[0] = x₀.
    Ps : ndarray, shape (K + 1, n, n)
    """
    n, K = len(x0), Q.shape[0]
    points = MerweScaledSigmaPoints(n, alpha=weights.alpha, beta=weights.beta,
                                    kappa=weights.kappa, sqrt_method=psd_sqrt)
    ukf = UnscentedKalmanFilter(dim_x=n, dim_z=len(z), dt=dt, fx=lambda x, dt: fx(x),
                                hx=hx, points=points)
    ukf.x = np.array(x0, float)
    ukf.P = np.zeros((n, n))
    xs, Ps = [], []
    for k in range(K):
        ukf.Q = Q[k]
        ukf.predict()
        ukf.update(np.asarray(z, float), R=R_last if (k == K - 1 and R_last is not None) else R[k])
        xs.append(ukf.x.copy())
        Ps.append(ukf.P.copy())
    # the smoother's step j goes from x_{j+1} to x_{j+2}: noise Q[j + 1], called j = K-2 … 0
    noise = iter(Q[K - 1:0:-1])

    def ut(sigmas, wm, wc, _ignored_noise, mean_fn=None, residual_fn=None):
        return unscented_transform(sigmas, wm, wc, next(noise), mean_fn, residual_fn)

    sm, sP, _ = ukf.rts_smoother(np.array(xs), np.array(Ps), UT=ut)
    return (np.vstack([x0, sm]), np.concatenate([np.zeros((1, n, n)), sP]))
