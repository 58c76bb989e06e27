"""The fast inter-execution-time solver against a bracketing root finder (the dissertation's
Theorems 7.4.1,
7.4.2): exact to 1e-9 relative, the rule holds at tau and fails just after it, tau > 0 from
|x_i| -> 0 to |x_i| -> inf, scalar and vectorised paths agree.  Speed: bench/trigger_tau.py."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from sdc_guidance.trigger.analytic import (A_bound, B_bound, C_bound, D_bound, TriggerParams,
                                           cd_rate, tau_ab, tau_cd, tau_periodic)
from sdc_guidance.trigger.solver import ROUND_DOWN, InterExecutionRule

LIN = TriggerParams(K=7.5025, L_m=34.0, theta=0.0028, theta_d=0.28, d_alpha=1.0)
CART = TriggerParams(K=0.25, L_m=1.0, theta=0.009, d_alpha=1.0)
# far from the dissertation's numbers too: theta near 1 (C/D side not convex), tiny and large
# d_alpha
OTHER = [TriggerParams(K=1.0, L_m=2.0, theta=0.9, d_alpha=5.0),
         TriggerParams(K=1.0, L_m=2.0, theta=0.5, d_alpha=1e-6),
         TriggerParams(K=30.0, L_m=500.0, theta=0.2, d_alpha=100.0)]
CASES = [dataclasses.replace(p, placement=pl) for p in [LIN, CART, *OTHER]
         for pl in ('outside', 'inside')]
X = np.concatenate([[0.0], np.geomspace(1e-9, 1e6, 121)])


def _raw_gap(theorem, p, x, tau):
    """lambda_c(upper) - RHS(lower) from eqs. 7.28-7.29 / 7.33-7.34 as printed."""
    if theorem == 'ab':
        up, low = A_bound(x, tau, p.K), B_bound(x, tau, p.K)
    else:
        up, low = C_bound(x, tau, p.L_m), D_bound(x, tau, p.L_m)
    low = max(float(low), 0.0)
    rhs = p.theta * low + p.d_alpha if p.placement == 'outside' else p.theta * (low + p.d_alpha)
    return float(up) - rhs


def _bracketed_root(theorem, p, x):
    """tau by Brent's method on the raw gap, bracket from doubling; machine precision."""
    hi = 1e-6
    while _raw_gap(theorem, p, x, hi) <= 0:
        hi *= 2.0
    return brentq(lambda t: _raw_gap(theorem, p, x, t), 0.0, hi, xtol=1e-300,
                  rtol=4 * np.finfo(float).eps, maxiter=500)


@pytest.mark.parametrize('p', CASES, ids=lambda p: f'K{p.K:g}-th{p.theta:g}-d{p.d_alpha:g}-'
                                                   f'{p.placement}')
@pytest.mark.parametrize('theorem', ['ab', 'cd'])
def test_fast_tau_matches_bracketing_root_finder(p, theorem):
    rule = InterExecutionRule(p, theorem)
    xs = X if theorem == 'ab' else X[1:]   # C/D at |x| = 0: inf, checked below
    fast = rule.tau(xs)
    ref = np.array([_bracketed_root(theorem, p, x) for x in xs])
    # the raw gap is evaluated with cancellation (exp(-s) - 1 for small s), so the reference
    # itself is good to ~1e-11 there; 1e-9 is the requirement of the issue
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=0)
    scalar = np.array([rule.tau_scalar(x) for x in xs])
    np.testing.assert_allclose(scalar, fast, rtol=1e-13, atol=0)


@pytest.mark.parametrize('p', CASES[:4])
@pytest.mark.parametrize('theorem', ['ab', 'cd'])
def test_rule_holds_at_tau_and_fails_just_after(p, theorem):
    rule = InterExecutionRule(p, theorem)
    for x in X[1:]:
        tau = rule.tau_scalar(x)
        assert _raw_gap(theorem, p, x, tau) <= 0.0, x              # rounded down: holds
        assert _raw_gap(theorem, p, x, tau * (1 + 1e-9)) > 0.0, x  # the first crossing


def test_tau_positive_from_zero_to_huge_norms():
    """Theorem 7.4.1: tau > 0 uniformly, with finite positive limits at |x| = 0 and
    |x| -> inf (closed forms of analytic.tau_ab's notes); Theorem 7.4.2: tau -> the periodic
    time as |x| -> inf and grows without bound as |x| -> 0 (inf at 0)."""
    huge = np.array([1e6, 1e100, 1e300])
    for p in (LIN, CART):
        ab = InterExecutionRule(p, 'ab')
        t = ab.tau(np.concatenate([X, huge]))
        assert np.all(np.isfinite(t)) and np.all(t > 0)
        assert ab.tau_scalar(0.0) == pytest.approx(math.log1p(3 * p.d_alpha) / (12 * p.K),
                                                   rel=1e-11)
        # 2 (E^2 - 1) = theta (5/E - 2), E = exp(6 K tau): the |x| -> inf limit
        r = np.roots([2.0, 0.0, 2.0 * p.theta - 2.0, -5.0 * p.theta])
        e = r[(np.abs(r.imag) < 1e-12) & (r.real > 1)].real.min()
        assert ab.tau_scalar(1e300) == pytest.approx(math.log(e) / (6 * p.K), rel=1e-9)
    cd = InterExecutionRule(LIN, 'cd')
    assert cd.tau_scalar(0.0) == math.inf and cd.tau(np.array([0.0]))[0] == math.inf
    t = cd.tau(np.geomspace(1e-300, 1e300, 61))
    assert np.all(np.isfinite(t)) and np.all(t > 0) and np.all(np.diff(t) <= 0)
    assert cd.tau_scalar(1e300) == pytest.approx(tau_periodic(LIN), rel=1e-9)


def test_periodic_rule_and_analytic_wrappers_use_the_fast_path():
    p0 = dataclasses.replace(LIN, d_alpha=0.0)
    rule = InterExecutionRule(p0, 'cd')
    np.testing.assert_allclose(rule.tau(X), tau_periodic(LIN) * (1 - ROUND_DOWN), rtol=1e-13)
    assert rule.tau_scalar(0.0) == pytest.approx(tau_periodic(LIN), rel=1e-11)
    np.testing.assert_array_equal(tau_ab(X, LIN), InterExecutionRule(LIN, 'ab').tau(X))
    np.testing.assert_array_equal(tau_cd(X[1:], LIN), InterExecutionRule(LIN, 'cd').tau(X[1:]))
    assert tau_ab(2.0, LIN).shape == () and rule.tau(np.ones((2, 3))).shape == (2, 3)


def test_rejects_what_it_cannot_solve():
    with pytest.raises(ValueError, match='identity'):
        InterExecutionRule(dataclasses.replace(LIN, alpha_v=np.square), 'ab')
    with pytest.raises(ValueError, match='d_alpha > 0'):
        InterExecutionRule(dataclasses.replace(LIN, d_alpha=0.0), 'ab')
    with pytest.raises(ValueError):
        InterExecutionRule(LIN, 'xy')
    rule = InterExecutionRule(LIN, 'ab')
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            rule.tau_scalar(bad)
        with pytest.raises(ValueError):
            rule.tau(np.array([1.0, bad]))


def test_cd_rate_scaling():
    """tau scales as 1/(4 sqrt L_m + 3 L_m) at fixed normalised coefficients: a check that
    the time unit is carried through (s = rate tau)."""
    p = dataclasses.replace(LIN, d_alpha=0.0)
    q = dataclasses.replace(p, L_m=4 * LIN.L_m)
    ratio = (InterExecutionRule(p, 'cd').tau_scalar(1.0)
             / InterExecutionRule(q, 'cd').tau_scalar(1.0))
    # only the rate and beta = (6 + 5 r)/(2 + 2 r) change with L_m; compare with the closed form
    assert ratio == pytest.approx(tau_periodic(p) / tau_periodic(q), rel=1e-11)
    assert cd_rate(q.L_m) > cd_rate(p.L_m)
