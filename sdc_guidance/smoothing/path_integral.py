"""Path-integral corrections (ω, a) from the unscented smoother (dissertation §6.3–6.4).

The optimal correction is u(x) = (E{x̃_1} − x)/Δt − f(x) on the controlled components (6.41,
6.42, 6.52; the matrix factor only selects them), where E{x̃_1} is the smoothed first state of
the *uncontrolled* dynamics (6.28) observed through pseudo-measurements y_k = μ (6.54–6.55):

* CUF (Algorithm 1): one fixed interval per hitting time τ_i = 1 … 10 s, noise (6.56–6.57)
  with the last measurement exact (η_N = 0); the controls are averaged with equal weights
  1/N_τ.  All horizons share one forward pass (:func:`urts.smooth_horizons`).
* IH (Algorithm 2): one interval [0, T], noise growing as e^{β t_k} (6.58–6.59).

Everything is batched over a leading axis: B agents (or agents × Monte Carlo runs) solve at
once.  ``x`` is each agent's state in :mod:`sdc_guidance.models.team` layout.

Two implementations of the same smoother (:data:`BACKENDS`), chosen once at import:

* ``'numba'``: :mod:`sdc_guidance.smoothing.compiled`, the model and every pass compiled
  (the default wherever numba imports);
* ``'numpy'``: :mod:`sdc_guidance.smoothing.urts` with the NumPy model (the fallback).

The environment variable ``SDC_GUIDANCE_SMOOTHER`` (``auto``, ``numba`` or ``numpy``) overrides
the choice for a process; the ``backend`` argument of the controls overrides it per call.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Optional

import numpy as np

from sdc_guidance.models.team import (FormationParameters, controlled_indices, drift, goal,
                                      measurement, state_cost)
from sdc_guidance.smoothing import urts
from sdc_guidance.smoothing.reference import reference_smooth

MODES = ('reference', 'cuf', 'ih')
BACKENDS = ('numba', 'numpy')
BACKEND_ENV = 'SDC_GUIDANCE_SMOOTHER'


def _select_backend():
    """(name, compiled module or None) from ``$SDC_GUIDANCE_SMOOTHER`` and numba's presence."""
    choice = os.environ.get(BACKEND_ENV, 'auto').strip().lower() or 'auto'
    if choice not in ('auto',) + BACKENDS:
        raise ValueError(f'{BACKEND_ENV} must be auto, numba or numpy, got {choice!r}')
    if choice == 'numpy':
        return 'numpy', None
    try:
        from sdc_guidance.smoothing import compiled
    except ImportError as exc:
        if choice == 'numba':
            raise ImportError(f'{BACKEND_ENV}=numba but the compiled smoother cannot be '
                              f'imported: {exc}') from exc
        return 'numpy', None
    return 'numba', compiled


#: The implementation the controls use unless told otherwise: 'numba' or 'numpy'.
BACKEND, _compiled = _select_backend()


def _backend(backend: Optional[str]) -> str:
    """``backend`` checked (None: :data:`BACKEND`); 'numba' imports the compiled smoother."""
    global _compiled
    backend = BACKEND if backend is None else backend
    if backend not in BACKENDS:
        raise ValueError(f'backend must be one of {BACKENDS}, got {backend!r}')
    if backend == 'numba' and _compiled is None:
        from sdc_guidance.smoothing import compiled as _compiled   # ImportError without numba
    return backend


def warm_up(backend: Optional[str] = None) -> float:
    """Compile (or load from numba's cache) the smoother of ``backend`` so that the first control
    is not late; returns the seconds it took (0 for the NumPy path)."""
    if _backend(backend) == 'numba':
        return _compiled.warm_up()
    return 0.0


@dataclass
class FormationProblem:
    """The smoothing problem (6.54)–(6.59) of a batch of agents with M neighbours each.

    Parameters
    ----------
    params : FormationParameters
    delta : ndarray, shape (B, M)
        Nominal distances δ_m of each agent's neighbours, m.
    """

    params: FormationParameters
    delta: np.ndarray

    def __post_init__(self):
        self.delta = np.atleast_2d(np.asarray(self.delta, float))
        self.m = self.delta.shape[-1]
        self.n = 2 + 4 * self.m
        self.weights = urts.SigmaWeights(self.n)
        self.controlled = controlled_indices(self.m)

    # batched model: X (B, S, n)
    def fx(self, X: np.ndarray) -> np.ndarray:
        """Euler step of the uncontrolled drift (6.54) without noise."""
        return X + self.params.dt * drift(X, self.delta[:, None, :], self.params.gains)

    def hx(self, X: np.ndarray) -> np.ndarray:
        return measurement(X)

    def z(self) -> np.ndarray:
        """μ (6.16) per agent, shape (B, 3 M)."""
        return goal(self.delta)

    def forward_pass(self, x0: np.ndarray, Q: np.ndarray, R: np.ndarray, update_last: bool,
                     backend: Optional[str] = None) -> urts.ForwardPass:
        """:func:`urts.forward_pass` of this model from x0 (B, n), by ``backend``."""
        if _backend(backend) == 'numba':
            return _compiled.formation_forward_pass(x0, self.delta, self.params.gains,
                                                    self.params.dt, Q, R, self.z(),
                                                    self.weights, update_last)
        return urts.forward_pass(self.fx, self.hx, x0, Q, R, self.z(), self.weights,
                                 update_last=update_last)

    def noise(self, steps: int, beta: float):
        """Q (steps, n, n) of ε_k (6.56 / 6.58) and R (steps, p, p) of η_{k+1} (6.57 / 6.59)."""
        p = self.params
        t = p.dt * np.arange(steps + 1)
        Q = np.zeros((steps, self.n, self.n))
        idx = np.arange(self.n)
        Q[:, idx, idx] = p.dt * p.noise_diagonal(self.m)[None, :] * np.exp(beta * t[:-1, None])
        r = p.lam / (p.dt * p.q) * np.exp(beta * t[1:])
        R = r[:, None, None] * np.eye(3 * self.m)[None]
        return Q, R

    def correction(self, x0: np.ndarray, first: np.ndarray) -> np.ndarray:
        """u = (E{x̃_1} − x)/Δt − f(x) on the controlled components, shape (..., 2 + 2M)."""
        step = self.fx(x0[:, None, :])[:, 0]
        u = (first - (step if first.ndim == 2 else step[:, None, :])) / self.params.dt
        return u[..., self.controlled]

    def action(self, traj: np.ndarray, steps: np.ndarray, beta: float) -> np.ndarray:
        """Action S of (6.37)/(6.51) along smoothed trajectories (..., K + 1, n) truncated at
        N_i: how likely each horizon's path is (lower = likelier); shape (...,)."""
        p = self.params
        K = traj.shape[-2] - 1
        t = p.dt * np.arange(K + 1)
        delta = self.delta.reshape(self.delta.shape[:1] + (1,) * (traj.ndim - 3) + (1, -1))
        k_cost = state_cost(traj[..., 1:, :], delta, p.q) * np.exp(-beta * t[1:])
        nxt = traj[..., :-1, :] + p.dt * drift(traj[..., :-1, :], delta, p.gains)
        inc = (traj[..., 1:, :] - nxt)[..., self.controlled]
        var = p.dt * p.noise_diagonal(self.m)[self.controlled] * np.exp(beta * t[:-1, None])
        kin = 0.5 * np.sum(inc * inc / var, -1)
        total = p.dt / (2 * p.lam) * k_cost + kin
        mask = np.arange(1, K + 1) <= np.asarray(steps)[..., None]
        return np.sum(np.where(mask, total, 0.0), -1)


@dataclass
class Correction:
    """Result of one batched solve.

    Attributes
    ----------
    u : ndarray, shape (B, 2 + 2M)
        Corrections [ω, a, ω_1, a_1, …] (rad/s, m/s²); the agent applies u[:, :2], the rest
        are the controls it assumes for its neighbours.
    trajectory : ndarray, shape (B, K + 1, n), optional
        Predicted smoothed trajectory (CUF: of the likeliest horizon).
    horizon : ndarray, shape (B,), optional
        CUF: the hitting time τ_i whose smoothed path has the least action, s (diagnostic;
        the control itself averages all horizons as Algorithm 1 does).
    """

    u: np.ndarray
    trajectory: Optional[np.ndarray] = None
    horizon: Optional[np.ndarray] = None

    @property
    def omega(self) -> np.ndarray:
        return self.u[:, 0]

    @property
    def a(self) -> np.ndarray:
        return self.u[:, 1]


def cuf_steps(params: FormationParameters) -> np.ndarray:
    return np.array([int(round(t / params.dt)) for t in params.cuf_horizons])


def cuf_control(x0: np.ndarray, delta: np.ndarray, params: FormationParameters,
                trajectories: bool = False, backend: Optional[str] = None) -> Correction:
    """Control until formation, Algorithm 1 (6.42): average over τ_i of the smoothed
    corrections.  x0 (B, n), delta (B, M); ``backend`` in :data:`BACKENDS` (default
    :data:`BACKEND`)."""
    backend = _backend(backend)
    x0 = np.atleast_2d(np.asarray(x0, float))
    prob = FormationProblem(params, np.broadcast_to(delta, (x0.shape[0], np.shape(delta)[-1])))
    steps = cuf_steps(params)
    K = int(steps.max())
    Q, R = prob.noise(K, 0.0)
    fp = prob.forward_pass(x0, Q, R, False, backend)
    smooth_horizons = _compiled.smooth_all_horizons if backend == 'numba' \
        else urts.smooth_horizons
    if trajectories:
        first, traj = smooth_horizons(fp, steps, trajectories=True)
    else:
        first, traj = smooth_horizons(fp, steps), None
    u = prob.correction(x0, first).mean(axis=1)
    if not trajectories:
        return Correction(u)
    best = np.argmin(prob.action(traj, steps, 0.0), axis=1)
    rows = np.arange(x0.shape[0])
    return Correction(u, traj[rows, best], np.asarray(params.cuf_horizons)[best])


def ih_control(x0: np.ndarray, delta: np.ndarray, params: FormationParameters,
               trajectories: bool = False, backend: Optional[str] = None) -> Correction:
    """Discounted infinite horizon, Algorithm 2 (6.52), horizon T with growing noise."""
    backend = _backend(backend)
    x0 = np.atleast_2d(np.asarray(x0, float))
    prob = FormationProblem(params, np.broadcast_to(delta, (x0.shape[0], np.shape(delta)[-1])))
    K = int(round(params.horizon / params.dt))
    Q, R = prob.noise(K, params.beta)
    fp = prob.forward_pass(x0, Q, R, True, backend)
    xs = (_compiled.smooth_pass if backend == 'numba' else urts.smooth)(fp)
    return Correction(prob.correction(x0, xs[:, 1]), xs if trajectories else None)


def control(mode: str, x0: np.ndarray, delta: np.ndarray, params: FormationParameters,
            trajectories: bool = False, backend: Optional[str] = None) -> Correction:
    """Correction for ``mode`` in :data:`MODES` ('reference' = zero)."""
    if mode == 'cuf':
        return cuf_control(x0, delta, params, trajectories, backend)
    if mode == 'ih':
        return ih_control(x0, delta, params, trajectories, backend)
    if mode == 'reference':
        x0 = np.atleast_2d(x0)
        m = np.shape(delta)[-1]
        return Correction(np.zeros((x0.shape[0], 2 + 2 * m)))
    raise ValueError(f'mode must be one of {MODES}, got {mode!r}')


# ------------------------------------------------------------------ filterpy reference versions
def _single(prob: FormationProblem):
    fx = lambda x: prob.fx(x[None, None, :])[0, 0]      # noqa: E731
    hx = lambda x: prob.hx(x[None, None, :])[0, 0]      # noqa: E731
    return fx, hx


def reference_cuf_control(x0: np.ndarray, delta: np.ndarray,
                          params: FormationParameters) -> np.ndarray:
    """:func:`cuf_control` of one agent with filterpy, one full smoother per horizon.
    Returns u, shape (2 + 2M,)."""
    prob = FormationProblem(params, np.asarray(delta, float)[None])
    fx, hx = _single(prob)
    us = []
    for steps in cuf_steps(params):
        Q, R = prob.noise(int(steps), 0.0)
        xs, _ = reference_smooth(fx, hx, np.asarray(x0, float), Q, R, prob.z()[0],
                                 prob.weights, R_last=np.zeros_like(R[0]))
        us.append(prob.correction(np.asarray(x0, float)[None], xs[1][None])[0])
    return np.mean(us, axis=0)


def reference_ih_control(x0: np.ndarray, delta: np.ndarray,
                         params: FormationParameters) -> np.ndarray:
    """:func:`ih_control` of one agent with filterpy.  Returns u, shape (2 + 2M,)."""
    prob = FormationProblem(params, np.asarray(delta, float)[None])
    fx, hx = _single(prob)
    K = int(round(params.horizon / params.dt))
    Q, R = prob.noise(K, params.beta)
    xs, _ = reference_smooth(fx, hx, np.asarray(x0, float), Q, R, prob.z()[0], prob.weights)
    return prob.correction(np.asarray(x0, float)[None], xs[1][None])[0]
