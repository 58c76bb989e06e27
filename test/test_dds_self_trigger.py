"""Self-triggered loops over DDS, every node its own process, recorded to a bag.

* The wheeled cart (dissertation eq. 7.52): sampled_plant + self_trigger + recorder.  The plant owns
  sim time and runs in lockstep, so the recorded run equals, sample for sample and bit for bit,
  the same run computed off-line (trigger.run.replay_run).
* The tracker with the §3.4 rule (update_rule: self_triggered) against the fixed 20 Hz loop on
  the same seed; both loops are computed off-line by sim.tracking_twin, which the DDS runs equal.
"""

import copy

import numpy as np
import pytest

from sdc_guidance.bag.reader import read_messages
from sdc_guidance.app.demo import run_demo
from sdc_guidance.sim.tracking_twin import twin_of_demo
from sdc_guidance.trigger.examples import example
from sdc_guidance.app.self_trigger_demo import (replay_run, run_self_trigger_demo,
                                                sampled_run_from_bag)
from sdc_guidance.trigger.solver import InterExecutionRule

DURATION = 10.0


@pytest.fixture(scope='module')
def cart_run(tmp_path_factory):
    root = tmp_path_factory.mktemp('self_trigger')
    return run_self_trigger_demo(str(root), 'cart', DURATION, seed=1)


def test_cart_run_is_the_offline_run_sample_for_sample(cart_run):
    assert cart_run['lockstep_timeouts'] == 0
    recorded = sampled_run_from_bag(cart_run['bag'], DURATION)
    offline = replay_run('cart', DURATION, step=1e-3, seed=1)
    assert cart_run['updates_reported'] == recorded.stamp_ns.size == offline.stamp_ns.size
    np.testing.assert_array_equal(recorded.stamp_ns, offline.stamp_ns)
    np.testing.assert_array_equal(recorded.state, offline.state)
    np.testing.assert_array_equal(recorded.control, offline.control)
    np.testing.assert_array_equal(recorded.next_ns, offline.next_ns)


def test_cart_samples_follow_the_schedule_and_the_rule(cart_run):
    run = sampled_run_from_bag(cart_run['bag'], DURATION)
    ex = example('cart')
    rule = InterExecutionRule(ex.params, 'ab')
    assert run.stamp_ns[0] == 0 and np.linalg.norm(run.state[0]) == pytest.approx(5.0)
    # every sample is taken exactly at the time scheduled from the one before
    np.testing.assert_array_equal(run.stamp_ns[1:], run.next_ns[:-1])
    for x, u, t, nxt in zip(run.state, run.control, run.stamp_ns, run.next_ns):
        np.testing.assert_array_equal(u, ex.feedback(x))                   # u = [k1 x1, k2 x2]
        assert nxt - t == int(round(rule.tau_scalar(float(np.hypot(*x))) * 1e9))
    # one request per sample after the first (the first sample is the plant's t = 0)
    requests = sum(1 for _ in read_messages(cart_run['bag'], ['/sample_request']))
    assert requests == run.stamp_ns.size - 1
    topics = {topic for topic, _, _ in read_messages(cart_run['bag'])}
    assert {'/clock', '/state', '/control', '/sample_request', '/self_trigger/next_update',
            '/diagnostics'} <= topics
    # one run of 10 s: tau from tau(5) = 0.023 s up, time average 0.217 s (Fig. 7.4: 1000
    # runs give 0.225 +- 0.034 s over runs, so one run lies within 0.15-0.30 s)
    summary = run.summary()
    # the shortest interval comes near the start, from |x| ~ 5 (noise can push |x| past it)
    assert 0.8 * rule.tau_scalar(5.0) < summary['tau_min'] <= run.tau[0]
    assert 0.15 < summary['tau_time_average'] < 0.30
    assert summary['final_state_norm'] < 3.0


def test_analyze_reports_the_update_intervals(cart_run, tmp_path):
    from sdc_guidance.app.bag_metrics import analyze_bag
    run = sampled_run_from_bag(cart_run['bag'], DURATION)
    result = analyze_bag(cart_run['bag'], tmp_path, plots=False)
    metric = result['metrics']['self_trigger']
    intervals = np.diff(run.stamp_ns) * 1e-9
    assert metric['samples'] == run.stamp_ns.size
    assert metric['interval_min_s'] == pytest.approx(intervals.min())
    assert metric['interval_mean_s'] == pytest.approx(intervals.mean())
    assert metric['controls'] == run.stamp_ns.size


#: Length of the self-triggered DDS run, s: its twin (equal to it, command for command) is
#: continued to TRACKER_DURATION off-line for the comparison with the fixed-rate loop.
DDS_TRACKER_DURATION = 20.0
#: Length of that comparison, s: long enough that the spread of the paired difference (below)
#: is well under the issue's 1 m.
TRACKER_DURATION = 150.0
# The sd of (self-triggered - fixed-rate) whole-run mean distance over one TRACKER_DURATION run
# of this scenario on the same seed is 0.297 m, measured with the twin over seeds 101-124
# (test_trigger_table_rule.test_self_triggered_twin_paired_monte_carlo, slow, asserts < 0.35).


@pytest.fixture(scope='module')
def tracker_run(tmp_path_factory):
    """The demo with the tracker self-triggered, default seed and parameters."""
    root = tmp_path_factory.mktemp('tracker_self_trigger')
    return run_demo(str(root), duration=DDS_TRACKER_DURATION,
                    tracker_overrides={'update_rule': 'self_triggered'})


def test_self_triggered_tracker_is_its_twin(tracker_run):
    """The self-triggered DDS run equals its self-triggered twin, to the last bit, and holds
    its command between updates."""
    run = tracker_run
    assert run['simulator_parameters']['seed'] == 1
    assert run['lockstep_timeouts'] == 0
    steps = round(DDS_TRACKER_DURATION / run['simulator_parameters']['step']) + 1
    assert run['commands_published'] == run['commands_recorded'] == steps   # one per odom
    assert run['tracker_parameters']['update_rule'] == 'self_triggered'
    twin = twin_of_demo(run)
    commands = _turn_rates(run)
    np.testing.assert_array_equal(commands, twin.turn_rate)
    assert run['mean_distance'] == twin.mean_distance
    assert run['command_updates'] == twin.updates
    # the command changes only at updates (held in between)
    assert int(np.count_nonzero(np.diff(commands))) < run['command_updates']


def test_self_triggered_tracker_keeps_the_standoff_with_3x_fewer_updates(tracker_run):
    """Issue 6: mean standoff within 1 m of the fixed-rate loop's, >= 3x fewer updates.

    Both loops over TRACKER_DURATION are computed by the twin from the DDS run's summary: the
    self-triggered one continues the DDS run (its first DDS_TRACKER_DURATION seconds are the
    DDS run's commands, checked here), and the fixed-rate DDS demo equals its twin in
    test_dds_demo.py, so the twin *is* each DDS loop.  Same seed (common random numbers: the
    same target path): pairing removes the target path's share of the run-to-run spread; what
    is left is the sd of the paired difference, 0.30 m at 150 s (0.51 m at 100 s, 0.82 m at
    50 s; 24 seeds), so 1 m is 3.4 sd (a false failure about once in 1000 seeds if the
    difference is normal; the largest of the 24 was 0.75 m).  Seed: the simulator's default
    (1), not chosen from results; it gives +0.57 m at 5.99 updates per second against 20.0.
    """
    longer = copy.deepcopy(tracker_run)
    longer['simulator_parameters']['duration'] = TRACKER_DURATION
    triggered = twin_of_demo(longer)
    commands = _turn_rates(tracker_run)
    np.testing.assert_array_equal(triggered.turn_rate[:commands.size], commands)
    fixed = twin_of_demo(longer, 'every_sample')
    steps = round(TRACKER_DURATION / tracker_run['simulator_parameters']['step']) + 1
    assert fixed.updates == steps and fixed.updates_per_second == pytest.approx(20.0, rel=1e-3)
    difference = triggered.mean_distance - fixed.mean_distance
    assert abs(difference) < 1.0, difference        # 1 m = 3.4 sd of 0.30 m
    assert 3.0 * triggered.updates <= fixed.updates


def _turn_rates(run) -> np.ndarray:
    return np.array([m.twist.angular.z for _, _, m in read_messages(run['bag'], ['/cmd_vel'])])
