"""Closed loops through the shipped vehicle profiles (config/vehicles/*.yaml), ROS-free: the
stack publishes the state as it does, the node's conversion core
(:mod:`sdc_guidance.vehicle_interface`, with the profile's parameters) reads it and builds the
command, and the stack reads that command as its own code does (test/stack_models.py).

Tracking (tracker table, 10 m/s, standoff 50 m, Brownian target 5 m/sqrt(s), start 80 m
away, 80 s at 20 Hz, 64 runs, fixed seeds): the RMS of r - 50 m over 40-80 s, per run.  The
stacks' estimate and the own contract's are made from different seeds, so each is one
independent Monte Carlo estimate: its standard error is the std of the per-run RMS / sqrt(64)
(measured 0.06-0.07 m); the two may differ by 3 standard errors of a difference,
3 sqrt(se_a^2 + se_b^2) (about 0.28 m on 4.2 m).  The stacks hold the commanded world
velocity over a step where the own simulator turns it with the heading: on the same seeds that
adds 0.13 +- 0.03 m (3 %), inside that band.  The wrong wirings the issue found fail the same
check by a factor of a hundred.

Wind (W1 table, start 3 m from the goal, random bearing and heading, 20 s, 64 runs): every run
reaches the 0.1 m disc through both stacks, as through the own contract; the mean arrival
times agree within 3 standard errors of a difference.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from stack_models import StackVehicle
from sdc_guidance.models.geometry import quaternion_from_yaw, relative_state, \
    yaw_from_quaternion
from sdc_guidance.models.wind import relative_state as wind_relative_state
from sdc_guidance.policy.defaults import load_table
from sdc_guidance.policy.tracking_law import TrackingLaw
from sdc_guidance.policy.wind_law import TableWindLaw, load_default_wind_table
from sdc_guidance.sim.targets import BrownianTarget
from sdc_guidance.sim.tracking_run import initial_states_at_distance
from sdc_guidance.sim.vehicle import step_dubins
from sdc_guidance.vehicle_interface import command_twist, world_state_frame

PROFILES = Path(__file__).resolve().parents[1] / 'config' / 'vehicles'
#: The node defaults a profile leaves as they are (the tracker's and wind_guidance's Specs).
DEFAULTS = {'state_input': 'odometry', 'frame_id': 'map', 'world_frame_alias': '',
            'command_frame': 'body', 'body_frame_id': 'base_link'}
N_RUNS = 64
DT = 0.05                 # s: one state and one command per step, as the stacks' ~20-50 Hz


def profile(name: str) -> dict:
    """A shipped profile's parameters over the node defaults."""
    data = yaml.safe_load((PROFILES / f'{name}.yaml').read_text())
    return {**DEFAULTS, **data['/**']['ros__parameters']}


class Node:
    """What a commanding node does with a stack's state and its own command, through the
    conversion core and the parameters ``params``."""

    def __init__(self, params: dict, stack: str):
        self.p, self.stack = params, stack

    def state(self, v: StackVehicle):
        """(x, y, yaw) the node admits from the stack's state message, or None (wrong frame)."""
        if self.stack == 'mavros':        # local_position/odom: frame map, child base_link
            frame, body = 'map', 'base_link'
            if self.p['state_input'] != 'odometry':
                return None               # no pose topic: the node hears nothing
        else:                             # /ap/pose/filtered: header base_link, ENU position
            if self.p['state_input'] != 'pose':
                return None
            frame, body = world_state_frame('base_link', self.p['frame_id'],
                                            self.p['world_frame_alias']), \
                self.p['body_frame_id']
        if frame != self.p['frame_id']:
            return None
        self.body = body
        qx, qy, qz, qw = quaternion_from_yaw(v.yaw)
        return v.x, v.y, yaw_from_quaternion(qx, qy, qz, qw)

    def command(self, v: StackVehicle, speed: float, heading: float, turn_rate: float):
        v.command(*command_twist(self.p['command_frame'], self.p['frame_id'], self.body, speed,
                                 heading, turn_rate))


def _tracking(stack, params, seed):
    """Per-run RMS of r - standoff over the second half and the mean final distance."""
    table, _ = load_table('')
    speed, standoff = table.parameters['speed'], table.parameters['nominal_distance']
    bound = table.parameters['max_turn_rate']
    law = TrackingLaw(table, 'linear', bound)
    rng = np.random.default_rng(seed)
    x, y, theta = initial_states_at_distance(N_RUNS, 80.0, rng)
    xt, yt = np.zeros(N_RUNS), np.zeros(N_RUNS)
    vehicles = None if stack is None else [
        StackVehicle(stack, x=float(a), y=float(b), yaw=float(c)) for a, b, c in zip(x, y, theta)]
    node = None if stack is None else Node(params, stack)
    steps, distance = int(round(80.0 / DT)), []
    for _ in range(steps + 1):
        if vehicles is not None:
            seen = [node.state(v) for v in vehicles]
            held = np.array([s is None for s in seen])
            x = np.array([v.x for v in vehicles])
            y = np.array([v.y for v in vehicles])
            theta = np.array([s[2] if s else v.yaw for s, v in zip(seen, vehicles)])
        distance.append(np.hypot(xt - x, yt - y))
        u = np.clip(law.command(*relative_state(x, y, theta, xt, yt), np.zeros(N_RUNS))[0],
                    -bound, bound)
        if vehicles is None:              # the own contract: a unicycle, arcs
            x, y, theta = step_dubins(x, y, theta, speed, u, DT)
        else:
            for k, v in enumerate(vehicles):
                if not held[k]:           # a dropped state is not answered
                    node.command(v, speed, theta[k], float(u[k]))
                v.step(DT)
        xt, yt = BrownianTarget(table.parameters['target_noise']).step(xt, yt, 0.0, DT, rng)
    distance = np.asarray(distance)
    late = np.arange(steps + 1) * DT >= 40.0
    rms = np.sqrt(((distance[late] - standoff) ** 2).mean(axis=0))
    return rms, float(distance[-1].mean()), vehicles


def _mean_se(values):
    return float(values.mean()), float(values.std(ddof=1) / math.sqrt(values.size))


@pytest.fixture(scope='module')
def own_tracking():
    rms, final, _ = _tracking(None, None, seed=7)
    return _mean_se(rms), final


def _within_mc_error(own, rms):
    (mean_a, se_a), (mean_b, se_b) = own, _mean_se(rms)
    return abs(mean_b - mean_a) <= 3.0 * math.hypot(se_a, se_b)


@pytest.mark.parametrize('stack', ['mavros', 'ardupilot_dds'])
def test_tracker_through_the_profile_holds_the_standoff_as_through_our_contract(
        stack, own_tracking):
    own, own_final = own_tracking
    rms, final, vehicles = _tracking(stack, profile(stack), seed=8)
    assert max(own[1], _mean_se(rms)[1]) < 0.1   # so the band is a few tenths of a metre
    assert _within_mc_error(own, rms), (own, _mean_se(rms))
    assert abs(final - 50.0) < 5.0 and abs(own_final - 50.0) < 5.0
    assert all(v.dropped == 0 and v.taken == int(round(80.0 / DT)) + 1 for v in vehicles)


def test_the_wrong_wirings_fail_the_same_check(own_tracking):
    """The issue's cases: our body command remapped onto MAVROS's setpoint_velocity (read as
    an ENU velocity: the vehicle flies east), and ArduPilot commanded in a frame it drops (it
    never moves: GUIDED holds position after its timeout)."""
    own, _ = own_tracking
    rms, final, _ = _tracking('mavros', DEFAULTS, seed=8)
    assert not _within_mc_error(own, rms)
    assert final > 500.0                  # the issue measured 592 m
    body_frame = {**profile('ardupilot_dds'), 'command_frame': 'body',
                  'body_frame_id': 'base_footprint'}
    rms, final, vehicles = _tracking('ardupilot_dds', body_frame, seed=8)
    assert not _within_mc_error(own, rms)
    assert all(v.taken == 0 and v.dropped > 0 for v in vehicles)
    # without the alias ArduPilot's base_link-labelled pose is a wrong frame: no command at all
    rms, _, vehicles = _tracking('ardupilot_dds', {**profile('ardupilot_dds'),
                                                   'world_frame_alias': ''}, seed=8)
    assert not _within_mc_error(own, rms)
    assert all(v.taken == 0 for v in vehicles)


def test_ardupilot_takes_the_body_frame_too():
    """command_frame body names base_link, which AP_DDS also takes (level flight: the same
    motion; the profile uses map so a pitched copter does not descend)."""
    params = {**profile('ardupilot_dds'), 'command_frame': 'body'}
    a, b = StackVehicle('ardupilot_dds', yaw=0.8), StackVehicle('ardupilot_dds', yaw=0.8)
    for vehicle, p in ((a, params), (b, profile('ardupilot_dds'))):
        node = Node(p, 'ardupilot_dds')
        for _ in range(40):
            node.command(vehicle, 10.0, node.state(vehicle)[2], 0.3)
            vehicle.step(DT)
    assert (a.x, a.y, a.yaw) == pytest.approx((b.x, b.y, b.yaw), abs=1e-9)
    assert math.hypot(a.x, a.y) > 15.0


def _wind(stack, params, seed, horizon=20.0):
    """Arrival times (nan: not arrived) of W1 runs started 3 m from the goal."""
    law = TableWindLaw(load_default_wind_table('wind_w1')[0])
    speed, sigma, radius = 1.0, 0.1, 0.1  # config/wind_guidance.yaml, the table's parameters
    rng = np.random.default_rng(seed)
    bearing, theta = rng.uniform(-np.pi, np.pi, N_RUNS), rng.uniform(-np.pi, np.pi, N_RUNS)
    x, y = 3.0 * np.cos(bearing), 3.0 * np.sin(bearing)
    vehicles = None if stack is None else [
        StackVehicle(stack, x=float(a), y=float(b), yaw=float(c)) for a, b, c in zip(x, y, theta)]
    node = None if stack is None else Node(params, stack)
    arrived = np.full(N_RUNS, np.nan)
    for k in range(int(round(horizon / DT))):
        if vehicles is not None:
            x = np.array([v.x for v in vehicles])
            y = np.array([v.y for v in vehicles])
            theta = np.array([node.state(v)[2] for v in vehicles])
        r, phi = wind_relative_state(x, y, theta)
        arrived[np.isnan(arrived) & (r <= radius)] = k * DT
        # wind_guidance: the law's normalised rate times speed / min_turn_radius (1 m)
        u = np.clip(np.asarray(law.command(np.array([r, phi]))) * speed, -1.0, 1.0)
        gust = sigma * math.sqrt(DT) * rng.standard_normal((2, N_RUNS))
        if vehicles is None:
            x, y, theta = step_dubins(x, y, theta, speed, u, DT)
            x, y = x + gust[0], y + gust[1]
        else:
            for i, v in enumerate(vehicles):
                node.command(v, speed, theta[i], float(u[i]))
                v.step(DT)
                v.x, v.y = v.x + gust[0, i], v.y + gust[1, i]   # the wind moves it as well
    return arrived


@pytest.mark.parametrize('stack', ['mavros', 'ardupilot_dds'])
def test_wind_guidance_through_the_profile_reaches_its_goal(stack):
    own = _wind(None, None, seed=3)
    through = _wind(stack, profile(stack), seed=4)
    assert np.all(np.isfinite(own)) and np.all(np.isfinite(through))
    (a, se_a), (b, se_b) = _mean_se(own), _mean_se(through)
    assert abs(b - a) <= 3.0 * math.hypot(se_a, se_b), (a, se_a, b, se_b)
    assert not np.isfinite(_wind('mavros', DEFAULTS, seed=4)).any()   # body read as ENU
