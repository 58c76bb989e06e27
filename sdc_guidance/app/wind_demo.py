"""The wind scenario as a recorded run: simulator (W1 or W2 wind) + wind_guidance + recorder,
each its own process, in lockstep on sim time (seed ch. 5)."""
from __future__ import annotations

import datetime as _dt
import os
import re
from typing import Optional

import numpy as np

from sdc_guidance.app import strict_json
from sdc_guidance.bag.reader import read_messages
from sdc_guidance.contract import (CMD_VEL, ODOM, RECORDED_WIND_GUIDANCE, RECORDED_WIND_SIMULATOR,
                                   WIND_TOPICS)
from sdc_guidance.app.demo import isolated_environment, published_counts, write_node_parameters
from sdc_guidance.app.domain import RunWatch
from sdc_guidance.app.launcher import ProcessGroup, finish_recorded_run, ros_args, wait_for_file
from sdc_guidance.app.resources import config_file

#: The wind scenario's simulator: vehicle and goal of the seed's scale (v = 1 m/s,
#: rho_min = 1 m, delta = 0.1 m), a finer step than the tracker's (0.02 s = 2 cm of flight).
WIND_SIMULATOR_DEFAULTS = {'speed': 1.0, 'max_turn_rate': 1.0, 'step': 0.02,
                           'vehicle_x': -3.0, 'vehicle_y': 1.0, 'vehicle_heading': 0.0}


def run_wind_demo(output_root: str = 'runs', duration: float = 30.0,
                  simulator_overrides: Optional[dict] = None,
                  guidance_overrides: Optional[dict] = None, domain_id: Optional[int] = None,
                  timeout: float = 600.0) -> dict:
    """Run it and write ``<output_root>/<stamp>/{bag,summary.json,trajectory.png,logs}``.

    The simulator ends the run when the vehicle enters the target disc (or after
    ``duration`` s).  Returns the summary: arrival time, path, commands and wind.
    """
    sim = {**WIND_SIMULATOR_DEFAULTS, 'wind_model': 'w2', **(simulator_overrides or {})}
    guidance = {'wind_model': sim['wind_model'], **(guidance_overrides or {})}
    stamp = _dt.datetime.now().strftime('%Y%m%d-%H%M%S')
    run_dir = os.path.abspath(os.path.join(output_root, stamp))
    os.makedirs(run_dir, exist_ok=True)
    bag = os.path.join(run_dir, 'bag')
    sim_params = {'duration': float(duration), **RECORDED_WIND_SIMULATOR, **sim}
    guidance_file = write_node_parameters(
        os.path.join(run_dir, 'wind_guidance_parameters.yaml'),
        {'use_sim_time': True, **RECORDED_WIND_GUIDANCE, **guidance})
    env = isolated_environment(domain_id)
    group = ProcessGroup(os.path.join(run_dir, 'logs'), env)
    with group, RunWatch(env, WIND_TOPICS, duration, 'wind demo') as watch:
        group.start('recorder', ros_args({'output': bag, 'topics': WIND_TOPICS,
                                          'use_sim_time': True}))
        wait_for_file(os.path.join(bag, '.ready'), 60.0, group)
        group.start('wind_guidance', ros_args(params_file=guidance_file))
        simulator = group.start('simulator', ros_args(sim_params,
                                                      params_file=config_file('simulator.yaml')))
        watch.wait(simulator, group, timeout)
        with watch.checking(bag):
            finish_recorded_run(group, bag, lambda: published_counts(
                group, 'simulator', 'wind_guidance', ['/' + ODOM]))
    summary = wind_summary(bag, sim)
    summary.update(bag=bag, ros_domain_id=int(env['ROS_DOMAIN_ID']),
                   simulator_parameters=sim_params, guidance_parameters=guidance,
                   arrival_time_simulator=_arrival(os.path.join(run_dir, 'logs',
                                                                'simulator.log')))
    strict_json.dump(summary, os.path.join(run_dir, 'summary.json'))
    _plot(bag, sim, os.path.join(run_dir, 'trajectory.png'), summary)
    latest = os.path.join(output_root, 'latest')
    if os.path.islink(latest):
        os.unlink(latest)
    if not os.path.exists(latest):
        os.symlink(stamp, latest)
    return summary


def _trajectory(bag: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t, x, y = [], [], []
    for _, _, msg in read_messages(bag, ['/' + ODOM]):
        t.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
        x.append(msg.pose.pose.position.x)
        y.append(msg.pose.pose.position.y)
    return np.array(t), np.array(x), np.array(y)


def wind_summary(bag: str, sim: dict) -> dict:
    """Time to goal and path of a recorded wind run (from odometry, goal from parameters)."""
    t, x, y = _trajectory(bag)
    gx, gy = sim.get('goal_x', 0.0), sim.get('goal_y', 0.0)
    distance = np.hypot(x - gx, y - gy)
    inside = np.flatnonzero(distance <= sim.get('target_radius', 0.1))
    commands = sum(1 for _ in read_messages(bag, ['/' + CMD_VEL]))
    return {'reached_goal': bool(inside.size), 'time_to_goal': float(t[inside[0]] - t[0])
            if inside.size else None, 'final_distance': float(distance[-1]),
            'path_length': float(np.sum(np.hypot(np.diff(x), np.diff(y)))),
            'odometry_samples': int(t.size), 'commands_recorded': commands}


def _arrival(log: str) -> Optional[float]:
    with open(log) as f:
        found = re.findall(r'arrival_time=([0-9.]+)', f.read())
    return float(found[-1]) if found else None


def _plot(bag: str, sim: dict, path: str, summary: dict) -> str:
    from sdc_guidance.app.plots import _save, plt
    t, x, y = _trajectory(bag)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(x, y, 'r-', lw=1.0, label='vehicle')
    ax.plot(x[:1], y[:1], 'ro')
    goal = plt.Circle((sim.get('goal_x', 0.0), sim.get('goal_y', 0.0)),
                      sim.get('target_radius', 0.1), color='g', alpha=0.5, label='target disc')
    ax.add_patch(goal)
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    reached = summary['time_to_goal']
    ax.set_title(f"wind {sim['wind_model']}: " +
                 (f'goal reached after {reached:.2f} s' if reached is not None else 'goal not reached'))
    ax.legend(loc='best')
    return _save(fig, path)
