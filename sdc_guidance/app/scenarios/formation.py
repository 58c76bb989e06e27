"""The formation scenario (dissertation ch. 6): team_simulator + one formation_agent per
unicycle, each in its namespace ``agent<i>``.

The agents hold the pentagon of side 5 m (the distances of every pair); the summary is the
formation error of the run, the picture the agents' paths and that error over time.
"""
from __future__ import annotations

from sdc_guidance.app.scenario import (NodeLaunch, RunContext, Scenario, commands_published,
                                       states_published)
from sdc_guidance.contract import (LOCKSTEP_FORMATION_AGENT, LOCKSTEP_QOS, ODOM, absolute_topic,
                                   formation_topics)

__all__ = ['SCENARIO']


def _agents(overrides: dict) -> int:
    return int(overrides.get('team_simulator', {}).get('agents', 5))


def _nodes(overrides: dict) -> dict:
    return {'team_simulator': 'team_simulator',
            **{f'agent{i}': 'formation_agent' for i in range(_agents(overrides))}}


def _prepare(overrides: dict) -> dict:
    import numpy as np

    from sdc_guidance.models.team import pentagon_distances

    # the dissertation's pentagon of side 5 m: delta_mn of every pair
    return {'distances': np.asarray(pentagon_distances(), float)}


def _launches(duration: float, overrides: dict, prepared: dict) -> list:
    n, D = _agents(overrides), prepared['distances']
    names = [f'agent{i}' for i in range(n)]
    launches = []
    for i, name in enumerate(names):
        others = [j for j in range(n) if j != i]
        params = {'mode': 'cuf', 'neighbours': [names[j] for j in others],
                  'nominal_distances': [float(D[i, j]) for j in others], 'use_sim_time': True,
                  'publish_path': False, **overrides.get(name, {}),
                  **LOCKSTEP_FORMATION_AGENT, **LOCKSTEP_QOS}
        launches.append(NodeLaunch(name, 'formation_agent', params, namespace=name,
                                   managed=True))
    sim = {'agents': n, 'duration': duration, 'seed': 1,
           **overrides.get('team_simulator', {}), **LOCKSTEP_QOS}
    return [*launches, NodeLaunch('team_simulator', 'team_simulator', sim)]


def _topics(launches: list) -> list:
    return formation_topics([launch.label for launch in launches if launch.namespace])


def _published(counters: dict, prepared: dict) -> dict:
    """Every agent's commands and the team simulator's states on the agent's odometry."""
    out = {}
    for label in counters:
        if label.startswith('agent'):
            out.update(commands_published(counters, label, namespace=label))
            out.update(states_published(counters, 'team_simulator',
                                        (absolute_topic(ODOM, label),)))
    return out


def _summary(ctx: RunContext) -> dict:
    from sdc_guidance.analysis.formation import formation_summary_from_bag

    names = [label for label, launch in ctx.launches.items() if launch.namespace]
    summary = formation_summary_from_bag(ctx.bag, names, ctx.prepared['distances'])
    sim = ctx.parameters['team_simulator']
    summary.update(mode=ctx.parameters[names[0]]['mode'], seed=sim['seed'], agents=len(names),
                   lockstep_timeouts=ctx.counters['team_simulator'].get('lockstep_timeouts'),
                   commands_published={name: ctx.counters[name].get('commands_sent')
                                       for name in names})
    return summary


def _plot(ctx: RunContext, summary: dict, path: str) -> None:
    from sdc_guidance.analysis.formation import formation_error, team_states_from_bag
    from sdc_guidance.app.plots import plt, save_figure

    names = [label for label, launch in ctx.launches.items() if launch.namespace]
    t, states = team_states_from_bag(ctx.bag, names)
    fig, (ax, ax_err) = plt.subplots(1, 2, figsize=(11, 5))
    for k, name in enumerate(names):
        ax.plot(states[:, k, 0], states[:, k, 1], lw=1.0, label=name)
        ax.plot(states[-1:, k, 0], states[-1:, k, 1], 'o', color=ax.lines[-1].get_color())
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.legend(loc='best', fontsize='small')
    ax.set_title(f"{summary['mode']} formation, {len(names)} agents (dot: final position)")
    ax_err.plot(t - t[0], formation_error(states, ctx.prepared['distances']), 'k-')
    ax_err.set_xlabel('t [s]')
    ax_err.set_ylabel('formation error [m]')
    ax_err.grid(True, alpha=0.3)
    save_figure(fig, path)


SCENARIO = Scenario(
    'formation', 20.0, 'team_simulator',
    {'simulator': 'team_simulator', 'guidance': '*formation_agent'},
    _nodes, _prepare, _launches, _topics, _published, _summary, _plot)
