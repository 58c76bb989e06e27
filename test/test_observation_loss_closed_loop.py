"""Closed loops under observation loss with the built-in tables (dissertation §4.4, Figs. 4.7,
4.10).

Monte Carlo sizes.  Every comparison between two policies is *paired*: both are simulated
with the same seed, so target paths and loss periods are identical run by run, and the
standard error is that of the per-run difference.  Loss-period means use the spread of the
per-run means (samples within a run are correlated over a loss period, runs are not).

* §4.4: 200 runs x 600 s (0.01/0.1; about 5 loss periods of mean 10 s per run) and 400 runs
  x 600 s (0.05/0.5; about 25 periods of mean 2 s, but a much smaller effect), after 30 s of
  approach.  Measured standard errors: loss-period means 0.31 / 0.09 m, paired gaps
  0.28 / 0.08 m.  Measured values against the bounds: anticipating means 49.44 / 49.82 m
  (bound 48.5-51.5), gaps 2.53 / 0.36 m (bounds 1.67 = half the dissertation's gap / 4 standard
  errors).

  Deviation from the seed, case 0.05/0.5: the dissertation's continuous-observation policy averages
  51.68 m during loss, ours 50.19 m, so the gap is 0.36 m, not half the dissertation's 1.85 m.  Ours
  is what the geometry predicts: circling the last-seen point at radius a while the target
  diffuses for tau, E|distance| ~ a + sigma^2 E[tau] / (2 a), and E[tau] = 1 / lambda_21 =
  2 s during a loss (exponential periods are memoryless), i.e. 49.5 + 0.5 m; the dissertation's
  51.68 m would need E[tau] ~ 9 s.  The test checks our baseline against that prediction.
* Fig. 4.7 is deterministic apart from the random initial bearing and heading (20 runs).
* Fig. 4.10: the sinusoidal path is deterministic; 50 runs x 300 s with random starts; the
  standard error of the mean is about 0.1 m against the 1.5 m tolerance.
"""
import numpy as np
import pytest

from sdc_guidance.analysis.observation_loss import loss_period_distance, paired_difference
from sdc_guidance.policy.defaults import load_default_tracking_table
from sdc_guidance.policy.tracking_law import TrackingLaw
from sdc_guidance.sim.observation import (AlternatingObservation, ExponentialObservation,
                                          ObservedOnlyAtStart)
from sdc_guidance.sim.targets import BrownianTarget, SinusoidalTarget, StationaryTarget
from sdc_guidance.sim.tracking_run import simulate_tracking, table_controller

#: name: loss rate, recovery rate, the dissertation's anticipating and continuous means (m), runs
CASES = {'observation_loss_0.01_0.1': (0.01, 0.1, 49.87, 53.21, 200),
         'observation_loss_0.05_0.5': (0.05, 0.5, 49.83, 51.68, 400)}


@pytest.fixture(scope='module')
def continuous():
    return TrackingLaw(load_default_tracking_table()[0])


def _run(law, target, observation, n_runs, duration, seed, initial_distance=50.0):
    return simulate_tracking(table_controller(law), target, n_runs, duration, 10.0, 1.0,
                             initial_distance=initial_distance, observation=observation,
                             seed=seed)


def test_fig_4_7_spiral_toward_last_seen_position(loss_tables, continuous):
    """Target fixed at the origin, seen at t = 0 only: the anticipating policies spiral in
    toward the last-seen position, the continuous-observation policy keeps circling at ~d."""
    def distance_profile(law):
        runs = _run(law, StationaryTarget(), ObservedOnlyAtStart(), 20, 60.0, seed=2)
        return runs.time, runs.distance_to_last_seen.mean(axis=1)

    time, held = distance_profile(continuous)
    late = time >= 10.0
    assert np.all(np.abs(held[late] - 50.0) < 2.5), held[late].min()
    for name, table in loss_tables.items():
        _, spiral = distance_profile(TrackingLaw(table))
        at = {t: spiral[np.argmin(np.abs(time - t))] for t in (5, 20, 40, 60)}
        print(name, {t: round(float(v), 1) for t, v in at.items()})
        assert at[5] > at[20] > at[40] > at[60]          # closing in as tau grows
        assert at[20] < held[np.argmin(np.abs(time - 20))] - 3.0
        assert at[60] < 25.0                              # toward r_min = 10 m (seed: reaches it)


@pytest.mark.parametrize('name', list(CASES))
def test_section_4_4_distance_during_loss(name, loss_tables, continuous):
    """During loss periods the anticipating policy stays near d and below the
    continuous-observation policy (which holds the last observation)."""
    loss_rate, recovery_rate, seed_anticipating, seed_continuous, n_runs = CASES[name]
    observation = ExponentialObservation(loss_rate, recovery_rate)
    stats = {}
    for label, law in (('anticipating', TrackingLaw(loss_tables[name])),
                       ('continuous', continuous)):
        runs = _run(law, BrownianTarget(5.0), observation, n_runs, 630.0, seed=11)
        stats[label] = loss_period_distance(runs.time, runs.distance, runs.seen, 30.0)
    held = _run(continuous, StationaryTarget(), ObservedOnlyAtStart(), 20, 60.0, seed=2)
    radius = held.distance_to_last_seen[held.time >= 10.0].mean()
    predicted = radius + 5.0 ** 2 / (2.0 * radius * recovery_rate)
    gap, gap_se = paired_difference(stats['continuous']['per_run_mean'],
                                    stats['anticipating']['per_run_mean'])
    a, c = stats['anticipating'], stats['continuous']
    print(f"{name}: anticipating {a['mean']:.2f} +- {a['standard_error']:.2f} "
          f"(seed {seed_anticipating}), continuous {c['mean']:.2f} +- "
          f"{c['standard_error']:.2f} (seed {seed_continuous}), paired gap {gap:.2f} +- "
          f"{gap_se:.2f}, loss fraction {a['loss_fraction']:.3f}; continuous predicted "
          f"{predicted:.2f} from its circle radius {radius:.2f}")
    assert abs(c['mean'] - predicted) < 0.6               # the baseline is what it should be
    assert abs(a['mean'] - 50.0) < 1.5
    assert a['loss_fraction'] == pytest.approx(loss_rate / (loss_rate + recovery_rate), abs=0.02)
    assert gap > 4.0 * gap_se                               # anticipation helps, significantly
    if name == 'observation_loss_0.01_0.1':
        assert gap >= 0.5 * (seed_continuous - seed_anticipating)


def test_fig_4_10_sinusoidal_target_alternating_observation(loss_tables):
    """Sinusoidal target at 4 m/s, 10 s seen / 5 s unseen, anticipating policy (0.01/0.1):
    mean distance to the last-seen position near the dissertation's 49.8 m (std 3.9 m)."""
    law = TrackingLaw(loss_tables['observation_loss_0.01_0.1'])
    runs = _run(law, SinusoidalTarget(speed=4.0), AlternatingObservation(10.0, 5.0), 50, 300.0,
                seed=3)
    d = runs.distance_to_last_seen
    per_run = d.mean(axis=0)
    print(f'Fig. 4.10: mean {d.mean():.2f} (se {per_run.std(ddof=1) / np.sqrt(per_run.size):.2f})'
          f', std {d.std():.2f}; seed 49.8 / 3.9')
    assert abs(d.mean() - 49.8) < 1.5
    assert 2.0 < d.std() < 6.0
