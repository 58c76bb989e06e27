"""The self-triggered sampling scenario (dissertation ch. 7): sampled_plant + self_trigger.

The trigger schedules each next sample of the plant's state; the summary is the sampled
run's (:func:`sdc_guidance.app.self_trigger_demo.sampled_run_from_bag`: samples, tau
statistics) with the nodes' counters, the picture |x| and tau over time.
"""
from __future__ import annotations

from sdc_guidance.app.run_folder import read_parameter_file
from sdc_guidance.app.scenario import NodeLaunch, RunContext, Scenario, counter, fixed_nodes
from sdc_guidance.contract import (CONTROL, LOCKSTEP_QOS, SELF_TRIGGER_TOPICS, STATE,
                                   absolute_topic)

__all__ = ['SCENARIO']


def _launches(duration: float, overrides: dict, prepared: dict) -> list:
    from sdc_guidance.app.resources import config_file

    plant = {**read_parameter_file(config_file('sampled_plant.yaml')), 'duration': duration,
             **overrides.get('sampled_plant', {}), **LOCKSTEP_QOS}
    trigger = {**read_parameter_file(config_file('self_trigger.yaml')), 'use_sim_time': True,
               'system': plant['system'], **overrides.get('self_trigger', {}), **LOCKSTEP_QOS}
    return [NodeLaunch('self_trigger', 'self_trigger', trigger, managed=True),
            NodeLaunch('sampled_plant', 'sampled_plant', plant)]


def _published(counters: dict, prepared: dict) -> dict:
    """The plant's samples on ``state``, the trigger's updates on ``control``."""
    return {absolute_topic(STATE): counter(counters, 'sampled_plant', 'samples'),
            absolute_topic(CONTROL): counter(counters, 'self_trigger', 'updates')}


def _summary(ctx: RunContext) -> dict:
    from sdc_guidance.app.self_trigger_demo import sampled_run_from_bag

    plant = ctx.parameters['sampled_plant']
    run = sampled_run_from_bag(ctx.bag, ctx.duration)
    ctx.prepared['run'] = run
    return {'system': plant['system'], 'seed': plant['seed'], **run.summary(),
            'plant_parameters': plant, 'self_trigger_parameters': ctx.parameters['self_trigger'],
            'lockstep_timeouts': ctx.counters['sampled_plant'].get('lockstep_timeouts'),
            'updates_reported': ctx.counters['self_trigger'].get('updates')}


def _plot(ctx: RunContext, summary: dict, path: str) -> None:
    from sdc_guidance.app.self_trigger_demo import plot_sampled_run

    plot_sampled_run(ctx.prepared['run'], path, f"{summary['system']} (self-triggered)")


SCENARIO = Scenario(
    'self_trigger', 10.0, 'sampled_plant',
    {'simulator': 'sampled_plant', 'guidance': 'self_trigger'},
    fixed_nodes({'sampled_plant': 'sampled_plant', 'self_trigger': 'self_trigger'}),
    lambda overrides: {}, _launches, lambda launches: list(SELF_TRIGGER_TOPICS), _published,
    _summary, _plot)
