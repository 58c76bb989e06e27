"""Cost of computing one inter-execution time tau_i(|x_i|) (the dissertation's Theorems 7.4.1,
7.4.2).

A self-triggered loop computes tau_i at every sample, so that must cost far less than the
shortest tau_i it produces (the dissertation's Fig. 7.1 reports a minimum of 3.78e-4 s).  Measured
in
one run, on the same |x_i| (uniform in [0, 10], the range of the §7.5 runs), for the linear
example's constants:

* the fast solver (:mod:`sdc_guidance.trigger.solver`): the scalar path (plain floats, what the
  ``self_trigger`` node calls) and the vectorised path (what the Monte Carlo calls);
* the baseline: Brent's method (``scipy.optimize.brentq``) on the rule as printed, bracketed
  by doubling, to machine precision -- the bracketing root finder the fast path is checked
  against (``test/test_trigger_solver.py``); also the vectorised bisection still used for
  non-identity alpha_v / lambda_c.

Prints microseconds per sample, the ratio to the baseline, the worst relative difference and the
cost as a fraction of the dissertation's shortest tau.  Exits non-zero if the scalar path exceeds
20 us per sample or differs from the baseline by more than 1e-9.

Usage: ``python bench/trigger_tau.py [--samples 20000] [--json out.json]``
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time

import numpy as np
from scipy.optimize import brentq

from sdc_guidance.trigger.analytic import (A_bound, B_bound, C_bound, D_bound, TriggerParams,
                                           _solve_first_crossing)
from sdc_guidance.trigger.solver import InterExecutionRule

LIN = TriggerParams(K=7.5025, L_m=34.0, theta=0.0028, theta_d=0.28, d_alpha=1.0)
SEED_MIN_TAU = 3.78e-4   # s, Fig. 7.1
BUDGET_US = 20.0
TOLERANCE = 1e-9


def _gap(theorem, p, x, tau):
    """The rule as printed (eqs. 7.28-7.29, 7.33-7.34, placement of 7.50), plain floats."""
    x2 = x * x
    if theorem == 'ab':
        up = (2 * x2 + 1) / 3 * math.expm1(12 * p.K * tau)
        low = (5 * x2 + 1) / 3 * math.exp(-6 * p.K * tau) - (2 * x2 + 1) / 3
    else:
        r = math.sqrt(p.L_m)
        rate = 4 * r + 3 * p.L_m
        up = 2 * x2 * (1 + r) / (4 + 3 * r) * math.expm1(rate * tau)
        low = x2 / (4 + 3 * r) * ((6 + 5 * r) * math.exp(-rate * tau) - 2 * (1 + r))
    return up - (p.theta * max(low, 0.0) + p.d_alpha)


def brent(theorem, p, x):
    """Brent's method on the printed rule; bracket [0, hi] by doubling from 1/(12 K)."""
    hi = 1.0 / (12 * p.K)
    while _gap(theorem, p, x, hi) <= 0:
        hi *= 2.0
    return brentq(lambda t: _gap(theorem, p, x, t), 0.0, hi, xtol=1e-300,
                  rtol=4 * np.finfo(float).eps, maxiter=500)


def per_sample_us(fn, repeats: int = 3) -> float:
    """Best of ``repeats`` timings of ``fn()`` (which returns its sample count), us/sample."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        n = fn()
        best = min(best, (time.perf_counter() - start) / n * 1e6)
    return best


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=20000)
    parser.add_argument('--json')
    args = parser.parse_args(argv)
    rng = np.random.default_rng(0)
    xs = rng.uniform(0.0, 10.0, args.samples)
    xs_list = [float(v) for v in xs]
    n_base = max(200, args.samples // 20)          # the baseline is slow: fewer samples
    report, ok = {}, True
    for theorem in ('ab', 'cd'):
        rule = InterExecutionRule(LIN, theorem)
        xb = xs_list[:n_base] if theorem == 'ab' else [max(v, 1e-3) for v in xs_list[:n_base]]

        def scalar():
            for v in xs_list:
                rule.tau_scalar(v)
            return len(xs_list)

        def vector():
            rule.tau(xs)
            return xs.size

        def baseline():
            for v in xb:
                brent(theorem, LIN, v)
            return len(xb)

        def bisection():
            x = np.asarray(xb) if theorem == 'ab' else np.asarray(xb)
            p = dataclasses.replace(LIN, alpha_v=lambda v: 1.0 * v)   # forces the generic path
            up = (lambda xx, t: A_bound(xx, t, p.K)) if theorem == 'ab' else \
                (lambda xx, t: C_bound(xx, t, p.L_m))
            low = (lambda xx, t: B_bound(xx, t, p.K)) if theorem == 'ab' else \
                (lambda xx, t: D_bound(xx, t, p.L_m))
            _solve_first_crossing(x, p, up, low, np.full(x.shape, 1e-3), rtol=1e-12)
            return x.size

        t_scalar, t_vector = per_sample_us(scalar), per_sample_us(vector)
        t_base, t_bisect = per_sample_us(baseline, 1), per_sample_us(bisection, 1)
        fast = np.array([rule.tau_scalar(v) for v in xb])
        ref = np.array([brent(theorem, LIN, v) for v in xb])
        err = float(np.max(np.abs(fast / ref - 1.0)))
        tau_min = float(rule.tau(xs).min())
        report[theorem] = {'scalar_us': t_scalar, 'vector_us': t_vector, 'brentq_us': t_base,
                           'bisection_vector_us': t_bisect,
                           'ratio_scalar_to_brentq': t_scalar / t_base,
                           'ratio_vector_to_brentq': t_vector / t_base,
                           'max_relative_difference': err,
                           'scalar_cost_over_seed_min_tau': t_scalar * 1e-6 / SEED_MIN_TAU,
                           'tau_min_of_samples_s': tau_min}
        print(f"rule {theorem}: scalar {t_scalar:.2f} us/sample, vectorised {t_vector:.3f} "
              f"us/sample; brentq baseline {t_base:.1f} us/sample (scalar is "
              f"{t_base / t_scalar:.0f}x faster, vectorised {t_base / t_vector:.0f}x); "
              f"vectorised bisection {t_bisect:.2f} us/sample; max |rel diff| {err:.1e}; "
              f"scalar cost = {100 * t_scalar * 1e-6 / SEED_MIN_TAU:.2f} % of the dissertation's "
              f"shortest tau ({SEED_MIN_TAU:g} s)")
        ok &= t_scalar <= BUDGET_US and err <= TOLERANCE
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(report, f, indent=2)
    if not ok:
        print(f'FAIL: budget {BUDGET_US} us/sample or tolerance {TOLERANCE:g} exceeded')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
