"""WindWorld: the simulator's wind scenario moves the vehicle as eqs. 5.1-5.3 with W1 / W2."""
import math

import numpy as np
import pytest

from sdc_guidance.sim.vehicle import step_dubins
from sdc_guidance.sim.wind_world import WindWorld


def test_w1_without_wind_is_the_dubins_arc_and_gusts_have_the_right_spread():
    calm = WindWorld('w1', wind_intensity=0.0, vehicle_x=-3.0, heading=0.3)
    calm.step(0.7, 0.1)
    x, y, h = step_dubins(np.array([-3.0]), np.array([0.0]), np.array([0.3]), 1.0, 0.7, 0.1)
    assert (calm.vehicle_x, calm.vehicle_y, calm.heading) == pytest.approx((x[0], y[0], h[0]))
    # 4000 one-step gusts: the sample std of each component is within 5 % of sigma sqrt(dt)
    # (standard error of a std estimate: 1 / sqrt(2 n) = 1.1 %)
    dx = []
    for seed in range(4000):
        w = WindWorld('w1', wind_intensity=0.4, vehicle_x=-3.0, seed=seed)
        w.step(0.0, 0.25)
        dx.append(w.vehicle_x - (-3.0 + 0.25))
    assert np.std(dx) == pytest.approx(0.4 * math.sqrt(0.25), rel=0.05)


def test_w2_wind_pushes_at_its_speed_and_arrival_is_detected():
    w = WindWorld('w2', wind_speed=0.5, direction_intensity=0.0, wind_direction=math.pi / 2,
                  vehicle_x=-1.0, vehicle_y=0.0, heading=0.0, goal_x=0.0, goal_y=0.5,
                  target_radius=0.1)
    for _ in range(50):
        w.step(0.0, 0.02)          # 1 s straight east at 1 m/s, pushed north at 0.5 m/s
    assert (w.vehicle_x, w.vehicle_y) == pytest.approx((0.0, 0.5), abs=1e-12)
    assert w.arrived and w.arrival_time == pytest.approx(1.0, abs=0.1)
    assert w.wind_velocity == pytest.approx((0.0, 0.5), abs=1e-12)
    with pytest.raises(ValueError):
        WindWorld('w3')
