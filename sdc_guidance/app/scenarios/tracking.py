"""The tracking scenario (dissertation ch. 3-4): simulator + tracker, a policy table.

The tracker follows a moving target at its nominal distance on the policy table's commands;
observation loss is this kind with a loss-anticipating table and an observation process
(``config/demo_observation_loss.yaml``).  Its summary is the distance statistics of the run
with the table it ran with and the nodes' counters; its picture is
:func:`sdc_guidance.app.plots.plot_tracking_run`'s.
"""
from __future__ import annotations

import os

from sdc_guidance.app.run_folder import read_parameter_file
from sdc_guidance.app.scenario import (NodeLaunch, RunContext, Scenario, fixed_nodes,
                                       lockstep_published)
from sdc_guidance.contract import (CMD_VEL, GROUND_TRUTH, LOCKSTEP_QOS, OBSERVATION,
                                   OBSERVATION_MSG_TYPES, ODOM, TRACKING_TOPICS, absolute_topic)

__all__ = ['SCENARIO']


def _prepare(overrides: dict) -> dict:
    from sdc_guidance.policy.defaults import BUILTIN_PREFIX, load_table

    tracker = overrides.setdefault('tracker', {})
    policy_table = tracker.get('policy_table', '')
    if policy_table and not policy_table.startswith(BUILTIN_PREFIX):
        policy_table = tracker['policy_table'] = os.path.abspath(policy_table)
    # a built-in table is solved (and cached) here, before any node starts, so the tracker
    # does not spend its start-up solving
    table, table_path = load_table(policy_table, print)
    return {'table': table, 'table_path': table_path}


def _topics(launches: list) -> list:
    """The recorded topics of a tracking run, target/observation typed as its simulator
    publishes it."""
    simulator = next(launch for launch in launches if launch.label == 'simulator')
    kind = simulator.params.get('observation_type', 'point')
    return [f'{OBSERVATION}:{OBSERVATION_MSG_TYPES[kind]}' if topic == OBSERVATION else topic
            for topic in TRACKING_TOPICS]


def _launches(duration: float, overrides: dict, prepared: dict) -> list:
    from sdc_guidance.app.resources import config_file

    # reliable inputs win over the user's: a composed run is loss-free and equals its twin
    sim = {**read_parameter_file(config_file('simulator.yaml')), 'duration': duration,
           **overrides.get('simulator', {}), **LOCKSTEP_QOS}
    trk = {**read_parameter_file(config_file('tracker.yaml')), 'use_sim_time': True,
           **overrides.get('tracker', {}), **LOCKSTEP_QOS}
    return [NodeLaunch('tracker', 'tracker', trk, managed=True),
            NodeLaunch('simulator', 'simulator', sim)]


def _summary(ctx: RunContext) -> dict:
    from sdc_guidance.analysis.bag_series import tracking_series_from_bag
    from sdc_guidance.analysis.tracking import tracking_summary
    from sdc_guidance.bag.reader import topic_info

    table = ctx.prepared['table']
    series = tracking_series_from_bag(ctx.bag)
    summary = tracking_summary(series, table.parameters['nominal_distance'], 30.0)
    sim, trk = ctx.counters['simulator'], ctx.counters['tracker']
    tracker_parameters = dict(ctx.parameters['tracker'])
    # the table the tracker reports it loaded (a file path also for builtin: and '')
    tracker_parameters['policy_table'] = trk.get('policy_table') or ctx.prepared['table_path']
    summary.update({
        'policy_table': {'path': ctx.prepared['table_path'], 'problem': table.problem,
                         'parameters': table.parameters, 'solver': table.solver},
        'simulator_parameters': ctx.parameters['simulator'],
        'tracker_parameters': tracker_parameters,
        'commands_recorded': topic_info(ctx.bag)[absolute_topic(CMD_VEL)].message_count,
        'commands_published': trk.get('commands_sent'),
        'lockstep_timeouts': sim.get('lockstep_timeouts'),
        # the tracker's lockstep waits: observations that came after their step's odometry
        **{key: trk.get(key) for key in ('observation_waits', 'observations_missed',
                                         'observations_late')},
        # the fixed-rate tracker updates at every command; a self-triggered one less often
        'command_updates': trk.get('command_updates'),
    })
    if summary['command_updates'] is not None and summary['duration_s'] > 0:
        summary['updates_per_second'] = summary['command_updates'] / summary['duration_s']
        summary['commands_per_second'] = summary['commands_published'] / summary['duration_s']
    ctx.prepared['series'] = series
    return summary


def _plot(ctx: RunContext, summary: dict, path: str) -> None:
    from sdc_guidance.app.plots import plot_tracking_run

    sim = ctx.parameters['simulator']
    plot_tracking_run(ctx.prepared['series'], path,
                      ctx.prepared['table'].parameters['nominal_distance'],
                      title=f"{sim.get('target_model')} target, {ctx.duration:g} s")


SCENARIO = Scenario(
    'tracking', 200.0, 'simulator',
    {'simulator': 'simulator', 'tracker': 'tracker', 'guidance': 'tracker'},
    fixed_nodes({'simulator': 'simulator', 'tracker': 'tracker'}), _prepare, _launches,
    _topics, lockstep_published('simulator', 'tracker', (ODOM, GROUND_TRUTH)), _summary, _plot)
