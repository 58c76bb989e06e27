"""The bag tools on bad input and on a bag from a robot stack; strict JSON everywhere.

`summarize`, `analyze`, `rerun` and `replay` answer a missing path, a folder that is not a
bag, an empty or non-MCAP file, a bag without messages and a bag of another scenario with one
line on stderr and exit code 2 (no traceback: an exception would fail these tests).  A bag
with ``odom`` and ``target/observation`` only is scored against the observations.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import small_bags
from recorded_run import recorded_run
from sdc_guidance.app import cli
from sdc_guidance.app import strict_json
from sdc_guidance.analysis.tracking import (REFERENCE_GROUND_TRUTH, REFERENCE_OBSERVATION,
                                            TrackingSeries, tracking_summary)
from sdc_guidance.bag.checks import BagInputError, bag_scenario, check_bag


def strict_loads(text: str):
    """json.loads that refuses NaN and Infinity, as every non-Python parser does."""
    def refuse(name):
        raise ValueError(f'not strict JSON: {name}')
    return json.loads(text, parse_constant=refuse)


def _bad_inputs(tmp_path):
    """name -> (path argument, what the one line must say)."""
    folder = tmp_path / 'not_a_bag'
    folder.mkdir()
    (folder / 'notes.txt').write_text('hello')
    (tmp_path / 'zero.mcap').write_bytes(b'')
    (tmp_path / 'text.mcap').write_text('this is not a bag\n')
    (tmp_path / 'sqlite_0.db3').write_bytes(b'SQLite format 3\x00' + bytes(100))
    return {
        'missing': (tmp_path / 'missing', 'no such file or folder'),
        'folder': (folder, 'not a bag'),
        'zero_bytes': (tmp_path / 'zero.mcap', 'is empty (0 bytes)'),
        'not_mcap': (tmp_path / 'text.mcap', 'is not an MCAP file'),
        'sqlite': (tmp_path / 'sqlite_0.db3', 'ros2 bag convert'),
        'no_messages': (small_bags.empty_bag(tmp_path / 'empty'), 'holds no message'),
    }


def _one_error_line(capsys) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith('error: ') and 'Traceback' not in captured.err
    return lines[0]


@pytest.mark.parametrize('verb', ['summarize', 'analyze', 'rerun', 'replay'])
def test_every_bag_tool_refuses_bad_paths_with_one_line(verb, tmp_path, capsys):
    for name, (path, says) in _bad_inputs(tmp_path).items():
        assert cli.main([verb, str(path)]) == 2, (verb, name)
        line = _one_error_line(capsys)
        assert says in line and str(path) in line, (verb, name, line)


def test_a_bag_of_another_scenario_names_it_and_the_command_that_reads_it(tmp_path, capsys):
    wind = small_bags.wind_bag(tmp_path / 'wind_run' / 'bag')
    # a wind run folder as the demo leaves it: its summary.json has no tracker parameters
    (tmp_path / 'wind_run' / 'summary.json').write_text(json.dumps(
        {'reached_goal': True, 'guidance_parameters': {'wind_model': 'w2'}}))
    for verb, path in (('summarize', wind), ('rerun', tmp_path / 'wind_run'),
                       ('rerun', wind)):
        assert cli.main([verb, str(path)]) == 2
        line = _one_error_line(capsys)
        assert 'wind-guidance run' in line and f'sdc-guidance analyze {wind}' in line, line
        assert 'summary.json' not in line and 'tracker' not in line
    # analyze reads every scenario; a bag of none is refused, naming what it has
    clock = small_bags.clock_bag(tmp_path / 'clock')
    for verb in ('summarize', 'analyze', 'rerun'):
        assert cli.main([verb, str(clock)]) == 2
        line = _one_error_line(capsys)
        assert '/clock' in line and str(clock) in line, line
    assert not (tmp_path / 'analysis').exists()     # nothing written for a refused bag


def test_summarize_says_when_odometry_and_ground_truth_never_share_a_stamp(tmp_path, capsys):
    bag = small_bags.tracking_bag(tmp_path / 'bag', truth_offset_ns=1000)
    assert cli.main(['summarize', str(bag)]) == 2
    assert 'no odometry with target ground truth' in _one_error_line(capsys)


def test_bag_scenarios_are_told_from_topics():
    assert bag_scenario(['/odom', '/target/ground_truth', '/target/observation']) == 'tracking'
    assert bag_scenario(['/odom', '/target/observation']) == 'tracking-observed'
    assert bag_scenario(['/robot1/odom', '/robot1/target/observation'],
                        'robot1') == 'tracking-observed'
    assert bag_scenario(['/odom', '/goal', '/wind']) == 'wind'
    assert bag_scenario(['/agent0/odom', '/agent1/odom']) == 'formation'
    assert bag_scenario(['/state', '/control']) == 'self-trigger'
    assert bag_scenario(['/clock', '/odom']) is None


def test_check_bag_accepts_a_run_folder_and_a_single_file(tmp_path):
    bag = small_bags.tracking_bag(tmp_path / 'run' / 'bag')
    assert check_bag(tmp_path / 'run') == bag
    single = next(bag.glob('*.mcap'))
    assert check_bag(single) == single
    with pytest.raises(BagInputError, match='not a bag'):
        check_bag(tmp_path)


def test_analyze_of_a_zero_byte_file_does_not_exit_0_in_a_real_process(tmp_path):
    (tmp_path / 'zero.mcap').write_bytes(b'')
    result = subprocess.run([sys.executable, '-m', 'sdc_guidance.app.cli', 'analyze',
                             str(tmp_path / 'zero.mcap')], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"error: {tmp_path / 'zero.mcap'}: zero.mcap is empty (0 bytes), not a bag"]


def test_summarize_scores_a_robot_stack_bag_against_the_observations(tmp_path, capsys):
    bag = small_bags.robot_stack_bag(tmp_path / 'robot')
    assert cli.main(['summarize', str(bag), '--steady-start', '0']) == 0
    captured = capsys.readouterr()
    summary = strict_loads(captured.out)
    assert summary['reference'] == REFERENCE_OBSERVATION
    assert 'last target observation' in captured.err and REFERENCE_OBSERVATION in captured.err
    samples = int(small_bags.DURATION_S * 20)
    assert summary['samples'] == samples          # every odometry stamp, none before a sighting
    # the vehicle circles the observed target at RADIUS
    assert summary['mean_distance'] == pytest.approx(small_bags.RADIUS, abs=1e-9)
    assert summary['mean_abs_turn_rate'] == pytest.approx(0.1)
    loss = summary['observation_loss']
    # observations stop after 3.9 s and resume at 6.0 s: the odometry of 3.95..5.95 s is lost
    assert loss['loss_periods'] == 1
    assert loss['loss_intervals_s'] == [pytest.approx([3.95, 6.0])]
    assert loss['lost_fraction'] == pytest.approx(41 / samples)
    assert 'true_distance_while_lost' not in loss     # there is no ground truth to say it


def test_analyze_scores_a_robot_stack_bag_and_draws_it(tmp_path, capsys):
    bag = small_bags.robot_stack_bag(tmp_path / 'robot')
    assert cli.main(['analyze', str(bag), '--output', str(tmp_path / 'out')]) == 0
    captured = capsys.readouterr()
    printed = strict_loads(captured.out)
    assert REFERENCE_OBSERVATION in captured.err
    written = strict_loads((tmp_path / 'out' / 'metrics.json').read_text())
    assert written['metrics'] == printed['metrics']
    tracking, loss = printed['metrics']['tracking'], printed['metrics']['observation_loss']
    assert tracking['reference'] == loss['reference'] == REFERENCE_OBSERVATION
    assert tracking['mean_distance'] == pytest.approx(small_bags.RADIUS, abs=1e-9)
    assert tracking['commands_recorded'] == 200
    assert loss['loss_periods'] == 1 and loss['longest_loss_s'] == pytest.approx(2.05)
    assert loss['samples_without_observation'] == 41
    assert 'distance_during_loss' not in loss
    assert loss['distance_to_last_seen_during_loss']['mean_distance'] == \
        pytest.approx(small_bags.RADIUS)
    assert {p.rsplit('/', 1)[-1] for p in printed['figures']} == {'tracking.png',
                                                                   'histograms.png'}


def test_strict_json_writes_null_for_non_finite_numbers(tmp_path):
    value = {'nan': math.nan, 'inf': np.float64(np.inf), 'array': np.array([1.0, np.nan]),
             'int': np.int64(3), 'nested': [{'x': -math.inf}], 'ok': 1.5}
    text = strict_json.dumps(value)
    assert strict_loads(text) == {'nan': None, 'inf': None, 'array': [1.0, None], 'int': 3,
                                  'nested': [{'x': None}], 'ok': 1.5}
    assert strict_loads(strict_json.dump(value, tmp_path / 'v.json').read_text()) == \
        strict_loads(text)
    # a run without a recorded command: no turn rate rather than NaN
    n = 4
    series = TrackingSeries(np.arange(n, dtype=float), np.zeros(n), np.zeros(n),
                            np.full(n, 50.0), np.zeros(n), np.full(n, 50.0), np.zeros(n),
                            np.full(n, np.nan))
    summary = tracking_summary(series, 50.0, 0.0)
    assert summary['mean_abs_turn_rate'] is None
    assert summary['reference'] == REFERENCE_GROUND_TRUTH


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    return recorded_run(tmp_path_factory)


def test_demo_summary_is_strict_json_and_summarize_reads_the_run_folder(run, capsys):
    run_dir, _ = run
    strict_loads((run_dir / 'summary.json').read_text())
    assert cli.main(['summarize', str(run_dir)]) == 0
    assert strict_loads(capsys.readouterr().out)['reference'] == REFERENCE_GROUND_TRUTH


def test_a_contract_topic_of_another_type_is_refused_in_one_line(tmp_path, capsys):
    """/odom recorded as PointStamped (another stack's bag, or a damaged channel record in a
    file without CRCs) is bad input, not an AttributeError from deep in the scoring."""
    from rclpy.serialization import serialize_message

    from sdc_guidance.bag import McapBagWriter

    bag = tmp_path / 'retyped'
    with McapBagWriter(bag) as writer:
        writer.add_topic('/odom', 'geometry_msgs/msg/PointStamped')
        writer.add_topic('/target/observation', 'nav_msgs/msg/Odometry')
        for k in range(5):
            writer.write('/odom', serialize_message(small_bags._point(k, 1.0, 2.0)), k)
            writer.write('/target/observation',
                         serialize_message(small_bags._odometry(k, 0.0, 0.0)), k)
    for argv in (['summarize', str(bag)],
                 ['analyze', str(bag), '--no-plots', '--output', str(tmp_path / 'a')]):
        assert cli.main(argv) == 2
        out, err = capsys.readouterr()
        assert out == ''
        assert err == (f'error: {bag}: topic /odom is geometry_msgs/msg/PointStamped, not '
                       'nav_msgs/msg/Odometry as it is read\n')
