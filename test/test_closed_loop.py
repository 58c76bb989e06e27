"""Closed-loop Monte Carlo of the tracking policy against the dissertation's distances (Figs.
4.8-4.9).

The dissertation reports the mean and standard deviation of the distance r(t) over *one* simulated
run
per case.  We simulate an ensemble (200 independent runs of 200 s, fixed seeds) with the
ROS-free :func:`simulate_tracking` and compare the ensemble's grand mean and pooled std.

Tolerances
----------
The Monte Carlo error of our grand mean is its standard error, computed from the per-run means
(std of the per-run means / sqrt(n_runs)); every case asserts it is below 0.1 m (measured
0.006-0.025 m).  The mean tolerances (1 m far, 1.5 m near and sinusoidal) are therefore more
than ten times our own sampling error; what they cover is the difference between the dissertation's
single run and our ensemble: a single run's mean has a spread (std of the per-run means) of
about 0.3-0.35 m for the Brownian target, so a 1 m band is about three single-run sigmas, and
the near case additionally contains the initial avoid phase, whose length varies from run to
run.  The std bounds ([4, 6.5] m far, [4, 7] m near, <= 5 m sinusoidal) bracket the dissertation's
4.97 / 5.98 / 3.74 m loosely because a single run's std also varies from run to run.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from sdc_guidance.models.tracking import TrackingParameters, tracking_problem
from sdc_guidance.policy.solve import compute_table
from sdc_guidance.policy.tracking_law import TrackingLaw
from sdc_guidance.sim.targets import BrownianTarget, SinusoidalTarget
from sdc_guidance.sim.tracking_run import simulate_tracking, table_controller

N_RUNS = 200
DURATION = 200.0     # s
MAX_STANDARD_ERROR = 0.1  # m


@dataclass(frozen=True)
class Stats:
    mean: float               # grand mean of r over runs and steady-phase samples, m
    std: float                # pooled std of r over the same samples, m
    standard_error: float     # std of the per-run means / sqrt(n_runs), m
    run_mean_spread: float    # std of the per-run means (a single run's mean spread), m
    mean_run_std: float       # average of the per-run stds, m


def _run(epsilon: float, target, initial_distance: float, start_time: float, seed: int,
         laws) -> Stats:
    law = laws[epsilon]
    params = TrackingParameters(control_penalty=epsilon)
    runs = simulate_tracking(table_controller(law), target, n_runs=N_RUNS, duration=DURATION,
                             speed=params.speed, max_turn_rate=params.max_turn_rate,
                             initial_distance=initial_distance, seed=seed)
    assert runs.distance.shape == (int(DURATION / 0.05) + 1, N_RUNS)
    r = runs.distance[runs.steady(start_time)]
    assert np.all(np.isfinite(r))
    per_run = r.mean(axis=0)
    stats = Stats(mean=float(r.mean()), std=float(r.std()),
                  standard_error=float(per_run.std(ddof=1) / np.sqrt(N_RUNS)),
                  run_mean_spread=float(per_run.std(ddof=1)),
                  mean_run_std=float(r.std(axis=0).mean()))
    print(f'\neps={epsilon:g} d0={initial_distance:g} t>={start_time:g}: {stats}')
    return stats


@pytest.fixture(scope='module')
def laws():
    """Tracking laws for epsilon = 0 and 1 at the shipped resolution (linear interpolation,
    as in the seed: 'the control is obtained by interpolating the current system state')."""
    tables = {eps: compute_table(tracking_problem(TrackingParameters(control_penalty=eps)))
              for eps in (0.0, 1.0)}
    return {eps: TrackingLaw(table, interpolation='linear') for eps, table in tables.items()}


def test_brownian_target_from_far(laws):
    """Seed Fig. 4.8(b), epsilon = 0: mean(r) = 50.23, std(r) = 4.97 after the approach."""
    s = _run(0.0, BrownianTarget(noise=5.0), initial_distance=80.0, start_time=30.0, seed=401,
             laws=laws)
    assert s.standard_error < MAX_STANDARD_ERROR
    assert abs(s.mean - 50.0) <= 1.0, s  # the issue asks for d = 50 within 1 m (dissertation 50.23)
    assert 4.0 <= s.std <= 6.5, s


@pytest.mark.parametrize('epsilon, seed_mean, seed_std, seed', [
    (0.0, 48.8, 5.98, 402),
    (1.0, 48.7, 5.94, 403),
])
def test_brownian_target_from_near(laws, epsilon, seed_mean, seed_std, seed):
    """Seed Fig. 4.8(d): starting at r = r_min the vehicle first opens the range; the dissertation's
    numbers include that avoid phase, so the whole run (t >= 0) counts."""
    params = TrackingParameters()
    s = _run(epsilon, BrownianTarget(noise=5.0), initial_distance=params.r_min, start_time=0.0,
             seed=seed, laws=laws)
    assert s.standard_error < MAX_STANDARD_ERROR
    assert abs(s.mean - seed_mean) <= 1.5, s
    assert 4.0 <= s.std <= 7.0, (s, seed_std)


def test_sinusoidal_target(laws):
    """Seed Fig. 4.9(b): a 4 m/s weaving target, policy for a Brownian one: mean 49.5, std 3.74."""
    s = _run(0.0, SinusoidalTarget(), initial_distance=80.0, start_time=30.0, seed=404,
             laws=laws)
    assert s.standard_error < MAX_STANDARD_ERROR
    assert abs(s.mean - 49.5) <= 1.5, s
    assert s.std <= 5.0, s
