"""The numbers docs/reproduction.md gives for the discrepancies with the dissertation.

Each is computed here from the package's own rule or from closed-form geometry, so the page
cannot drift from the code: if a constant of a §7.5 example changes, these fail.
"""
import dataclasses

import numpy as np
import pytest
from scipy import integrate, optimize, special

from sdc_guidance.trigger.analytic import tau_ab, tau_cd
from sdc_guidance.trigger.examples import example


def _theta_for(x_norm: float, tau: float) -> float:
    cart = example('cart').params
    return optimize.brentq(
        lambda th: float(tau_ab(x_norm, dataclasses.replace(cart, theta=th))) - tau, 0.01, 0.999)


def test_cart_theta_that_lifts_tau5_is_not_the_one_that_lifts_the_floor():
    """Fig. 7.4: theta = 0.872 lifts tau(|x| = 5) to the printed 0.195 s; 0.918 lifts the
    large-|x| limit (and then tau(5) is 0.200 s); the cart's theta is 0.009."""
    assert _theta_for(5.0, 0.195) == pytest.approx(0.872, abs=5e-4)
    assert _theta_for(1e300, 0.195) == pytest.approx(0.918, abs=5e-4)
    cart = example('cart').params
    assert float(tau_ab(5.0, cart)) == pytest.approx(0.0230, abs=5e-5)


def test_fig7_2_minima_lie_below_the_first_interval_from_norm_one():
    """Fig. 7.2: min 0.0054 s (A/B) and 0.0056 s (C/D) are below tau(1), so they are not
    first intervals from |x0| = 1; tau decreases in |x|, and they need |x_i| = 1.38 / 1.24."""
    lin = example('linear').params
    tau1_ab, tau1_cd = float(tau_ab(1.0, lin)), float(tau_cd(1.0, lin))
    assert tau1_ab == pytest.approx(0.00771, abs=1e-5) and 0.0054 < tau1_ab
    assert tau1_cd == pytest.approx(0.00754, abs=1e-5) and 0.0056 < tau1_cd
    x = np.linspace(0.0, 3.0, 301)
    assert np.all(np.diff(tau_ab(x, lin)) < 0) and np.all(np.diff(tau_cd(x[1:], lin)) < 0)
    need_ab = optimize.brentq(lambda v: float(tau_ab(v, lin)) - 0.0054, 1.0, 10.0)
    need_cd = optimize.brentq(lambda v: float(tau_cd(v, lin)) - 0.0056, 1.0, 10.0)
    assert need_ab == pytest.approx(1.38, abs=0.01)
    assert need_cd == pytest.approx(1.24, abs=0.01)


def _mean_true_distance(radius: float, recovery_rate: float, sigma: float = 5.0) -> float:
    """Mean true distance while lost, circling the last-seen point at ``radius`` (m): the
    target has moved by N(0, sigma^2 tau I), tau ~ Exp(recovery_rate) at a random lost
    instant (exponential loss periods are memoryless); E|a e + X| is the Rice mean."""
    def rice_mean(tau):
        s2 = sigma ** 2 * tau
        x = -radius ** 2 / (2.0 * s2)
        # L_{1/2}(x) with exponentially scaled Bessel functions (x is very negative)
        laguerre = (1.0 - x) * special.i0e(-x / 2.0) - x * special.i1e(-x / 2.0)
        return np.sqrt(s2 * np.pi / 2.0) * laguerre
    value, _ = integrate.quad(
        lambda t: recovery_rate * np.exp(-recovery_rate * t) * rice_mean(max(t, 1e-12)),
        0.0, 60.0 / recovery_rate, limit=200)
    return value


def test_observation_loss_baselines_need_a_circle_outside_d():
    """§4.4: the dissertation's continuous-observation baselines (53.21 m at 0.01/0.1, 51.68 m
    at 0.05/0.5) need the vehicle circling 0.6 m and 1.2 m outside d = 50 m while the target is
    lost; our policy circles inside d (Fig. 4.7: ~49.5 m), which gives our 52.25 / 50.19 m."""
    def radius_for(mean_distance, recovery_rate):
        return optimize.brentq(
            lambda a: _mean_true_distance(a, recovery_rate) - mean_distance, 30.0, 70.0)
    assert radius_for(53.21, 0.1) - 50.0 == pytest.approx(0.59, abs=0.02)
    assert radius_for(51.68, 0.5) - 50.0 == pytest.approx(1.19, abs=0.02)
    for ours, rate in ((52.25, 0.1), (50.19, 0.5)):
        assert 49.5 < radius_for(ours, rate) < 50.0
    # the first-order form the docs quote, a + sigma^2 / (2 a lambda21), is within 0.2 m
    for rate in (0.1, 0.5):
        assert _mean_true_distance(49.5, rate) == \
            pytest.approx(49.5 + 25.0 / (2 * 49.5 * rate), abs=0.2)
