"""The wind scenario as a recorded run: simulator (W1 or W2 wind) + wind_guidance + recorder,
each its own process, in lockstep on sim time (the dissertation's ch. 5).  The run is the
scenario runner's (:mod:`sdc_guidance.app.scenario_run` with
:mod:`sdc_guidance.app.scenarios.wind`); here are its summary and picture."""
from __future__ import annotations

from typing import Optional

import numpy as np

from sdc_guidance.bag.reader import read_messages
from sdc_guidance.contract import CMD_VEL, ODOM, absolute_topic
from sdc_guidance.stamps import stamp_to_seconds


def run_wind_demo(output_root: str = 'runs', duration: float = 30.0,
                  simulator_overrides: Optional[dict] = None,
                  guidance_overrides: Optional[dict] = None, domain_id: Optional[int] = None,
                  timeout: float = 600.0) -> dict:
    """The wind scenario (:data:`sdc_guidance.app.scenarios.SCENARIOS` ``'wind'``).

    The simulator ends the run when the vehicle enters the target disc (or after
    ``duration`` s).  Returns the summary: arrival time, path, commands and wind.
    """
    from sdc_guidance.app.scenario_run import run_scenario

    return run_scenario('wind', output_root, duration,
                        {'simulator': dict(simulator_overrides or {}),
                         'wind_guidance': dict(guidance_overrides or {})}, domain_id, timeout)


def _trajectory(bag: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t, x, y = [], [], []
    for _, _, msg in read_messages(bag, [absolute_topic(ODOM)]):
        t.append(stamp_to_seconds(msg.header.stamp))
        x.append(msg.pose.pose.position.x)
        y.append(msg.pose.pose.position.y)
    return np.array(t), np.array(x), np.array(y)


def wind_summary(bag: str, sim: dict) -> dict:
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


def plot_wind_run(bag: str, sim: dict, path: str, summary: dict) -> str:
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
