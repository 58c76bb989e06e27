"""Re-run a recorded tracking run: replay its inputs into a fresh tracker, compare commands.

``sdc-guidance rerun RUN`` takes a run directory written by the demo (``bag/`` and
``params/tracker.yaml``) or a bag plus the tracker's parameter file, and

1. writes the recorded inputs (the simulator's topics ``/clock``, ``target/ground_truth``,
   ``target/observation``, ``odom``) into a new bag, ordered step by step by header stamp
   and, within one step, in the simulator's publication order (:func:`prepare_inputs`),
2. starts a recorder, a tracker with the recorded parameters and the ``replay`` node in
   lockstep: odometry k is published only after the tracker answered odometry k-1, so
   nothing is lost and the timing cannot change the result,
3. compares the new ``cmd_vel`` with the recorded one stamp by stamp
   (:func:`compare_commands`): the tracker stamps each command with its odometry's stamp.

For the deterministic tracker on lockstep sim time the difference is zero.  The run itself
is the scenario runner's (:func:`sdc_guidance.app.scenario_run.run_scenario` with
:func:`rerun_scenario`), so the re-run folder has a demo's layout.  This module never imports
rclpy: the nodes run as processes.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
from pathlib import Path
from typing import Any, Optional

import numpy as np
import yaml

from sdc_guidance.app import strict_json
from sdc_guidance.app.run_folder import PARAMS_DIR, read_parameter_file
from sdc_guidance.app.scenario import NodeLaunch, Scenario, commands_published
from sdc_guidance.bag.cdr import cdr_stamp_ns
from sdc_guidance.bag.reader import read_messages, read_raw_messages, topic_info
from sdc_guidance.bag.writer import McapBagWriter
from sdc_guidance.bag.checks import BagInputError, check_bag, require_scenario
from sdc_guidance.contract import (CLOCK, CMD_VEL, GROUND_TRUTH, LOCKSTEP_QOS, OBSERVATION, ODOM,
                                   RECORDER_READY, TRACKER_READY, TRACKING_TOPICS,
                                   absolute_topic)
from sdc_guidance.errors import RerunError  # noqa: F401 (re-exported)
from sdc_guidance.stamps import ns_to_seconds, stamp_to_ns

__all__ = ['INPUT_TOPICS', 'RerunError', 'command_series', 'compare_commands',
           'find_recorded_run', 'prepare_inputs', 'run_rerun']

#: The simulator's topics, in the order it publishes them within one step.
INPUT_TOPICS = (CLOCK, GROUND_TRUTH, OBSERVATION, ODOM)
#: Where a run folder keeps the parameter file its tracker read (the runner's naming).
TRACKER_PARAMETERS_FILE = f'{PARAMS_DIR}/tracker.yaml'
#: The name of that file in run folders written before the scenario runner.
_OLD_TRACKER_PARAMETERS_FILE = 'tracker_parameters.yaml'


def _load_node_parameters(path: Path) -> dict:
    """Parameters of a ROS 2 parameter file, all node sections merged.

    Raises
    ------
    RerunError
        If the file is missing or not a ROS 2 parameter file.
    """
    try:
        return read_parameter_file(str(path))
    except (OSError, ValueError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else 'not a ROS 2 parameter file'
        raise RerunError(f'tracker parameters {str(path)!r}: {reason}') from None


def _summary_tracker_parameters(path: Path) -> Optional[dict]:
    """The ``tracker_parameters`` block of a run's summary.json, None if it has none."""
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise RerunError(f'{str(path)!r} is not readable JSON ({exc})') from None
    return summary.get('tracker_parameters') if isinstance(summary, dict) else None


def find_recorded_run(path: str | os.PathLike[str],
                      tracker_parameters: Optional[str | os.PathLike[str]] = None
                      ) -> tuple[Path, dict]:
    """Bag and tracker parameters of a recorded run.

    Parameters
    ----------
    path : str or os.PathLike
        A run directory (holding ``bag/``) or a bag directory / ``.mcap`` file.
    tracker_parameters : str or os.PathLike, optional
        ROS 2 parameter file of the recorded tracker; default: ``tracker_parameters.yaml``
        in the run directory, else the ``tracker_parameters`` of its ``summary.json``.

    Returns
    -------
    (pathlib.Path, dict)
        Bag path and tracker parameters.

    Raises
    ------
    RerunError
        If there is no bag, it is not a tracking bag (the message names the scenario and
        the command that reads it) or the parameters cannot be recovered.
    """
    path = Path(path)
    try:
        bag = check_bag(path)
        require_scenario(bag, ('tracking', 'tracking-observed'), 'rerun')
    except BagInputError as exc:
        raise RerunError(str(exc)) from None
    if tracker_parameters is not None:
        return bag, _load_node_parameters(Path(tracker_parameters))
    # the run folder: the one holding bag/, or the bag folder's parent for a .mcap file
    folders = [bag.parent] if bag.is_dir() else [bag.parent, bag.parent.parent]
    for run_dir in folders:
        for name in (TRACKER_PARAMETERS_FILE, _OLD_TRACKER_PARAMETERS_FILE):
            stored = run_dir / name
            if stored.is_file():
                return bag, _load_node_parameters(stored)
        summary = run_dir / 'summary.json'
        if summary.is_file():
            params = _summary_tracker_parameters(summary)
            if params:
                # runs from before the parameter file: the demo always added these
                return bag, {**params, 'use_sim_time': True, 'transient_local': True}
            raise RerunError(f'cannot recover the tracker parameters of {str(path)!r}: no '
                             f'{TRACKER_PARAMETERS_FILE} beside the bag and {str(summary)!r} '
                             'holds no tracker_parameters; pass them with --tracker-params FILE')
    raise RerunError(f'cannot recover the tracker parameters of {str(path)!r}: no '
                     f'{TRACKER_PARAMETERS_FILE} or summary.json beside the bag; pass them '
                     'with --tracker-params FILE')


def prepare_inputs(bag: str | os.PathLike[str], output: str | os.PathLike[str]) -> dict[str, int]:
    """Write a recorded run's inputs into a bag ordered for lockstep replay.

    Messages are sorted by their stamp (``header.stamp``; the clock value for ``/clock``)
    and, for one stamp, in the order of :data:`INPUT_TOPICS`; each is logged at its stamp,
    so replaying it yields the simulator's sequence whatever order the recorder received it
    in.  The bytes are the recorded ones.

    Parameters
    ----------
    bag : str or os.PathLike
        Recorded bag.
    output : str or os.PathLike
        Bag directory to create.

    Returns
    -------
    dict of str to int
        Messages written per topic.

    Raises
    ------
    RerunError
        If the bag has no odometry to replay.
    """
    wanted = [absolute_topic(t) for t in INPUT_TOPICS]
    info = topic_info(bag)
    present = [t for t in wanted if t in info]
    if absolute_topic(ODOM) not in present:
        raise RerunError(f'{bag}: no {absolute_topic(ODOM)} to replay (topics: {sorted(info)})')
    rank = {topic: k for k, topic in enumerate(wanted)}
    messages = sorted(((cdr_stamp_ns(m.data), rank[m.topic], k, m)
                       for k, m in enumerate(read_raw_messages(bag, present))),
                      key=lambda item: item[:3])
    counts = {t: 0 for t in present}
    with McapBagWriter(output) as writer:
        for topic in present:
            offered = info[topic].offered_qos_profiles
            if not isinstance(offered, str):
                offered = yaml.safe_dump(offered, sort_keys=False).strip() if offered else ''
            writer.add_topic(topic, info[topic].type_name, offered)
        for stamp, _, _, message in messages:
            writer.write(message.topic, message.data, stamp)
            counts[message.topic] += 1
    return counts


def command_series(bag: str | os.PathLike[str], topic: str = CMD_VEL
                   ) -> dict[int, tuple[float, float]]:
    """Commands of a bag by header stamp.

    Returns
    -------
    dict of int to (float, float)
        Stamp (ns) -> (``linear.x`` speed in m/s, ``angular.z`` turn rate in rad/s).

    Raises
    ------
    RerunError
        If the commands carry no stamp (plain Twist) or one stamp occurs twice.
    """
    commands: dict[int, tuple[float, float]] = {}
    for _, _, msg in read_messages(bag, [absolute_topic(topic)]):
        if not hasattr(msg, 'header'):
            raise RerunError(f'{bag}: {topic} is not stamped (Twist), commands cannot be matched')
        stamp = stamp_to_ns(msg.header.stamp)
        if stamp in commands:
            raise RerunError(f'{bag}: two {topic} commands stamped {ns_to_seconds(stamp):.9f} s')
        commands[stamp] = (float(msg.twist.linear.x), float(msg.twist.angular.z))
    return commands


def compare_commands(recorded: dict[int, tuple[float, float]],
                     rerun: dict[int, tuple[float, float]], tolerance: float = 1e-9) -> dict:
    """Difference between two command series matched by stamp.

    Parameters
    ----------
    recorded, rerun : dict of int to (float, float)
        As :func:`command_series` returns them.
    tolerance : float
        Largest absolute difference (m/s or rad/s) that still counts as equal.

    Returns
    -------
    dict
        Counts (recorded, rerun, matched, missing from / extra in the rerun), max and RMS
        of the turn-rate and speed differences over matched stamps, and the first
        divergence: the earliest stamp where a difference exceeds ``tolerance`` or a
        recorded command is missing (``first_divergence_stamp_s``, and
        ``first_divergence_s`` counted from the first recorded command), ``None`` if none.
    """
    matched = sorted(set(recorded) & set(rerun))
    missing = sorted(set(recorded) - set(rerun))
    extra = sorted(set(rerun) - set(recorded))
    old = np.array([recorded[s] for s in matched], dtype=float).reshape(-1, 2)
    new = np.array([rerun[s] for s in matched], dtype=float).reshape(-1, 2)
    diff = np.abs(new - old)
    # NaN never compares equal: a non-finite difference is a divergence
    diff[~np.isfinite(diff)] = math.inf

    def stats(column: np.ndarray) -> tuple[float, float]:
        if column.size == 0:
            return 0.0, 0.0
        return float(column.max()), float(np.sqrt(np.mean(column ** 2)))

    max_turn, rms_turn = stats(diff[:, 1])
    max_speed, rms_speed = stats(diff[:, 0])
    diverged = [s for s, d in zip(matched, diff.max(axis=1) if diff.size else []) if d > tolerance]
    first = min(diverged[:1] + missing[:1], default=None)
    start = min(recorded) if recorded else 0
    return {
        'commands_recorded': len(recorded),
        'commands_rerun': len(rerun),
        'commands_matched': len(matched),
        'missing_in_rerun': len(missing),
        'extra_in_rerun': len(extra),
        'max_abs_turn_rate_difference': max_turn,
        'rms_turn_rate_difference': rms_turn,
        'max_abs_speed_difference': max_speed,
        'rms_speed_difference': rms_speed,
        'tolerance': float(tolerance),
        'diverging_commands': len(diverged),
        'first_divergence_stamp_s': None if first is None else ns_to_seconds(first),
        'first_divergence_s': None if first is None else ns_to_seconds(first - start),
        'identical': not missing and not extra and max_turn == 0.0 and max_speed == 0.0,
        'within_tolerance': first is None and not extra,
    }


def _rerun_launches(duration: float, overrides: dict, prepared: dict) -> list:
    params = prepared['tracker_parameters']
    replay = {
        'bag': prepared['inputs'], 'publish_clock': False, 'lockstep': True,
        'lockstep_input': ODOM, 'lockstep_output': CMD_VEL,
        'lockstep_output_type': 'geometry_msgs/msg/TwistStamped',
        'transient_local': bool(params.get('transient_local', False)),
        'start_triggers': [RECORDER_READY, TRACKER_READY],
        # the tracker and the recorder on every stream (the tracker's clock subscription
        # counts for /clock): the same handshake as the demo's simulator
        'required_subscribers': [f'{CLOCK}=2', f'{ODOM}=2', f'{OBSERVATION}=2',
                                 f'{GROUND_TRUTH}=1'],
    }
    return [NodeLaunch('tracker', 'tracker', params, managed=True),
            NodeLaunch('replay', 'replay', replay)]


def _rerun_published(counters: dict, prepared: dict) -> dict:
    return {**prepared['inputs_replayed'], **commands_published(counters, 'tracker')}


def _rerun_summary(ctx) -> dict:
    recorded = ctx.prepared['recorded']
    rerun = command_series(ctx.bag)
    ctx.prepared['rerun'] = rerun
    report = compare_commands(recorded, rerun, ctx.prepared['tolerance'])
    replay, tracker = ctx.counters['replay'], ctx.counters['tracker']
    report.update({
        'recorded_bag': str(ctx.prepared['recorded_bag']), 'rerun_bag': ctx.bag,
        'inputs_bag': ctx.prepared['inputs'], 'inputs_replayed': ctx.prepared['inputs_replayed'],
        'tracker_parameters': ctx.parameters['tracker'],
        'lockstep_timeouts': replay.get('lockstep_timeouts'),
        'rerun_commands_published': tracker.get('commands_sent'),
    })
    return report


def plot_rerun(recorded: dict[int, tuple[float, float]], rerun: dict[int, tuple[float, float]],
               path: str, title: str = 're-run') -> str:
    """Recorded and re-run turn-rate commands over time and their difference, as PNG.

    Parameters
    ----------
    recorded, rerun : dict of int to (float, float)
        As :func:`command_series` returns them.
    path : str
        PNG file to write.
    title : str
        Figure title.
    """
    from sdc_guidance.app.plots import plt, save_figure

    start = min(recorded) if recorded else 0
    fig, (ax, ax_diff) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for series, style, label in ((recorded, 'k-', 'recorded'), (rerun, 'r--', 're-run')):
        stamps = sorted(series)
        ax.plot([ns_to_seconds(s - start) for s in stamps], [series[s][1] for s in stamps], style,
                lw=1.0, label=label)
    matched = sorted(set(recorded) & set(rerun))
    ax_diff.plot([ns_to_seconds(s - start) for s in matched],
                 [rerun[s][1] - recorded[s][1] for s in matched], 'b.', ms=2)
    ax.set_ylabel('turn rate [rad/s]')
    ax.legend(loc='best')
    ax.set_title(title)
    ax_diff.set_ylabel('re-run - recorded [rad/s]')
    ax_diff.set_xlabel('t [s]')
    for a in (ax, ax_diff):
        a.grid(True, alpha=0.3)
    return save_figure(fig, path)


def _rerun_plot(ctx, summary: dict, path: str) -> None:
    verdict = 'identical' if summary['identical'] else \
        f"{summary['diverging_commands']} diverging commands"
    plot_rerun(ctx.prepared['recorded'], ctx.prepared['rerun'], path,
               f"re-run of {ctx.prepared['recorded_bag']}: {verdict}")


def rerun_scenario():
    """The re-run as a :class:`sdc_guidance.app.scenario.Scenario`: recorder, a tracker with
    the recorded parameters and the ``replay`` node in lockstep (which ends the run)."""
    return Scenario('rerun', 0.0, 'tracker', {}, lambda overrides: {'tracker': 'tracker'},
                    lambda overrides: {}, _rerun_launches,
                    lambda launches: list(TRACKING_TOPICS), _rerun_published, _rerun_summary,
                    _rerun_plot)


def run_rerun(path: str | os.PathLike[str], output: Optional[str | os.PathLike[str]] = None,
              tracker_parameters: Optional[str | os.PathLike[str]] = None,
              tracker_overrides: Optional[dict[str, Any]] = None, tolerance: float = 1e-9,
              domain_id: Optional[int] = None, timeout: float = 600.0,
              skipped: Optional[dict] = None) -> dict:
    """Replay a recorded run's inputs into a fresh tracker and compare its commands.

    Parameters
    ----------
    path : str or os.PathLike
        Run directory or bag (see :func:`find_recorded_run`).
    output : str or os.PathLike, optional
        Directory to create for the re-run: a run folder of the scenario runner
        (``bag/``, ``logs/``, ``params/``, ``summary.json``, ``summary.png``) plus the
        ``inputs/`` bag and ``rerun.json``; default ``<run>/rerun-<time>``.
    tracker_parameters : str or os.PathLike, optional
        Parameter file of the recorded tracker, if the run directory lacks one.
    tracker_overrides : dict, optional
        Parameters to change for the new tracker (an experiment: expect a divergence).
    tolerance : float
        See :func:`compare_commands`.
    domain_id : int, optional
        ROS domain to run on, visible to other tools; default: a run of its own, invisible.
    timeout : float
        Wall seconds the replay may take.
    skipped : dict, optional
        What of a corrupt recorded bag is skipped
        (:meth:`sdc_guidance.bag.integrity.BagIntegrity.skipped`), recorded in the report.

    Returns
    -------
    dict
        :func:`compare_commands`'s report plus paths, the tracker parameters used and the
        replay's lockstep counters (from the /diagnostics of the re-run's bag); also written
        to ``<output>/rerun.json`` and, with the runner's blocks, ``summary.json``.

    Raises
    ------
    RerunError
        If the run cannot be found or a node fails.
    """
    from sdc_guidance.app.domain import ForeignPublisherError
    from sdc_guidance.app.launcher import NodeStartError, RunFailedError
    from sdc_guidance.app.scenario_run import run_scenario

    bag, params = find_recorded_run(path, tracker_parameters)
    # reliable inputs: every replayed step is answered (a run recorded before the qos
    # parameter existed has none in its file)
    params = {**LOCKSTEP_QOS, **params, **(tracker_overrides or {}), 'use_sim_time': True}
    if not params.get('stamped_cmd_vel', True):
        raise RerunError('the tracker publishes plain Twist (stamped_cmd_vel false): its '
                         'commands carry no stamp to match them by')
    base = Path(bag).parent      # the run folder of <run>/bag
    stamp = _dt.datetime.now().strftime('%Y%m%d-%H%M%S')
    out = Path(output) if output is not None else base / f'rerun-{stamp}'
    if out.exists() and any(out.iterdir()):
        raise RerunError(f'output directory {str(out)!r} is not empty')
    out.mkdir(parents=True, exist_ok=True)
    inputs = out / 'inputs'
    counts = prepare_inputs(bag, inputs)
    recorded = command_series(bag)
    duration = ns_to_seconds(max(recorded) - min(recorded)) if recorded else 0.0
    context = {'tracker_parameters': params, 'inputs': str(inputs), 'inputs_replayed': counts,
               'recorded': recorded, 'recorded_bag': bag, 'tolerance': tolerance}
    try:
        summary = run_scenario(rerun_scenario(), duration=duration, domain_id=domain_id,
                               timeout=timeout, run_dir=str(out), context=context)
    except NodeStartError:
        raise
    except (RunFailedError, ForeignPublisherError) as exc:
        raise RerunError(str(exc)) from None
    report = {k: v for k, v in summary.items()
              if k not in ('status', 'kind', 'run_dir', 'bag', 'ros_domain_id', 'parameters',
                           'units', 'diagnostics')}
    if skipped is not None:
        report['skipped'] = skipped
    strict_json.dump(report, out / 'rerun.json')
    return report
