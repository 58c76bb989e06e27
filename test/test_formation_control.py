"""Closed-loop formation in the ROS-free core: small seeded cases of the bench's Monte Carlo.

Five agents, pentagon of side 5 m, seeded random starts (bench/formation_closed_loop.py runs
the ≥ 20-run versions).  Paired comparisons (same starts, same noise) keep small samples
meaningful: over 3 starts × 20 s the CUF team's largest distance error at 10 s was 0.34–0.40
of the reference law's, so the 0.6 bound leaves room for noise while still failing if the
correction did nothing.
"""
import numpy as np

from sdc_guidance.models.team import FormationParameters, line_distances, pentagon_distances
from sdc_guidance.sim.team_run import random_starts, simulate_team

P = FormationParameters()
D = pentagon_distances()


def test_cuf_closes_the_pentagon_much_faster_than_the_reference_law():
    start = random_starts(2, 5, np.random.default_rng(11), 2.5)
    ref = simulate_team('reference', start, D, 10.0, P, seed=3)
    cuf = simulate_team('cuf', start, D, 10.0, P, seed=3)
    assert np.all(cuf.error()[:, -1] < 0.6 * ref.error()[:, -1])
    assert cuf.min_distance.min() > 0.5 and ref.min_distance.min() > 0.5


def test_ih_cost_is_below_the_reference_laws():
    # discounting e^{-βt}, β = 0.5: the first 5 s carry 92 % of the weight of (6.17)
    start = random_starts(2, 5, np.random.default_rng(12), 1.0)
    ref = simulate_team('reference', start, D, 5.0, P, seed=4)
    ih = simulate_team('ih', start, D, 5.0, P, seed=4)
    assert np.all(ih.cost < ref.cost)
    assert ih.min_distance.min() > 0.5


def test_schedule_switches_the_nominal_distances():
    start = random_starts(1, 5, np.random.default_rng(13), 2.5)
    line = line_distances(5, 5.0)
    run = simulate_team('reference', start, D, 1.0, P, schedule=[(0.5, line)], noise=False)
    assert np.array_equal(run.distances, line)
