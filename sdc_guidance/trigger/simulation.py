"""Vectorised Monte Carlo of self-triggered sample-and-hold loops (ch. 7.5).

Runs are array rows.  All runs advance synchronously *by interval index*:
at each trigger every active run samples ``x_i``, evaluates its own
``tau_i = rule(|x_i|, t_i)`` (one vectorised call for all runs), holds
``u = k(x_i)`` and takes ``n_sub`` Euler-Maruyama steps of length
``tau_i / n_sub`` (the last interval is truncated at the horizon).  A run stops
when its time reaches the horizon.  Every ``tau_i`` of every run is recorded.

Systems
-------
* :class:`LinearSystem` -- ``dx = (A x + B u) dt + 1/2 (sigma + sigma_x |x|) dw``
  with ``u = Kgain x_i`` (section 7.5.1, from Tabuada).
* :class:`CartSystem` -- wheeled cart of eq. (7.52), ``u = [k1 x1_i, k2 x2_i]``,
  noise ``sigma dw``.

Statistics
----------
The "mean(tau_i)" reported in Figs. 7.1, 7.2, 7.4 is reproduced (to 1-5 %)
by :meth:`SimResult.time_averaged_stats` (time average of the ensemble curve
E(tau_i)(t)), not by the pooled per-trigger mean of
:meth:`SimResult.tau_stats`, which is 2-2.5x smaller for |x(0)| = 5.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .analytic import TriggerParams, tau_ab, tau_cd, tau_periodic

__all__ = [
    'LinearSystem',
    'CartSystem',
    'SimResult',
    'rule_ab',
    'rule_cd',
    'rule_periodic',
    'switched_rule',
    'initial_states',
    'simulate_self_triggered',
]


# --------------------------------------------------------------------------
# Systems
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class LinearSystem:
    """Linear SDE with state-dependent isotropic noise (section 7.5.1).

    Parameters
    ----------
    A : (n, n) array_like
        Drift matrix, 1/s.
    B : (n, m) array_like
        Input matrix.
    Kgain : (m, n) array_like
        State feedback, ``u = Kgain @ x_i``.
    sigma : float
        Constant noise scale; diffusion is ``(sigma + sigma_x |x|)/2 * I``.
    sigma_x : float
        State-proportional noise scale.
    """

    A: np.ndarray = field(default_factory=lambda: np.array([[0.0, 1.0], [-2.0, 3.0]]))
    B: np.ndarray = field(default_factory=lambda: np.array([[0.0], [1.0]]))
    Kgain: np.ndarray = field(default_factory=lambda: np.array([[1.0, -4.0]]))
    sigma: float = 0.1
    sigma_x: float = 0.1

    @property
    def dim(self) -> int:
        return int(np.asarray(self.A).shape[0])

    def control(self, xi):
        """``u = Kgain x_i``; ``xi`` shape (R, n) -> (R, m)."""
        return xi @ np.asarray(self.Kgain, dtype=float).T

    def drift(self, x, u):
        """``A x + B u``; shapes (R, n), (R, m) -> (R, n)."""
        return x @ np.asarray(self.A, dtype=float).T + u @ np.asarray(self.B, dtype=float).T

    def diffusion(self, x, dw):
        """``1/2 (sigma + sigma_x |x|) dw``; shapes (R, n) -> (R, n)."""
        s = 0.5 * (self.sigma + self.sigma_x * np.linalg.norm(x, axis=1))
        return s[:, None] * dw


@dataclass(frozen=True)
class CartSystem:
    """Stochastic wheeled cart of eq. (7.52), state ``[x1, x2]`` in the body frame.

    ``dx = [[-1, x2], [0, -(0.1 + x1)]] u dt + sigma dw`` with the held
    control ``u = [k1 x1_i, k2 x2_i]`` (speed, turn rate).
    """

    k1: float = 0.5
    k2: float = 0.5
    sigma: float = 0.4

    dim: int = 2

    def control(self, xi):
        """``u = [k1 x1_i, k2 x2_i]``; shape (R, 2) -> (R, 2)."""
        return xi * np.array([self.k1, self.k2])

    def drift(self, x, u):
        """Drift of (7.52); shapes (R, 2), (R, 2) -> (R, 2)."""
        return np.stack([-u[:, 0] + x[:, 1] * u[:, 1], -(0.1 + x[:, 0]) * u[:, 1]], axis=1)

    def diffusion(self, x, dw):
        """``sigma dw``."""
        return self.sigma * dw


# --------------------------------------------------------------------------
# Rules as callables (|x_i| array, t_i array) -> tau array
# --------------------------------------------------------------------------
def rule_ab(params: TriggerParams, rtol: float = 1e-9) -> Callable:
    """Theorem 7.4.1 rule as ``rule(xnorm, t) -> tau`` (see :func:`tau_ab`)."""
    return lambda xn, t: tau_ab(xn, params, rtol=rtol)


def rule_cd(params: TriggerParams, rtol: float = 1e-9) -> Callable:
    """Theorem 7.4.2 rule as ``rule(xnorm, t) -> tau`` (see :func:`tau_cd`)."""
    return lambda xn, t: tau_cd(xn, params, rtol=rtol)


def rule_periodic(params: TriggerParams) -> Callable:
    """Periodic rule of section 7.5.1 as ``rule(xnorm, t) -> tau``."""
    tp = tau_periodic(params)
    return lambda xn, t: np.full(np.shape(xn), tp)


def switched_rule(first: Callable, second: Callable, t_switch: float) -> Callable:
    """Use ``first`` for samples at ``t_i < t_switch`` and ``second`` afterwards
    (Fig. 7.2, third row: C/D rule then periodic from t = 8 s)."""

    def rule(xn, t):
        xn = np.asarray(xn, dtype=float)
        t = np.broadcast_to(np.asarray(t, dtype=float), xn.shape)
        out = np.empty(xn.shape)
        early = t < t_switch
        if early.any():
            out[early] = first(xn[early], t[early])
        if (~early).any():
            out[~early] = second(xn[~early], t[~early])
        return out

    return rule


def initial_states(rng: np.random.Generator, n_runs: int, dim: int, norm: float,
                   mode: str = 'sphere'):
    """Initial conditions, shape (n_runs, dim).

    ``mode="sphere"``: random direction, magnitude exactly ``norm`` (as stated
    in section 7.5).  ``mode="box"``: uniform in ``[-norm, norm]^dim`` (used
    only to diagnose the reported minimum tau, see the tests).
    """
    if mode == 'sphere':
        v = rng.standard_normal((n_runs, dim))
        return norm * v / np.linalg.norm(v, axis=1, keepdims=True)
    if mode == 'box':
        return rng.uniform(-norm, norm, size=(n_runs, dim))
    raise ValueError(f'unknown mode {mode!r}')


# --------------------------------------------------------------------------
# Monte Carlo
# --------------------------------------------------------------------------
@dataclass
class SimResult:
    """All trigger events of a Monte Carlo batch, and time-binned ensemble curves.

    Attributes
    ----------
    run : (N,) int ndarray
        Run index of each trigger.
    t : (N,) ndarray
        Trigger time t_i, s.
    xnorm : (N,) ndarray
        Sampled |x_i|.
    tau : (N,) ndarray
        Inter-execution time tau_i returned by the rule, s.
    n_runs : int
        Number of runs.
    horizon : float
        Simulated time per run, s.
    ms_t : (M,) ndarray
        Left edges of the time bins, s.
    ms : (M,) ndarray
        E|x|^2 per bin: the time average of |x(t)|^2 over the bin in each run, averaged over
        runs (Figs. 7.1(a), 7.2, 7.4(a)).
    ms_runs : (R, M) ndarray
        The per-run bin averages behind ``ms`` (std bands: ``ms_runs.std(axis=0)``).
    tau_runs : (R, M) ndarray
        Per run and bin, the time average of the tau_i in force (``tau(t) = tau_i`` on
        ``[t_i, t_{i+1})``); its mean over runs is the curve E(tau_i)(t) of Figs. 7.1(b), 7.4(b).
    """

    run: np.ndarray
    t: np.ndarray
    xnorm: np.ndarray
    tau: np.ndarray
    n_runs: int
    horizon: float
    ms_t: np.ndarray
    ms: np.ndarray
    ms_runs: np.ndarray = None
    tau_runs: np.ndarray = None

    @property
    def ms_std(self) -> np.ndarray:
        """Standard deviation over runs of the binned |x|^2, shape (M,)."""
        return self.ms_runs.std(axis=0)

    @property
    def tau_mean_t(self) -> np.ndarray:
        """E(tau_i)(t) per bin, s, shape (M,)."""
        return self.tau_runs.mean(axis=0)

    def tau_stats(self) -> dict:
        """Pooled mean, std and min of all tau_i, and the standard error of the
        pooled mean (ratio estimator clustered by run, since tau_i within a run
        are correlated)."""
        tau = self.tau[np.isfinite(self.tau)]
        run = self.run[np.isfinite(self.tau)]
        n = tau.size
        mean = float(tau.mean())
        s_r = np.bincount(run, weights=tau, minlength=self.n_runs)
        n_r = np.bincount(run, minlength=self.n_runs).astype(float)
        R = self.n_runs
        se = float(np.sqrt(np.sum((s_r - mean * n_r) ** 2) * R / max(R - 1, 1)) / n)
        return {'mean': mean, 'std': float(tau.std()), 'min': float(tau.min()),
                'n': int(n), 'se_mean': se}

    def time_averaged_tau(self) -> np.ndarray:
        """Per-run time average of the tau in force, ``(1/T) int_0^T tau(t) dt``.

        ``tau(t) = tau_i`` on ``[t_i, t_{i+1})``, so the average is
        ``sum_i tau_i min(tau_i, T - t_i) / T``; shape (n_runs,), s.  Its mean
        over runs equals the time average of the ensemble curve E(tau_i)(t)
        plotted in Figs. 7.1(b), 7.2, 7.4(b).
        """
        hold = np.minimum(self.tau, self.horizon - self.t)
        w = np.where(np.isfinite(self.tau), self.tau, self.horizon) * hold
        return np.bincount(self.run, weights=w, minlength=self.n_runs) / self.horizon

    def time_averaged_stats(self) -> dict:
        """Mean, std and min over runs of :meth:`time_averaged_tau`, and the
        standard error of the mean (runs are independent)."""
        a = self.time_averaged_tau()
        return {'mean': float(a.mean()), 'std': float(a.std(ddof=1)), 'min': float(a.min()),
                'se_mean': float(a.std(ddof=1) / np.sqrt(a.size))}


def simulate_self_triggered(system, rule: Callable, x0, horizon: float,
                            rng: np.random.Generator, n_sub: int = 10,
                            ms_bin: float = 0.05, max_step: float | None = None) -> SimResult:
    """Monte Carlo of the self-triggered loop (7.6)-(7.8), runs vectorised.

    Parameters
    ----------
    system : LinearSystem or CartSystem
        Provides ``control(xi)``, ``drift(x, u)``, ``diffusion(x, dw)``.
    rule : callable
        ``rule(xnorm, t) -> tau`` on arrays (e.g. :func:`rule_ab`).
    x0 : (R, n) array_like
        Initial states, one row per run (see :func:`initial_states`).
    horizon : float
        Simulated time per run, s.
    rng : numpy.random.Generator
        Source of the Wiener increments.
    n_sub : int
        Euler-Maruyama steps per hold interval (step ``tau_i / n_sub``, far below tau_i).
    ms_bin : float
        Width of the time bins of the ensemble curves, s.
    max_step : float, optional
        Instead of ``n_sub``: as many sub-steps per interval as the longest hold among the
        runs needs to keep every step <= ``max_step`` (s).  For the periodic rule, whose
        intervals (3.5e-5 s) are far below the dynamics' time scale, one step per hold.

    Returns
    -------
    SimResult
    """
    X = np.array(x0, dtype=float, copy=True)
    R, n = X.shape
    t = np.zeros(R)
    nb = int(np.ceil(horizon / ms_bin))
    # per run and bin: integral of |x|^2 dt, of tau(t) dt, and the time covered
    ms_acc = np.zeros((R, nb))
    tau_acc = np.zeros((R, nb))
    cover = np.zeros((R, nb))
    rec_run, rec_t, rec_x, rec_tau = [], [], [], []
    idx = np.arange(R)
    while idx.size:
        xi = X[idx]
        ti = t[idx]
        xn = np.sqrt(np.einsum('ij,ij->i', xi, xi))
        tau = np.asarray(rule(xn, ti), dtype=float)
        if np.any(~(tau > 0)):
            raise RuntimeError('rule returned a non-positive tau')
        rec_run.append(idx)
        rec_t.append(ti)
        rec_x.append(xn)
        rec_tau.append(tau)
        u = system.control(xi)
        hold = np.minimum(tau, horizon - ti)
        steps = n_sub if max_step is None else max(1, int(np.ceil(hold.max() / max_step)))
        dt = hold / steps
        dtc = dt[:, None]
        dw = rng.standard_normal((steps, idx.size, n)) * np.sqrt(dtc)
        x = xi
        for k in range(steps):
            x = x + system.drift(x, u) * dtc + system.diffusion(x, dw[k])
            # every run appears once per sub-step, so plain fancy-index += is exact
            b = np.minimum(((ti + (k + 0.5) * dt) / ms_bin).astype(np.int64), nb - 1)
            ms_acc[idx, b] += np.einsum('ij,ij->i', x, x) * dt
            tau_acc[idx, b] += np.where(np.isfinite(tau), tau, horizon) * dt
            cover[idx, b] += dt
        X[idx] = x
        # exact end of the hold interval (avoid round-off drift of the sub-steps)
        t[idx] = np.where(tau >= horizon - ti, horizon, ti + tau)
        idx = idx[t[idx] < horizon]
    with np.errstate(invalid='ignore'):
        ms_runs = ms_acc / cover
        tau_runs = tau_acc / cover
    return SimResult(run=np.concatenate(rec_run), t=np.concatenate(rec_t),
                     xnorm=np.concatenate(rec_x), tau=np.concatenate(rec_tau),
                     n_runs=R, horizon=float(horizon), ms_t=np.arange(nb) * ms_bin,
                     ms=ms_runs.mean(axis=0), ms_runs=ms_runs, tau_runs=tau_runs)
