"""The recorded demos by keyword: tracking (the main job: simulator + tracker + recorder, then
a summary and a picture), formation and wind.

The nodes run composed in one process (:mod:`sdc_guidance.nodes.composition`); the simulator
runs in lockstep on sim time, so the result depends on the seed only, not on machine load.
The run itself is the scenario runner's (:func:`sdc_guidance.app.scenario_run.run_scenario`);
the functions here keep the keyword interface the tests and benches call.
"""
from __future__ import annotations

from typing import Optional

__all__ = ['run_demo', 'run_formation_demo', 'run_wind_demo']


def run_demo(output_root: str = 'runs', duration: float = 200.0,
             simulator_overrides: Optional[dict] = None, policy_table: str = '',
             domain_id: Optional[int] = None, timeout: float = 600.0,
             tracker_overrides: Optional[dict] = None) -> dict:
    """The tracking scenario (:data:`sdc_guidance.app.scenarios.SCENARIOS` ``'tracking'``).

    ``policy_table`` is a file, ``builtin:<name>`` or '' (the shipped table); a
    ``policy_table`` in ``tracker_overrides`` wins.  Returns the summary.
    """
    from sdc_guidance.app.scenario_run import run_scenario

    tracker = {'policy_table': policy_table, **(tracker_overrides or {})}
    return run_scenario('tracking', output_root, duration,
                        {'simulator': dict(simulator_overrides or {}), 'tracker': tracker},
                        domain_id, timeout)


def run_formation_demo(output_root: str = 'runs', duration: float = 20.0, agents: int = 5,
                       mode: str = 'cuf', seed: int = 1, domain_id: Optional[int] = None,
                       timeout: float = 900.0) -> dict:
    """The formation scenario: ``agents`` formation_agent nodes (pentagon of side 5 m), a
    team_simulator and a recorder; returns the summary."""
    from sdc_guidance.app.scenario_run import run_scenario

    overrides = {'team_simulator': {'agents': int(agents), 'seed': int(seed)},
                 **{f'agent{i}': {'mode': mode} for i in range(agents)}}
    return run_scenario('formation', output_root, duration, overrides, domain_id, timeout)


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
