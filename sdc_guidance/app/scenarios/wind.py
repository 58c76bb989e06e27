"""The wind scenario (dissertation ch. 5): simulator in W1 or W2 wind + wind_guidance.

The vehicle flies to a goal disc; the simulator ends the run when it enters it.  Summary and
picture are :mod:`sdc_guidance.app.wind_demo`'s (time to goal, path) with the nodes'
counters.
"""
from __future__ import annotations

from sdc_guidance.app.run_folder import read_parameter_file
from sdc_guidance.app.scenario import (NodeLaunch, RunContext, Scenario, fixed_nodes,
                                       lockstep_published)
from sdc_guidance.contract import LOCKSTEP_QOS, ODOM, WIND_TOPICS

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
    from sdc_guidance.app.wind_demo import wind_summary

    sim = ctx.parameters['simulator']
    summary = wind_summary(ctx.bag, sim)
    arrival = ctx.counters['simulator'].get('arrival_time')
    summary.update(simulator_parameters=sim, guidance_parameters=ctx.parameters['wind_guidance'],
                   commands_published=ctx.counters['wind_guidance'].get('commands_sent'),
                   lockstep_timeouts=ctx.counters['simulator'].get('lockstep_timeouts'),
                   arrival_time_simulator=arrival if isinstance(arrival, float) else None)
    return summary


def _plot(ctx: RunContext, summary: dict, path: str) -> None:
    from sdc_guidance.app.wind_demo import plot_wind_run

    plot_wind_run(ctx.bag, ctx.parameters['simulator'], path, summary)


SCENARIO = Scenario(
    'wind', 30.0, 'simulator', {'simulator': 'simulator', 'guidance': 'wind_guidance'},
    fixed_nodes({'simulator': 'simulator', 'wind_guidance': 'wind_guidance'}),
    lambda overrides: {}, _launches, lambda launches: list(WIND_TOPICS),
    lockstep_published('simulator', 'wind_guidance', (ODOM,)), _summary, _plot)
