"""The main job: simulator + tracker + recorder over DDS, then a summary and a picture.

Each node is its own process (as on a robot); the simulator runs in lockstep on sim time, so
the result depends on the seed only, not on machine load.
"""
from __future__ import annotations

import datetime as _dt
import os
import re
from typing import Optional

import yaml

from sdc_guidance.app import strict_json
from sdc_guidance.analysis.bag_series import tracking_series_from_bag
from sdc_guidance.analysis.tracking import tracking_summary
from sdc_guidance.bag.reader import read_messages
from sdc_guidance.contract import (CMD_VEL, GROUND_TRUTH, ODOM, RECORDED_FORMATION_AGENT,
                                   RECORDED_RUN_SIMULATOR,
                                   RECORDED_RUN_TRACKER, TRACKING_TOPICS, formation_topics,
                                   recorded_formation_simulator)
from sdc_guidance.app.domain import RunWatch
from sdc_guidance.app.launcher import (ProcessGroup, RunFailedError, finish_recorded_run, ros_args,
                                   wait_for_file)
from sdc_guidance.app.plots import plot_tracking_run
from sdc_guidance.policy.defaults import BUILTIN_PREFIX, load_table
from sdc_guidance.app.resources import config_file



def _node_parameters(path: str) -> dict:
    with open(path) as f:
        data = yaml.safe_load(f) or {}
    params = {}
    for section in data.values():
        params.update((section or {}).get('ros__parameters', {}))
    return params


#: Parameters of a run's tracker, in the run directory (ROS 2 parameter file).
TRACKER_PARAMETERS_FILE = 'tracker_parameters.yaml'


def write_node_parameters(path: str, params: dict) -> str:
    """Write ``params`` as a ROS 2 parameter file for any node name; returns ``path``."""
    with open(path, 'w') as f:
        yaml.safe_dump({'/**': {'ros__parameters': params}}, f, sort_keys=False)
    return path


def isolated_environment(domain_id: Optional[int] = None) -> dict:
    """Environment for a run's processes: a ROS domain of its own, discovery on this machine.

    The domain is ``domain_id``, else the user's ``ROS_DOMAIN_ID``, else one on which no
    other ROS node is present (:func:`sdc_guidance.app.domain.choose_domain_id`, which looks
    before the run starts); discovery stays on this machine unless the user chose otherwise.
    Every runner (demos, wind, formation, self-trigger, rerun) takes its domain from here.
    """
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('PYTHONUNBUFFERED', '1')
    from sdc_guidance.app.domain import check_domain_id, choose_domain_id

    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(check_domain_id(domain_id))
    elif not env.get('ROS_DOMAIN_ID', '').strip():
        env['ROS_DOMAIN_ID'] = str(choose_domain_id(env=env))
    return env


def run_demo(output_root: str = 'runs', duration: float = 200.0,
             simulator_overrides: Optional[dict] = None, policy_table: str = '',
             domain_id: Optional[int] = None, timeout: float = 600.0,
             steady_start: float = 30.0, tracker_overrides: Optional[dict] = None) -> dict:
    """Run the scenario and write ``<output_root>/<stamp>/{bag,summary.json,summary.png,logs}``,
    pointing ``<output_root>/latest`` at it.  Returns the summary.

    ``policy_table`` is a file, ``builtin:<name>`` or '' (the shipped table); a
    ``policy_table`` in ``tracker_overrides`` wins.  A built-in table is solved (and cached)
    here, before any node starts, so the tracker does not spend its start-up solving.
    """
    tracker_overrides = dict(tracker_overrides or {})
    policy_table = tracker_overrides.pop('policy_table', policy_table)
    if policy_table and not policy_table.startswith(BUILTIN_PREFIX):
        policy_table = os.path.abspath(policy_table)
    table, table_path = load_table(policy_table, print)
    stamp = _dt.datetime.now().strftime('%Y%m%d-%H%M%S')
    run_dir = os.path.abspath(os.path.join(output_root, stamp))
    os.makedirs(run_dir, exist_ok=True)
    bag = os.path.join(run_dir, 'bag')
    sim_file, trk_file = config_file('simulator.yaml'), config_file('tracker.yaml')
    sim_params = {'duration': float(duration), **RECORDED_RUN_SIMULATOR,
                  **(simulator_overrides or {})}

    env = isolated_environment(domain_id)
    group = ProcessGroup(os.path.join(run_dir, 'logs'), env)
    with group, RunWatch(env, TRACKING_TOPICS, duration, 'tracking demo') as watch:
        group.start('recorder', ros_args({'output': bag, 'topics': TRACKING_TOPICS,
                                          'use_sim_time': True}))
        wait_for_file(os.path.join(bag, '.ready'), 60.0, group)
        # the tracker reads its parameters from a file kept in the run directory, so that
        # `sdc-guidance rerun` can start an identical tracker later
        tracker_file = write_node_parameters(
            os.path.join(run_dir, TRACKER_PARAMETERS_FILE),
            {**_node_parameters(trk_file), 'use_sim_time': True,
             'policy_table': policy_table, **tracker_overrides, **RECORDED_RUN_TRACKER})
        group.start('tracker', ros_args(params_file=tracker_file))
        simulator = group.start('simulator', ros_args(sim_params, params_file=sim_file))
        watch.wait(simulator, group, timeout)
        with watch.checking(bag):
            finish_recorded_run(group, bag, lambda: published_counts(
                group, 'simulator', 'tracker', ['/' + ODOM, '/' + GROUND_TRUTH]))

    sim_all = {**_node_parameters(sim_file), **sim_params}
    series = tracking_series_from_bag(bag)
    with open(os.path.join(run_dir, 'logs', 'tracker.log')) as f:
        tracker_log = f.read()
    summary = tracking_summary(series, table.parameters['nominal_distance'], steady_start)
    summary.update({
        'bag': bag, 'ros_domain_id': int(env['ROS_DOMAIN_ID']),
        'policy_table': {'path': table_path, 'problem': table.problem,
                         'parameters': table.parameters, 'solver': table.solver},
        'simulator_parameters': sim_all,
        'tracker_parameters': {**_node_parameters(trk_file), **tracker_overrides,
                               'policy_table': table_path},
        'commands_recorded': sum(1 for _ in read_messages(bag, ['/' + CMD_VEL])),
        'commands_published': _last_count(tracker_log, r'published (\d+) commands'),
        'lockstep_timeouts': _count_from_log(os.path.join(run_dir, 'logs', 'simulator.log'),
                                             r'lockstep_timeouts=(\d+)'),
        # the tracker's lockstep waits: observations that came after their step's odometry
        **{key: _last_count(tracker_log, key + r'=(\d+)')
           for key in ('observation_waits', 'observation_wait_timeouts', 'observations_late')},
        # the fixed-rate tracker updates at every command; a self-triggered one less often
        'command_updates': _last_count(tracker_log, r'(\d+) command updates'),
    })
    if summary['command_updates'] is not None and summary['duration_s'] > 0:
        summary['updates_per_second'] = summary['command_updates'] / summary['duration_s']
        summary['commands_per_second'] = summary['commands_published'] / summary['duration_s']
    strict_json.dump(summary, os.path.join(run_dir, 'summary.json'))
    plot_tracking_run(series, os.path.join(run_dir, 'summary.png'),
                      table.parameters['nominal_distance'],
                      title=f"{sim_all.get('target_model')} target, {duration:g} s")
    latest = os.path.join(output_root, 'latest')
    if os.path.islink(latest) or not os.path.exists(latest):
        if os.path.islink(latest):
            os.unlink(latest)
        os.symlink(stamp, latest)
    return summary


def published_counts(group: ProcessGroup, simulator: str, controller: str,
                     state_topics: list[str]) -> dict[str, int]:
    """What a lockstep run published, from its nodes' shutdown reports: the simulator's
    ``steps=N`` means N + 1 messages on each of ``state_topics`` (the final state is
    published too), the controller's ``published N commands`` N on /cmd_vel.

    Raises
    ------
    RunFailedError
        If a report is missing: what was published cannot be checked, so the run fails.
    """
    steps = _count_from_log(group.log_path(simulator), r'\bsteps=(\d+)')
    commands = _count_from_log(group.log_path(controller), r'published (\d+) commands')
    if steps is None or commands is None:
        missing = simulator if steps is None else controller
        raise RunFailedError(f'{missing} did not report what it published; see '
                             f'{group.log_path(missing)}')
    return {**{topic: steps + 1 for topic in state_topics}, '/' + CMD_VEL: commands}


def _agent_commands(group: ProcessGroup, names: list[str]) -> dict[str, int]:
    """Commands each formation agent reports publishing, by its cmd_vel topic."""
    counts = {}
    for name in names:
        n = _count_from_log(group.log_path(name), r'published (\d+) commands')
        if n is None:
            raise RunFailedError(f'{name} did not report what it published; see '
                                 f'{group.log_path(name)}')
        counts[f'/{name}/{CMD_VEL}'] = n
    return counts


def _count_from_log(path: str, pattern: str) -> Optional[int]:
    with open(path) as f:
        return _last_count(f.read(), pattern)


def _last_count(text: str, pattern: str) -> Optional[int]:
    """The integer of the last match of ``pattern`` in a node's log ``text``, or None."""
    found = re.findall(pattern, text)
    return int(found[-1]) if found else None


# ------------------------------------------------------------------ formation scenario (ch. 6)
def run_formation_demo(output_root: str = 'runs', duration: float = 20.0, agents: int = 5,
                       mode: str = 'cuf', seed: int = 1, domain_id: Optional[int] = None,
                       timeout: float = 900.0, distances=None) -> dict:
    """Five (``agents``) formation_agent processes, a team_simulator and a recorder over DDS.

    Each agent observes all others with the pentagon's δ_mn (side 5 m; or ``distances``,
    an (N, N) array); the simulator runs in lockstep on sim time.  Writes
    ``<output_root>/<stamp>/{bag,summary.json,logs}`` and returns the summary.
    """
    import numpy as np

    from sdc_guidance.analysis.formation import formation_summary_from_bag
    from sdc_guidance.models.team import pentagon_distances

    D = np.asarray(distances if distances is not None else pentagon_distances(), float)
    names = [f'agent{i}' for i in range(agents)]
    stamp = _dt.datetime.now().strftime('%Y%m%d-%H%M%S-formation')
    run_dir = os.path.abspath(os.path.join(output_root, stamp))
    os.makedirs(run_dir, exist_ok=True)
    bag = os.path.join(run_dir, 'bag')
    topics = formation_topics(names)
    env = isolated_environment(domain_id)
    group = ProcessGroup(os.path.join(run_dir, 'logs'), env)
    with group, RunWatch(env, topics, duration, 'formation demo') as watch:
        group.start('recorder', ros_args({'output': bag, 'topics': topics, 'use_sim_time': True}))
        wait_for_file(os.path.join(bag, '.ready'), 60.0, group)
        for i, a in enumerate(names):
            others = [j for j in range(agents) if j != i]
            group.start('formation_agent', ros_args(
                {'mode': mode, 'neighbours': [names[j] for j in others],
                 'nominal_distances': [float(D[i, j]) for j in others], 'use_sim_time': True,
                 **RECORDED_FORMATION_AGENT, 'publish_path': False}, namespace=a), name=a)
        sim = group.start('team_simulator', ros_args(
            {'agents': agents, 'duration': float(duration), 'seed': seed,
             **recorded_formation_simulator(agents)}))
        watch.wait(sim, group, timeout)
        with watch.checking(bag):
            finish_recorded_run(group, bag, lambda: _agent_commands(group, names))
    summary = formation_summary_from_bag(bag, names, D)
    summary.update(bag=bag, ros_domain_id=int(env['ROS_DOMAIN_ID']), mode=mode, seed=seed,
                   agents=agents,
                   lockstep_timeouts=_count_from_log(
                       os.path.join(run_dir, 'logs', 'team_simulator.log'),
                       r'lockstep_timeouts=(\d+)'))
    strict_json.dump(summary, os.path.join(run_dir, 'summary.json'))
    return summary
