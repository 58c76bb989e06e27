"""Backward jumps of time over DDS: one tracker process survives a simulator restarted from
t = 0 and a bag replayed in a loop, answering every step of every run.

Before the reset existed the tracker's input gates remembered the first run's last stamp and
dropped the whole second run as out of order (the simulator then timed out at every step).
"""
from __future__ import annotations

import re
from functools import partial

import pytest
import rclpy
from geometry_msgs.msg import TwistStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

from ros_helpers import spin_until as _spin_until
from sdc_guidance.contract import (LOCKSTEP_FORMATION_AGENT, LOCKSTEP_QOS, RECORDED_RUN_TRACKER,
                                   TRACKER_READY)
from sdc_guidance.app.launcher import ProcessGroup, ros_args
from test_interop import write_foreign_bag

TIMEOUT_S = 60.0
spin_until = partial(_spin_until, timeout=TIMEOUT_S, poll=0.02)
DURATION_S, STEP_S = 2.0, 0.05
STEPS = int(round(DURATION_S / STEP_S)) + 1        # the simulator answers its final state too


class Listener:
    """The test's own node: records every cmd_vel (reliable, deep enough for two runs)."""

    def __init__(self):
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('jump_listener', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.commands = []
        self.sub = self.node.create_subscription(
            TwistStamped, '/cmd_vel', self.commands.append,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _stamp(c) -> int:
    return c.header.stamp.sec * 10**9 + c.header.stamp.nanosec


def test_two_lockstep_runs_from_zero_against_one_tracker_are_both_answered(tmp_path,
                                                                            ros_domain_env):
    listener = Listener()
    group = ProcessGroup(str(tmp_path / 'logs'), ros_domain_env)
    try:
        with group:
            tracker = group.start('tracker', ros_args({
                'use_sim_time': True, **RECORDED_RUN_TRACKER}))
            assert spin_until(listener.executor, lambda: tracker.poll() is None and
                              listener.sub.get_publisher_count() >= 1), 'no tracker'
            runs = []
            for run in range(2):
                before = len(listener.commands)
                sim = group.start('simulator', ros_args({
                    'duration': DURATION_S, 'step': STEP_S, 'seed': 3, 'lockstep': True,
                    'required_subscribers': ['odom=1', 'target/observation=1', 'cmd_vel=2'],
                    'start_triggers': [TRACKER_READY], 'transient_local': True,
                    'observation_type': 'pose_array', **LOCKSTEP_QOS}), name=f'simulator{run}')
                assert spin_until(listener.executor, lambda: sim.poll() is not None), \
                    f'simulator run {run} did not end'
                assert sim.returncode == 0
                assert spin_until(listener.executor,
                                  lambda: len(listener.commands) >= before + STEPS)
                runs.append(listener.commands[before:])
            codes = group.stop()
    finally:
        listener.close()
    logs = tmp_path / 'logs'
    for run in range(2):
        log = (logs / f'simulator{run}.log').read_text()
        assert 'lockstep_timeouts=0' in log, log        # every step was answered at once
        assert f'commands={STEPS}' in log, log
    first, second = runs
    assert len(first) == len(second) == STEPS
    assert [_stamp(c) for c in first] == [_stamp(c) for c in second] == \
        [k * int(STEP_S * 1e9) for k in range(STEPS)]
    # the same scenario, the same commands: the reset leaves nothing of the first run behind
    assert [c.twist.angular.z for c in first] == [c.twist.angular.z for c in second]
    tracker_log = (logs / 'tracker.log').read_text()
    assert codes['tracker'] == 0, tracker_log
    assert len(re.findall(r'WARN.*new run, run state reset', tracker_log)) == 1, tracker_log
    assert 'time_resets=1' in tracker_log
    assert 'dropped 0 inputs' in tracker_log, tracker_log


def test_replay_loop_into_a_tracker_is_answered_on_every_loop(tmp_path, ros_domain_env):
    bag = tmp_path / 'foreign'
    steps = write_foreign_bag(bag)
    loops = 3
    listener = Listener()
    group = ProcessGroup(str(tmp_path / 'logs'), ros_domain_env)
    try:
        with group:
            tracker = group.start('tracker', ros_args({'use_sim_time': True,
                                                       'transient_local': True, **LOCKSTEP_QOS}))
            assert spin_until(listener.executor, lambda: tracker.poll() is None and
                              listener.sub.get_publisher_count() >= 1), 'no tracker'
            group.start('replay', ros_args({
                'bag': str(bag), 'loop': True,
                'remap': ['/robot/odometry:=odom', '/robot/target_pose:=target/observation'],
                'adapt': ['/robot/target_pose=pose_to_point'],
                'lockstep': True, 'transient_local': True, 'lockstep_timeout': 5.0,
                'required_subscribers': ['odom=1', 'target/observation=1', '/clock=1']}))
            assert spin_until(listener.executor, lambda: len(listener.commands) >= loops * steps,
                              timeout=TIMEOUT_S * 2), \
                f'{len(listener.commands)} commands; ' + \
                (tmp_path / 'logs' / 'replay.log').read_text()
            group.stop()
    finally:
        listener.close()
    commands = listener.commands[:loops * steps]
    stamps = [_stamp(c) for c in commands]
    turns = [c.twist.angular.z for c in commands]
    for k in range(1, loops):
        assert stamps[k * steps:(k + 1) * steps] == stamps[:steps]
        assert turns[k * steps:(k + 1) * steps] == turns[:steps]
    assert len(set(stamps[:steps])) == steps
    tracker_log = (tmp_path / 'logs' / 'tracker.log').read_text()
    assert len(re.findall(r'WARN.*new run, run state reset', tracker_log)) >= loops - 1, \
        tracker_log


# the other commanding nodes: one controller process, its lockstep source run twice from t = 0
_FORMATION_AGENT = {'mode': 'reference', 'use_sim_time': True, 'transient_local': True,
                    'nominal_distances': [5.0], **LOCKSTEP_FORMATION_AGENT, **LOCKSTEP_QOS}
SCENARIOS = {
    'wind_guidance': (
        [('wind_guidance', {'use_sim_time': True, 'wind_model': 'w2', 'transient_local': True,
                            **LOCKSTEP_QOS}, '')],
        'simulator', {'wind_model': 'w2', 'speed': 1.0, 'step': 0.02, 'duration': 2.0,
                      'vehicle_x': -3.0, 'vehicle_y': 1.0, 'vehicle_heading': 0.0,
                      'required_subscribers': ['odom=1', 'wind=1', 'cmd_vel=1'],
                      'start_triggers': ['wind_guidance/ready'], 'transient_local': True,
                      **LOCKSTEP_QOS}),
    # transient-local, as recorded: the plant must not take the earlier run's schedules
    # from the self_trigger's writer history
    'self_trigger': (
        [('self_trigger', {'use_sim_time': True, 'transient_local': True, **LOCKSTEP_QOS}, '')],
        'sampled_plant', {'duration': 2.0, 'transient_local': True, **LOCKSTEP_QOS}),
    'formation_agent': (
        [('formation_agent', {**_FORMATION_AGENT, 'neighbours': ['agent1']}, 'agent0'),
         ('formation_agent', {**_FORMATION_AGENT, 'neighbours': ['agent0']}, 'agent1')],
        'team_simulator', {'agents': 2, 'duration': 2.0, 'odom_subscribers': 2,
                           'start_triggers': ['/agent0/formation_agent/ready',
                                              '/agent1/formation_agent/ready'],
                           **LOCKSTEP_QOS}),
}


def _report(log: str, name: str) -> str:
    """The source's shutdown report without the counts of an earlier run's commands (from a
    transient-local writer's history): dropped as written before the run or, if they came
    before the run began, as ahead of its time."""
    lines = [line for line in log.splitlines() if line.startswith(f'[{name}]')]
    assert lines, log
    return re.sub(r'(commands|inputs)_dropped_(ahead|earlier_run)=\d+(, )?', '', lines[-1])


@pytest.mark.parametrize('scenario', sorted(SCENARIOS))
def test_a_source_restarted_from_zero_is_answered_at_every_step(scenario, tmp_path,
                                                                ros_domain_env):
    controllers, source, source_params = SCENARIOS[scenario]
    listener = Listener()
    group = ProcessGroup(str(tmp_path / 'logs'), ros_domain_env)
    names = [ns or node for node, _, ns in controllers]
    try:
        with group:
            procs = [group.start(node, ros_args(params, namespace=ns), name=ns or node)
                     for node, params, ns in controllers]
            for run in range(2):
                sim = group.start(source, ros_args({'seed': 3, **source_params}),
                                  name=f'{source}{run}')
                assert spin_until(listener.executor, lambda: sim.poll() is not None), \
                    (tmp_path / 'logs' / f'{source}{run}.log').read_text()
                assert sim.returncode == 0
                assert all(p.poll() is None for p in procs)
            codes = group.stop()
    finally:
        listener.close()
    logs = tmp_path / 'logs'
    reports = [_report((logs / f'{source}{run}.log').read_text(), source) for run in range(2)]
    assert 'lockstep_timeouts=0' in reports[0], reports
    # the second run is answered at every step, as the first: the same report, word by word
    assert reports[1] == reports[0]
    for name in names:
        log = (logs / f'{name}.log').read_text()
        assert codes[name] == 0, log
        assert 'time_resets=1' in log, log
        assert len(re.findall(r'WARN.*new run, run state reset', log)) == 1, log
