"""Self-triggered inter-execution times of Anderson (dissertation ch. 7).

All functions are ROS-free, vectorised over the last sampled state norm
``x = |x_i|`` (scalar or any-shaped array, dimensionless state units) and
return inter-execution times ``tau_i`` in seconds (time unit of the SDE).

Rules implemented
-----------------
* :func:`tau_ab` -- Theorem 7.4.1, moment bounds A, B (eqs. 7.28-7.29), rule
  (7.39) or (7.50) depending on :attr:`TriggerParams.placement`.
* :func:`tau_cd` -- Theorem 7.4.2, moment bounds C, D (eqs. 7.33-7.34), rule
  (7.45)/(7.51).
* :func:`tau_periodic` -- the periodic rule of section 7.5.1 (C/D, d_alpha=0).
* :func:`lower_bound_ab`, :func:`lower_bound_cd` -- the analytic lower bounds
  (7.44), (7.48), in a corrected form (see below).

With the identity alpha_v and lambda_c (the default, and the dissertation's choice in both examples)
:func:`tau_ab` and :func:`tau_cd` use the closed form / Newton solver of
:mod:`sdc_guidance.trigger.solver` (a few microseconds per sample); other class-K functions go
through the vectorised bisection in log(tau) below.

Placement of d_alpha
--------------------
(7.39) reads ``lambda_c(A) <= theta * alpha_v(B + d_alpha)`` ("inside"),
(7.50)/(7.45) read ``lambda_c(A) <= theta * alpha_v(B) + d_alpha``
("outside").  With the section 7.5.1 numbers (K = 7.5025, theta = 0.0028,
d_alpha = 1) the "inside" rule gives tau between 4.7e-5 s (|x|->inf) and
9.3e-5 s (|x| -> 0), two orders of magnitude below the reported mean
tau = 0.0104 s, whereas the "outside" rule gives 6.8e-4 s at |x| = 5 and
0.0154 s at |x| -> 0, matching the reported means (see the tests).  The
default is therefore ``placement="outside"``.

Corrections to the printed formulas
-----------------------------------
* (7.48) prints the prefactor ``1/(4 + 3 sqrt(L_m))``; inverting (7.33)-(7.34)
  gives ``1/(4 sqrt(L_m) + 3 L_m)``, which is used here.
* (7.44)/(7.48) use the same level kappa on both sides of the rule, which
  bounds tau only if theta = 1.  Here the A- (C-) side level is kappa and the
  B- (D-) side level is the one at which the right-hand side of the rule
  equals kappa, which makes the bound valid for every theta (it reduces to the
  printed formula with kappa replaced by kappa/theta in the second term).
* The periodic formula of section 7.5.1 prints ``(1-theta)^2`` as the first
  term of the numerator; solving ``C <= theta D`` gives ``(1-theta)``.  Only
  the corrected form reproduces the reported 3.5e-5 s (printed: 2.4e-5 s).
* ``E|x|^2 >= max(B, 0)`` (and ``max(D, 0)``), because the second moment is
  non-negative and alpha_v is only defined on [0, inf); the clipped bound is
  used inside alpha_v.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

__all__ = [
    'identity',
    'TriggerParams',
    'A_bound',
    'B_bound',
    'C_bound',
    'D_bound',
    'cd_rate',
    'tau_ab',
    'tau_cd',
    'tau_periodic',
    'lower_bound_ab',
    'lower_bound_cd',
]

_PLACEMENTS = ('outside', 'inside')


def identity(v):
    """Identity class-K function ``v -> v`` (default alpha_v and lambda_c)."""
    return v


@dataclass(frozen=True)
class TriggerParams:
    """Parameters of the self-triggering rules.

    Parameters
    ----------
    K : float
        Monotone-growth constant of (7.10), 1/s, > 0.
    L_m : float
        Local Lipschitz constant of (7.11), 1/s^2 (squared-norm form), > 0.
    theta : float
        Error/state trade-off of (7.24), 0 < theta < 1, dimensionless.
    theta_d : float
        Disturbance weight of (7.24); enters only through the user's choice of
        ``d_alpha`` (e.g. ``d_alpha = theta_d sigma^2 / theta`` in sec. 7.5.1).
        Kept for bookkeeping, see :meth:`disturbance_offset`.
    d_alpha : float
        Offset of the rules (7.39)/(7.45)/(7.50), state-units^2, >= 0.
        Theorem 7.4.1 needs ``d_alpha > 0``.
    alpha_v : callable
        Convex class-K function of (7.37), applied element-wise to arrays.
    lambda_c : callable
        Concave class-K function of (7.38), applied element-wise to arrays.
    placement : {"outside", "inside"}
        ``"outside"``: ``lambda_c(A) <= theta alpha_v(B) + d_alpha`` (eq. 7.50,
        7.45); ``"inside"``: ``lambda_c(A) <= theta alpha_v(B + d_alpha)``
        (eq. 7.39).  Applies to both the A/B and C/D rules.
    """

    K: float
    L_m: float
    theta: float
    theta_d: float = 0.0
    d_alpha: float = 1.0
    alpha_v: Callable = field(default=identity, compare=False)
    lambda_c: Callable = field(default=identity, compare=False)
    placement: str = 'outside'

    def __post_init__(self):
        if not self.K > 0:
            raise ValueError(f'K must be > 0, got {self.K}')
        if not self.L_m > 0:
            raise ValueError(f'L_m must be > 0, got {self.L_m}')
        if not 0 < self.theta < 1:
            raise ValueError(f'theta must be in (0, 1), got {self.theta}')
        if not self.d_alpha >= 0:
            raise ValueError(f'd_alpha must be >= 0, got {self.d_alpha}')
        if self.placement not in _PLACEMENTS:
            raise ValueError(f'placement must be one of {_PLACEMENTS}')

    @property
    def is_identity(self) -> bool:
        """True when both alpha_v and lambda_c are the identity."""
        return self.alpha_v is identity and self.lambda_c is identity

    def disturbance_offset(self) -> float:
        """``theta_d d = theta alpha_v(2 d_alpha) / 2`` of eq. (7.40)."""
        return float(self.theta * self.alpha_v(2.0 * self.d_alpha) / 2.0)


# --------------------------------------------------------------------------
# Moment bounds (Lemmas 7.4.1, 7.4.2)
# --------------------------------------------------------------------------
def A_bound(x, tau, K):
    """Upper bound on E|e(t_i + tau)|^2, eq. (7.28).

    Parameters
    ----------
    x : array_like
        Sampled state norm |x_i| (any shape), state units.
    tau : array_like
        Elapsed time since the sample, s, broadcastable with ``x``.
    K : float
        Monotone-growth constant, 1/s.

    Returns
    -------
    ndarray
        ``(2 x^2 + 1)/3 (exp(12 K tau) - 1)``, state-units^2.
    """
    x = np.asarray(x, dtype=float)
    return (2.0 * x * x + 1.0) / 3.0 * np.expm1(12.0 * K * np.asarray(tau, dtype=float))


def B_bound(x, tau, K):
    """Lower bound on E|x(t_i + tau)|^2, eq. (7.29) (may be negative).

    Returns ``(5 x^2 + 1)/3 exp(-6 K tau) - (2 x^2 + 1)/3``; same shapes and
    units as :func:`A_bound`.
    """
    x = np.asarray(x, dtype=float)
    x2 = x * x
    return (5.0 * x2 + 1.0) / 3.0 * np.exp(-6.0 * K * np.asarray(tau, dtype=float)) - (
        2.0 * x2 + 1.0
    ) / 3.0


def cd_rate(L_m):
    """Exponential rate ``4 sqrt(L_m) + 3 L_m`` (1/s) of eqs. (7.33)-(7.34)."""
    r = np.sqrt(L_m)
    return 4.0 * r + 3.0 * L_m


def C_bound(x, tau, L_m):
    """Upper bound on E|e(t_i + tau)|^2 when f(0,0)=g(0,0)=0, eq. (7.33).

    Returns ``2 x^2 (1 + sqrt L_m)/(4 + 3 sqrt L_m) (exp(r tau) - 1)`` with
    ``r = 4 sqrt(L_m) + 3 L_m``; shapes as in :func:`A_bound`.
    """
    x = np.asarray(x, dtype=float)
    r = np.sqrt(L_m)
    return 2.0 * x * x * (1.0 + r) / (4.0 + 3.0 * r) * np.expm1(
        cd_rate(L_m) * np.asarray(tau, dtype=float)
    )


def D_bound(x, tau, L_m):
    """Lower bound on E|x(t_i + tau)|^2 when f(0,0)=g(0,0)=0, eq. (7.34).

    Returns ``x^2/(4 + 3 sqrt L_m) ((6 + 5 sqrt L_m) exp(-r tau)
    - 2 (1 + sqrt L_m))`` (may be negative); shapes as in :func:`A_bound`.
    """
    x = np.asarray(x, dtype=float)
    r = np.sqrt(L_m)
    return (x * x) / (4.0 + 3.0 * r) * (
        (6.0 + 5.0 * r) * np.exp(-cd_rate(L_m) * np.asarray(tau, dtype=float))
        - 2.0 * (1.0 + r)
    )


# --------------------------------------------------------------------------
# Generic vectorised root finder for g(tau) = lambda_c(upper) - rhs(lower)
# --------------------------------------------------------------------------
def _gap(x, tau, p: TriggerParams, upper, lower):
    """g(x, tau) = lambda_c(upper) - RHS(lower); increasing in tau."""
    up = p.lambda_c(upper(x, tau))
    low = np.maximum(lower(x, tau), 0.0)
    if p.placement == 'outside':
        rhs = p.theta * p.alpha_v(low) + p.d_alpha
    else:
        rhs = p.theta * p.alpha_v(low + p.d_alpha)
    return up - rhs


def _solve_first_crossing(x, p, upper, lower, tau_guess, rtol=1e-12, max_expand=2000):
    """Vectorised root of the strictly increasing g(tau) on tau > 0.

    Works in u = log(tau): brackets by halving/doubling from ``tau_guess``
    (a loop over iterations, never over samples), then bisects the whole
    array until every bracket is narrower than ``rtol`` in log(tau) (relative
    error <= rtol).  Returns the lower bracket end, where the rule holds.
    Entries with g(0) >= 0 must be removed by the caller.
    """
    lo = np.array(tau_guess, dtype=float, copy=True)
    hi = lo.copy()
    glo = _gap(x, lo, p, upper, lower)
    for _ in range(max_expand):  # lower end: g(lo) <= 0
        bad = glo > 0
        if not bad.any():
            break
        lo = np.where(bad, lo * 0.5, lo)
        glo = np.where(bad, _gap(x, lo, p, upper, lower), glo)
    else:  # pragma: no cover - would need tau < 2**-2000
        raise RuntimeError('could not bracket tau from below')
    hi = np.where(glo < 0, lo, lo * 2.0)
    ghi = _gap(x, hi, p, upper, lower)
    for _ in range(max_expand):  # upper end: g(hi) > 0
        bad = ghi <= 0
        if not bad.any():
            break
        lo = np.where(bad, hi, lo)
        glo = np.where(bad, ghi, glo)
        hi = np.where(bad, hi * 2.0, hi)
        ghi = np.where(bad, _gap(x, hi, p, upper, lower), ghi)
    else:
        raise RuntimeError('could not bracket tau from above (rule never violated)')
    llo, lhi = np.log(lo), np.log(hi)
    n_iter = int(np.ceil(np.log2(max(float(np.max(lhi - llo)), rtol) / rtol)))
    for _ in range(n_iter):
        m = 0.5 * (llo + lhi)
        below = _gap(x, np.exp(m), p, upper, lower) <= 0
        llo = np.where(below, m, llo)
        lhi = np.where(below, lhi, m)
    return np.exp(llo)  # largest tau (to rtol) at which the rule still holds


def _prepare(x):
    x = np.asarray(x, dtype=float)
    if np.any(~np.isfinite(x)) or np.any(x < 0):
        raise ValueError('|x_i| must be finite and >= 0')
    return x


# --------------------------------------------------------------------------
# Theorem 7.4.1
# --------------------------------------------------------------------------
def tau_ab(x, params: TriggerParams, rtol: float = 1e-12):
    """Inter-execution time of Theorem 7.4.1 (A/B rule).

    ``tau_i`` is the first crossing (largest tau for which the rule still
    holds) of ``lambda_c(A(|x_i|, tau)) <= theta alpha_v(B(|x_i|, tau)) +
    d_alpha`` (placement "outside", eq. 7.50) or ``<= theta alpha_v(B +
    d_alpha)`` (placement "inside", eq. 7.39), with B clipped at 0.

    Parameters
    ----------
    x : array_like
        Sampled state norm(s) |x_i| >= 0, any shape, state units.
    params : TriggerParams
        Rule parameters; ``d_alpha`` must be > 0 (Theorem 7.4.1).
    rtol : float
        Relative tolerance of the bisection on tau, used only for non-identity alpha_v or
        lambda_c; with the identity (the default) the fast solver of
        :mod:`sdc_guidance.trigger.solver` is used, exact to ~1e-12.

    Returns
    -------
    ndarray
        tau_i in seconds, same shape as ``x``, finite and > 0.

    Notes
    -----
    Limits (identity alpha_v, lambda_c), with ``E = exp(6 K tau)``:
    |x| -> 0: ``(E^2-1)/3 = theta (E^-1 - 1)/3 + d_alpha`` ("outside") or
    ``= theta ((E^-1 - 1)/3 + d_alpha)`` ("inside"); |x| -> inf (both):
    ``2 (E^2 - 1) = theta (5/E - 2)``.  Both limits are strictly positive, so
    tau_i is bounded away from 0 uniformly in |x_i|.
    """
    if not params.d_alpha > 0:
        raise ValueError('Theorem 7.4.1 requires d_alpha > 0 (otherwise tau -> 0 as |x| -> 0)')
    x = _prepare(x)
    if params.is_identity:  # closed form / monotone Newton, exact to ~1e-12 (solver.py)
        from .solver import InterExecutionRule
        return InterExecutionRule(params, 'ab').tau(x)
    guess = np.full(x.shape, 1.0 / (12.0 * params.K))
    up = lambda xx, t: A_bound(xx, t, params.K)  # noqa: E731
    low = lambda xx, t: B_bound(xx, t, params.K)  # noqa: E731
    if np.any(_gap(x, np.zeros_like(x), params, up, low) >= 0):
        raise ValueError('rule violated at tau = 0; check alpha_v/lambda_c (class K required)')
    return _solve_first_crossing(x, params, up, low, guess, rtol=rtol)


# --------------------------------------------------------------------------
# Theorem 7.4.2 and the periodic rule
# --------------------------------------------------------------------------
def tau_periodic(params: TriggerParams):
    """Periodic inter-execution time of section 7.5.1 (C/D rule, d_alpha=0).

    Solves ``C(|x|, tau) <= theta D(|x|, tau)`` (identity alpha_v, lambda_c),
    which is independent of |x|:

    ``tau = ln(((1-theta) + sqrt((1-theta)^2 + 2 theta (6+5 sqrt L_m)/(1+sqrt L_m)))/2)
    / (4 sqrt L_m + 3 L_m)``.

    (The dissertation prints ``(1-theta)^2`` as the first term, a typo: see module
    docstring.)  Only ``L_m`` and ``theta`` of ``params`` are used.

    Returns
    -------
    float
        tau in seconds, > 0.
    """
    th = params.theta
    r = np.sqrt(params.L_m)
    s = (6.0 + 5.0 * r) / (1.0 + r)
    E = 0.5 * ((1.0 - th) + np.sqrt((1.0 - th) ** 2 + 2.0 * th * s))
    return float(np.log(E) / cd_rate(params.L_m))


def tau_cd(x, params: TriggerParams, rtol: float = 1e-12):
    """Inter-execution time of Theorem 7.4.2 (C/D rule, eqs. 7.45/7.51).

    First crossing of ``lambda_c(C(|x_i|, tau)) <= theta alpha_v(D(|x_i|, tau))
    + d_alpha`` (placement "outside", as printed in 7.45) or ``<= theta
    alpha_v(D + d_alpha)`` ("inside"), D clipped at 0.

    Parameters
    ----------
    x : array_like
        Sampled state norm(s) |x_i| >= 0, any shape, state units.
    params : TriggerParams
        Rule parameters; ``d_alpha >= 0``.
    rtol : float
        Relative tolerance of the bisection (non-identity alpha_v or lambda_c only; see
        :func:`tau_ab`).

    Returns
    -------
    ndarray
        tau_i in seconds, same shape as ``x``, > 0.

    Notes
    -----
    * |x| -> inf: tau -> :func:`tau_periodic` (for identity functions).
    * |x| -> 0 with d_alpha > 0: tau grows like
      ``ln(d_alpha / |x|^2) / (4 sqrt L_m + 3 L_m)`` without bound; at exactly
      |x_i| = 0 the rule never triggers and ``inf`` is returned (the trivial
      solution stays at 0 since f(0,0) = g(0,0) = 0).
    * d_alpha = 0 with identity functions: the rule is homogeneous in |x|, and
      :func:`tau_periodic` is returned for every entry (including |x| = 0, by
      continuity).  With non-identity functions and d_alpha = 0, |x| = 0 is
      rejected (Theorem 7.4.2 assumes |x_i| > 0).
    """
    x = _prepare(x)
    if params.d_alpha == 0 and params.is_identity:
        return np.full(x.shape, tau_periodic(params))
    if params.is_identity:  # closed form (a quadratic in exp(rate tau)), see solver.py
        from .solver import InterExecutionRule
        return InterExecutionRule(params, 'cd').tau(x)
    zero = x == 0
    if params.d_alpha == 0 and np.any(zero):
        raise ValueError('Theorem 7.4.2 with d_alpha = 0 requires |x_i| > 0')
    out = np.full(x.shape, np.inf)
    xs = x[~zero]
    if xs.size:
        up = lambda xx, t: C_bound(xx, t, params.L_m)  # noqa: E731
        low = lambda xx, t: D_bound(xx, t, params.L_m)  # noqa: E731
        if np.any(_gap(xs, np.zeros_like(xs), params, up, low) >= 0):
            raise ValueError('rule violated at tau = 0; check alpha_v/lambda_c')
        guess = np.full(xs.shape, 1.0 / cd_rate(params.L_m))
        out[~zero] = _solve_first_crossing(xs, params, up, low, guess, rtol=rtol)
    return out


# --------------------------------------------------------------------------
# Analytic lower bounds (7.44), (7.48), corrected
# --------------------------------------------------------------------------
def _require_identity(params):
    if not params.is_identity:
        raise ValueError('analytic lower bounds are implemented for identity alpha_v, lambda_c')


def _levels(x2, params, q):
    """Level kappa on the A/C side and matching level on the B/D side."""
    if not 0 < q < 1:
        raise ValueError('q must be in (0, 1)')
    th, da = params.theta, params.d_alpha
    if params.placement == 'outside':
        kappa = q * (th * x2 + da)  # in (0, theta |x|^2 + d_alpha)
        lower_level = (kappa - da) / th  # B (or D) such that theta B + d = kappa
    else:
        kappa = q * th * (x2 + da)  # in (0, theta (|x|^2 + d_alpha))
        lower_level = kappa / th - da  # B (or D) such that theta (B + d) = kappa
    return kappa, lower_level


def lower_bound_ab(x, params: TriggerParams, q: float = 0.5):
    """Analytic lower bound on :func:`tau_ab`, eq. (7.44) in corrected form.

    With ``kappa = q * RHS(|x_i|, 0)`` (``0 < q < 1``), tau_i is at least the
    smaller of the time at which A reaches kappa and the time at which the
    right-hand side of the rule falls to kappa:

    ``tau >= ln(1 + 3 kappa/(2x^2+1))/(12K)  ^  -ln(1 - 3 (x^2 - b)/(5x^2+1))/(6K)``

    with ``b`` the B-level at which the RHS equals kappa (``b = kappa/theta -
    d_alpha`` for "inside", ``(kappa - d_alpha)/theta`` for "outside"); the
    second term is ``+inf`` when B never falls to ``b``.

    Parameters
    ----------
    x : array_like
        |x_i| >= 0, any shape.
    params : TriggerParams
        Identity alpha_v, lambda_c; d_alpha > 0.
    q : float
        Position of kappa between 0 and the RHS at tau = 0.

    Returns
    -------
    ndarray
        Lower bound in seconds, > 0 and finite; tends to positive constants as
        |x| -> 0 and |x| -> inf.
    """
    _require_identity(params)
    if not params.d_alpha > 0:
        raise ValueError('Theorem 7.4.1 requires d_alpha > 0')
    x = _prepare(x)
    x2 = x * x
    kappa, b = _levels(x2, params, q)
    t1 = np.log1p(3.0 * kappa / (2.0 * x2 + 1.0)) / (12.0 * params.K)
    arg = 1.0 - 3.0 * (x2 - b) / (5.0 * x2 + 1.0)
    with np.errstate(divide='ignore', invalid='ignore'):
        t2 = np.where(arg > 0, -np.log(np.where(arg > 0, arg, 1.0)) / (6.0 * params.K), np.inf)
    return np.minimum(t1, t2)


def lower_bound_cd(x, params: TriggerParams, q: float = 0.5):
    """Analytic lower bound on :func:`tau_cd`, eq. (7.48) in corrected form.

    With ``kappa = q * RHS(|x_i|, 0)`` and ``r = sqrt(L_m)``:

    ``tau >= ln(1 + (4+3r)/(2+2r) kappa/x^2) / (4r + 3L_m)
    ^ -ln(1 - (4+3r)/(6+5r) (x^2 - b)/x^2) / (4r + 3L_m)``

    with ``b`` the D-level at which the RHS equals kappa (see
    :func:`lower_bound_ab`); the printed (7.48) has the prefactor
    ``1/(4+3r)`` and ``b = kappa - d_alpha``, both corrected here.

    Parameters
    ----------
    x : array_like
        |x_i| > 0 (entries equal to 0 give ``inf`` if d_alpha > 0).
    params : TriggerParams
        Identity alpha_v, lambda_c.
    q : float
        Position of kappa between 0 and the RHS at tau = 0.

    Returns
    -------
    ndarray
        Lower bound in seconds, > 0; equals a positive |x|-independent
        constant if d_alpha = 0 and grows like ln(1/|x|^2) as |x| -> 0 when
        d_alpha > 0.
    """
    _require_identity(params)
    x = _prepare(x)
    x2 = x * x
    r = np.sqrt(params.L_m)
    rate = cd_rate(params.L_m)
    kappa, b = _levels(x2, params, q)
    with np.errstate(divide='ignore', invalid='ignore'):
        if params.d_alpha == 0:
            # kappa = q theta x^2 and b = q x^2 for both placements
            ratio_k = np.full(x.shape, q * params.theta)  # kappa / x^2
            ratio_b = np.full(x.shape, 1.0 - q)  # (x^2 - b) / x^2
        else:
            ratio_k = np.where(x2 > 0, kappa / np.where(x2 > 0, x2, 1.0), np.inf)
            ratio_b = np.where(x2 > 0, (x2 - b) / np.where(x2 > 0, x2, 1.0), -np.inf)
        t1 = np.log1p((4.0 + 3.0 * r) / (2.0 + 2.0 * r) * ratio_k) / rate
        arg = 1.0 - (4.0 + 3.0 * r) / (6.0 + 5.0 * r) * ratio_b
        t2 = np.where(arg > 0, -np.log(np.where(arg > 0, arg, 1.0)) / rate, np.inf)
    return np.minimum(t1, t2)
