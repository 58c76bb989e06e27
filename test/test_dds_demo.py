"""End to end over DDS: simulator, tracker and recorder on sim time, recorded to a bag.

The simulator runs in lockstep with the tracker, so one seeded run is its off-line twin
(sim.tracking_twin) bit for bit.  The DDS run is short (20 s); the standoff it holds is checked
on its twin continued to 100 s, whose first 20 s are the DDS run's commands: the 2 m tolerance
on the mean is ~5 times the spread of a single 100-s run's mean (about 0.4 m, measured over 200
runs in test_closed_loop.py), so it can fail only if the loop is broken.
"""
import copy
import json
import math

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from sdc_guidance.bag.reader import read_messages
from sdc_guidance.app.demo import run_demo
from sdc_guidance.sim.tracking_twin import twin_of_demo

DURATION_S = 20.0
#: the twin's length for the standoff statistics, and the summary's steady-state start, s
TWIN_DURATION_S, STEADY_START_S = 100.0, 30.0


@pytest.fixture(scope='module')
def demo_run(tmp_path_factory):
    root = tmp_path_factory.mktemp('runs')
    summary = run_demo(str(root), duration=DURATION_S)
    return root, summary


def _turn_rates(summary):
    return [m.twist.angular.z for _, _, m in read_messages(summary['bag'], ['/cmd_vel'])]


def test_lockstep_run_is_its_offline_twin(demo_run):
    """The fixed-rate run equals, command for command, the same lockstep run computed without
    ROS (sim.tracking_twin), which test_dds_self_trigger.py uses as the fixed-rate loop.  (Two
    runs of one seed are therefore equal too: no separate reproducibility run.)"""
    _, summary = demo_run
    twin = twin_of_demo(summary)
    commands = _turn_rates(summary)
    assert commands == twin.turn_rate.tolist()
    assert summary['mean_distance'] == twin.mean_distance
    assert summary['command_updates'] == twin.updates == len(commands)
    assert summary['duration_s'] == pytest.approx(DURATION_S)
    assert summary['lockstep_timeouts'] == 0
    # composed: no odometry is held for its observation, none comes late
    assert summary['observation_waits'] == summary['observations_missed'] == 0
    assert summary['observations_late'] == 0


def test_tracker_holds_standoff_distance(demo_run):
    """The run continued off-line to 100 s (the same seed's first 20 s are the run's commands)
    holds the 50-m standoff, over the whole run and after the 30-s approach."""
    _, summary = demo_run
    longer = copy.deepcopy(summary)
    longer['simulator_parameters']['duration'] = TWIN_DURATION_S
    twin = twin_of_demo(longer)
    commands = _turn_rates(summary)
    assert twin.turn_rate[:len(commands)].tolist() == commands
    assert abs(twin.mean_distance - 50.0) < 2.0
    steady = twin.distance[twin.time >= STEADY_START_S]
    assert abs(float(np.mean(steady)) - 50.0) < 2.0


def test_bag_holds_every_command_the_tracker_sent(demo_run):
    _, summary = demo_run
    steps = int(round(DURATION_S / summary['simulator_parameters']['step']))
    # one command per odometry message, including the final state's
    assert summary['commands_published'] == steps + 1
    assert summary['commands_recorded'] == summary['commands_published']
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
              for _, _, m in read_messages(summary['bag'], ['/cmd_vel'])]
    assert stamps == sorted(set(stamps))


def test_run_directory_has_summary_picture_and_readable_bag(demo_run):
    root, summary = demo_run
    latest = root / 'latest'
    on_disk = json.loads((latest / 'summary.json').read_text())
    for key in ('mean_distance', 'std_distance', 'duration_s', 'policy_table',
                'simulator_parameters', 'tracker_parameters'):
        assert key in on_disk
    assert on_disk['policy_table']['parameters']['speed'] == 10.0
    assert on_disk['policy_table']['solver']['residual'] <= 1e-6
    assert (latest / 'summary.png').stat().st_size > 10_000
    with AnyReader([Path(summary['bag'])]) as reader:
        topics = {c.topic for c in reader.connections}
        assert {'/clock', '/odom', '/cmd_vel', '/target/observation',
                '/target/ground_truth', '/diagnostics', '/tracker/markers'} <= topics
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts['/odom'] == counts['/cmd_vel'] == summary['commands_recorded']
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
    # markers for RViz/Foxglove: the standoff circle of radius d around the last sighting
    markers = [m for _, _, m in read_messages(summary['bag'], ['/tracker/markers'])]
    assert len(markers) >= DURATION_S - 1                       # 1 Hz of sim time
    point, circle = markers[-1].markers
    centre = (point.pose.position.x, point.pose.position.y)
    assert all(abs(math.hypot(p.x - centre[0], p.y - centre[1]) - 50.0) < 1e-9
               for p in circle.points)

