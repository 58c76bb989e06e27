"""Analytic wind-guidance laws (dissertation §5.3.1, §5.4.1): GPP (5.5), OPP (5.8) with C+-
(5.6-5.7),
GPN (5.12-5.13), OPN through H (5.14-5.15), and the Markov-Dubins time T_DV (Fig. 5.3).

Closed-loop checks fly the deterministic vehicle (sigma -> 0) with
:func:`sdc_guidance.sim.wind_run.simulate_wind`; a 1 ms step moves the vehicle 1 mm, so hitting
times are exact to a few ms plus the disc radius.
"""
from __future__ import annotations

import numpy as np
import pytest

from sdc_guidance.laws import dubins
from sdc_guidance.models.geometry import wrap_to_pi_inclusive
from sdc_guidance.models.wind import WindW1Parameters, WindW2Parameters
from sdc_guidance.policy.wind_law import AnalyticWindLaw
from sdc_guidance.sim.wind_run import simulate_wind


def test_gpp_turns_toward_the_target():
    phi = np.array([0.5, np.pi, -np.pi, -0.5, 0.0, 2 * np.pi + 0.1])
    np.testing.assert_array_equal(dubins.gpp_control(phi), [-1, -1, -1, 1, 0, -1])


def test_c_regions_and_opp():
    """C+ (target inside the right turning circle, phi > 0): OPP turns *away* (u = +1);
    C- mirrored; GPP elsewhere; on S_0 (phi = 0) u = 0."""
    rho = 1.0
    # 2 sin 0.6 = 1.13
    assert dubins.in_c_plus(1.0, 0.6, rho) and not dubins.in_c_plus(1.2, 0.6, rho)
    assert dubins.in_c_minus(1.0, -0.6, rho) and not dubins.in_c_plus(1.0, -0.6, rho)
    assert dubins.opp_control(1.0, 0.6, rho) == 1.0
    assert dubins.opp_control(1.2, 0.6, rho) == -1.0
    assert dubins.opp_control(1.0, -0.6, rho) == -1.0
    assert dubins.opp_control(0.5, 0.0, rho) == 0.0
    # rho_min scales C+-: 2 * 1.5 * sin 2 = 2.73
    assert dubins.opp_control(2.5, 2.0, 1.5) == 1.0 and dubins.opp_control(3.0, 2.0, 1.5) == -1.0
    rng = np.random.default_rng(0)
    r, phi = rng.uniform(0.01, 4, 2000), rng.uniform(-np.pi, np.pi, 2000)
    np.testing.assert_array_equal(dubins.opp_control(r, -phi), -dubins.opp_control(r, phi))


def test_opp_is_the_markov_dubins_synthesis():
    """The first control of the fastest of the four path families (right/left arc then a
    straight line, or two opposite arcs) is OPP at every sampled state (dissertation Fig. 5.2)."""
    rng = np.random.default_rng(1)
    r, phi = rng.uniform(0.01, 4, 100_000), rng.uniform(-np.pi, np.pi, 100_000)
    _, first = dubins.markov_dubins(r, phi)
    np.testing.assert_array_equal(first, dubins.opp_control(r, phi))


def test_markov_dubins_time_closed_forms():
    """T_DV = r / v straight ahead; 2 rho |phi| / v on S_+- (seed, below eq. 5.15); the mirror
    image has the same time; T_DV >= r / v."""
    v, rho = 2.0, 1.5
    assert dubins.markov_dubins_time(3.0, 0.0, v, rho) == pytest.approx(1.5)
    phi = np.linspace(0.05, 1.5, 30)
    on_boundary = 2 * rho * np.sin(phi) * (1 + 1e-9)
    np.testing.assert_allclose(dubins.markov_dubins_time(on_boundary, phi, v, rho),
                               2 * rho * phi / v, rtol=1e-6)
    rng = np.random.default_rng(2)
    r, phi = rng.uniform(0.01, 5, 5000), rng.uniform(-np.pi, np.pi, 5000)
    t = dubins.markov_dubins_time(r, phi, v, rho)
    np.testing.assert_allclose(dubins.markov_dubins_time(r, -phi, v, rho), t, rtol=1e-12)
    assert np.all(t >= r / v - 1e-12) and np.all(np.isfinite(t))


def test_markov_dubins_time_is_flown_by_opp():
    """Flying OPP in still air reaches a disc of radius delta after T_DV - delta / v (the last
    leg heads at the centre; the arcs of the C+- manoeuvre pass through it), for states in
    every region of Fig. 5.2.  dt = 1 ms, delta = 5 mm: tolerance 2 delta / v + 5 dt."""
    rng = np.random.default_rng(3)
    n = 150
    r, phi = rng.uniform(0.2, 3.5, n), rng.uniform(-np.pi, np.pi, n)
    delta = 0.005
    still = WindW1Parameters(wind_intensity=1e-12, target_radius=delta)
    runs = simulate_wind(AnalyticWindLaw('opp'), still, np.stack([r, phi]), n, horizon=12.0,
                         time_step=1e-3, seed=0, bridge=False)
    assert runs.hit.all()
    expected = dubins.markov_dubins_time(r, phi) - delta
    np.testing.assert_allclose(runs.hitting_time, expected, atol=2 * delta + 5e-3)
    # and the C+- states really are the ones that first turn away
    inside = dubins.in_c_plus(r, phi) | dubins.in_c_minus(r, phi)
    assert 10 < inside.sum() < n


def test_gpp_fails_inside_c_regions():
    """From inside C+ pure pursuit circles the target for ever (no wind)."""
    still = WindW1Parameters(wind_intensity=1e-12)
    runs = simulate_wind(AnalyticWindLaw('gpp'), still, (0.5, 1.0), 4, horizon=15.0,
                         time_step=2e-3, bridge=False)
    assert not runs.hit.any()


def test_inertial_los_angle():
    """psi is the angle from the line of sight to the inertial velocity v e_theta + w."""
    rng = np.random.default_rng(4)
    phi, gamma = rng.uniform(-np.pi, np.pi, (2, 1000))
    v, vw = 1.0, 0.5
    # vehicle frame: heading +x, LOS at -phi, wind toward -gamma
    velocity = np.stack([v + vw * np.cos(-gamma), vw * np.sin(-gamma)])
    los = -phi
    psi = wrap_to_pi_inclusive(np.arctan2(velocity[1], velocity[0]) - los)
    inertial = dubins.inertial_los_angle(phi, gamma, v, vw)
    np.testing.assert_allclose(wrap_to_pi_inclusive(inertial - psi),
                               0.0, atol=1e-12)
    np.testing.assert_array_equal(dubins.gpn_control(phi, gamma, v, 0.0), dubins.gpp_control(phi))
    np.testing.assert_array_equal(dubins.gpn_control(phi, 0.0, v, vw), dubins.gpp_control(phi))


def test_opn_without_wind_is_opp():
    rng = np.random.default_rng(5)
    r, phi, gamma = rng.uniform(0.05, 4, 20_000), rng.uniform(-np.pi, np.pi, 20_000), \
        rng.uniform(-np.pi, np.pi, 20_000)
    agree = dubins.opn_control(r, phi, gamma, wind_speed=1e-9) == dubins.opp_control(r, phi)
    # the 73-vertex polygon cuts the circle by at most rho (2 pi / 72)^2 / 8 = 1e-3 m
    assert agree.mean() > 0.999


def test_opn_switching_curves_are_flown_by_one_turn():
    """Eqs. 5.14-5.15: a state on OPN's S_- (the image of OPP's S_- under H, T_DV = 2 rho phi / v)
    reaches the target by the right turn alone, in T_DV, through the wind."""
    v, rho, vw, delta = 1.0, 1.0, 0.5, 0.005
    wind = WindW2Parameters(direction_intensity=0.0, target_radius=delta)
    for gamma in (0.0, np.pi, 1.0):
        r, phi = dubins.opn_switching_curves(gamma, v, rho, vw, n=13)['S_-']
        a = np.linspace(0.0, 2 * np.pi, 13)
        keep = (a > 0.3) & (a < 2.6)                     # inside the first half turn
        n = int(keep.sum())
        right_turn = type('RightTurn', (),
                          {'command': staticmethod(lambda s: -np.ones(s.shape[1:]))})
        runs = simulate_wind(right_turn, wind, np.stack([r[keep], phi[keep], np.full(n, gamma)]),
                             n, horizon=8.0, time_step=1e-3, bridge=False)
        np.testing.assert_allclose(runs.hitting_time, rho * a[keep] / v,
                                   atol=delta / (v - vw) + 5e-3)


def test_opn_beats_gpn_where_they_differ_in_a_tailwind():
    """In a tailwind the image of C+ under H loops; starting inside a loop, turning away first
    (OPN) reaches the target much sooner than GPN, which must circle (measured 4.4 s against
    11.3 s on average; deterministic flight, so no sampling tolerance is needed beyond 1 s)."""
    rng = np.random.default_rng(6)
    r, phi = rng.uniform(1.6, 2.6, 400), rng.uniform(0.5, 0.9, 400)
    differ = dubins.opn_control(r, phi, 0.0) != dubins.gpn_control(phi, 0.0)
    assert differ.mean() > 0.3
    state = np.stack([r[differ], phi[differ], np.zeros(differ.sum())])
    wind = WindW2Parameters(direction_intensity=0.0)
    times = {}
    for name in ('opn', 'gpn'):
        runs = simulate_wind(AnalyticWindLaw(name), wind, state, state.shape[1], horizon=40.0,
                             time_step=5e-3)
        assert runs.hit.all()
        times[name] = runs.hitting_time.mean()
    assert times['opn'] + 3.0 < times['gpn'], times
