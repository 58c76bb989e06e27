"""Observation loss over DDS: simulator and tracker in separate processes, recorded to a bag,
started from the shipped scenario file (`sdc-guidance demo --scenario ...`)."""
from pathlib import Path

import numpy as np
import pytest

from sdc_guidance.bag.reader import read_messages
from sdc_guidance.models.geometry import relative_state
from sdc_guidance.nodes.messages import odometry_pose
from sdc_guidance.policy.defaults import load_table
from sdc_guidance.policy.tracking_law import TrackingLaw
from sdc_guidance.app.resources import config_file
from demo_runs import demo_run

DURATION = 100.0


@pytest.fixture(scope='module')
def loss_run(tmp_path_factory, loss_tables):
    # also test_scenario_run's observation-loss run (demo_runs.py makes it once)
    done = demo_run(tmp_path_factory, '--scenario', config_file('demo_observation_loss.yaml'),
                    '--duration', str(DURATION))
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return done.root / 'latest', done.summary


def test_loss_scenario_runs_and_reports_both_distances(loss_run):
    latest, summary = loss_run
    assert summary['tracker_parameters']['policy_table'].endswith('.npz')
    assert summary['policy_table']['problem'] == 'tracking_observation_loss'
    assert summary['lockstep_timeouts'] == 0
    assert summary['commands_recorded'] == summary['commands_published'] == \
        int(round(DURATION / 0.05)) + 1
    loss = summary['observation_loss']
    assert 0.0 < loss['lost_fraction'] < 0.5
    # true distance and distance to the last-seen position, separately, while lost
    assert loss['true_distance_while_lost']['samples'] > 0
    assert loss['distance_to_last_seen_while_lost']['samples'] == \
        loss['true_distance_while_lost']['samples']
    assert abs(loss['true_distance_while_lost']['mean_distance'] - 50.0) < 10.0
    assert abs(summary['steady']['mean_distance'] - 50.0) < 3.0


def test_tracker_commands_follow_the_loss_table_at_tau(loss_run):
    """Every recorded command is the table's u(r, phi, tau) for the recorded odometry, the
    last recorded sighting and tau = odometry stamp - sighting stamp: the node measures tau
    as documented and uses the anticipating table while the target is lost."""
    latest, summary = loss_run
    law = TrackingLaw(load_table(summary['policy_table']['path'])[0])
    bag = str(latest / 'bag')
    odom, commands = {}, {}
    observations = []
    for topic, _, msg in read_messages(bag, ['/odom', '/target/observation', '/cmd_vel']):
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if topic == '/target/observation':
            observations.append((stamp, msg.point.x, msg.point.y))
        elif topic == '/odom':
            odom[stamp] = odometry_pose(msg)[:3]
        else:
            commands[stamp] = msg.twist.angular.z
    observations.sort()
    stamps = np.array([o[0] for o in observations])
    checked = lost = 0
    for stamp, (x, y, yaw) in sorted(odom.items()):
        i = np.searchsorted(stamps, stamp + 1e-9) - 1
        if i < 0:
            continue
        seen_at, tx, ty = observations[i]
        tau = max(0.0, stamp - seen_at)
        r, phi = relative_state(x, y, yaw, tx, ty)
        expected = float(law.command(r, phi, tau)[0])
        assert commands[stamp] == pytest.approx(expected, abs=1e-9), (stamp, tau)
        checked += 1
        lost += tau > 0
    assert checked == len(commands) and lost > 20
    # diagnostics say when the tracker is anticipating the loss, and publish tau
    states = set()
    for _, _, msg in read_messages(bag, ['/diagnostics']):
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'target' in values:
                states.add(values['target'])
                assert float(values['tau']) >= 0.0 or values['tau'] == 'nan'
    assert {'seen', 'lost: anticipating policy'} <= states, states
    assert Path(latest / 'summary.png').stat().st_size > 10_000
