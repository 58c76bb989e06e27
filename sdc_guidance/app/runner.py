"""One scenario runner for every recorded demo: tracking, observation loss, wind, formation,
self-triggered sampling.

A :class:`Scenario` says what differs between the demos -- which nodes run with which
parameters, what is recorded, which node ends the run, what its nodes published and how the
run is summarised and drawn.  :func:`run_scenario` does the rest the same way for all of them:

1. a run folder ``<output>/<stamp>-<kind>/`` with ``params/<label>.yaml`` -- the one
   ROS 2 parameter file each node reads (``--params-file``, nothing on the command line), so
   the folder holds exactly what every node was given -- and ``params/members.yaml``;
2. one process that runs the recorder (``bag/``) and the nodes on one executor, the last
   of them driving the run (:mod:`sdc_guidance.nodes.composition`, started by
   :mod:`sdc_guidance.app.composed_run`): the bag holds everything published and the run
   equals its off-line twin by construction; ``logs/run.log`` holds what they logged;
3. at the end the lifecycle nodes are deactivated, which makes them publish their final
   ``/diagnostics``, and the bag is closed; it is checked against what the nodes report
   they published;
4. ``summary.json`` -- the parameters each node ran with (its parameter file over its
   declared defaults) with their units, its final ``/diagnostics`` counters read back from
   the bag, and the scenario's own numbers -- and ``summary.png``;
5. ``<output>/latest`` pointing at the folder once the run is complete.

A run that went wrong (a timeout, an exit code, a bag that misses messages) still gets
``summary.json`` (``"status": "incomplete"`` and what was ``"lost"``, in one line) and
``summary.png`` of what was recorded, then raises :class:`~sdc_guidance.errors.RunFailedError`
with that line; ``latest`` keeps pointing at the last complete run.  A run with nothing to
summarise leaves ``summary.json`` with ``"status": "failed"`` and the ``"reason"``, and raises
:class:`~sdc_guidance.errors.NodeStartError` if a node refused its parameters (its
``[FATAL]`` lines in the message; the CLI exits 2),
:class:`~sdc_guidance.errors.RunFailedError` or
:class:`~sdc_guidance.errors.ForeignPublisherError` otherwise (exit 1).

No rclpy at module level: the nodes are another process's.
"""
from __future__ import annotations

import datetime as _dt
import enum
import importlib
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Optional

import yaml

from sdc_guidance.app import strict_json
from sdc_guidance.contract import (CMD_VEL, GROUND_TRUTH, LOCKSTEP_FORMATION_AGENT,
                                   LOCKSTEP_QOS, OBSERVATION, OBSERVATION_MSG_TYPES, ODOM,
                                   SELF_TRIGGER_TOPICS, TRACKING_TOPICS, WIND_TOPICS,
                                   formation_topics)
from sdc_guidance.errors import (ForeignPublisherError, NodeStartError, RunFailedError,
                                 USAGE_EXIT_CODE)

__all__ = ['NodeLaunch', 'PARAMS_DIR', 'RunContext', 'SCENARIOS', 'Scenario',
           'new_run_dir', 'parameter_file', 'parameter_units', 'point_latest',
           'read_parameter_file', 'run_scenario', 'scenario_overrides',
           'write_parameter_file']

#: Folder of a run's parameter files, one per node: ``params/<label>.yaml``.
PARAMS_DIR = 'params'
#: Label of the recorder in every run.
RECORDER = 'recorder'
#: The composition's members file, in :data:`PARAMS_DIR`.
MEMBERS_FILE = 'members.yaml'
#: The run's log, in ``logs/``: the composition's standard error and the nodes' reports.
RUN_LOG = 'run.log'


# ------------------------------------------------------------------ parameter files and units
def parameter_file(run_dir: str, label: str) -> str:
    """Path of the parameter file the node labelled ``label`` reads in ``run_dir``."""
    return os.path.join(run_dir, PARAMS_DIR, f'{label}.yaml')


def write_parameter_file(path: str, params: Mapping[str, Any]) -> str:
    """Write ``params`` as a ROS 2 parameter file for any node name (``/**``); returns
    ``path``."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w') as f:
        yaml.safe_dump({'/**': {'ros__parameters': dict(params)}}, f, sort_keys=False)
    return path


def read_parameter_file(path: str) -> dict:
    """The parameters of a ROS 2 parameter file, all node sections merged.

    Raises
    ------
    OSError
        If it cannot be read.
    ValueError
        If it is not a ROS 2 parameter file.
    """
    with open(path) as f:
        try:
            data = yaml.safe_load(f) or {}
        except yaml.YAMLError as exc:
            raise ValueError(f'{path}: not YAML ({exc})') from None
    if not isinstance(data, dict):
        raise ValueError(f'{path}: not a ROS 2 parameter file')
    params: dict = {}
    for section in data.values():
        inner = (section or {}).get('ros__parameters', {}) if isinstance(section, dict) else None
        if not isinstance(inner, dict):
            raise ValueError(f'{path}: not a ROS 2 parameter file')
        params.update(inner)
    return params


def _node_specs(node: str) -> tuple:
    """The declared parameters (``Spec``) of the node module ``node``, the lifecycle ones
    included (imports the node module, hence rclpy)."""
    from sdc_guidance.nodes.managed import AUTOSTART, ManagedNode

    module = importlib.import_module(f'sdc_guidance.nodes.{node}')
    specs = tuple(getattr(module, 'PARAMETERS', ()))
    if any(isinstance(v, type) and issubclass(v, ManagedNode) and v is not ManagedNode
           for v in vars(module).values()):
        specs += (AUTOSTART,)      # ManagedNode declares it besides the node's own
    return specs


def parameter_units(node: str) -> dict[str, str]:
    """Units of the node's parameters (:attr:`~sdc_guidance.parameter_spec.Spec.unit`);
    parameters without one (names, flags, counts) are absent."""
    return {spec.name: spec.unit for spec in _node_specs(node) if spec.unit is not None}


def effective_parameters(node: str, given: Mapping[str, Any]) -> dict[str, Any]:
    """What a node runs with: its declared defaults, overridden by what its parameter file
    gave (``use_sim_time`` and any name the node does not declare stay as given)."""
    return {**{spec.name: _plain(spec.default) for spec in _node_specs(node)}, **given}


def _plain(default: Any) -> Any:
    """A declared default as JSON: a parameter declared by its type alone (an empty list
    whose element type rclpy must be told, ``Parameter.Type.STRING_ARRAY``) is ``[]``."""
    if isinstance(default, enum.Enum):
        return [] if default.name.endswith('ARRAY') else None
    return default


# ------------------------------------------------------------------ scenario description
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
        return (f'/{self.namespace.strip("/")}' if self.namespace.strip('/') else '') + \
            f'/{self.node}'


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
        By label: the parameters the node ran with (:func:`effective_parameters`).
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


# ------------------------------------------------------------------ the runner
def run_scenario(kind: 'str | Scenario', output_root: str = 'runs',
                 duration: Optional[float] = None,
                 overrides: Optional[Mapping[str, Mapping[str, Any]]] = None,
                 domain_id: Optional[int] = None, timeout: float = 900.0,
                 run_dir: Optional[str] = None, context: Optional[Mapping[str, Any]] = None
                 ) -> dict:
    """Run one demo kind and write its run folder (see the module docstring).

    Parameters
    ----------
    kind : str or Scenario
        A key of :data:`SCENARIOS`, or a scenario of its own (the rerun's).
    output_root : str
        Runs directory; the run goes to ``<output_root>/<stamp>-<kind>``, ``latest`` -> it.
    duration : float, optional
        Simulated seconds; default the scenario's.
    overrides : dict of str to dict, optional
        Already validated parameters by node label (``{'simulator': {'seed': 3}}``); the
        labels are those of ``SCENARIOS[kind].nodes(overrides)``.
    domain_id : int, optional
        Run on this ROS domain, visible to other tools on this machine; default: invisible
        to every other process (:func:`sdc_guidance.app.composed_run.run_environment`).
    timeout : float
        Wall seconds the run may take.
    run_dir : str, optional
        The run folder to use instead of a new one under ``output_root`` (``latest`` is then
        left alone: the rerun's folder lies inside the run it re-runs).
    context : dict, optional
        Given to the scenario's functions with what its ``prepare`` returns.

    Returns
    -------
    dict
        The summary (also ``summary.json``), with ``run_dir``.

    Raises
    ------
    NodeStartError, RunFailedError, ForeignPublisherError, DomainError
        See the module docstring; the folder holds what could be made of the run first.
    """
    from sdc_guidance.app.composed_run import (run_composition, run_environment,
                                               write_members_file)
    from sdc_guidance.app.launcher import fatal_lines

    scenario = SCENARIOS[kind] if isinstance(kind, str) else kind
    kind = scenario.kind
    overrides = {label: dict(values) for label, values in (overrides or {}).items()}
    duration = float(scenario.default_duration if duration is None else duration)
    prepared = {**(context or {}), **scenario.prepare(overrides)}
    launches = scenario.launches(duration, overrides, prepared)
    topics = scenario.topics(launches)
    own_folder = run_dir is None
    if own_folder:
        run_dir = new_run_dir(output_root, kind)
    else:
        run_dir = os.path.abspath(run_dir)
        os.makedirs(run_dir, exist_ok=True)
    bag = os.path.join(run_dir, 'bag')
    recorder = NodeLaunch(RECORDER, 'recorder',
                          {'output': bag, 'topics': topics, 'use_sim_time': True})
    members = (recorder, *launches)
    for launch in members:
        write_parameter_file(parameter_file(run_dir, launch.label), launch.params)
    members_file = write_members_file(
        os.path.join(run_dir, PARAMS_DIR, MEMBERS_FILE),
        [{'label': m.label, 'node': m.node, 'params_file': parameter_file(run_dir, m.label),
          'namespace': m.namespace} for m in members], launches[-1].label)
    log = os.path.join(run_dir, 'logs', RUN_LOG)
    summary_written = False
    try:
        env = run_environment(domain_id)
        result = run_composition(members_file, log, env, duration, f'{kind} run', timeout)
        if result.code == USAGE_EXIT_CODE:
            fatal = fatal_lines(log)
            raise NodeStartError(_refusing_member(fatal, members), result.code, log, fatal)
        _check_own(bag, result.foreign, domain_id)
        failures = [] if result.code == 0 else [
            f'the run did not end within {timeout:g} wall s (stopped at t = '
            f'{result.last_progress:g} s)' if result.timed_out else
            f'the run ended with exit code {result.code} at t = {result.last_progress:g} s']
        if not any(name.endswith('.mcap') for name in _listing(bag)):
            raise RunFailedError('; '.join(failures + ['nothing was recorded']) +
                                 f'; log {log}')
        if failures:
            _complete_bag(bag)
        counters = _by_label(_final_diagnostics(bag, launches), launches)
        failures += _losses(bag, launches[-1].label, counters,
                            scenario.published(counters, prepared))
        context = RunContext(run_dir, bag, {launch.label: launch for launch in launches},
                             {launch.label: effective_parameters(
                                 launch.node, read_parameter_file(
                                     parameter_file(run_dir, launch.label)))
                              for launch in launches},
                             counters, duration, prepared)
        lost = '; '.join(failures)
        try:
            summary = {'status': 'incomplete' if failures else 'ok', 'kind': kind,
                       **({'lost': lost} if failures else {}),
                       'run_dir': run_dir, 'bag': bag, 'ros_domain_id': domain_id,
                       **scenario.summarise(context),
                       'parameters': context.parameters,
                       'units': {launch.label: parameter_units(launch.node)
                                 for launch in launches},
                       'diagnostics': counters}
        except Exception as exc:
            if not failures:
                raise           # a complete bag that cannot be summarised: a defect
            raise RunFailedError(f'{lost}; what was recorded cannot be summarised ({exc}); '
                                 f'bag {bag}, log {log}') from None
        strict_json.dump(summary, os.path.join(run_dir, 'summary.json'))
        summary_written = True
        scenario.plot(context, summary, os.path.join(run_dir, 'summary.png'))
        if failures:
            raise RunFailedError(f'{lost}; summary.json and summary.png of what was recorded '
                                 f'are in {run_dir}, log {log}')
        if own_folder:
            # only a complete run: `rerun runs/latest`, `summarize runs/latest/bag` need one
            point_latest(output_root, run_dir)
        return summary
    except BaseException as exc:
        if not summary_written:
            _mark_failed(run_dir, kind, domain_id, exc)
        raise


def new_run_dir(output_root: str, kind: str) -> str:
    """A new run folder ``<output_root>/<stamp>-<kind>/`` (absolute path), made."""
    # microseconds: two runs started within a second (tests, scripts) get two folders
    stamp = _dt.datetime.now().strftime('%Y%m%d-%H%M%S-%f')
    run_dir = os.path.abspath(os.path.join(output_root, f'{stamp}-{kind}'))
    os.makedirs(run_dir)
    return run_dir


def point_latest(output_root: str, run_dir: str) -> None:
    """``<output_root>/latest`` -> ``run_dir`` (relative, replaced atomically); a real
    folder of that name is left alone."""
    latest = os.path.join(output_root, 'latest')
    if os.path.exists(latest) and not os.path.islink(latest):
        return
    tmp = f'{latest}.{os.getpid()}'
    if os.path.lexists(tmp):
        os.unlink(tmp)
    os.symlink(os.path.basename(run_dir), tmp)
    os.replace(tmp, latest)


def _mark_failed(run_dir: str, kind: str, domain_id: Optional[int],
                 exc: BaseException) -> None:
    """summary.json of a run that left nothing to summarise: status, reason, the log."""
    reason = 'interrupted' if isinstance(exc, KeyboardInterrupt) else str(exc) or \
        type(exc).__name__
    summary = {'status': 'failed', 'kind': kind, 'reason': reason, 'run_dir': run_dir,
               'logs': os.path.join(run_dir, 'logs'), 'ros_domain_id': domain_id}
    fatal = getattr(exc, 'fatal', None)
    if fatal is not None:
        summary.update(failed_node=exc.label, exit_code=exc.code, fatal=fatal)
    strict_json.dump(summary, os.path.join(run_dir, 'summary.json'))


def _refusing_member(fatal: list, members: Sequence[NodeLaunch]) -> str:
    """The label of the member a composition's ``[FATAL] <label>: ...`` line names."""
    for line in fatal:
        head = line.partition('[FATAL]')[2].strip().partition(':')[0]
        if any(head == m.label for m in members):
            return head
    return 'composition'


def _complete_bag(bag: str) -> None:
    """Repair the bag of a run whose process was killed (it holds what was flushed: at
    most the recorder's ``flush_interval`` is lost), and say so."""
    from sdc_guidance.bag.repair import bag_needs_repair, repair_bag

    if bag_needs_repair(bag):
        print(repair_bag(bag).describe(), file=sys.stderr)


def _listing(path: str) -> list:
    try:
        return os.listdir(path)
    except OSError:
        return []


def _check_own(bag: str, foreign: Sequence, domain_id: Optional[int]) -> None:
    """Fail a run on a ROS domain (``--domain-id``) if another process published on its
    topics: a stranger the composition saw on the graph, or the bag's clock or odometry
    going back in time (two sources interleaved).  An isolated run cannot have one.

    Raises
    ------
    ForeignPublisherError
    """
    if domain_id is None:
        return
    from sdc_guidance.bag.checks import stamp_reversals

    problems = [f'{topic} published by {node}' for topic, node in sorted(set(foreign))]
    try:
        reversals = stamp_reversals(bag)
    except (OSError, ValueError):
        reversals = {}
    problems += [f'{topic} goes back in time {count} times'
                 for topic, count in sorted(reversals.items())]
    if problems:
        raise ForeignPublisherError(
            f"the bag {bag} is not this run's alone: another process on ROS domain "
            f"{domain_id} published on its topics ({'; '.join(problems)}); run again "
            'without --domain-id (a run of its own) or on a domain no one else uses')


def _final_diagnostics(bag: str, launches: list) -> dict:
    from sdc_guidance.bag.diagnostics import final_diagnostics

    return final_diagnostics(bag, [launch.name for launch in launches])


def _by_label(reports: Mapping[str, dict], launches: list) -> dict[str, dict]:
    """Reports by fully qualified node name -> by label (nodes without one get ``{}``)."""
    return {launch.label: dict(reports.get(launch.name, {})) for launch in launches}


def _losses(bag: str, source: str, counters: Mapping[str, dict],
            expected: Mapping[str, int]) -> list[str]:
    """What the bag misses, one phrase each: the report the run's source publishes after its
    last step (``run_complete``: without it the counts below would be those of an earlier,
    periodic report), and messages the nodes' final /diagnostics say they published."""
    from sdc_guidance.bag.reader import topic_info

    lost = []
    if counters.get(source, {}).get('run_complete') is not True:
        last = counters.get(source, {}).get('_stamp')
        seen = 'none of its reports' if last is None else f'its last report is of t = {last:g} s'
        lost.append(f'the bag lacks the end of the run: no final report of {source} ({seen})')
    recorded = {name: info.message_count for name, info in topic_info(bag).items()}
    short = {t: (recorded.get(t, 0), n) for t, n in expected.items() if recorded.get(t, 0) < n}
    if short:
        lost.append('the bag misses published messages (' +
                    ', '.join(f'{t}: {got} of {n}' for t, (got, n) in short.items()) + ')')
    return lost


def _count(counters: Mapping[str, dict], label: str, key: str) -> int:
    value = counters.get(label, {}).get(key)
    return int(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else 0


def _absolute(topic: str) -> str:
    name = topic.partition(':')[0]
    return name if name.startswith('/') else '/' + name


# ------------------------------------------------------------------ tracking (ch. 3-4)
def _tracking_prepare(overrides: dict) -> dict:
    from sdc_guidance.policy.defaults import BUILTIN_PREFIX, load_table

    tracker = overrides.setdefault('tracker', {})
    policy_table = tracker.get('policy_table', '')
    if policy_table and not policy_table.startswith(BUILTIN_PREFIX):
        policy_table = tracker['policy_table'] = os.path.abspath(policy_table)
    # a built-in table is solved (and cached) here, before any node starts, so the tracker
    # does not spend its start-up solving
    table, table_path = load_table(policy_table, print)
    return {'table': table, 'table_path': table_path}


def _tracking_topics(launches: list) -> list:
    """The recorded topics of a tracking run, target/observation typed as its simulator
    publishes it."""
    simulator = next(launch for launch in launches if launch.label == 'simulator')
    kind = simulator.params.get('observation_type', 'point')
    return [f'{OBSERVATION}:{OBSERVATION_MSG_TYPES[kind]}' if topic == OBSERVATION else topic
            for topic in TRACKING_TOPICS]


def _tracking_launches(duration: float, overrides: dict, prepared: dict) -> list:
    from sdc_guidance.app.resources import config_file

    # reliable inputs win over the user's: a composed run is loss-free and equals its twin
    sim = {**read_parameter_file(config_file('simulator.yaml')), 'duration': duration,
           **overrides.get('simulator', {}), **LOCKSTEP_QOS}
    trk = {**read_parameter_file(config_file('tracker.yaml')), 'use_sim_time': True,
           **overrides.get('tracker', {}), **LOCKSTEP_QOS}
    return [NodeLaunch('tracker', 'tracker', trk, managed=True),
            NodeLaunch('simulator', 'simulator', sim)]


def _lockstep_published(controller: str, state_topics: tuple) -> Callable[[dict, dict], dict]:
    """A lockstep simulator publishes steps + 1 states (the final one too) on each of
    ``state_topics``; the controller its ``commands_sent`` commands."""
    def published(counters: dict, prepared: dict) -> dict:
        steps = counters.get('simulator', {}).get('steps')
        out = {} if steps is None else {'/' + t: int(steps) + 1 for t in state_topics}
        out['/' + CMD_VEL] = _count(counters, controller, 'commands_sent')
        return out
    return published


def _tracking_summary(ctx: RunContext) -> dict:
    from sdc_guidance.analysis.bag_series import tracking_series_from_bag
    from sdc_guidance.analysis.tracking import tracking_summary
    from sdc_guidance.bag.reader import topic_info

    table = ctx.prepared['table']
    series = tracking_series_from_bag(ctx.bag)
    summary = tracking_summary(series, table.parameters['nominal_distance'], 30.0)
    sim, trk = ctx.counters['simulator'], ctx.counters['tracker']
    tracker_parameters = dict(ctx.parameters['tracker'])
    # the table the tracker reports it loaded (a file path also for builtin: and '')
    tracker_parameters['policy_table'] = trk.get('policy_table') or ctx.prepared['table_path']
    summary.update({
        'policy_table': {'path': ctx.prepared['table_path'], 'problem': table.problem,
                         'parameters': table.parameters, 'solver': table.solver},
        'simulator_parameters': ctx.parameters['simulator'],
        'tracker_parameters': tracker_parameters,
        'commands_recorded': topic_info(ctx.bag)['/' + CMD_VEL].message_count,
        'commands_published': trk.get('commands_sent'),
        'lockstep_timeouts': sim.get('lockstep_timeouts'),
        # the tracker's lockstep waits: observations that came after their step's odometry
        **{key: trk.get(key) for key in ('observation_waits', 'observations_missed',
                                         'observations_late')},
        # the fixed-rate tracker updates at every command; a self-triggered one less often
        'command_updates': trk.get('command_updates'),
    })
    if summary['command_updates'] is not None and summary['duration_s'] > 0:
        summary['updates_per_second'] = summary['command_updates'] / summary['duration_s']
        summary['commands_per_second'] = summary['commands_published'] / summary['duration_s']
    ctx.prepared['series'] = series
    return summary


def _tracking_plot(ctx: RunContext, summary: dict, path: str) -> None:
    from sdc_guidance.app.plots import plot_tracking_run

    sim = ctx.parameters['simulator']
    plot_tracking_run(ctx.prepared['series'], path,
                      ctx.prepared['table'].parameters['nominal_distance'],
                      title=f"{sim.get('target_model')} target, {ctx.duration:g} s")


# ------------------------------------------------------------------ wind (ch. 5)
#: The wind scenario's simulator: vehicle and goal of the dissertation's scale (v = 1 m/s,
#: rho_min = 1 m, delta = 0.1 m), a finer step than the tracker's (0.02 s = 2 cm of flight).
WIND_SIMULATOR_DEFAULTS = {'speed': 1.0, 'max_turn_rate': 1.0, 'step': 0.02,
                           'vehicle_x': -3.0, 'vehicle_y': 1.0, 'vehicle_heading': 0.0,
                           'wind_model': 'w2'}


def _wind_launches(duration: float, overrides: dict, prepared: dict) -> list:
    from sdc_guidance.app.resources import config_file

    given = {**WIND_SIMULATOR_DEFAULTS, **overrides.get('simulator', {})}
    sim = {**read_parameter_file(config_file('simulator.yaml')), 'duration': duration,
           **given, **LOCKSTEP_QOS}
    guidance = {'use_sim_time': True, 'wind_model': sim['wind_model'],
                **overrides.get('wind_guidance', {}), **LOCKSTEP_QOS}
    return [NodeLaunch('wind_guidance', 'wind_guidance', guidance, managed=True),
            NodeLaunch('simulator', 'simulator', sim)]


def _wind_summary(ctx: RunContext) -> dict:
    from sdc_guidance.app.wind_demo import wind_summary

    sim = ctx.parameters['simulator']
    summary = wind_summary(ctx.bag, sim)
    arrival = ctx.counters['simulator'].get('arrival_time')
    summary.update(simulator_parameters=sim, guidance_parameters=ctx.parameters['wind_guidance'],
                   commands_published=ctx.counters['wind_guidance'].get('commands_sent'),
                   lockstep_timeouts=ctx.counters['simulator'].get('lockstep_timeouts'),
                   arrival_time_simulator=arrival if isinstance(arrival, float) else None)
    return summary


def _wind_plot(ctx: RunContext, summary: dict, path: str) -> None:
    from sdc_guidance.app.wind_demo import plot_wind_run

    plot_wind_run(ctx.bag, ctx.parameters['simulator'], path, summary)


# ------------------------------------------------------------------ formation (ch. 6)
def _agents(overrides: dict) -> int:
    return int(overrides.get('team_simulator', {}).get('agents', 5))


def _formation_nodes(overrides: dict) -> dict:
    return {'team_simulator': 'team_simulator',
            **{f'agent{i}': 'formation_agent' for i in range(_agents(overrides))}}


def _formation_prepare(overrides: dict) -> dict:
    import numpy as np

    from sdc_guidance.models.team import pentagon_distances

    # the dissertation's pentagon of side 5 m: delta_mn of every pair
    return {'distances': np.asarray(pentagon_distances(), float)}


def _formation_launches(duration: float, overrides: dict, prepared: dict) -> list:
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


def _formation_topics(launches: list) -> list:
    return formation_topics([launch.label for launch in launches if launch.namespace])


def _formation_published(counters: dict, prepared: dict) -> dict:
    steps = counters.get('team_simulator', {}).get('steps')
    out = {}
    for label in counters:
        if label.startswith('agent'):
            out[f'/{label}/{CMD_VEL}'] = _count(counters, label, 'commands_sent')
            if steps is not None:
                out[f'/{label}/{ODOM}'] = int(steps) + 1
    return out


def _formation_summary(ctx: RunContext) -> dict:
    from sdc_guidance.analysis.formation import formation_summary_from_bag

    names = [label for label, launch in ctx.launches.items() if launch.namespace]
    summary = formation_summary_from_bag(ctx.bag, names, ctx.prepared['distances'])
    sim = ctx.parameters['team_simulator']
    summary.update(mode=ctx.parameters[names[0]]['mode'], seed=sim['seed'], agents=len(names),
                   lockstep_timeouts=ctx.counters['team_simulator'].get('lockstep_timeouts'),
                   commands_published={name: ctx.counters[name].get('commands_sent')
                                       for name in names})
    return summary


def _formation_plot(ctx: RunContext, summary: dict, path: str) -> None:
    from sdc_guidance.analysis.formation import formation_error, team_states_from_bag
    from sdc_guidance.app.plots import _save, plt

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
    _save(fig, path)


# ------------------------------------------------------------------ self-trigger (ch. 7)
def _self_trigger_launches(duration: float, overrides: dict, prepared: dict) -> list:
    from sdc_guidance.app.resources import config_file

    plant = {**read_parameter_file(config_file('sampled_plant.yaml')), 'duration': duration,
             **overrides.get('sampled_plant', {}), **LOCKSTEP_QOS}
    trigger = {**read_parameter_file(config_file('self_trigger.yaml')), 'use_sim_time': True,
               'system': plant['system'], **overrides.get('self_trigger', {}), **LOCKSTEP_QOS}
    return [NodeLaunch('self_trigger', 'self_trigger', trigger, managed=True),
            NodeLaunch('sampled_plant', 'sampled_plant', plant)]


def _self_trigger_published(counters: dict, prepared: dict) -> dict:
    return {'/state': _count(counters, 'sampled_plant', 'samples'),
            '/control': _count(counters, 'self_trigger', 'updates')}


def _self_trigger_summary(ctx: RunContext) -> dict:
    from sdc_guidance.app.self_trigger_demo import sampled_run_from_bag

    plant = ctx.parameters['sampled_plant']
    run = sampled_run_from_bag(ctx.bag, ctx.duration)
    ctx.prepared['run'] = run
    return {'system': plant['system'], 'seed': plant['seed'], **run.summary(),
            'plant_parameters': plant, 'self_trigger_parameters': ctx.parameters['self_trigger'],
            'lockstep_timeouts': ctx.counters['sampled_plant'].get('lockstep_timeouts'),
            'updates_reported': ctx.counters['self_trigger'].get('updates')}


def _self_trigger_plot(ctx: RunContext, summary: dict, path: str) -> None:
    from sdc_guidance.app.self_trigger_demo import plot_sampled_run

    plot_sampled_run(ctx.prepared['run'], path, f"{summary['system']} (self-triggered)")


def _fixed(nodes: dict) -> Callable[[dict], dict]:
    return lambda overrides: dict(nodes)


#: Every demo kind, by the ``kind`` of its scenario file.
SCENARIOS: dict[str, Scenario] = {
    'tracking': Scenario(
        'tracking', 200.0, 'simulator',
        {'simulator': 'simulator', 'tracker': 'tracker', 'guidance': 'tracker'},
        _fixed({'simulator': 'simulator', 'tracker': 'tracker'}), _tracking_prepare,
        _tracking_launches, _tracking_topics,
        _lockstep_published('tracker', (ODOM, GROUND_TRUTH)), _tracking_summary,
        _tracking_plot),
    'wind': Scenario(
        'wind', 30.0, 'simulator', {'simulator': 'simulator', 'guidance': 'wind_guidance'},
        _fixed({'simulator': 'simulator', 'wind_guidance': 'wind_guidance'}),
        lambda overrides: {}, _wind_launches, lambda launches: list(WIND_TOPICS),
        _lockstep_published('wind_guidance', (ODOM,)), _wind_summary, _wind_plot),
    'formation': Scenario(
        'formation', 20.0, 'team_simulator',
        {'simulator': 'team_simulator', 'guidance': '*formation_agent'},
        _formation_nodes, _formation_prepare, _formation_launches, _formation_topics,
        _formation_published, _formation_summary, _formation_plot),
    'self_trigger': Scenario(
        'self_trigger', 10.0, 'sampled_plant',
        {'simulator': 'sampled_plant', 'guidance': 'self_trigger'},
        _fixed({'sampled_plant': 'sampled_plant', 'self_trigger': 'self_trigger'}),
        lambda overrides: {}, _self_trigger_launches, lambda launches: list(SELF_TRIGGER_TOPICS),
        _self_trigger_published, _self_trigger_summary, _self_trigger_plot),
}
