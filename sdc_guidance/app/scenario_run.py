"""Running a recorded demo of any kind: tracking, observation loss, wind, formation,
self-triggered sampling.

A :class:`~sdc_guidance.app.scenario.Scenario` (:mod:`sdc_guidance.app.scenarios`, one
module each) says what differs between the demos -- which nodes run with which parameters,
what is recorded, which node ends the run, what its nodes published and how the run is
summarised and drawn.  :func:`run_scenario` does the rest the same way for all of them:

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

import os
import sys
from collections.abc import Sequence
from typing import Any, Mapping, Optional

from sdc_guidance.app import strict_json
from sdc_guidance.app.node_specs import effective_parameters, parameter_units
from sdc_guidance.app.run_folder import (MEMBERS_FILE, PARAMS_DIR, RUN_LOG, mark_failed,
                                         new_run_dir, parameter_file, point_latest,
                                         read_parameter_file, write_parameter_file)
from sdc_guidance.app.scenario import NodeLaunch, RunContext, Scenario
from sdc_guidance.app.scenarios import SCENARIOS
from sdc_guidance.errors import (ForeignPublisherError, NodeStartError, RunFailedError,
                                 USAGE_EXIT_CODE)

__all__ = ['RECORDER', 'run_scenario']

#: Label of the recorder in every run.
RECORDER = 'recorder'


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
        A key of :data:`~sdc_guidance.app.scenarios.SCENARIOS`, or a scenario of its own
        (the rerun's).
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
            mark_failed(run_dir, kind, domain_id, exc)
        raise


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
