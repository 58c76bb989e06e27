"""`sdc-guidance rerun`: a recorded run's inputs into a fresh tracker, commands compared.

The tracker is deterministic and the replay is in lockstep on the recorded sim time, so the
re-run must reproduce every recorded command exactly; a changed tracker parameter must show
up as a divergence.  The comparison and the input ordering are also checked on synthetic
data, without ROS.
"""
from __future__ import annotations

import json
import math

import pytest
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

import small_bags
from recorded_run import recorded_run
from sdc_guidance.app import cli
from sdc_guidance.bag import McapBagWriter
from sdc_guidance.bag.reader import read_raw_messages
from sdc_guidance.contract import LOCKSTEP_QOS
from sdc_guidance.app.resources import config_file
from sdc_guidance.app.run_folder import read_parameter_file, write_parameter_file
from sdc_guidance.app.rerun import (TRACKER_PARAMETERS_FILE, RerunError, command_series,
                                compare_commands, find_recorded_run, prepare_inputs, run_rerun)


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    return recorded_run(tmp_path_factory)


def test_demo_stores_the_tracker_parameters_it_used(run):
    run_dir, summary = run
    stored = yaml.safe_load((run_dir / TRACKER_PARAMETERS_FILE).read_text())
    params = stored['/**']['ros__parameters']
    assert params['use_sim_time'] is True and params['pair_observations'] is False
    configured = read_parameter_file(config_file('tracker.yaml'))
    assert params == {**configured, 'use_sim_time': True, 'policy_table': '', **LOCKSTEP_QOS}


def test_rerun_reproduces_every_recorded_command(run, tmp_path):
    run_dir, summary = run
    report = run_rerun(run_dir, tmp_path / 'rerun')
    steps = summary['commands_recorded']
    assert steps == 241                                     # 12 s at 50 ms, plus the final state
    assert report['commands_recorded'] == report['commands_rerun'] == steps
    assert report['commands_matched'] == steps
    assert report['missing_in_rerun'] == report['extra_in_rerun'] == 0
    assert report['max_abs_speed_difference'] == 0.0
    assert report['lockstep_timeouts'] == 0
    assert report['rerun_commands_published'] == steps
    assert report['inputs_replayed']['/odom'] == steps
    # unseen 2 s of every 6 s: 80 of the 241 steps carry no observation
    assert report['inputs_replayed']['/target/observation'] == steps - 80
    assert json.loads((tmp_path / 'rerun' / 'rerun.json').read_text()) == \
        json.loads(json.dumps(report))

    recorded = command_series(run_dir / 'bag')
    rerun = command_series(tmp_path / 'rerun' / 'bag')
    # every command is bit-identical: the recorded run's simulator and the re-run's replay
    # both start only once the tracker reports its inputs matched (tracker/ready)
    assert rerun == recorded
    assert report['identical'] and report['within_tolerance']
    assert report['max_abs_turn_rate_difference'] == 0.0
    assert report['rms_turn_rate_difference'] == 0.0
    assert report['first_divergence_s'] is None


def test_rerun_cli_reports_a_changed_parameter_as_divergence(run, tmp_path, capsys):
    run_dir, _ = run
    code = cli.main(['rerun', str(run_dir), '--output', str(tmp_path / 'nearest'),
                     '--set', 'interpolation=nearest'])
    out = capsys.readouterr().out.rstrip('\n').split('\n')
    # the report, then the line naming the re-run's summary and picture
    report = json.loads('\n'.join(out[:-1]))
    assert out[-1].startswith('summary: ') and out[-1].endswith('summary.png')
    assert code == 1
    assert report['commands_matched'] == report['commands_recorded'] == 241
    assert report['max_abs_turn_rate_difference'] > 1e-3
    assert 0.0 < report['rms_turn_rate_difference'] <= report['max_abs_turn_rate_difference']
    assert report['first_divergence_s'] is not None and report['first_divergence_s'] >= 0.0
    assert report['diverging_commands'] > 0 and not report['within_tolerance']
    stored = yaml.safe_load((tmp_path / 'nearest' / TRACKER_PARAMETERS_FILE).read_text())
    assert stored['/**']['ros__parameters']['interpolation'] == 'nearest'


# ------------------------------------------------------------------------------ ROS-free

def test_compare_commands_counts_and_first_divergence():
    recorded = {k * 50_000_000: (10.0, 0.1 * k) for k in range(10)}
    assert compare_commands(recorded, dict(recorded))['identical']
    rerun = dict(recorded)
    rerun[3 * 50_000_000] = (10.0, 0.3 + 1e-12)             # below tolerance
    rerun[6 * 50_000_000] = (10.0, 0.6 + 0.02)
    rerun[8 * 50_000_000] = (10.0, math.nan)
    del rerun[5 * 50_000_000]
    rerun[99] = (10.0, 0.0)
    report = compare_commands(recorded, rerun, tolerance=1e-9)
    assert (report['commands_matched'], report['missing_in_rerun'], report['extra_in_rerun']) \
        == (9, 1, 1)
    assert report['first_divergence_s'] == pytest.approx(0.25)   # the missing command
    assert report['max_abs_turn_rate_difference'] == math.inf     # NaN counts as divergence
    assert report['diverging_commands'] == 2
    assert not report['identical'] and not report['within_tolerance']
    close = dict(recorded)
    close[0] = (10.0, 1e-12)
    report = compare_commands(recorded, close, tolerance=1e-9)
    assert report['within_tolerance'] and not report['identical']
    assert report['max_abs_turn_rate_difference'] == pytest.approx(1e-12)
    assert report['rms_turn_rate_difference'] == pytest.approx(1e-12 / math.sqrt(10))


def _stamp(ns: int) -> Time:
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def test_prepare_inputs_orders_each_step_as_the_simulator_publishes(tmp_path):
    """Recorder log times may put a step's odometry before its observation; the inputs bag
    restores clock, ground truth, observation, odometry for every stamp."""
    bag = tmp_path / 'recorded'
    sent = {}
    with McapBagWriter(bag) as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        writer.add_topic('/target/observation', 'geometry_msgs/msg/PointStamped')
        writer.add_topic('/target/ground_truth', 'geometry_msgs/msg/PointStamped')
        writer.add_topic('/cmd_vel', 'geometry_msgs/msg/TwistStamped')
        for k in range(3):
            t = k * 50_000_000
            odom, point = Odometry(), PointStamped()
            odom.header.stamp = point.header.stamp = _stamp(t)
            point.point.x = float(k)
            messages = {'/odom': odom, '/target/observation': point,
                        '/target/ground_truth': point, '/clock': Clock(clock=_stamp(t))}
            # scrambled, and logged one step late as a recorder on sim time may do
            for topic in ('/odom', '/target/observation', '/clock', '/target/ground_truth'):
                data = serialize_message(messages[topic])
                sent[(topic, t)] = data
                writer.write(topic, data, t + 50_000_000 if topic == '/odom' else t)
    counts = prepare_inputs(bag, tmp_path / 'inputs')
    assert counts == {'/clock': 3, '/target/ground_truth': 3, '/target/observation': 3,
                      '/odom': 3}
    got = list(read_raw_messages(tmp_path / 'inputs'))
    order = ['/clock', '/target/ground_truth', '/target/observation', '/odom']
    assert [m.topic for m in got] == order * 3
    assert [m.log_time_ns for m in got] == [k * 50_000_000 for k in range(3) for _ in order]
    assert all(m.data == sent[(m.topic, m.log_time_ns)] for m in got)
    with pytest.raises(RerunError, match='/odom'):
        prepare_inputs(_bag_without_odom(tmp_path), tmp_path / 'none')
    assert command_series(bag) == {}


def _bag_without_odom(tmp_path):
    bag = tmp_path / 'no_odom'
    with McapBagWriter(bag) as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        writer.write('/clock', serialize_message(Clock()), 0)
    return bag


def test_find_recorded_run_needs_parameters(tmp_path):
    with pytest.raises(RerunError, match='none of those topics'):
        find_recorded_run(_bag_without_odom(tmp_path))
    bag = small_bags.tracking_bag(tmp_path / 'bag')
    with pytest.raises(RerunError, match='tracker parameters'):
        find_recorded_run(bag)
    with pytest.raises(RerunError, match='no such file'):
        find_recorded_run(tmp_path / 'missing')
    (tmp_path / 'summary.json').write_text(json.dumps({'reached_goal': True}))
    with pytest.raises(RerunError, match='holds no tracker_parameters'):
        find_recorded_run(bag)
    (tmp_path / 'summary.json').write_text('{"cut off')
    with pytest.raises(RerunError, match='is not readable JSON'):
        find_recorded_run(bag)
    with pytest.raises(RerunError, match='No such file'):
        find_recorded_run(bag, tmp_path / 'none.yaml')
    (tmp_path / 'bad.yaml').write_text('[1, 2')
    with pytest.raises(RerunError, match='not a ROS 2 parameter file'):
        find_recorded_run(bag, tmp_path / 'bad.yaml')
    (tmp_path / 'summary.json').write_text(json.dumps({'tracker_parameters': {'speed': 10.0}}))
    found, params = find_recorded_run(bag)
    assert found == bag and params['speed'] == 10.0 and params['transient_local'] is True
    write_parameter_file(str(tmp_path / 'p.yaml'), {'speed': 12.0})
    assert find_recorded_run(bag, tmp_path / 'p.yaml')[1] == {'speed': 12.0}
