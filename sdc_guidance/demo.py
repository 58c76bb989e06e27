"""The main job: simulator + tracker + recorder over DDS, then a summary and a picture.

Each node is its own process (as on a robot); the simulator runs in lockstep on sim time, so
the result depends on the seed only, not on machine load.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import re
from typing import Optional

import yaml

from sdc_guidance.analysis.bag_series import tracking_series_from_bag
from sdc_guidance.analysis.tracking import tracking_summary
from sdc_guidance.bag.reader import read_messages
from sdc_guidance.contract import (CMD_VEL, RECORDED_FORMATION_AGENT, RECORDED_RUN_SIMULATOR,
                                   RECORDED_RUN_TRACKER, TRACKING_TOPICS, formation_topics,
                                   recorded_formation_simulator)
from sdc_guidance.launcher import ProcessGroup, ros_args, wait_for_file
from sdc_guidance.plots import plot_tracking_run
from sdc_guidance.policy.defaults import BUILTIN_PREFIX, load_table
from sdc_guidance.resources import config_file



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
    """Environment for the demo's processes: its own ROS domain unless the user set one, and
    discovery kept on this machine unless the user chose otherwise."""
    env = dict(os.environ)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('PYTHONUNBUFFERED', '1')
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

    group = ProcessGroup(os.path.join(run_dir, 'logs'), isolated_environment(domain_id))
    with group:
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
        simulator.wait(timeout=timeout)
        codes = group.stop()
    if any(code != 0 for code in codes.values()):
        raise RuntimeError(f'a node failed: exit codes {codes}; logs in {run_dir}/logs')

    sim_all = {**_node_parameters(sim_file), **sim_params}
    series = tracking_series_from_bag(bag)
    with open(os.path.join(run_dir, 'logs', 'tracker.log')) as f:
        tracker_log = f.read()
    summary = tracking_summary(series, table.parameters['nominal_distance'], steady_start)
    summary.update({
        'bag': bag,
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
    with open(os.path.join(run_dir, 'summary.json'), 'w') as f:
        json.dump(summary, f, indent=2, default=float)
    plot_tracking_run(series, os.path.join(run_dir, 'summary.png'),
                      table.parameters['nominal_distance'],
                      title=f"{sim_all.get('target_model')} target, {duration:g} s")
    latest = os.path.join(output_root, 'latest')
    if os.path.islink(latest) or not os.path.exists(latest):
        if os.path.islink(latest):
            os.unlink(latest)
        os.symlink(stamp, latest)
    return summary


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
    group = ProcessGroup(os.path.join(run_dir, 'logs'), isolated_environment(domain_id))
    with group:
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
        sim.wait(timeout=timeout)
        codes = group.stop()
    if any(code != 0 for code in codes.values()):
        raise RuntimeError(f'a node failed: exit codes {codes}; logs in {run_dir}/logs')
    summary = formation_summary_from_bag(bag, names, D)
    summary.update(bag=bag, mode=mode, seed=seed, agents=agents,
                   lockstep_timeouts=_count_from_log(
                       os.path.join(run_dir, 'logs', 'team_simulator.log'),
                       r'lockstep_timeouts=(\d+)'))
    with open(os.path.join(run_dir, 'summary.json'), 'w') as f:
        json.dump(summary, f, indent=2, default=float)
    return summary
