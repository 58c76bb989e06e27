"""What a recorded demo is: its nodes, what is recorded, how it is summarised and drawn.

A :class:`Scenario` says what differs between the demo kinds (one module each in
:mod:`sdc_guidance.app.scenarios`); :func:`sdc_guidance.app.scenario_run.run_scenario` runs
any of them the same way.  Here are the description (:class:`NodeLaunch`, :class:`Scenario`,
:class:`RunContext` -- what a summary is made from), how a scenario file's sections address
the run's nodes (:func:`scenario_overrides`) and the pieces the scenarios share: what a
lockstep run's nodes published by their final counters.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

from sdc_guidance.contract import CMD_VEL, absolute_topic

__all__ = ['NodeLaunch', 'RunContext', 'Scenario', 'commands_published', 'counter',
           'fixed_nodes', 'lockstep_published', 'scenario_overrides', 'states_published']


@dataclass(frozen=True)
class NodeLaunch:
    """One node of a run.

    Attributes
    ----------
    label : str
        Its name in the run: ``logs/<label>.log``, ``params/<label>.yaml``, the key of its
        parameters and counters in summary.json and of ``--set label.name=value``.
    node : str
        Node executable (module ``sdc_guidance.nodes.<node>``).
    params : dict
        Every parameter it is given (written to its parameter file).
    namespace : str
        ROS namespace ('' = root).
    managed : bool
        A lifecycle node: deactivated at the end so it reports its final counters.
    """

    label: str
    node: str
    params: dict
    namespace: str = ''
    managed: bool = False

    @property
    def name(self) -> str:
        """Fully qualified node name (the ``hardware_id`` of its /diagnostics)."""
        return absolute_topic(self.node, self.namespace)


@dataclass
class RunContext:
    """What a scenario's summary and picture are made from.

    Attributes
    ----------
    run_dir, bag : str
        Run folder and its bag.
    launches : dict of str to NodeLaunch
        The run's nodes by label.
    parameters : dict of str to dict
        By label: the parameters the node ran with
        (:func:`sdc_guidance.app.node_specs.effective_parameters`).
    counters : dict of str to dict
        By label: the node's last /diagnostics values in the bag.
    duration : float
        Simulated seconds asked for.
    prepared : dict
        What :attr:`Scenario.prepare` computed before the run (a policy table).
    """

    run_dir: str
    bag: str
    launches: dict
    parameters: dict
    counters: dict
    duration: float
    prepared: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    """One demo kind.

    Attributes
    ----------
    kind : str
        ``tracking``, ``wind``, ``formation`` or ``self_trigger`` (a scenario file's
        ``kind``; observation loss is the tracking kind with a loss-anticipating table).
    default_duration : float
        Simulated seconds when none is given.
    default_node : str
        The label ``--set name=value`` (without ``label.``) addresses.
    sections : dict of str to str
        Scenario-file section -> label it configures (``'*' + node``: every node of that
        executable, e.g. all formation agents).
    nodes : callable
        ``nodes(overrides) -> {label: node executable}``: the run's nodes, for validating
        overrides before anything starts.
    prepare : callable
        ``prepare(overrides) -> dict`` before the folder is made (solve a built-in table).
    launches : callable
        ``launches(duration, overrides, prepared) -> [NodeLaunch]``; the last one ends the
        run.
    topics : callable
        ``topics(launches) -> [topic]`` to record.
    published : callable
        ``published(counters, prepared) -> {topic: messages}``: what the nodes' final
        counters (by label) say they published on recorded topics; the bag must hold at
        least that.
    summarise : callable
        ``summarise(context) -> dict``: the scenario's numbers.
    plot : callable
        ``plot(context, summary, path)``: write the picture.
    """

    kind: str
    default_duration: float
    default_node: str
    sections: dict
    nodes: Callable[[dict], dict]
    prepare: Callable[[dict], dict]
    launches: Callable[[float, dict, dict], list]
    topics: Callable[[list], list]
    published: Callable[[dict, dict], dict]
    summarise: Callable[[RunContext], dict]
    plot: Callable[[RunContext, dict, str], Any]


def scenario_overrides(scenario: Scenario, sections: Mapping[str, Any],
                       nodes: Mapping[str, str]) -> dict[str, dict]:
    """A scenario file's sections (``simulator:``, ``tracker:``, ``guidance:``) as
    overrides by label.

    Raises
    ------
    ValueError
        A section this kind has no node for (the message names the known ones).
    """
    out: dict[str, dict] = {}
    for section, values in sections.items():
        if section not in scenario.sections:
            raise ValueError(f"section {section!r} does not configure a node of a "
                             f"{scenario.kind} run; expected one of "
                             f"{', '.join(sorted(scenario.sections))}")
        if not isinstance(values, dict):
            raise ValueError(f'section {section!r} must map parameter names to values')
        target = scenario.sections[section]
        labels = [label for label, node in nodes.items() if node == target[1:]] \
            if target.startswith('*') else [target]
        for label in labels:
            out.setdefault(label, {}).update(values)
    return out


def fixed_nodes(nodes: Mapping[str, str]) -> Callable[[dict], dict]:
    """:attr:`Scenario.nodes` of a scenario whose nodes do not depend on the overrides."""
    return lambda overrides: dict(nodes)


def counter(counters: Mapping[str, dict], label: str, key: str) -> int:
    """The node ``label``'s final /diagnostics counter ``key``, 0 if it has none."""
    value = counters.get(label, {}).get(key)
    return int(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else 0


def states_published(counters: Mapping[str, dict], source: str,
                     topics: Sequence[str]) -> dict[str, int]:
    """What the lockstep source ``source`` published on each of ``topics``: steps + 1 states
    (the final one too) by its final ``steps`` counter; nothing without one."""
    steps = counters.get(source, {}).get('steps')
    return {} if steps is None else {absolute_topic(t): int(steps) + 1 for t in topics}


def commands_published(counters: Mapping[str, dict], controller: str,
                       namespace: str = '') -> dict[str, int]:
    """What the controller ``controller`` published on its ``cmd_vel`` (in ``namespace``):
    its ``commands_sent``."""
    return {absolute_topic(CMD_VEL, namespace): counter(counters, controller, 'commands_sent')}


def lockstep_published(source: str, controller: str,
                       state_topics: Sequence[str]) -> Callable[[dict, dict], dict]:
    """:attr:`Scenario.published` of a lockstep run of one source and one controller: the
    source's states on ``state_topics`` (:func:`states_published`), the controller's
    commands (:func:`commands_published`)."""
    def published(counters: dict, prepared: dict) -> dict:
        return {**states_published(counters, source, state_topics),
                **commands_published(counters, controller)}
    return published
