"""ROS-free simulator core: geometry conventions, exact Dubins arcs, targets, observation
processes, the input gate."""
import math

import numpy as np
import pytest

from sdc_guidance.input_gate import InputGate, Rejection
from sdc_guidance.models.geometry import (quaternion_from_yaw, relative_state, wrap_to_pi,
                                          yaw_from_quaternion)
from sdc_guidance.sim.observation import (AlternatingObservation, AlwaysObserved,
                                          ExponentialObservation)
from sdc_guidance.sim.targets import BrownianTarget, SinusoidalTarget, StationaryTarget
from sdc_guidance.sim.vehicle import step_dubins
from sdc_guidance.sim.world import TrackingWorld


def test_viewing_angle_follows_seed_convention():
    # target straight ahead -> phi = 0; to the left (CCW) -> +pi/2; behind -> -pi (wrapped)
    r, phi = relative_state(0.0, 0.0, 0.0, np.array([10.0, 0.0, -10.0]), np.array([0.0, 10.0, 0.0]))
    np.testing.assert_allclose(r, 10.0)
    np.testing.assert_allclose(phi, [0.0, math.pi / 2, -math.pi])
    # phi = atan2(dy, dx) - theta
    _, phi = relative_state(1.0, 2.0, 0.3, 4.0, 6.0)
    assert phi == pytest.approx(math.atan2(4.0, 3.0) - 0.3)


def test_wrap_and_quaternion_round_trip():
    angles = np.linspace(-10, 10, 101)
    wrapped = wrap_to_pi(angles)
    assert np.all((wrapped >= -math.pi) & (wrapped < math.pi))
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    for yaw in (-3.0, -1.0, 0.0, 0.5, 3.1):
        assert yaw_from_quaternion(*quaternion_from_yaw(yaw)) == pytest.approx(yaw)


@pytest.mark.parametrize('u', [0.0, 0.3, -1.0])
def test_dubins_step_is_exact_for_any_step(u):
    x, y, h = np.array([1.0]), np.array([-2.0]), np.array([0.4])
    big = step_dubins(x, y, h, 10.0, u, 0.5)
    xs, ys, hs = x, y, h
    for _ in range(50_000):  # fine explicit integration of the same arc
        xs, ys, hs = xs + 10.0 * np.cos(hs) * 1e-5, ys + 10.0 * np.sin(hs) * 1e-5, hs + u * 1e-5
    np.testing.assert_allclose(big[0], xs, atol=1e-3)
    np.testing.assert_allclose(big[1], ys, atol=1e-3)
    assert wrap_to_pi(big[2] - hs)[0] == pytest.approx(0.0, abs=1e-9)


def test_brownian_target_increments_have_sigma_squared_variance():
    rng = np.random.default_rng(3)
    x, y = BrownianTarget(5.0).step(np.zeros(200_000), np.zeros(200_000), 0.0, 0.2, rng)
    # variance sigma^2 dt = 5; the std error of a variance estimate from n samples is
    # var * sqrt(2 / n) = 0.016, so 0.1 is > 6 standard errors
    assert np.var(x) == pytest.approx(5.0, abs=0.1)
    assert np.var(y) == pytest.approx(5.0, abs=0.1)


def test_sinusoidal_target_keeps_its_speed_and_stationary_stays():
    target = SinusoidalTarget(speed=4.0)
    x, y = np.zeros(1), np.zeros(1)
    rng = np.random.default_rng(0)
    for k in range(100):
        nx, ny = target.step(x, y, 0.05 * k, 0.05, rng)
        assert math.hypot(nx[0] - x[0], ny[0] - y[0]) == pytest.approx(0.2, rel=1e-12)
        x, y = nx, ny
    assert StationaryTarget().step(x, y, 0.0, 1.0, rng) == (x, y)


def test_exponential_observation_has_the_stationary_seen_fraction():
    # seen fraction -> lambda21 / (lambda12 + lambda21); 20 000 independent chains after a
    # long burn-in give a standard error of ~0.003 on the fraction
    process = ExponentialObservation(loss_rate=0.05, recovery_rate=0.5)
    rng = np.random.default_rng(1)
    seen = np.ones(20_000, dtype=bool)
    for k in range(400):
        seen = process.step(seen, 0.1 * k, 0.1, rng)
    assert seen.mean() == pytest.approx(0.5 / 0.55, abs=0.015)


def test_alternating_and_always_observation():
    process = AlternatingObservation(10.0, 5.0)
    rng = np.random.default_rng(0)
    seen, pattern = np.ones(1, dtype=bool), []
    for k in range(300):
        seen = process.step(seen, 0.1 * k, 0.1, rng)
        pattern.append(bool(seen[0]))
    pattern = np.array(pattern)          # pattern[k] is the state at t = 0.1 (k + 1)
    assert pattern[:99].all() and not pattern[100:149].any() and pattern[150:249].all()
    assert AlwaysObserved().step(np.zeros(3, dtype=bool), 0.0, 1.0, rng).all()


def test_world_time_counts_steps_and_clips_turn_rate():
    world = TrackingWorld(10.0, 1.0, StationaryTarget(), seed=0, vehicle_x=0.0, vehicle_y=0.0,
                          heading=0.0)
    for _ in range(1000):
        world.step(5.0, 0.05)   # clipped to 1 rad/s: 50 s at 1 rad/s = 50 rad of heading
    assert world.time == 50.0
    assert wrap_to_pi(world.heading - 50.0) == pytest.approx(0.0, abs=1e-9)
    # a circle of radius v / u_max = 10 m about (0, 10)
    assert math.hypot(world.vehicle_x, world.vehicle_y - 10.0) == pytest.approx(10.0)
    with pytest.raises(ValueError):
        world.step(0.0, 0.1)


def test_input_gate_rejections():
    gate = InputGate('odom', max_age=0.5, frame_id='map')
    assert gate.check(10.0, (1.0, 2.0), now=10.1, frame_id='map') is None
    assert gate.check(10.2, (math.nan,), now=10.2, frame_id='map') is Rejection.NOT_FINITE
    assert gate.check(10.2, (1.0,), now=10.2, frame_id='odom') is Rejection.WRONG_FRAME
    assert gate.check(9.0, (1.0,), now=10.2, frame_id='map') is Rejection.STALE
    assert gate.check(10.0, (1.0,), now=10.2, frame_id='map') is Rejection.OUT_OF_ORDER
    assert gate.check(15.0, (1.0,), now=10.2, frame_id='map') is Rejection.FUTURE
    assert gate.check(10.3, (1.0,), now=10.3, frame_id='map') is None
    report = gate.report()
    assert report['odom_accepted'] == 2
    assert all(report[f'odom_dropped_{r.value}'] == 1 for r in Rejection)
