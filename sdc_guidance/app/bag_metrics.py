"""Metrics and figures of any bag that follows the topic contract (``sdc-guidance analyze``).

Which metrics apply depends on which topics the bag holds: every :class:`Metric` in the
registry names the topics it needs, and :func:`analyze_bag` runs those whose topics are all
present, writing one JSON file and the metrics' PNG figures.  Registered here:

``tracking``
    Standoff-distance statistics of the run, the same numbers (same code) as the demo's
    ``summary.json``; figures: trajectories and r(t) (dissertation Fig. 4.8, as the demo draws them)
    and histograms of r.  Needs ``odom`` and ``target/ground_truth`` or, for a bag from a
    robot stack, ``target/observation``: then the distances are to the last observation at
    or before each odometry stamp (``reference`` says which).
``observation_loss``
    Periods in which ``target/observation`` stops while the odometry goes on, and the
    distance to the last-seen position during them (and to the true target, with ground
    truth).  Needs ``odom`` and ``target/observation``.

``goal``
    Time to enter the target disc and closest approach.  Needs ``odom`` and ``goal``.
``formation``
    Reach time of the formation set (6.63), formation error and the closest pair, for a team
    of ``agentN`` namespaces.  Needs two or more ``agentN/odom``.
``self_trigger``
    Number, rate and intervals of the samples of a self-triggered loop.  Needs ``state`` and
    ``control``.

Other metrics add themselves with :func:`register_metric`.

This module never imports rclpy.
"""
from __future__ import annotations

import functools
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from sdc_guidance import contract

from sdc_guidance.app import strict_json
from sdc_guidance.analysis.bag_series import tracking_series_from_bag
from sdc_guidance.analysis.observation_loss import loss_intervals, loss_mask, observation_gap
from sdc_guidance.analysis.tracking import (REFERENCE_GROUND_TRUTH, TrackingSeries,
                                            distance_statistics, tracking_summary)
from sdc_guidance.bag.reader import read_messages, topic_types
from sdc_guidance.stamps import ns_to_seconds, stamp_to_ns
from sdc_guidance.bag.checks import BagInputError, check_bag

__all__ = ['AnalysisContext', 'METRICS', 'Metric', 'analyze_bag', 'loss_intervals',
           'loss_mask', 'register_metric']


@dataclass
class AnalysisContext:
    """What metrics get: the bag, its topics and the options, with shared cached readings.

    Attributes
    ----------
    bag : str
        Bag directory or ``.mcap`` file.
    topics : dict of str to str
        Every recorded topic (fully qualified) and its type.
    namespace : str
        Namespace of the contract topics, ``''`` for the root.
    nominal_distance : float
        Standoff distance d, m.
    steady_start : float
        Start of the steady phase, s after the first sample.
    observation_gap : float or None
        Observations further apart than this, s, mark a period in which the target was not
        seen (:func:`loss_mask`); ``None`` takes 1.5 times their median interval.
    output_dir : pathlib.Path
        Where figures go.
    target_radius : float
        Radius delta of a goal's target disc, m (wind guidance).
    formation : str
        Nominal formation of a team bag: ``pentagon:SIDE`` (5 agents) or ``line:SPACING``, m.
    """

    bag: str
    topics: dict[str, str]
    namespace: str = ''
    nominal_distance: float = 50.0
    steady_start: float = 30.0
    observation_gap: Optional[float] = None
    output_dir: Path = field(default_factory=lambda: Path('.'))
    target_radius: float = 0.1
    formation: str = 'pentagon:5'

    def topic(self, name: str) -> str:
        """Fully qualified name of a contract topic in this bag's namespace."""
        return contract.absolute_topic(name, self.namespace)

    @functools.cached_property
    def tracking_series(self) -> TrackingSeries:
        """Samples at each odometry stamp (see :func:`tracking_series_from_bag`)."""
        return tracking_series_from_bag(self.bag, self.namespace, self.observation_gap)

    @functools.cached_property
    def sample_stamps_s(self) -> np.ndarray:
        """Absolute stamps of the tracking series' samples, s, shape (n,)."""
        # the same samples as tracking_series_from_bag: odometry stamps with a ground truth,
        # every odometry stamp in a bag without ground truth
        odom = {_stamp_ns(m) for _, _, m in read_messages(self.bag, [self.topic(
            contract.ODOM)])}
        if self.topic(contract.GROUND_TRUTH) in self.topics:
            odom &= {_stamp_ns(m) for _, _, m in read_messages(self.bag, [self.topic(
                contract.GROUND_TRUTH)])}
        return ns_to_seconds(np.array(sorted(odom), dtype=float))

    @functools.cached_property
    def observation_stamps_s(self) -> np.ndarray:
        """Stamps of every observation, s, sorted, shape (m,)."""
        return ns_to_seconds(np.array(sorted(_stamp_ns(m) for _, _, m in read_messages(
            self.bag, [self.topic(contract.OBSERVATION)])), dtype=float))

    def count(self, name: str) -> int:
        """Messages recorded on a contract topic."""
        return sum(1 for _ in read_messages(self.bag, [self.topic(name)]))


def _stamp_ns(msg: Any) -> int:
    return stamp_to_ns(msg.header.stamp)


@dataclass(frozen=True)
class Metric:
    """One metric family: the topics it needs, how to compute it and what to draw.

    Attributes
    ----------
    name : str
        Key in the output JSON.
    required_topics : tuple of str
        Contract topic names (relative: resolved in the analysed namespace) that must all be
        in the bag.
    compute : callable
        ``compute(context) -> dict`` of JSON-serialisable values.
    plot : callable, optional
        ``plot(context, values) -> list of str`` paths of the figures written into
        ``context.output_dir``.
    """

    name: str
    required_topics: tuple[str, ...]
    compute: Callable[[AnalysisContext], dict]
    plot: Optional[Callable[[AnalysisContext, dict], list[str]]] = None

    def missing_topics(self, context: AnalysisContext) -> list[str]:
        return [context.topic(t) for t in self.required_topics
                if context.topic(t) not in context.topics]


#: Registered metrics by name, in the order they run.
METRICS: dict[str, Metric] = {}


def register_metric(metric: Metric) -> Metric:
    """Add (or replace) a metric in :data:`METRICS`; returns it."""
    METRICS[metric.name] = metric
    return metric


# ---------------------------------------------------------------------------- tracking

def _tracking(context: AnalysisContext) -> dict:
    summary = tracking_summary(context.tracking_series, context.nominal_distance,
                               context.steady_start)
    if context.topic(contract.CMD_VEL) in context.topics:
        summary['commands_recorded'] = context.count(contract.CMD_VEL)
    return summary


def _bins(values: np.ndarray, bins: int = 40) -> int:
    """``bins``, or 1 for values (nearly) all alike: matplotlib cannot split a zero range."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return 1
    return bins if np.ptp(finite) > 1e-9 * max(1.0, float(np.abs(finite).max())) else 1


def _histograms(series: TrackingSeries, loss: np.ndarray, nominal_distance: float,
                path: str) -> str:
    """Histograms of r (whole run) and, if the target was lost, of both distances then."""
    from sdc_guidance.app import plots  # sets the file-only backend
    import matplotlib.pyplot as plt

    d = series.distance
    lost = loss & np.isfinite(series.distance_to_last_seen)
    panels = 2 if lost.any() else 1
    fig, axes = plt.subplots(1, panels, figsize=(6 * panels, 4.5), squeeze=False)
    ax = axes[0][0]
    ax.hist(d[np.isfinite(d)], bins=_bins(d), color='0.4')
    ax.axvline(nominal_distance, color='g', ls='--', label=f'd = {nominal_distance:g} m')
    ax.set_xlabel('distance to target r [m]')
    ax.set_ylabel('samples')
    ax.set_title(f'r: mean {np.nanmean(d):.2f} m, std {np.nanstd(d):.2f} m')
    ax.legend(loc='best')
    if panels == 2:
        ax = axes[0][1]
        to_seen = series.distance_to_last_seen[lost]
        ax.hist(to_seen, bins=_bins(to_seen), alpha=0.6, label='to last seen')
        if series.reference == REFERENCE_GROUND_TRUTH:   # else d is the distance to last seen
            ax.hist(d[lost], bins=_bins(d[lost]), alpha=0.6, label='to true target')
        ax.axvline(nominal_distance, color='g', ls='--')
        ax.set_xlabel('distance while the target is not seen [m]')
        ax.set_ylabel('samples')
        ax.set_title(f'{int(lost.sum())} samples without observation')
        ax.legend(loc='best')
    fig.tight_layout()
    return plots.save_figure(fig, path)


def _plot_tracking(context: AnalysisContext, values: dict) -> list[str]:
    from sdc_guidance.app.plots import plot_tracking_run

    series = context.tracking_series
    out = context.output_dir
    figures = [plot_tracking_run(series, str(out / 'tracking.png'), context.nominal_distance,
                                 title=f"{os.path.basename(os.path.normpath(context.bag))}, "
                                       f"{values['duration_s']:g} s")]
    loss = _loss_mask(context) if context.topic(contract.OBSERVATION) in context.topics \
        else np.zeros(series.time.shape, dtype=bool)
    figures.append(_histograms(series, loss, context.nominal_distance,
                               str(out / 'histograms.png')))
    return figures


@dataclass(frozen=True)
class TrackingMetric(Metric):
    """Applies to a bag with odometry and either the target's ground truth or observations."""

    def missing_topics(self, context: AnalysisContext) -> list[str]:
        missing = super().missing_topics(context)
        references = [context.topic(t) for t in (contract.GROUND_TRUTH, contract.OBSERVATION)]
        if not any(t in context.topics for t in references):
            missing.append(' or '.join(references))
        return missing


register_metric(TrackingMetric('tracking', (contract.ODOM,), _tracking, _plot_tracking))


# -------------------------------------------------------------------- observation loss

def _observation_gap(context: AnalysisContext) -> float:
    return observation_gap(context.observation_stamps_s, context.observation_gap)


def _loss_mask(context: AnalysisContext) -> np.ndarray:
    return loss_mask(context.sample_stamps_s, context.observation_stamps_s,
                     _observation_gap(context))


def _observation_loss(context: AnalysisContext) -> dict:
    series = context.tracking_series
    lost = _loss_mask(context)
    intervals = loss_intervals(series.time, lost)
    durations = [b - a for a, b in intervals]
    values = {
        'reference': series.reference,
        'observation_gap_s': _observation_gap(context),
        'observations': int(context.observation_stamps_s.size),
        'samples': int(lost.size),
        'samples_without_observation': int(lost.sum()),
        'loss_fraction': float(lost.mean()) if lost.size else 0.0,
        'loss_periods': len(intervals),
        'longest_loss_s': max(durations, default=0.0),
        'loss_intervals_s': [list(i) for i in intervals],
        'distance_to_last_seen_during_loss': distance_statistics(
            series.distance_to_last_seen[lost], series.time[lost]),
    }
    if series.reference == REFERENCE_GROUND_TRUTH:
        values['distance_during_loss'] = distance_statistics(series.distance[lost],
                                                             series.time[lost])
    return values


register_metric(Metric('observation_loss', (contract.ODOM, contract.OBSERVATION),
                       _observation_loss))


# ------------------------------------------------------------------------ goal (ch. 5)

def _goal_track(context: AnalysisContext) -> tuple[np.ndarray, np.ndarray, tuple]:
    """Odometry stamps (s), distances to the (first) goal (m), and the goal (x, y)."""
    goals = [m for _, _, m in read_messages(context.bag, [context.topic(contract.GOAL)])]
    if not goals:
        raise ValueError(f'{context.bag}: no message on {context.topic(contract.GOAL)}')
    goal = (goals[0].point.x, goals[0].point.y)
    stamps, xy = [], []
    for _, _, m in read_messages(context.bag, [context.topic(contract.ODOM)]):
        stamps.append(ns_to_seconds(_stamp_ns(m)))
        xy.append((m.pose.pose.position.x, m.pose.pose.position.y))
    xy = np.array(xy, dtype=float).reshape(-1, 2)
    return np.array(stamps), np.hypot(xy[:, 0] - goal[0], xy[:, 1] - goal[1]), goal


def _goal(context: AnalysisContext) -> dict:
    stamps, distance, goal = _goal_track(context)
    inside = np.flatnonzero(distance <= context.target_radius)
    return {'goal': list(goal), 'target_radius': context.target_radius,
            'reached': bool(inside.size),
            'time_to_goal_s': float(stamps[inside[0]] - stamps[0]) if inside.size else None,
            'initial_distance': float(distance[0]) if distance.size else None,
            'closest_approach': float(distance.min()) if distance.size else None,
            'samples': int(distance.size)}


register_metric(Metric('goal', (contract.ODOM, contract.GOAL), _goal))


# ------------------------------------------------------------------- formation (ch. 6)

def agent_names(context: AnalysisContext) -> list[str]:
    """Namespaces ``agentN`` with an odometry topic, in N order."""
    names = [t.strip('/').split('/')[0] for t in context.topics
             if re.fullmatch(r'/agent\d+/odom', t)]
    return sorted(names, key=lambda n: int(n[5:]))


@dataclass(frozen=True)
class FormationMetric(Metric):
    """Applies to a bag with the odometry of two or more agents (``/agentN/odom``)."""

    def missing_topics(self, context: AnalysisContext) -> list[str]:
        return [] if len(agent_names(context)) >= 2 else ['/agent0/odom', '/agent1/odom']


def _formation(context: AnalysisContext) -> dict:
    from sdc_guidance.analysis.formation import formation_summary_from_bag
    from sdc_guidance.models.team import line_distances, pentagon_distances

    names = agent_names(context)
    shape, _, size = context.formation.partition(':')
    side = float(size or 5.0)
    if shape == 'pentagon' and len(names) == 5:
        distances = pentagon_distances(side)
    elif shape == 'line':
        distances = line_distances(len(names), side)
    else:
        raise ValueError(f'formation {context.formation!r} does not fit {len(names)} agents: '
                         'use pentagon:SIDE (5 agents) or line:SPACING')
    summary = formation_summary_from_bag(context.bag, names, distances)
    summary.update(agents=names, formation=context.formation)
    return summary


register_metric(FormationMetric('formation', (), _formation))


# ------------------------------------------------------------- self-triggering (ch. 7)

def _self_trigger(context: AnalysisContext) -> dict:
    stamps = ns_to_seconds(np.array(sorted(_stamp_ns(m) for _, _, m in read_messages(
        context.bag, [context.topic(contract.STATE)])), dtype=float))
    intervals = np.diff(stamps)
    duration = float(stamps[-1] - stamps[0]) if stamps.size else 0.0
    return {'samples': int(stamps.size), 'duration_s': duration,
            'updates_per_second': float(intervals.size / duration) if duration > 0 else 0.0,
            'interval_mean_s': float(intervals.mean()) if intervals.size else None,
            'interval_min_s': float(intervals.min()) if intervals.size else None,
            'interval_max_s': float(intervals.max()) if intervals.size else None,
            'controls': context.count(contract.CONTROL)}


register_metric(Metric('self_trigger', (contract.STATE, contract.CONTROL), _self_trigger))


# ------------------------------------------------------------------------------ runner

def analyze_bag(bag: str | os.PathLike[str], output_dir: Optional[str | os.PathLike[str]] = None,
                namespace: str = '', nominal_distance: float = 50.0, steady_start: float = 30.0,
                observation_gap: Optional[float] = None, plots: bool = True,
                metrics: Optional[Sequence[str]] = None, target_radius: float = 0.1,
                formation: str = 'pentagon:5', skipped: Optional[dict] = None) -> dict:
    """Compute every applicable registered metric of a bag and write JSON and figures.

    Parameters
    ----------
    bag : str or os.PathLike
        Bag directory or ``.mcap`` file following the topic contract.
    output_dir : str or os.PathLike, optional
        Directory for ``metrics.json`` and the PNG figures; default ``analysis`` beside the bag.
    namespace : str
        Namespace of the contract topics.
    nominal_distance : float
        Standoff distance d, m.
    steady_start : float
        Start of the steady phase, s.
    observation_gap : float, optional
        See :class:`AnalysisContext`.
    plots : bool
        Draw the figures.
    metrics : sequence of str, optional
        Only these registered metrics; all by default.
    target_radius : float
        Radius of a goal's target disc, m (the ``goal`` metric).
    formation : str
        Nominal formation of a team (the ``formation`` metric), see :class:`AnalysisContext`.
    skipped : dict, optional
        What of a corrupt bag was skipped
        (:meth:`sdc_guidance.bag.integrity.BagIntegrity.skipped`), recorded in the result.

    Returns
    -------
    dict
        ``bag``, ``topics``, ``metrics`` (by name), ``not_applicable`` (metric -> missing
        topics), ``figures`` and, given ``skipped``, ``skipped``; the same is written to
        ``<output_dir>/metrics.json``.

    Raises
    ------
    sdc_guidance.bag.checks.BagInputError
        If there is no bag at ``bag``, it is empty or not MCAP, or no metric applies to it.
    ValueError
        If a metric name is unknown.
    """
    bag = os.fspath(check_bag(bag))
    out = Path(output_dir) if output_dir is not None else \
        Path(os.path.normpath(bag)).parent / 'analysis'
    names = list(metrics) if metrics is not None else list(METRICS)
    unknown = [n for n in names if n not in METRICS]
    if unknown:
        raise ValueError(f'unknown metric(s) {unknown}; registered: {list(METRICS)}')
    context = AnalysisContext(bag, topic_types(bag), namespace, float(nominal_distance),
                              float(steady_start), observation_gap, out, float(target_radius),
                              formation)
    result: dict[str, Any] = {'bag': bag, 'topics': context.topics, 'metrics': {},
                              'not_applicable': {}, 'figures': []}
    if skipped is not None:
        result['skipped'] = skipped
    applicable = []
    for name in names:
        missing = METRICS[name].missing_topics(context)
        if missing:
            result['not_applicable'][name] = f'bag lacks {", ".join(missing)}'
        else:
            applicable.append(name)
    if not applicable:
        shown = ', '.join(sorted(context.topics)[:8]) + (', ...' if len(context.topics) > 8
                                                         else '')
        where = f" in namespace '{namespace}'" if namespace.strip('/') else ''
        raise BagInputError(f'{bag}: no metric applies: it has none of the topics of a '
                            f'tracking, wind, formation or self-triggered run{where} '
                            f'(it has {shown})')
    out.mkdir(parents=True, exist_ok=True)
    for name in applicable:
        metric = METRICS[name]
        values = metric.compute(context)
        result['metrics'][name] = values
        if plots and metric.plot is not None:
            result['figures'] += metric.plot(context, values)
    strict_json.dump(result, out / 'metrics.json')
    return result
