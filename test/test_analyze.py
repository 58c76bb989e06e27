"""`sdc-guidance analyze`: metrics registry, observation-loss metrics, JSON and figures."""
from __future__ import annotations

import json

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message

from recorded_run import DURATION_S, SEEN_S, UNSEEN_S, recorded_run
from sdc_guidance.app import cli
from sdc_guidance.app import bag_metrics
from sdc_guidance.app.bag_metrics import (METRICS, Metric, analyze_bag, loss_intervals,
                                               loss_mask, register_metric)
from sdc_guidance.bag import McapBagWriter

STEP_S = 0.05


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    return recorded_run(tmp_path_factory)


def test_loss_mask_marks_samples_inside_long_observation_gaps():
    samples = np.arange(60) * 50 / 1000                  # 20 Hz for 3 s (exact multiples)
    # observations at 10 Hz (half the sample rate) from 0.5 s, a gap from 1.0 to 2.0 s, and
    # none after 2.5 s although the recording goes on
    seen = np.concatenate([np.arange(500, 1001, 100), np.arange(2000, 2501, 100)]) / 1000
    lost = loss_mask(samples, seen, gap=0.15)
    expected = ((samples > 1.0 + 1e-9) & (samples < 2.0 - 1e-9)) | (samples > 2.5 + 1e-9)
    assert np.array_equal(lost, expected)
    assert not lost[samples < 0.5].any()          # never seen yet is not a loss
    intervals = loss_intervals(samples, lost)
    assert intervals[0] == pytest.approx((1.05, 2.0))
    assert intervals[1] == pytest.approx((2.55, samples[-1]))
    assert not loss_mask(samples, np.array([]), 0.1).any()


def test_demo_bag_observation_loss(run, tmp_path):
    run_dir, _ = run
    result = analyze_bag(run_dir / 'bag', tmp_path)
    loss = result['metrics']['observation_loss']
    period = SEEN_S + UNSEEN_S
    expected = [(k * period + SEEN_S, min((k + 1) * period, DURATION_S))
                for k in range(int(DURATION_S // period))]
    assert loss['loss_periods'] == len(expected) == 2
    for got, want in zip(loss['loss_intervals_s'], expected):
        assert got == pytest.approx(want, abs=1e-9)
    steps_unseen = int(round(UNSEEN_S / STEP_S))
    assert loss['samples_without_observation'] == len(expected) * steps_unseen
    assert loss['observations'] == loss['samples'] - len(expected) * steps_unseen
    assert loss['longest_loss_s'] == pytest.approx(UNSEEN_S)
    last_seen = loss['distance_to_last_seen_during_loss']
    assert last_seen['samples'] == loss['samples_without_observation']
    # the tracker keeps circling the last-seen position: that distance stays near d
    assert abs(last_seen['mean_distance'] - 50.0) < 10.0
    assert loss['observation_gap_s'] == pytest.approx(1.5 * STEP_S)
    # a tracking bag: the wind, team and self-trigger metrics do not apply
    assert set(result['not_applicable']) == {'goal', 'formation', 'self_trigger'}
    assert {p.rsplit('/', 1)[-1] for p in result['figures']} == {'tracking.png',
                                                                  'histograms.png'}
    for figure in result['figures']:
        with open(figure, 'rb') as f:
            assert f.read(8) == b'\x89PNG\r\n\x1a\n'
        assert (tmp_path / figure.rsplit('/', 1)[-1]).stat().st_size > 10_000
    assert json.loads((tmp_path / 'metrics.json').read_text())['metrics'] == \
        json.loads(json.dumps(result['metrics']))


def _tracking_only_bag(path, steps=5):
    with McapBagWriter(path) as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        writer.add_topic('/target/ground_truth', 'geometry_msgs/msg/PointStamped')
        for k in range(steps):
            stamp = Time(sec=k)
            odom, truth = Odometry(), PointStamped()
            odom.header.stamp = truth.header.stamp = stamp
            odom.pose.pose.position.x = -40.0 - k
            writer.write('/target/ground_truth', serialize_message(truth), k * 10**9)
            writer.write('/odom', serialize_message(odom), k * 10**9)
    return path


def test_metrics_run_by_topics_present_and_registry_is_open(tmp_path):
    bag = _tracking_only_bag(tmp_path / 'bag')
    calls = []
    extra = Metric('goal_test', ('odom', 'goal'), lambda context: calls.append('goal') or {})
    seen = Metric('odom_count', ('odom',), lambda context: {'n': context.count('odom')})
    try:
        register_metric(extra)
        register_metric(seen)
        result = analyze_bag(bag, tmp_path / 'out', plots=False)
    finally:
        METRICS.pop('goal_test')
        METRICS.pop('odom_count')
    assert set(result['metrics']) == {'tracking', 'odom_count'}
    assert result['metrics']['odom_count'] == {'n': 5}
    assert result['metrics']['tracking']['mean_distance'] == pytest.approx(42.0)
    assert 'commands_recorded' not in result['metrics']['tracking']
    assert result['not_applicable'] == {
        'observation_loss': 'bag lacks /target/observation',
        'goal': 'bag lacks /goal', 'goal_test': 'bag lacks /goal',
        'formation': 'bag lacks /agent0/odom, /agent1/odom',
        'self_trigger': 'bag lacks /state, /control'}
    assert calls == []
    assert result['figures'] == []
    with pytest.raises(ValueError, match='unknown metric'):
        analyze_bag(bag, tmp_path / 'x', metrics=['nope'])
    assert list(bag_metrics.METRICS)[:2] == ['tracking', 'observation_loss']


def test_analyze_cli(tmp_path, capsys):
    bag = _tracking_only_bag(tmp_path / 'bag')
    assert cli.main(['analyze', str(bag), '--no-plots']) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed['metrics']['tracking']['samples'] == 5
    assert (tmp_path / 'analysis' / 'metrics.json').is_file()      # default: beside the bag
    assert cli.main(['analyze', str(tmp_path / 'missing')]) == 2
    assert 'error' in capsys.readouterr().err
