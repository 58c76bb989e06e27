"""The scenario kinds a campaign can sweep: parameters, laws, tables, simulation, metrics.

Each scenario maps one Monte Carlo chunk (``n_runs`` runs of one law at one grid point, one
random stream) onto the package's existing vectorised simulators and reduces it, per run, with
the metric functions the demos and tests use:

=================  ========================================  ==================================
scenario           simulator                                 per-run metrics from
=================  ========================================  ==================================
tracking           :func:`~sdc_guidance.sim.tracking_run     :func:`~sdc_guidance.analysis.
                   .simulate_tracking`                       tracking.distance_statistics`
adaptive-tracking  :func:`~sdc_guidance.sim.adaptive_twin    :class:`~sdc_guidance.sim.
                   .adaptive_twin_run` (the node's twin,     adaptive_twin.AdaptiveRun`
                   one run at a time)
observation-loss   same, with ``ExponentialObservation``     :func:`~sdc_guidance.analysis.
                                                             observation_loss.loss_period_distance`
wind-w1, wind-w2   :func:`~sdc_guidance.sim.wind_run         :class:`~sdc_guidance.sim.wind_run
                   .simulate_wind`                           .WindRuns`
formation          :func:`~sdc_guidance.sim.team_run         :class:`~sdc_guidance.sim.team_run
                   .simulate_team`                           .TeamRun` (reach time, error)
self-trigger       :func:`~sdc_guidance.trigger.simulation   :class:`~sdc_guidance.trigger.
                   .simulate_self_triggered`                 simulation.SimResult`
=================  ========================================  ==================================

A chunk returns only per-run numbers (a few floats per run), never trajectories, so results
are small to ship back from a worker and to store.
"""
from __future__ import annotations

import functools
from dataclasses import MISSING, dataclass, fields
from typing import Callable, Mapping, Optional

import numpy as np

#: A table a law needs: (solver kind, parameters) -- see :mod:`sdc_guidance.app.campaign.tasks`.
TableSpec = tuple


@dataclass(frozen=True)
class Metric:
    """One reported metric.  ``kind`` is 'mean' (mean of the finite per-run values, standard
    error std/sqrt(n)), 'proportion' (fraction of runs, binomial standard error) or 'spread'
    (standard deviation over runs of the finite per-run values).  ``source`` names the
    per-run values it is computed from (default: ``name``)."""

    name: str
    kind: str
    unit: str
    label: str
    source: str = ''

    @property
    def values(self) -> str:
        return self.source or self.name


@dataclass(frozen=True)
class Scenario:
    """A scenario kind.

    Attributes
    ----------
    parameters : mapping name -> default
        Every parameter a config may fix or sweep (problem and law parameters); the type of
        the default is the type a config value must have.
    laws : tuple of str
        The laws that can be compared.
    metrics : tuple of Metric
    duration : float
        Default simulated time per run, s.
    table : callable (law, point) -> TableSpec or None
        The policy table the law needs at a grid point.
    simulate : callable (law, point, n_runs, duration, seed, table_path) -> dict
        Per-run arrays (name -> ndarray (n_runs,)) of one chunk; ``seed`` is a
        numpy.random.SeedSequence.
    per_run : callable (raw, point, duration) -> dict
        Per-run values of each metric (NaN where a run has none, e.g. a miss's hitting time).
    check : callable (point) -> None, optional
        Raises ValueError or TypeError for a point the simulation would refuse (checked
        before anything runs).
    """

    name: str
    parameters: Mapping[str, object]
    laws: tuple
    metrics: tuple
    duration: float
    table: Callable[[str, dict], Optional[TableSpec]]
    simulate: Callable
    per_run: Callable
    check: Optional[Callable] = None


# ---- law loading (cached per worker process: one table read per process, not per chunk) ----
@functools.lru_cache(maxsize=16)
def _policy_table(path: str):
    from sdc_guidance.policy.table import PolicyTable
    return PolicyTable.load(path)


def _fields(cls) -> dict:
    return {f.name: f.default for f in fields(cls) if f.default is not MISSING}


def _pick(point: Mapping, names) -> dict:
    return {k: point[k] for k in names}


# ---- tracking ------------------------------------------------------------------------------------
def _tracking_table_fields() -> dict:
    from sdc_guidance.models.tracking import TrackingParameters
    return {f.name: f.default for f in fields(TrackingParameters)}


def _tracking_per_run_distance(runs, steady_start: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-run steady-phase mean and std of the true distance, by the demo's statistics."""
    from sdc_guidance.analysis.tracking import distance_statistics
    stats = [distance_statistics(runs.distance[:, i], runs.time, steady_start)
             for i in range(runs.distance.shape[1])]
    return (np.array([s.get('mean_distance', np.nan) for s in stats]),
            np.array([s.get('std_distance', np.nan) for s in stats]))


def _target(point: Mapping):
    from sdc_guidance.sim.targets import BrownianTarget, SinusoidalTarget, StationaryTarget
    kind = point['target']
    if kind == 'brownian':
        return BrownianTarget(noise=point['target_noise'])
    if kind == 'sinusoidal':
        return SinusoidalTarget(speed=point['target_speed'])
    if kind == 'stationary':
        return StationaryTarget()
    raise ValueError(f"parameter 'target' must be brownian, sinusoidal or stationary, "
                     f'got {kind!r}')


def _tracking_table(law: str, point: Mapping) -> Optional[TableSpec]:
    if law == 'table':
        return ('tracking', _pick(point, _tracking_table_fields()))
    return ('shipped-tracking', {})


def _simulate_table_tracking(point, n_runs, duration, seed, table_path, observation=None):
    """The tracking Monte Carlo of the point under the table at ``table_path``."""
    from sdc_guidance.policy.tracking_law import TrackingLaw
    from sdc_guidance.sim.tracking_run import simulate_tracking, table_controller
    tracking_law = TrackingLaw(_policy_table(table_path), interpolation=point['interpolation'])
    return simulate_tracking(table_controller(tracking_law), _target(point), n_runs, duration,
                             point['speed'], tracking_law.max_turn_rate,
                             control_period=point['control_period'],
                             initial_distance=point['initial_distance'],
                             observation=observation, seed=seed)


def _tracking_simulate(law, point, n_runs, duration, seed, table_path):
    runs = _simulate_table_tracking(point, n_runs, duration, seed, table_path)
    mean, std = _tracking_per_run_distance(runs, point['steady_start'])
    return {'mean_distance': mean, 'std_distance': std}


def _tracking_per_run(raw, point, duration):
    mean, std = raw['mean_distance'], raw['std_distance']
    # distance_statistics' std has ddof 0, so mean((r - d)^2) = std^2 + (mean - d)^2 exactly
    return {'mean_distance': mean, 'std_distance': std,
            'rms_error': np.sqrt(std ** 2 + (mean - point['nominal_distance']) ** 2)}


TRACKING_METRICS = (
    Metric('mean_distance', 'mean', 'm', 'standoff distance, mean of r (steady phase)'),
    Metric('std_distance', 'mean', 'm', 'standoff distance, std of r within a run'),
    Metric('rms_error', 'mean', 'm', 'RMS standoff error sqrt(mean (r - d)^2)'),
)


# ---- adaptive tracking ------------------------------------------------------------------------
def _adaptive_parameters() -> dict:
    return {'target_noise': 1.0, 'switch_time': 0.0, 'target_noise_after': 5.0,
            'delay': 5.0, 'adapt_band': 0.25, 'noise_window': 30.0, 'steady_start': 30.0}


def _adaptive_simulate(law, point, n_runs, duration, seed, table_path):
    """``n_runs`` runs of the off-line twin of the node (:mod:`sdc_guidance.sim.adaptive_twin`)
    with the tracker's table following the target ('adaptive'), fixed at the shipped one
    ('fixed') or the target's true sigma ('matched'); the run seeds come from ``seed``, so
    every law sees the same targets."""
    from sdc_guidance.sim.adaptive_twin import TableSource, adaptive_twin_run
    tables = TableSource.shipped()
    noise = point['target_noise']
    if point['switch_time'] > 0:
        noise = [(0.0, noise), (point['switch_time'], point['target_noise_after'])]
    final_sigma = point['target_noise_after'] if point['switch_time'] > 0 else \
        point['target_noise']
    out = {k: np.full(n_runs, np.nan) for k in ('rms_error', 'estimate', 'table_sigma', 'swaps',
                                                 'rms_before', 'rms_after')}
    for i, child in enumerate(seed.spawn(n_runs)):
        run = adaptive_twin_run(tables, noise, duration, seed=int(child.generate_state(1)[0]),
                                mode=law, delay=point['delay'],
                                noise_window=point['noise_window'],
                                adapt_band=point['adapt_band'])
        d, switch = tables.values['nominal_distance'], point['switch_time']
        out['rms_error'][i] = run.rms_error(d, point['steady_start'])
        if switch > 0:          # each phase on its own: before the switch, and after it
            out['rms_before'][i] = run.rms_error(d, point['steady_start'], switch)
            out['rms_after'][i] = run.rms_error(d, switch)
        out['estimate'][i] = run.estimate[-1] / final_sigma
        out['table_sigma'][i] = run.solved_for[-1] / final_sigma
        out['swaps'][i] = len(run.swaps)
    return out


def _adaptive_per_run(raw, point, duration):
    return {'rms_error': raw['rms_error'], 'estimate_ratio': raw['estimate'],
            'estimate_within_25': (np.abs(raw['estimate'] - 1.0) <= 0.25).astype(float),
            'table_ratio': raw['table_sigma'], 'swaps': raw['swaps'],
            'rms_before_switch': raw['rms_before'], 'rms_after_switch': raw['rms_after']}


def _check_adaptive(point: Mapping) -> None:
    for name in ('target_noise', 'target_noise_after', 'noise_window', 'adapt_band'):
        if not point[name] > 0:
            raise ValueError(f'parameter {name!r} must be > 0, got {point[name]!r}')
    for name in ('switch_time', 'delay', 'steady_start'):
        if not point[name] >= 0:
            raise ValueError(f'parameter {name!r} must be >= 0, got {point[name]!r}')


ADAPTIVE_METRICS = (
    Metric('rms_error', 'mean', 'm', 'RMS standoff error sqrt(mean (r - d)^2), steady phase'),
    Metric('estimate_ratio', 'mean', '-', "final target-noise estimate / the target's sigma"),
    Metric('estimate_within_25', 'proportion', '-', 'final estimate within 25 % of the truth'),
    Metric('table_ratio', 'mean', '-', "sigma of the final table / the target's sigma"),
    Metric('swaps', 'mean', '-', 'tables put in force per run'),
    Metric('rms_before_switch', 'mean', 'm', 'RMS standoff error, steady_start <= t < switch'),
    Metric('rms_after_switch', 'mean', 'm', 'RMS standoff error, t >= switch (from the switch)'),
)


# ---- observation loss
# ------------------------------------------------------------------------------
def _loss_table_fields() -> dict:
    from sdc_guidance.models.observation_loss import ObservationLossParameters
    from sdc_guidance.policy.defaults import LOSS_TRACKING
    values = {f.name: getattr(LOSS_TRACKING, f.name) for f in fields(LOSS_TRACKING)}
    values.update({f.name: f.default for f in fields(ObservationLossParameters)
                   if f.name != 'tracking'})
    values['tau_step'] = 0.5     # the built-in tables' resolution (policy/defaults.py)
    return values


def _loss_table(law: str, point: Mapping) -> Optional[TableSpec]:
    if law == 'anticipating':
        return ('observation-loss', _pick(point, _loss_table_fields()))
    return ('shipped-tracking', {})


def _loss_simulate(law, point, n_runs, duration, seed, table_path):
    from sdc_guidance.analysis.observation_loss import loss_period_distance
    from sdc_guidance.sim.observation import ExponentialObservation
    runs = _simulate_table_tracking(
        point, n_runs, duration, seed, table_path,
        ExponentialObservation(point['loss_rate'], point['recovery_rate']))
    lost = loss_period_distance(runs.time, runs.distance, runs.seen, point['steady_start'])
    steady = runs.time >= point['steady_start']
    mean, _ = _tracking_per_run_distance(runs, point['steady_start'])
    return {'distance_while_lost': lost['per_run_mean'],
            'lost_fraction': (~runs.seen[steady]).mean(axis=0),
            'mean_distance': mean}


def _loss_per_run(raw, point, duration):
    return dict(raw)


LOSS_METRICS = (
    Metric('distance_while_lost', 'mean', 'm',
           'true distance while the target is lost (per-run mean, steady phase)'),
    Metric('lost_fraction', 'mean', '1', 'fraction of the steady phase without observation'),
    Metric('mean_distance', 'mean', 'm', 'mean true distance (steady phase)'),
)


# ---- wind
# ------------------------------------------------------------------------------------------
def _wind_class(w2: bool):
    from sdc_guidance.models.wind import WindW1Parameters, WindW2Parameters
    return WindW2Parameters if w2 else WindW1Parameters


def _wind_table(w2: bool):
    kind = 'wind-w2' if w2 else 'wind-w1'

    def table(law: str, point: Mapping) -> Optional[TableSpec]:
        if law != 'table':
            return None
        return (kind, _pick(point, _fields(_wind_class(w2))))
    return table


def _wind_simulate(w2: bool):
    def simulate(law, point, n_runs, duration, seed, table_path):
        from sdc_guidance.policy.wind_law import AnalyticWindLaw, TableWindLaw
        from sdc_guidance.sim.wind_run import simulate_wind
        cls = _wind_class(w2)
        wind = cls(**_pick(point, _fields(cls)))
        if law == 'table':
            wind_law = TableWindLaw(_policy_table(table_path), point['interpolation'])
        else:
            wind_law = AnalyticWindLaw(law, wind.speed, wind.min_turn_radius,
                                       getattr(wind, 'wind_speed', 0.0))
        state = ((point['initial_r'], point['initial_phi'], point['initial_gamma']) if w2
                 else (point['initial_r'], point['initial_phi']))
        runs = simulate_wind(wind_law, wind, state, n_runs, horizon=duration,
                             time_step=point['time_step'], seed=seed, bridge=point['bridge'])
        return {'hitting_time': runs.hitting_time, 'first_pass': runs.first_pass}
    return simulate


def _wind_per_run(raw, point, duration):
    from sdc_guidance.sim.wind_run import WindRuns
    runs = WindRuns(hitting_time=raw['hitting_time'], first_pass=raw['first_pass'],
                    time=np.zeros(0), x=np.zeros((0, 0)), y=np.zeros((0, 0)), vehicle_steps=0,
                    elapsed_s=0.0, horizon=duration)
    within = point['within'] if point['within'] > 0 else duration
    return {'hit_within': (runs.hitting_time <= within).astype(float),
            'hitting_time': np.where(runs.hit, runs.hitting_time, np.nan),
            'hit': runs.hit.astype(float),
            'first_pass': runs.first_pass.astype(float)}


WIND_METRICS = (
    Metric('hit_within', 'proportion', '1', 'P(hitting time <= within), within in s'),
    Metric('hitting_time', 'mean', 's', 'hitting time of the runs that hit'),
    Metric('hitting_time_std', 'spread', 's', 'std of the hitting time of the runs that hit',
           'hitting_time'),
    Metric('hit', 'proportion', '1', 'P(hit within the duration)'),
    Metric('first_pass', 'proportion', '1', 'first-pass hits (before the target is abeam)'),
)


# ---- formation
# -------------------------------------------------------------------------------------
def _formation_simulate(law, point, n_runs, duration, seed, table_path):
    from sdc_guidance.models.team import (FormationParameters, line_distances,
                                          pentagon_distances)
    from sdc_guidance.sim.team_run import label_around_centroid, random_starts, simulate_team
    # two independent streams from the chunk's: the starts and the plant noise, the same for
    # every law at the point (paired)
    starts_seed, noise_seed = seed.spawn(2)
    if point['shape'] == 'pentagon':
        distances = pentagon_distances(point['size'])
    elif point['shape'] == 'line':
        distances = line_distances(point['n_agents'], point['size'])
    else:
        raise ValueError(f"parameter 'shape' must be pentagon or line, got {point['shape']!r}")
    start = label_around_centroid(random_starts(n_runs, distances.shape[0],
                                                np.random.default_rng(starts_seed),
                                                point['speed'], half_width=point['half_width']))
    params = FormationParameters(dt=point['dt'], lam=point['lam'],
                                 sigma_theta=point['sigma_theta'], sigma_v=point['sigma_v'],
                                 q=point['q'], beta=point['beta'], horizon=point['horizon'])
    run = simulate_team(law, start, distances, duration, params, seed=noise_seed)
    return {'reach_time': run.reach_time, 'final_error': run.error()[:, -1],
            'min_distance': run.min_distance}


def _formation_per_run(raw, point, duration):
    reached = np.isfinite(raw['reach_time'])
    return {'reached': reached.astype(float),
            'reach_time': np.where(reached, raw['reach_time'], np.nan),
            'final_error': raw['final_error'], 'min_distance': raw['min_distance']}


FORMATION_METRICS = (
    Metric('reached', 'proportion', '1', 'reach rate of the formation set (6.63)'),
    Metric('reach_time', 'mean', 's', 'reach time of the runs that reach it'),
    Metric('reach_time_std', 'spread', 's', 'std of the reach time of the runs that reach it',
           'reach_time'),
    Metric('final_error', 'mean', 'm', 'formation error max|r_mn - delta_mn| at the end'),
    Metric('min_distance', 'mean', 'm', 'closest approach of any pair'),
)


# ---- self-triggered control
# ------------------------------------------------------------------------
def _trigger_simulate(law, point, n_runs, duration, seed, table_path):
    from sdc_guidance.trigger.examples import example
    from sdc_guidance.trigger.simulation import (initial_states, rule_ab, rule_cd,
                                                 rule_periodic, simulate_self_triggered)
    if point['system'] == 'linear':
        ex = example('linear', sigma=point['sigma'], sigma_x=point['sigma_x'])
    elif point['system'] == 'cart':
        ex = example('cart', sigma=point['sigma'])
    else:
        raise ValueError(f"parameter 'system' must be linear or cart, got {point['system']!r}")
    rule = {'ab': rule_ab, 'cd': rule_cd, 'periodic': rule_periodic}[law](ex.params)
    rng = np.random.default_rng(seed)
    x0 = initial_states(rng, n_runs, 2, point['initial_norm'])
    result = simulate_self_triggered(ex.system, rule, x0, duration, rng, n_sub=point['n_sub'])
    return {'mean_tau': result.time_averaged_tau(),
            'updates_per_second': np.bincount(result.run, minlength=n_runs) / duration,
            'final_ms': result.ms_runs[:, -1]}


def _trigger_per_run(raw, point, duration):
    return dict(raw)


TRIGGER_METRICS = (
    Metric('mean_tau', 'mean', 's', 'time-averaged inter-execution time tau'),
    Metric('updates_per_second', 'mean', '1/s', 'updates (samples) per second'),
    Metric('final_ms', 'mean', '1', '|x|^2 over the last bin'),
)


def _choice(point: Mapping, name: str, choices: tuple) -> None:
    if point[name] not in choices:
        raise ValueError(f"parameter {name!r} must be one of {', '.join(choices)}, got "
                         f'{point[name]!r}')


def _check_tracking(point: Mapping) -> None:
    _choice(point, 'target', ('brownian', 'sinusoidal', 'stationary'))
    _choice(point, 'interpolation', ('nearest', 'linear'))


def _check_wind(w2: bool):
    def check(point: Mapping) -> None:
        cls = _wind_class(w2)
        cls(**_pick(point, _fields(cls)))
        _choice(point, 'interpolation', ('nearest', 'linear'))
    return check


# ---- registry
# --------------------------------------------------------------------------------------
def _tracking_parameters() -> dict:
    values = _tracking_table_fields()
    values.update(target='brownian', target_speed=4.0, initial_distance=80.0,
                  steady_start=30.0, control_period=0.05, interpolation='linear')
    return values


def _loss_parameters() -> dict:
    values = _loss_table_fields()
    values.update(target='brownian', target_speed=4.0, initial_distance=50.0,
                  steady_start=30.0, control_period=0.05, interpolation='linear')
    return values


def _wind_parameters(w2: bool) -> dict:
    values = _fields(_wind_class(w2))
    values.update(initial_r=1.0, initial_phi=0.0, within=0.0, time_step=0.01, bridge=True,
                  interpolation='nearest')
    if w2:
        values['initial_gamma'] = float(np.pi)
    return values


def _formation_parameters() -> dict:
    return {'shape': 'pentagon', 'size': 5.0, 'n_agents': 5, 'speed': 2.5,
            'half_width': 10.0, 'dt': 0.1, 'lam': 100.0, 'sigma_theta': 0.1, 'sigma_v': 0.1,
            'q': 100.0, 'beta': 0.5, 'horizon': 10.0}


SCENARIOS = {
    'tracking': Scenario('tracking', _tracking_parameters(), ('table', 'shipped'),
                         TRACKING_METRICS, 200.0, _tracking_table, _tracking_simulate,
                         _tracking_per_run, _check_tracking),
    'adaptive-tracking': Scenario('adaptive-tracking', _adaptive_parameters(),
                                  ('adaptive', 'fixed', 'matched'), ADAPTIVE_METRICS, 200.0,
                                  lambda law, point: None, _adaptive_simulate,
                                  _adaptive_per_run, _check_adaptive),
    'observation-loss': Scenario('observation-loss', _loss_parameters(),
                                 ('anticipating', 'holding'), LOSS_METRICS, 630.0, _loss_table,
                                 _loss_simulate, _loss_per_run, _check_tracking),
    'wind-w1': Scenario('wind-w1', _wind_parameters(False), ('table', 'gpp', 'opp'),
                        WIND_METRICS, 20.0, _wind_table(False), _wind_simulate(False),
                        _wind_per_run, _check_wind(False)),
    'wind-w2': Scenario('wind-w2', _wind_parameters(True),
                        ('table', 'gpp', 'opp', 'gpn', 'opn'), WIND_METRICS, 20.0,
                        _wind_table(True), _wind_simulate(True), _wind_per_run,
                        _check_wind(True)),
    'formation': Scenario('formation', _formation_parameters(), ('cuf', 'ih', 'reference'),
                          FORMATION_METRICS, 40.0, lambda law, point: None,
                          _formation_simulate, _formation_per_run,
                          lambda point: _choice(point, 'shape', ('pentagon', 'line'))),
    'self-trigger': Scenario('self-trigger', {'system': 'linear', 'sigma': 0.1, 'sigma_x': 0.1,
                                              'initial_norm': 5.0, 'n_sub': 4},
                             ('ab', 'cd', 'periodic'), TRIGGER_METRICS, 10.0,
                             lambda law, point: None, _trigger_simulate, _trigger_per_run,
                             lambda point: _choice(point, 'system', ('linear', 'cart'))),
}
