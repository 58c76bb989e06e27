"""The wind scenario (dissertation ch. 5): simulator in W1 or W2 wind + wind_guidance.

The vehicle flies to a goal disc; the simulator ends the run when it enters it.  The summary
is the time to goal and the path, from the recorded odometry, with the nodes' counters; the
picture the path and the target disc.
"""
from __future__ import annotations

import numpy as np

from sdc_guidance.app.run_folder import read_parameter_file
from sdc_guidance.app.scenario import (NodeLaunch, RunContext, Scenario, fixed_nodes,
                                       lockstep_published)
from sdc_guidance.bag.reader import read_messages
from sdc_guidance.contract import CMD_VEL, LOCKSTEP_QOS, ODOM, WIND_TOPICS, absolute_topic
from sdc_guidance.stamps import stamp_to_seconds

__all__ = ['SCENARIO', 'WIND_SIMULATOR_DEFAULTS']


#: The wind scenario's simulator: vehicle and goal of the dissertation's scale (v = 1 m/s,
#: rho_min = 1 m, delta = 0.1 m), a finer step than the tracker's (0.02 s = 2 cm of flight).
WIND_SIMULATOR_DEFAULTS = {'speed': 1.0, 'max_turn_rate': 1.0, 'step': 0.02,
                           'vehicle_x': -3.0, 'vehicle_y': 1.0, 'vehicle_heading': 0.0,
                           'wind_model': 'w2'}


def _launches(duration: float, overrides: dict, prepared: dict) -> list:
    from sdc_guidance.app.resources import config_file

    given = {**WIND_SIMULATOR_DEFAULTS, **overrides.get('simulator', {})}
    sim = {**read_parameter_file(config_file('simulator.yaml')), 'duration': duration,
           **given, **LOCKSTEP_QOS}
    guidance = {'use_sim_time': True, 'wind_model': sim['wind_model'],
                **overrides.get('wind_guidance', {}), **LOCKSTEP_QOS}
    return [NodeLaunch('wind_guidance', 'wind_guidance', guidance, managed=True),
            NodeLaunch('simulator', 'simulator', sim)]


def _summary(ctx: RunContext) -> dict:
    sim = ctx.parameters['simulator']
    summary = _path_summary(ctx.bag, sim)
    arrival = ctx.counters['simulator'].get('arrival_time')
    summary.update(simulator_parameters=sim, guidance_parameters=ctx.parameters['wind_guidance'],
                   commands_published=ctx.counters['wind_guidance'].get('commands_sent'),
                   lockstep_timeouts=ctx.counters['simulator'].get('lockstep_timeouts'),
                   arrival_time_simulator=arrival if isinstance(arrival, float) else None)
    return summary


def _plot(ctx: RunContext, summary: dict, path: str) -> None:
    _draw(ctx.bag, ctx.parameters['simulator'], path, summary)


def _trajectory(bag: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t, x, y = [], [], []
    for _, _, msg in read_messages(bag, [absolute_topic(ODOM)]):
        t.append(stamp_to_seconds(msg.header.stamp))
        x.append(msg.pose.pose.position.x)
        y.append(msg.pose.pose.position.y)
    return np.array(t), np.array(x), np.array(y)


def _path_summary(bag: str, sim: dict) -> dict:
    """Time to goal and path of a recorded wind run (from odometry, goal from parameters)."""
    t, x, y = _trajectory(bag)
    gx, gy = sim.get('goal_x', 0.0), sim.get('goal_y', 0.0)
    distance = np.hypot(x - gx, y - gy)
    inside = np.flatnonzero(distance <= sim.get('target_radius', 0.1))
    commands = sum(1 for _ in read_messages(bag, [absolute_topic(CMD_VEL)]))
    return {'reached_goal': bool(inside.size), 'time_to_goal': float(t[inside[0]] - t[0])
            if inside.size else None, 'final_distance': float(distance[-1]),
            'path_length': float(np.sum(np.hypot(np.diff(x), np.diff(y)))),
            'odometry_samples': int(t.size), 'commands_recorded': commands}


def _draw(bag: str, sim: dict, path: str, summary: dict) -> str:
    """The vehicle's path and the target disc of a recorded wind run, as PNG ``path``."""
    from sdc_guidance.app.plots import plt, save_figure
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
                 (f'goal reached after {reached:.2f} s' if reached is not None
                  else 'goal not reached'))
    ax.legend(loc='best')
    return save_figure(fig, path)


SCENARIO = Scenario(
    'wind', 30.0, 'simulator', {'simulator': 'simulator', 'guidance': 'wind_guidance'},
    fixed_nodes({'simulator': 'simulator', 'wind_guidance': 'wind_guidance'}),
    lambda overrides: {}, _launches, lambda launches: list(WIND_TOPICS),
    lockstep_published('simulator', 'wind_guidance', (ODOM,)), _summary, _plot)
