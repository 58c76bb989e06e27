"""Tests of the self-triggered inter-execution times (dissertation ch. 7).

Parameters of section 7.5.1 (linear example): K = 7.5025, L_m = 34,
theta = 0.0028, theta_d = 0.28, d_alpha = 1; cart (7.52): K = 0.25,
theta = 0.009, d_alpha = 1.
"""
import dataclasses

import numpy as np
import pytest

from sdc_guidance.trigger.analytic import (
    A_bound,
    B_bound,
    C_bound,
    D_bound,
    TriggerParams,
    cd_rate,
    lower_bound_ab,
    lower_bound_cd,
    tau_ab,
    tau_cd,
    tau_periodic,
)
from sdc_guidance.trigger.simulation import (
    CartSystem,
    LinearSystem,
    initial_states,
    rule_ab,
    rule_periodic,
    simulate_self_triggered,
    switched_rule,
)

LIN = TriggerParams(K=7.5025, L_m=34.0, theta=0.0028, theta_d=0.28, d_alpha=1.0)
CART = TriggerParams(K=0.25, L_m=1.0, theta=0.009, d_alpha=1.0)
X_WIDE = np.concatenate([[0.0], np.geomspace(1e-12, 1e6, 361)])


def _square(v):
    return np.asarray(v) ** 2  # convex class K


def _sqrt(v):
    return np.sqrt(np.asarray(v))  # concave class K


def _variants(base):
    out = []
    for pl in ('outside', 'inside'):
        out.append(dataclasses.replace(base, placement=pl))
        out.append(dataclasses.replace(base, placement=pl, alpha_v=_square, lambda_c=_sqrt))
    return out


def _gap(rule, p, x, tau):
    """lambda_c(upper) - RHS, re-implemented from eqs. 7.39/7.45/7.50."""
    if rule == 'ab':
        up, low = A_bound(x, tau, p.K), B_bound(x, tau, p.K)
    else:
        up, low = C_bound(x, tau, p.L_m), D_bound(x, tau, p.L_m)
    low = np.maximum(low, 0.0)
    if p.placement == 'outside':
        rhs = p.theta * p.alpha_v(low) + p.d_alpha
    else:
        rhs = p.theta * p.alpha_v(low + p.d_alpha)
    return p.lambda_c(up) - rhs


# --------------------------------------------------------------------------
# positivity and first-crossing property
# --------------------------------------------------------------------------
@pytest.mark.parametrize('p', _variants(LIN) + _variants(CART))
def test_tau_ab_positive_finite_and_first_crossing(p):
    tau = tau_ab(X_WIDE, p)
    assert tau.shape == X_WIDE.shape
    assert np.all(np.isfinite(tau)) and np.all(tau > 0)
    assert np.all(_gap('ab', p, X_WIDE, tau) <= 0)  # rule holds at tau
    assert np.all(_gap('ab', p, X_WIDE, tau * (1 + 1e-8)) > 0)  # violated just after


@pytest.mark.parametrize('p', _variants(LIN))
def test_tau_cd_positive_and_first_crossing(p):
    tau = tau_cd(X_WIDE, p)
    assert tau[0] == np.inf  # |x_i| = 0 with d_alpha > 0: never triggers again
    t, x = tau[1:], X_WIDE[1:]
    assert np.all(np.isfinite(t)) and np.all(t > 0)
    assert np.all(_gap('cd', p, x, t) <= 0)
    assert np.all(_gap('cd', p, x, t * (1 + 1e-8)) > 0)


def test_scalar_input_and_periodic_positive():
    assert np.ndim(tau_ab(2.0, LIN)) == 0 and float(tau_ab(2.0, LIN)) > 0
    p0 = dataclasses.replace(LIN, d_alpha=0.0)
    tp = tau_periodic(LIN)
    assert tp > 0
    np.testing.assert_array_equal(tau_cd(X_WIDE, p0), tp)


def test_invalid_parameters_rejected():
    with pytest.raises(ValueError):
        tau_ab(1.0, dataclasses.replace(LIN, d_alpha=0.0))  # tau -> 0 as |x| -> 0
    with pytest.raises(ValueError):
        TriggerParams(K=1.0, L_m=1.0, theta=1.5)
    with pytest.raises(ValueError):
        tau_ab(-1.0, LIN)
    with pytest.raises(ValueError):
        tau_cd(0.0, dataclasses.replace(LIN, d_alpha=0.0, alpha_v=_square))


# --------------------------------------------------------------------------
# monotonicity and limits implied by the theorems
# --------------------------------------------------------------------------
@pytest.mark.parametrize('placement', ['outside', 'inside'])
def test_tau_decreases_with_state_norm(placement):
    """Sec. 7.5: larger |x_i| -> A, C grow and B, D fall faster -> shorter tau."""
    p = dataclasses.replace(LIN, placement=placement)
    x = np.geomspace(1e-6, 1e6, 400)
    for tau in (tau_ab(x, p), tau_cd(x, p)):
        # non-increasing up to the solver's relative tolerance (1e-12)
        assert np.all(np.diff(tau) <= 2e-12 * tau[:-1])
        assert tau[0] > 1.5 * tau[-1]


def _root_gt1(coeffs):
    r = np.roots(coeffs)
    r = r[np.abs(r.imag) < 1e-12].real
    return r[r > 1].min()


def test_tau_ab_limits_closed_form():
    K, th, da = LIN.K, LIN.theta, LIN.d_alpha
    # |x| -> inf (both placements): 2(E^2 - 1) = theta (5/E - 2), E = exp(6 K tau)
    E = _root_gt1([2.0, 0.0, 2.0 * th - 2.0, -5.0 * th])
    for pl in ('outside', 'inside'):
        p = dataclasses.replace(LIN, placement=pl)
        np.testing.assert_allclose(tau_ab(1e6, p), np.log(E) / (6 * K), rtol=1e-8)
    # |x| = 0: B(0, tau) < 0 so max(B, 0) = 0: (E^2 - 1)/3 = d_alpha or theta d_alpha
    np.testing.assert_allclose(tau_ab(0.0, LIN), np.log1p(3 * da) / (12 * K), rtol=1e-10)
    p_in = dataclasses.replace(LIN, placement='inside')
    np.testing.assert_allclose(tau_ab(0.0, p_in), np.log1p(3 * th * da) / (12 * K), rtol=1e-10)


def test_tau_cd_limits():
    r = np.sqrt(LIN.L_m)
    # |x| -> inf: tau -> the periodic time
    np.testing.assert_allclose(tau_cd(1e6, LIN), tau_periodic(LIN), rtol=1e-9)
    # |x| -> 0: theta D is negligible, C = d_alpha gives the log growth
    x = np.array([1e-12, 1e-9, 1e-6])
    expected = np.log1p(LIN.d_alpha * (4 + 3 * r) / (2 * (1 + r)) / x**2) / cd_rate(LIN.L_m)
    np.testing.assert_allclose(tau_cd(x, LIN), expected, rtol=1e-9)


def test_periodic_closed_form_matches_generic_solver_and_seed():
    """tau_periodic (corrected (1-theta)) equals the root of C <= theta D found
    numerically (a non-identity-object alpha_v forces the generic solver), and
    rounds to the reported 3.5e-5 s; the printed (1-theta)^2 form gives 2.4e-5 s."""
    p0 = dataclasses.replace(LIN, d_alpha=0.0, alpha_v=lambda v: 1.0 * v)
    x = np.array([1e-3, 1.0, 1e3])
    np.testing.assert_allclose(tau_cd(x, p0), tau_periodic(LIN), rtol=1e-9)
    assert round(tau_periodic(LIN), 6) == pytest.approx(3.5e-5, abs=1e-12)
    th, r, L = LIN.theta, np.sqrt(LIN.L_m), LIN.L_m
    printed = np.log(((1 - th) ** 2 + np.sqrt((1 - th) ** 2 + 2 * th * (6 + 5 * r) / (1 + r))) / 2)
    assert abs(printed / (4 * r + 3 * L) - 3.5e-5) > 1e-5


# --------------------------------------------------------------------------
# analytic lower bounds (7.44), (7.48), corrected
# --------------------------------------------------------------------------
@pytest.mark.parametrize('placement', ['outside', 'inside'])
@pytest.mark.parametrize('q', [0.05, 0.5, 0.95])
def test_lower_bounds_positive_and_below_tau(placement, q):
    for base in (LIN, CART):
        p = dataclasses.replace(base, placement=placement)
        lb = lower_bound_ab(X_WIDE, p, q=q)
        assert np.all(np.isfinite(lb)) and np.all(lb > 0)
        assert np.all(lb <= tau_ab(X_WIDE, p))
    p = dataclasses.replace(LIN, placement=placement)
    x = X_WIDE[1:]
    lb = lower_bound_cd(x, p, q=q)
    assert np.all(lb > 0) and np.all(lb <= tau_cd(x, p))
    p0 = dataclasses.replace(p, d_alpha=0.0)
    lb0 = lower_bound_cd(x, p0, q=q)
    assert np.all(lb0 > 0) and np.all(lb0 <= tau_periodic(p0) * (1 + 1e-12))


def test_printed_7_44_is_not_a_bound_for_small_theta():
    """The printed (7.44) (same kappa on both sides) exceeds the true tau of
    rule (7.39) at |x| = 0 for theta = 0.0028: the reason for the correction."""
    p = dataclasses.replace(LIN, placement='inside')
    kappa = 0.5  # satisfies 0 < kappa < |x|^2 + d_alpha at |x| = 0
    printed_first_term = np.log1p(3 * kappa / 1.0) / (12 * p.K)
    # the second term of the printed bound is +inf at |x| = 0 (log of a negative)
    assert printed_first_term > 10 * tau_ab(0.0, p)


# --------------------------------------------------------------------------
# d_alpha placement and section 7.5 reproduction
# --------------------------------------------------------------------------
def test_placement_inside_cannot_reproduce_section_7_5():
    """With (7.39) tau_i < 1e-4 s for every |x_i|, so no average can be the
    reported 0.0104 s (|x0| = 5) or 0.0143 s (|x0| = 1); with (7.50) the
    reported means lie between tau(|x0|) and tau(0)."""
    x = np.geomspace(1e-9, 1e6, 300)
    inside = tau_ab(x, dataclasses.replace(LIN, placement='inside'))
    assert inside.max() < 1e-4
    out = tau_ab(np.array([0.0, 1.0, 5.0]), LIN)
    assert out[2] < 0.0104 < out[0] and out[1] < 0.0143 < out[0]


def _time_avg_mean(system, rule, x0_norm, runs, mode, seed, n_sub=4):
    rng = np.random.default_rng(seed)
    x0 = initial_states(rng, runs, 2, x0_norm, mode=mode)
    res = simulate_self_triggered(system, rule, x0, 10.0, rng, n_sub=n_sub)
    return res.time_averaged_stats()


@pytest.mark.parametrize(
    'system,params,x0_norm,seed_mean,runs,n_sub',
    [
        (LinearSystem(sigma=0.0, sigma_x=0.1), LIN, 1.0, 0.0143, 200, 4),
        (CartSystem(k1=0.5, k2=0.5, sigma=0.4), CART, 5.0, 0.2375, 1000, 10),
    ],
    ids=['linear_x0_1_AB', 'cart_x0_5'],
)
def test_monte_carlo_mean_tau_bracketed_by_initial_condition_models(
    system, params, x0_norm, seed_mean, runs, n_sub
):
    """Reported mean(tau_i) of Fig. 7.2 row 1 (0.0143 s) and Fig. 7.4 (0.2375 s).

    The reported value is matched by the time average of the ensemble curve
    E(tau_i)(t) over the 10 s run (per-run ``sum tau_i * hold_i / T``,
    averaged over runs); the pooled per-event mean is much smaller (0.0137 s,
    0.109 s).  Section 7.5 says |x(0)| is fixed with a random direction
    ("sphere"), while the reported minimum tau of Figs. 7.1/7.2 (3.78e-4 s,
    0.0054 s) needs |x_i| ~ 1.4 |x(0)|, as from a uniform box
    [-|x(0)|, |x(0)|]^2 ("box").  1000-run reference values: linear sphere
    0.01415 (SE 1e-5), box 0.01453 (SE 1.7e-5); cart sphere 0.225-0.229,
    box 0.242-0.2455 (SE 1.1e-3 / 1.3e-3; several seeds).

    The test asserts that the seed value lies strictly between the two
    models, each with a margin of 2 standard errors at the test size
    (linear, 200 runs: SE ~ 2.3e-5 / 3.8e-5 against gaps of 1.5e-4 / 2.3e-4
    to the seed value; cart, 1000 runs: SE ~ 1.1e-3 / 1.3e-3 against gaps of
    ~1.0e-2 / ~5.5e-3), so it fails if either model moves by more than ~2 SE
    towards or past the seed value (e.g. the pooled mean, placement (7.39)
    or a wrong K all fail it).  EM steps per hold: linear n_sub = 4 (n_sub =
    4, 10, 30 differ by < 0.1%); cart n_sub = 10 (holds reach 0.46 s; the box
    mean drops by ~1.2% from n_sub = 10 to 4, which would eat the margin).
    The bracket held for 5 other seed pairs as well.
    """
    rule = rule_ab(params)
    lo = _time_avg_mean(system, rule, x0_norm, runs, 'sphere', seed=11, n_sub=n_sub)
    hi = _time_avg_mean(system, rule, x0_norm, runs, 'box', seed=12, n_sub=n_sub)
    assert lo['mean'] + 2 * lo['se_mean'] < seed_mean < hi['mean'] - 2 * hi['se_mean']


def test_switch_to_periodic_uses_periodic_tau_after_switch():
    """Fig. 7.2 third row: the rule switches to tau = 3.5e-5 s at t = 8 s."""
    p0 = dataclasses.replace(LIN, d_alpha=0.0)
    rule = switched_rule(rule_ab(LIN), rule_periodic(p0), t_switch=0.05)
    rng = np.random.default_rng(3)
    res = simulate_self_triggered(LinearSystem(sigma=0.0, sigma_x=0.1), rule,
                                  initial_states(rng, 5, 2, 1.0), 0.06, rng, n_sub=2)
    late = res.t >= 0.05
    tp = tau_periodic(LIN)
    for k in range(5):
        t_late = res.t[(res.run == k) & late]
        # one periodic trigger every tp from the first late sample to the horizon
        assert t_late.size == pytest.approx(np.ceil((0.06 - t_late[0]) / tp), abs=1)
        np.testing.assert_allclose(np.diff(t_late), tp, rtol=1e-9)
    np.testing.assert_allclose(res.tau[late], tp)
    np.testing.assert_allclose(res.tau[~late], tau_ab(res.xnorm[~late], LIN), rtol=1e-8)
