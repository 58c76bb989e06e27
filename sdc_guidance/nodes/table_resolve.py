"""Live re-solve of a node's policy table: every parameter that identifies the table applies.

A commanding node runs a *base* table (``policy_table``) and parameters that identify a
table (the tracker's speed, standoff distance, turn-rate bound, target noise and loss model;
wind_guidance's vehicle and wind statistics).  A request that changes them is checked at
once (a problem no table can be solved for is refused, naming the parameter) and then

* if the table in force already answers it: nothing to do (a pending solve is cancelled);
* if the base table answers it (a ``policy_table`` swap to a table solved for the values):
  that table is in force at once, as before;
* otherwise the table is made in the background (:class:`~sdc_guidance.policy.background.
  BackgroundTable`): read from the table store if a setting was made before, else solved in
  a child process.  The node keeps commanding with the table in force; a timer on the
  steady clock polls the job; the new table is validated on the executor thread and swapped
  in at the documented point below.  A second request supersedes the first (its child is
  killed).  A failed solve, or a table the node refuses, keeps the table in force, logs why
  and puts the parameters back (``set_parameters``, so a parameter event shows the values in
  force).

Swap point.  The new table commands from the first odometry message the node accepts whose
stamp is at or after the node-clock time at which the table was ready (validated): in a
lockstep simulation, where the node clock is /clock, the next state the simulator sends.
The stamp of that odometry is reported (``table_since_ns``) and logged, so the off-line twin
(:func:`sdc_guidance.sim.tracking_twin.tracking_twin_run`, its ``swaps`` in ns) reproduces the run
command for command; when the solve ends depends on the machine, what follows from it does
not.

/diagnostics (:meth:`LiveTable.report`): the table in force (``policy_table``, what it was
solved for ``table_parameters``, since which stamp, how many swaps), and while a table is
being made ``table_state`` = ``solving`` / ``loading`` / ``ready``, since which node-clock
time (``solving_since``) and wall seconds, for which parameters (``solving_for``), the
solver's process id; the last failure stays in ``table_failure``.

Lifecycle: cleanup, shutdown and the node's destruction cancel a job and end its child
(:meth:`LiveTable.close`); a new run (the clock went back) swaps a ready table at the next
odometry.  ROS glue only: the problems are :mod:`sdc_guidance.policy.table_problem`, the
store :mod:`sdc_guidance.policy.store`, the target-noise estimate
:mod:`sdc_guidance.analysis.target_noise` and its rule
:mod:`sdc_guidance.policy.noise_adaptation`.
"""
from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter

from sdc_guidance.errors import ParameterError, PolicyTableError
from sdc_guidance.policy.background import BackgroundTable, SolveFailed
from sdc_guidance.policy.store import TableStore
from sdc_guidance.stamps import ns_to_seconds, seconds_to_ns

__all__ = ['LiveTable', 'Plan', 'POLL_PERIOD_S']

#: Period of the steady-clock timer that polls a job, s.
POLL_PERIOD_S = 0.05
#: Swaps kept in ``table_history``.
HISTORY = 8


@dataclass
class Plan:
    """What a request needs.

    Attributes
    ----------
    action : {'keep', 'now', 'background'}
        The table in force answers it; ``table`` answers it now; a job must make one.
    values : dict
        The identifying parameters (and ``policy_table``) asked for.
    table, path
        For 'now': the table and its path.
    problem
        For 'background': the problem's parameter object.
    """

    action: str
    values: dict
    table: Any = None
    path: str = ''
    problem: Any = None


@dataclass(frozen=True)
class Base:
    """A node's base table (its ``policy_table``), as far as a plan needs it.

    Attributes
    ----------
    setting : str
        The ``policy_table`` value.
    problem : str
        The table's problem name.
    parameters : dict
        Its physical parameters.
    values : dict
        The identifying parameters it was solved for.
    table, path
        The table and its path if it is at hand (a built-in table not yet solved is not).
    """

    setting: str
    problem: str
    parameters: dict
    values: dict
    table: Any = None
    path: str = ''


@dataclass
class _Job:
    """A table being made: the background job and what it was asked for."""

    background: BackgroundTable
    values: dict
    since: float                 # node clock at the request, s
    staged: Any = None           # the accepted table's node-side object, once ready
    ready_at: float = math.nan   # node clock at which it was accepted, s
    path: str = ''


@dataclass
class _InForce:
    """The table commanding and the parameter values it answers."""

    values: dict
    path: str
    since_ns: Optional[int] = None       # stamp of the first odometry it answered
    history: deque = field(default_factory=lambda: deque(maxlen=HISTORY))


class LiveTable:
    """A node's table, re-solved in the background when the parameters identifying it change.

    Parameters
    ----------
    node : ManagedNode
        The node (its ``params``, clock, logger, ``set_parameters``).
    names : tuple of str
        The parameters that identify its table, ``policy_table`` among them.
    accept : callable (table, path, values) -> object
        Builds what the node installs (its law) from a finished table, on the executor
        thread; raises ``ParameterError`` or ``PolicyTableError`` to refuse it.
    install : callable (object, values) -> None
        Puts it in force (called from :meth:`take`).
    path : str
        The path of the table configure put in force.
    describe : callable (values) -> str
        Text of the values a table was solved for (diagnostics, logs).
    problem_for : callable (base, values) -> parameter object
        The problem of ``values`` from ``base``; raises ParameterError naming what no table
        can be solved for.
    store : TableStore, optional
    relevant : callable (params) -> tuple of str, optional
        The names among ``names`` that identify the table ``params`` ask for (wind_guidance:
        a W1 table has no wind speed); default all of them.
    """

    def __init__(self, node, names: tuple, accept: Callable, install: Callable, path: str,
                 describe: Callable[[dict], str], problem_for: Callable,
                 store: Optional[TableStore] = None,
                 relevant: Optional[Callable[[dict], tuple]] = None) -> None:
        self.node, self.names = node, tuple(names)
        self.accept, self.install, self.describe = accept, install, describe
        self.problem_for = problem_for
        self.store = store or TableStore()
        self.relevant = relevant or (lambda params: self.names)
        self.in_force = _InForce(self.requested(node.params), path)
        self.job: Optional[_Job] = None
        self.failure = ''
        self.swaps = 0
        self.timer = node.create_timer(POLL_PERIOD_S, self.poll,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.timer.cancel()

    # ---- requests (from the node's validate_parameters / on_parameters_changed) -------------
    def requested(self, params: dict) -> dict:
        """The identifying values of ``params``."""
        return {k: params[k] for k in self.relevant(params)}

    def answers(self, values: dict) -> bool:
        """Whether the table in force answers ``values``."""
        return _same(self.in_force.values, values)

    def plan(self, new: dict, changed: dict, base: Base) -> Optional[Plan]:
        """What the validated values ``new`` (``changed`` by the request) need, or None if
        the request changes nothing that identifies the table.

        Raises
        ------
        ParameterError
            Naming the parameter no table can be solved for.
        """
        if not changed.keys() & set(self.names):
            return None
        values = self.requested(new)
        if self.answers(values):
            return Plan('keep', values)
        if base.table is not None and _same(base.values, {k: values[k] for k in base.values}):
            return Plan('now', values, base.table, base.path)
        return Plan('background', values, problem=self.problem_for(base, values))

    def apply(self, plan: Optional[Plan]) -> None:
        """Carry out a validated plan (the node put a 'now' table in force itself)."""
        if plan is None:
            return
        if plan.action == 'background' and self.job is not None and \
                _same(self.job.values, plan.values):
            return                              # the same request again: keep its job
        self.cancel()
        if plan.action == 'now':
            self._record(plan.values, plan.path, None)
        elif plan.action == 'background':
            self.start(plan.problem, plan.values)

    def start(self, problem, values: dict) -> None:
        """Make the table of ``problem`` for ``values`` in the background."""
        self.job = _Job(BackgroundTable(problem, self.store), dict(values), self.now())
        self.timer.reset()
        self.node.get_logger().info(
            f'table for {self.changes(values)}: '
            + ('solving in the background (pid '
               f'{self.job.background.pid})' if self.job.background.pid else
               'found in the table store, loading') + '; the table in force commands meanwhile')

    def cancel(self) -> None:
        """Drop a pending job (superseded) and end its child."""
        if self.job is not None:
            self.job.background.cancel()
            self.job = None
        self.timer.cancel()

    def close(self) -> None:
        """Cleanup, shutdown, destruction: end the job and its child.  The timer is not
        touched: cleanup has destroyed it already (it goes with configure's entities)."""
        if self.job is not None:
            self.job.background.cancel()
            self.job = None

    # ---- the job ---------------------------------------------------------------------------
    def poll(self) -> None:
        """Timer: take a finished job's table (validated now) or its failure."""
        job = self.job
        if job is None or job.staged is not None:
            self.timer.cancel()
            return
        try:
            done = job.background.poll()
        except SolveFailed as exc:
            self.fail(job, f'the table was not made: {exc}')
            return
        if done is None:
            return
        try:
            job.staged = self.accept(done.table, done.path, job.values)
        except (ParameterError, PolicyTableError, ValueError) as exc:
            self.fail(job, f'the new table was refused: {exc}')
            return
        job.ready_at, job.path = self.now(), done.path
        self.timer.cancel()
        self.node.get_logger().info(
            f"table for {self.changes(job.values)} {'solved' if done.solved else 'loaded'} "
            f'in {done.elapsed_s:.2f} s ({done.path}); in force from the first odometry '
            f'stamped at or after {job.ready_at:.3f} s')

    def fail(self, job: _Job, reason: str) -> None:
        """Keep the table in force, say why and put the parameters back."""
        self.job = None
        self.timer.cancel()
        self.failure = reason
        back = {k: v for k, v in self.in_force.values.items()
                if k in self.names and not _same({k: self.node.params[k]}, {k: v})}
        self.node.get_logger().error(
            f'{reason}; keeping {self.in_force.path} ({self.describe(self.in_force.values)})'
            + (', parameters back to ' + ', '.join(f'{k}={v!r}' for k, v in back.items())
               if back else ''))
        if back:
            self.node.set_parameters([Parameter(k, value=v) for k, v in back.items()])

    def take(self, stamp: float, stamp_ns: Optional[int] = None) -> None:
        """At an accepted odometry message stamped ``stamp`` (s; ``stamp_ns`` the same
        exactly, ns, which is reported): the swap point."""
        job = self.job
        if job is None or job.staged is None or stamp < job.ready_at:
            return
        self.job = None
        self._record(job.values, job.path,
                     seconds_to_ns(stamp) if stamp_ns is None else int(stamp_ns))
        self.install(job.staged, job.values)
        self.node.get_logger().info(
            f'table {job.path} ({self.describe(job.values)}) in force from the odometry '
            f'stamped {stamp:.6f} s')

    def new_run(self) -> None:
        """The clock went back: a ready table swaps at the next odometry of the new run."""
        if self.job is not None and self.job.staged is not None:
            self.job.ready_at = -math.inf

    def _record(self, values: dict, path: str, stamp_ns: Optional[int]) -> None:
        history = self.in_force.history
        self.in_force = _InForce(dict(values), path, stamp_ns, history)
        if stamp_ns is not None:
            self.swaps += 1
            history.append(f'{stamp_ns} {path}')
        self.failure = ''

    # ---- reporting ---------------------------------------------------------------------------
    def now(self) -> float:
        return ns_to_seconds(self.node.get_clock().now().nanoseconds)

    def changes(self, values: dict) -> str:
        """``values`` where they differ from the table in force (all if none differs)."""
        diff = {k: v for k, v in values.items() if k not in self.in_force.values
                or not _same({k: v}, {k: self.in_force.values[k]})}
        return ', '.join(f'{k}={v!r}' for k, v in (diff or values).items())

    @property
    def state(self) -> str:
        job = self.job
        if job is None:
            return 'in force'
        if job.staged is not None:
            return 'ready'
        return 'solving' if job.background.solving else 'loading'

    def report(self) -> dict:
        """Diagnostics values (see the module docstring)."""
        job, force = self.job, self.in_force
        values = {'table_state': self.state,
                  'table_parameters': self.describe(force.values),
                  'table_since_ns': '' if force.since_ns is None else force.since_ns,
                  'table_swaps': self.swaps,
                  'table_history': '; '.join(force.history),
                  'table_failure': self.failure}
        if job is not None:
            values.update({'solving_for': self.changes(job.values),
                           'solving_since': job.since,
                           'solving_wall_s': time.monotonic() - job.background.started,
                           'solver_pid': job.background.pid or ''})
        return values


def _same(a: dict, b: dict) -> bool:
    """Whether two sets of parameter values agree (numbers to a relative 1e-9)."""
    if a.keys() != b.keys():
        return False
    for k, x in a.items():
        y = b[k]
        if isinstance(x, (int, float)) and isinstance(y, (int, float)) and \
                not isinstance(x, bool) and not isinstance(y, bool):
            if not math.isclose(float(x), float(y), rel_tol=1e-9, abs_tol=0.0):
                return False
        elif x != y:
            return False
    return True



def table_for(base: Base, values: dict, problem_for: Callable, store: TableStore,
              log: Callable[[str], None]) -> tuple:
    """The table of ``values`` (and its path) now, for configure: the base table if it
    answers them, else the store's, solved here if need be (start-up may wait for it).

    Raises
    ------
    ParameterError
        Naming what no table can be solved for.
    """
    own = _same(base.values, {k: values[k] for k in base.values})
    if base.table is not None and own:
        return base.table, base.path
    from sdc_guidance.policy.defaults import BUILTIN_PREFIX, load_builtin_table
    if own and base.setting.startswith(BUILTIN_PREFIX):     # a built-in table's first use
        return load_builtin_table(base.setting[len(BUILTIN_PREFIX):], log)
    problem = problem_for(base, values)
    found = store.find(problem)
    if found is None:
        log(f'no table of the base {base.path or base.setting or "shipped table"} answers '
            f'{", ".join(f"{k}={v!r}" for k, v in values.items() if k != "policy_table")}: '
            'solving it now')
    return store.get(problem)


# ---- the tracker's table -------------------------------------------------------------------
def tracker_base(setting: str, store: TableStore) -> Base:
    """The tracker's base table named by ``policy_table`` = ``setting``: '' the shipped
    table, ``builtin:<name>`` a built-in one (in hand once the store has it), else a file.

    Raises
    ------
    ParameterError
        Naming ``policy_table`` for a missing, malformed or non-tracking table.
    """
    from sdc_guidance.models.observation_loss import PROBLEM_NAME as LOSS
    from sdc_guidance.policy.defaults import (BUILTIN_PREFIX, builtin_parameters,
                                              load_default_tracking_table)
    from sdc_guidance.policy.table import PolicyTable
    from sdc_guidance.policy.table_problem import identified_values
    try:
        if setting.startswith(BUILTIN_PREFIX):
            params = builtin_parameters(setting[len(BUILTIN_PREFIX):])
            parameters = params.to_dict()
            found = store.find(params)
            table = PolicyTable.load(found) if found else None
            return Base(setting, LOSS, parameters, identified_values(LOSS, parameters),
                        table, found or '')
        table, path = load_default_tracking_table() if not setting else \
            (PolicyTable.load(setting), setting)
        if table.problem not in ('tracking', LOSS):
            raise PolicyTableError(f"policy table is for problem '{table.problem}', not one "
                                   f'of tracking, {LOSS}')
        return Base(setting, table.problem, dict(table.parameters),
                    identified_values(table.problem, table.parameters), table, path)
    except PolicyTableError as exc:
        raise ParameterError(f"parameter 'policy_table': {exc}") from exc


def tracker_problem(base: Base, values: dict):
    """The tracking problem of ``values`` from ``base`` (:func:`~sdc_guidance.policy.
    table_problem.tracking_problem_for`)."""
    from sdc_guidance.policy.table_problem import tracking_problem_for
    return tracking_problem_for(base.problem, base.parameters, values)


def check_tracker_request(new: dict, changed: dict) -> None:
    """Refuse what no re-solve can apply: a recovery rate without loss (continuous
    observation has none), a self-triggered loop with an observation-loss table."""
    if 'recovery_rate' in changed and new['loss_rate'] <= 0 and 'loss_rate' not in changed:
        raise ParameterError("parameter 'recovery_rate': a continuous-observation table "
                             '(loss_rate 0) has no recovery; set loss_rate > 0 with it')
    if new['update_rule'] == 'self_triggered' and new['loss_rate'] > 0:
        name = 'loss_rate' if 'update_rule' not in changed else 'update_rule'
        raise ParameterError(f"parameter '{name}': self_triggered needs a "
                             'continuous-observation (r, phi) table, i.e. loss_rate 0')


def describe_tracking(values: dict) -> str:
    """'speed=10, nominal_distance=50, ...' of the identifying values of a tracking table."""
    names = ['speed', 'nominal_distance', 'max_turn_rate', 'target_noise', 'loss_rate']
    if values.get('loss_rate', 0) > 0:
        names.append('recovery_rate')
    return ', '.join(f'{k}={values[k]:g}' for k in names if k in values)


# ---- wind_guidance's table --------------------------------------------------------------
#: wind_guidance's parameters that identify its table (per model: :func:`wind_relevant`).
WIND_PARAMETERS = ('policy_table', 'wind_model', 'speed', 'min_turn_radius', 'target_radius',
                   'wind_intensity', 'wind_speed', 'direction_intensity')
#: ``wind_model`` -> table problem.
WIND_TABLE_MODEL = {'w1': 'wind_w1', 'w2': 'wind_w2'}


def wind_relevant(params: dict) -> tuple:
    """The names of :data:`WIND_PARAMETERS` that identify the table of ``params``'s
    ``wind_model`` (a W1 table has no wind speed, a W2 one no wind intensity)."""
    from sdc_guidance.policy.table_problem import WIND_IDENTIFIED
    return ('policy_table', 'wind_model',
            *WIND_IDENTIFIED[WIND_TABLE_MODEL[params['wind_model']]])


def wind_base(path: str, table=None) -> Base:
    """wind_guidance's base table at ``path`` (``table``: already loaded from it).

    Raises
    ------
    ParameterError
        Naming ``policy_table`` for a missing, malformed or non-wind table.
    """
    from sdc_guidance.policy.table import PolicyTable
    from sdc_guidance.policy.table_problem import WIND_IDENTIFIED, identified_values
    try:
        table = table if table is not None else PolicyTable.load(path)
    except PolicyTableError as exc:
        raise ParameterError(f"parameter 'policy_table': {exc}") from exc
    if table.problem not in WIND_IDENTIFIED:
        raise ParameterError(f"parameter 'policy_table': table is for problem "
                             f"'{table.problem}', not a wind table")
    return Base(path, table.problem, dict(table.parameters),
                identified_values(table.problem, table.parameters), table, path)


def wind_problem(base: Base, values: dict):
    """The wind problem of ``values`` from ``base`` (:func:`~sdc_guidance.policy.
    table_problem.wind_problem_for`); a wind model other than the base table's is refused."""
    from sdc_guidance.policy.table_problem import wind_problem_for
    model = WIND_TABLE_MODEL[values['wind_model']]
    if model != base.problem:
        raise ParameterError(f"parameter 'wind_model': {values['wind_model']!r} needs a "
                             f"'{model}' table, policy_table is a '{base.problem}' one")
    return wind_problem_for(model, base.parameters, values)


def describe_wind(values: dict) -> str:
    """'wind_model=w1, speed=1, ...' of the identifying values of a wind table."""
    return ', '.join(f'{k}={v:g}' if isinstance(v, float) else f'{k}={v}'
                     for k, v in values.items() if k != 'policy_table')


# ---- the target's intensity, measured ------------------------------------------------------
class NoiseWatch:
    """The tracker's estimate of its target's intensity from the sightings it accepts and,
    with ``adapt_to_target``, its re-solve for it
    (:class:`~sdc_guidance.policy.noise_adaptation.TargetWatch`: window ``noise_window``,
    band ``adapt_band``, a check once per second of sighting stamps while no table is being
    made): when the estimate's interval has left the band of the table in force it sets
    ``target_noise`` on the node (a parameter event shows it) -- which re-solves like any
    other setting.  Deterministic in the sightings' stamps and positions, so a lockstep run
    re-solves at the same sighting every time, and the off-line twin
    (:mod:`sdc_guidance.sim.adaptive_twin`) runs the same watch.
    """

    def __init__(self, node, live: LiveTable) -> None:
        from sdc_guidance.policy.noise_adaptation import TargetWatch
        self.node, self.live = node, live
        self.watch = TargetWatch(node.params['noise_window'], node.params['adapt_band'])
        self.estimator = self.watch.estimator
        self.adaptations = 0

    def follow(self, params: dict) -> None:
        """Live ``noise_window`` and ``adapt_band``."""
        self.estimator.window = float(params['noise_window'])
        self.watch.band = float(params['adapt_band'])

    def new_run(self) -> None:
        self.watch.reset()

    def observe(self, stamp: float, x: float, y: float) -> None:
        """An accepted sighting at (x, y) m stamped ``stamp`` s."""
        solved = float(self.live.in_force.values['target_noise'])
        target = self.watch.observe(stamp, x, y, solved, self.live.job is not None,
                                    self.node.params['adapt_to_target'])
        if not math.isfinite(target):
            return
        estimate = self.estimator.estimate()
        low, high = self.watch.rule().bounds(solved)
        self.node.get_logger().info(
            f'target noise estimate {estimate.sigma[0]:.3g} m/sqrt(s) (95 % '
            f'[{estimate.low[0]:.3g}, {estimate.high[0]:.3g}], {estimate.count[0]} triples) '
            f'left the band [{low:.3g}, {high:.3g}] of the table solved for {solved:g}: '
            f'target_noise -> {target:g}')
        result = self.node.set_parameters([Parameter('target_noise', value=target)])[0]
        if result.successful:
            self.adaptations += 1
        else:
            self.node.get_logger().warn(f'target_noise {target:g} refused: {result.reason}')

    def report(self) -> dict:
        """Diagnostics: the estimate, its interval and the band of the table in force."""
        e = self.estimator.estimate()
        low, high = self.watch.rule().bounds(float(self.live.in_force.values['target_noise']))
        return {'target_noise_estimate': float(e.sigma[0]),
                'target_noise_low': float(e.low[0]), 'target_noise_high': float(e.high[0]),
                'target_noise_triples': int(e.count[0]),
                'target_noise_band': f'[{low:.4g}, {high:.4g}]',
                'target_noise_adaptations': self.adaptations}


class WindWatch:
    """wind_guidance's measurement of the W2 wind's statistics from its ``wind`` input
    (:class:`~sdc_guidance.analysis.wind_statistics.WindStatisticsEstimator`, window
    ``wind_window``) and, with ``adapt_to_wind`` and a W2 table in force, its re-solve for
    them: once per :data:`~sdc_guidance.policy.noise_adaptation.ADAPT_CHECK_S` s of sample
    stamps while no table is being made, each of ``wind_speed`` and ``direction_intensity``
    whose estimate's interval has left the band ``adapt_band`` around the table's value is
    set to the estimate (two significant digits) in one request, which re-solves like any
    other setting.  W1 has nothing to measure here (its wind is a Brownian displacement, no
    velocity; :mod:`sdc_guidance.analysis.wind_statistics`).
    """

    #: parameter -> the estimate's field
    MEASURED = {'wind_speed': 'speed', 'direction_intensity': 'direction_intensity'}

    def __init__(self, node, live: LiveTable) -> None:
        from sdc_guidance.analysis.wind_statistics import WindStatisticsEstimator
        self.node, self.live = node, live
        self.estimator = WindStatisticsEstimator(window=node.params['wind_window'])
        self.next_check = -math.inf
        self.adaptations = 0

    def follow(self, params: dict) -> None:
        self.estimator.window = float(params['wind_window'])

    def new_run(self) -> None:
        self.estimator.reset()
        self.next_check = -math.inf

    def rule(self):
        from sdc_guidance.policy.noise_adaptation import NoiseAdaptation
        return NoiseAdaptation(band=self.node.params['adapt_band'], floor=0.01)

    def observe(self, stamp: float, wx: float, wy: float) -> None:
        """An accepted wind sample (m/s) stamped ``stamp`` s."""
        self.estimator.observe(stamp, wx, wy)
        p, force = self.node.params, self.live.in_force.values
        if not p['adapt_to_wind'] or stamp < self.next_check:
            return
        from sdc_guidance.policy.noise_adaptation import ADAPT_CHECK_S
        self.next_check = stamp + ADAPT_CHECK_S
        if self.live.job is not None or p['law'] != 'table' or \
                force.get('wind_model') != 'w2':
            return
        estimate, rule = self.estimator.estimate(), self.rule()
        new = {}
        for name, part in self.MEASURED.items():
            value = float(rule.decide(float(force[name]), getattr(estimate, part))[0])
            if math.isfinite(value):
                new[name] = value
        if not new:
            return
        self.node.get_logger().info(
            'wind estimate ' + ', '.join(f'{k} {getattr(estimate, v).sigma[0]:.3g} (95 % '
                                         f'[{getattr(estimate, v).low[0]:.3g}, '
                                         f'{getattr(estimate, v).high[0]:.3g}])'
                                         for k, v in self.MEASURED.items())
            + ' left the band of the table in force: ' + ', '.join(f'{k} -> {v:g}'
                                                                   for k, v in new.items()))
        result = self.node.set_parameters_atomically(
            [Parameter(k, value=v) for k, v in new.items()])
        if result.successful:
            self.adaptations += 1
        else:
            self.node.get_logger().warn(f'wind statistics refused: {result.reason}')

    def report(self) -> dict:
        """Diagnostics: both estimates and their intervals."""
        e = self.estimator.estimate()
        values = {'wind_adaptations': self.adaptations}
        for name, part in self.MEASURED.items():
            x = getattr(e, part)
            values.update({f'{name}_estimate': float(x.sigma[0]),
                           f'{name}_low': float(x.low[0]), f'{name}_high': float(x.high[0])})
        values['wind_samples'] = int(e.speed.count[0])
        return values
