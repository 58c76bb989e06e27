"""Fast inter-execution times tau_i(|x_i|) for the rules of Theorems 7.4.1 and 7.4.2.

The self-triggered loop must compute tau_i in far less time than tau_i itself (the dissertation's
shortest is 3.78e-4 s), so this module replaces the bisection of
:func:`sdc_guidance.trigger.analytic.tau_ab` for the dissertation's choice of identity alpha_v and
lambda_c (both examples of section 7.5) by a closed form or a few Newton steps:

* a **scalar path** (:meth:`InterExecutionRule.tau_scalar`) in plain ``math``, for a node that
  computes one tau per sample without NumPy call overhead;
* a **vectorised path** (:meth:`InterExecutionRule.tau`) for the Monte Carlo over runs.

Both solve the same normalised equation.  Divide the rule by the scale of the upper bound
(``a = (2x^2 + 1)/3`` for A, ``c = 2x^2 (1 + sqrt L_m)/(4 + 3 sqrt L_m)`` for C) and write
``s = 6 K tau`` (A/B) or ``s = (4 sqrt L_m + 3 L_m) tau`` (C/D).  Then the rule reads

    h(s) = expm1(m s) - theta max(beta e^{-s} - 1, 0) - delta  <=  0,

with m = 2 for A/B and m = 1 for C/D, ``beta = B(|x|, 0)/a + 1`` (A/B:
``(5x^2 + 1)/(2x^2 + 1)``; C/D: the constant ``(6 + 5 sqrt L_m)/(2 + 2 sqrt L_m)``), and
``delta = d_alpha / a`` (placement "outside", eqs. 7.45/7.50) or ``theta d_alpha / a``
("inside", eq. 7.39).  h is strictly increasing, negative at s = 0, and the lower bound B (D)
is clipped at 0 for ``s > ln beta``:

* if ``h(ln beta) <= 0`` the root is in the clipped part: ``s = log1p(delta)/m`` exactly;
* otherwise, for m = 1, ``w = e^s - 1`` solves ``w^2 + (1 + theta - delta) w - (delta + theta
  (beta - 1)) = 0``, taken in its cancellation-free form;
* for m = 2, h is convex on s >= 0 (``theta beta < 2.5 < 4``), so Newton's method started at the
  zero of the tangent at s = 0 (which lies right of the root) decreases monotonically to it,
  quadratically; it stops once a step is below 1e-15 s (4-5 steps for the dissertation's numbers).

The result is rounded down by :data:`ROUND_DOWN` (1e-12 relative), so that the rule still holds
at ``t_i + tau_i`` when evaluated in floating point; that is 1000 times below the required
accuracy of 1e-9 against a bracketing root finder (``test/test_trigger_solver.py``,
``bench/trigger_tau.py``).
"""
from __future__ import annotations

import math

import numpy as np

from .analytic import TriggerParams, cd_rate

__all__ = ['ROUND_DOWN', 'THEOREMS', 'InterExecutionRule']

#: Relative amount by which a computed root is rounded down (see module docstring).
ROUND_DOWN = 1e-12
#: Rules this module computes: Theorem 7.4.1 (A/B) and Theorem 7.4.2 (C/D).
THEOREMS = ('ab', 'cd')
_MAX_NEWTON = 60
_STEP_TOL = 1e-15   # relative Newton step at which the iteration has converged


class InterExecutionRule:
    """tau_i(|x_i|) of one rule and parameter set, identity alpha_v and lambda_c.

    Parameters
    ----------
    params : TriggerParams
        K (1/s), L_m (1/s^2), theta, d_alpha and placement; ``alpha_v`` and ``lambda_c`` must be
        the identity (use :func:`sdc_guidance.trigger.analytic.tau_ab` / ``tau_cd`` for others).
    theorem : {'ab', 'cd'}
        'ab': Theorem 7.4.1, bounds A, B of eqs. 7.28-7.29 (d_alpha > 0 required);
        'cd': Theorem 7.4.2, bounds C, D of eqs. 7.33-7.34 (d_alpha >= 0; d_alpha = 0 is the
        periodic rule of section 7.5.1).

    Notes
    -----
    ``rule(xnorm, t)`` makes an instance usable wherever
    :func:`sdc_guidance.trigger.simulation.simulate_self_triggered` expects a rule.
    """

    def __init__(self, params: TriggerParams, theorem: str = 'ab'):
        if theorem not in THEOREMS:
            raise ValueError(f'theorem must be one of {THEOREMS}, got {theorem!r}')
        if not params.is_identity:
            raise ValueError('the fast rule needs identity alpha_v and lambda_c; use '
                             'analytic.tau_ab / tau_cd for other class-K functions')
        if theorem == 'ab' and not params.d_alpha > 0:
            raise ValueError('Theorem 7.4.1 requires d_alpha > 0 (otherwise tau -> 0 as |x| -> 0)')
        self.params = params
        self.theorem = theorem
        self.theta = float(params.theta)
        # delta = scale * d_alpha / a: "inside" puts d_alpha under theta
        self._d = float(params.d_alpha) * (self.theta if params.placement == 'inside' else 1.0)
        if theorem == 'ab':
            self.m = 2
            self.rate = 6.0 * float(params.K)          # s = rate * tau, 1/s
        else:
            r = math.sqrt(float(params.L_m))
            self.m = 1
            self.rate = float(cd_rate(params.L_m))
            self._beta = (6.0 + 5.0 * r) / (2.0 + 2.0 * r)
            self._beta_m1 = (4.0 + 3.0 * r) / (2.0 + 2.0 * r)
            self._c_over_x2 = 2.0 * (1.0 + r) / (4.0 + 3.0 * r)   # c = x^2 * this

    # ---- normalised coefficients -------------------------------------------------------------
    def _coefficients(self, x: float) -> tuple[float, float, float]:
        """(beta, beta - 1, delta) for one |x_i| (floats); delta may be inf (C/D at x = 0)."""
        if self.m == 2:
            if x <= 1.0:
                x2 = x * x
                den = 2.0 * x2 + 1.0
                return (5.0 * x2 + 1.0) / den, 3.0 * x2 / den, 3.0 * self._d / den
            inv = 1.0 / (x * x)   # x^2 may overflow; 1/x^2 then underflows to 0 harmlessly
            den = 2.0 + inv
            return (5.0 + inv) / den, 3.0 / den, 3.0 * self._d * inv / den
        x2 = x * x
        delta = self._d / (self._c_over_x2 * x2) if x2 > 0 else math.inf
        return self._beta, self._beta_m1, delta

    # ---- scalar path ---------------------------------------------------------------------------
    def tau_scalar(self, x: float) -> float:
        """tau_i in s for one sampled norm ``x = |x_i|`` >= 0 (plain floats, no NumPy).

        Returns ``inf`` for the C/D rule at x = 0 with d_alpha > 0 (f(0,0) = g(0,0) = 0: the
        trivial solution never needs a new sample).
        """
        x = float(x)
        if not (x >= 0.0 and x < math.inf):
            raise ValueError(f'|x_i| must be finite and >= 0, got {x!r}')
        theta, m = self.theta, self.m
        if m == 1 and self._d == 0.0:
            x = 1.0   # homogeneous (periodic) rule: tau does not depend on |x|
        beta, beta_m1, delta = self._coefficients(x)
        if delta == math.inf:
            if x == 0.0:
                return math.inf
            # x^2 underflowed (|x| < ~1e-154): log1p(delta) = log(delta) to within 1/delta
            s = math.log(self._d / self._c_over_x2) - 2.0 * math.log(x)
            return s / self.rate * (1.0 - ROUND_DOWN)
        if math.expm1(m * math.log1p(beta_m1)) <= delta:
            s = math.log1p(delta) / m                    # B (D) clipped at 0: exact
        elif m == 1:
            p = 1.0 + theta - delta
            q = delta + theta * beta_m1
            root = math.sqrt(p * p + 4.0 * q)
            w = 2.0 * q / (p + root) if p > 0 else 0.5 * (root - p)
            s = math.log1p(w)
        else:
            tb = theta * beta
            s = min((theta * beta_m1 + delta) / (2.0 + tb), math.log1p(beta_m1))
            for _ in range(_MAX_NEWTON):
                e = math.exp(-s)
                h = math.expm1(2.0 * s) - theta * (beta_m1 + beta * math.expm1(-s)) - delta
                step = h / (2.0 * math.exp(2.0 * s) + tb * e)
                s -= step
                # monotone from the right, quadratic: a step this small leaves ~step^2 error,
                # and round-off would otherwise let it creep on by ulps
                if not step > _STEP_TOL * s:
                    break
        return s / self.rate * (1.0 - ROUND_DOWN)

    # ---- vectorised path -----------------------------------------------------------------------
    def tau(self, x) -> np.ndarray:
        """tau_i in s for any-shaped array of norms |x_i| >= 0; same shape, float64."""
        x = np.asarray(x, dtype=float)
        if np.any(~np.isfinite(x)) or np.any(x < 0):
            raise ValueError('|x_i| must be finite and >= 0')
        theta, m = self.theta, self.m
        if m == 1 and self._d == 0.0:
            return np.full(x.shape, self.tau_scalar(1.0))
        shape, x = x.shape, x.ravel()
        with np.errstate(divide='ignore', over='ignore', invalid='ignore'):
            if m == 2:
                small = x <= 1.0
                x2 = x * x
                inv = np.where(small, 0.0, 1.0 / np.where(small, 1.0, x2))
                den = np.where(small, 2.0 * x2 + 1.0, 2.0 + inv)
                beta = np.where(small, 5.0 * x2 + 1.0, 5.0 + inv) / den
                beta_m1 = np.where(small, 3.0 * x2, 3.0) / den
                delta = 3.0 * self._d * np.where(small, 1.0, inv) / den
            else:
                beta = np.full(x.shape, self._beta)
                beta_m1 = np.full(x.shape, self._beta_m1)
                delta = np.where(x > 0, self._d / (self._c_over_x2 * x * x), np.inf)
            clipped = np.expm1(m * np.log1p(beta_m1)) <= delta
            s = np.log1p(delta) / m
            if m == 1:   # x^2 underflowed to 0 for some |x| > 0: log1p(delta) = log(delta)
                tiny = (x > 0) & np.isinf(delta)
                s[tiny] = np.log(self._d / self._c_over_x2) - 2.0 * np.log(x[tiny])
            free = ~clipped
            if np.any(free):
                b, bm1, d = beta[free], beta_m1[free], delta[free]
                if m == 1:
                    p = 1.0 + theta - d
                    q = d + theta * bm1
                    root = np.sqrt(p * p + 4.0 * q)
                    w = np.where(p > 0, 2.0 * q / np.where(p > 0, p + root, 1.0),
                                 0.5 * (root - p))
                    s[free] = np.log1p(w)
                else:
                    s[free] = self._newton_ab(b, bm1, d)
        return (s / self.rate * (1.0 - ROUND_DOWN)).reshape(shape)

    def _newton_ab(self, beta, beta_m1, delta):
        """Monotone Newton iteration of the A/B rule on arrays (see module docstring)."""
        theta = self.theta
        tb = theta * beta
        s = np.minimum((theta * beta_m1 + delta) / (2.0 + tb), np.log1p(beta_m1))
        active = np.ones(s.shape, dtype=bool)
        for _ in range(_MAX_NEWTON):
            sa = s[active]
            h = np.expm1(2.0 * sa) - theta * (beta_m1[active] + beta[active] * np.expm1(-sa)) \
                - delta[active]
            step = h / (2.0 * np.exp(2.0 * sa) + tb[active] * np.exp(-sa))
            idx = np.flatnonzero(active)
            s[idx] = sa - step
            active[idx[~(step > _STEP_TOL * s[idx])]] = False
            if not active.any():
                break
        return s

    def __call__(self, xnorm, t=None) -> np.ndarray:
        """Rule signature of :func:`~sdc_guidance.trigger.simulation.simulate_self_triggered`."""
        return self.tau(xnorm)
