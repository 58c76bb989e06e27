"""Closed-loop formation in the ROS-free core: small seeded cases of the slow Monte Carlo
(test_formation_monte_carlo.py, bench/formation_closed_loop.py run the ≥ 20-run versions).

Five agents, pentagon of side 5 m, seeded random starts.  Paired comparisons (same starts,
same noise) keep small samples meaningful: over 3 starts × 20 s the CUF team's largest
distance error at 10 s was 0.34–0.40 of the reference law's, so the 0.6 bound leaves room for
noise while still failing if the correction did nothing.
"""
import numpy as np
from scipy import stats

from sdc_guidance.laws.flocking import FlockingGains
from sdc_guidance.models.team import (FormationParameters, line_distances, pentagon_distances,
                                      team_distances)
from sdc_guidance.models.team_linear import distance_error_std, regular_polygon, union_bound
from sdc_guidance.sim.team_run import random_starts, settled_start, simulate_team

P = FormationParameters()
D = pentagon_distances()


def test_cuf_closes_the_pentagon_much_faster_than_the_reference_law():
    start = random_starts(2, 5, np.random.default_rng(11), 2.5)
    ref = simulate_team('reference', start, D, 10.0, P, seed=3)
    cuf = simulate_team('cuf', start, D, 10.0, P, seed=3)
    assert np.all(cuf.error()[:, -1] < 0.6 * ref.error()[:, -1])
    assert cuf.min_distance.min() > 0.5 and ref.min_distance.min() > 0.5


def paired_upper_limit(a, b, confidence=0.99):
    """One-sided upper confidence limit of the mean of a/b − 1 over paired runs (Student t,
    n − 1 degrees of freedom): below 0 means a < b beyond the run-to-run spread."""
    d = np.asarray(a) / np.asarray(b) - 1.0
    se = d.std(ddof=1) / np.sqrt(d.size)
    return d.mean() + stats.t.ppf(confidence, d.size - 1) * se


def test_ih_cost_is_below_the_reference_laws():
    # Discounting e^{-βt}, β = 0.5: the first 5 s carry 92 % of the weight of (6.17).  The
    # gain is small (slow test and bench: 0.6 % at 30 s) because the reference law already
    # stabilises the team and R = λ/σ² = 1e4 ≫ q: the linearised discounted LQ problem
    # predicts 0.5 % (README).  It is consistent across starts (paired SE ~0.05 % over 4
    # runs), so 4 paired runs and a 99 % one-sided t limit decide it.
    # Runs in which an agent reverses (v < 0) are outside the comparison, as in the slow test.
    start = random_starts(4, 5, np.random.default_rng(12), 1.0)
    ref = simulate_team('reference', start, D, 5.0, P, seed=4)
    ih = simulate_team('ih', start, D, 5.0, P, seed=4)
    for run in (ref, ih):
        assert run.states[..., 3].min() > 0
    assert paired_upper_limit(ih.cost, ref.cost) < 0
    assert paired_upper_limit(ih.link_cost, ref.link_cost) < 0
    assert ih.min_distance.min() > 0.5


def test_ih_correction_is_optimal_for_the_agents_own_cost(monkeypatch):
    # Is the small IH gain genuine?  Scale the applied correction by c (same starts,
    # noise-free truth so the comparison is exact per start): for a pair, link_cost is each
    # agent's own (6.17), the objective Algorithm 2 minimises, so c = 1 must beat c = 0.5 and
    # c = 2 in every run (bench/formation_ih_gain.py: 16 of 16 pairs, 4 of 4 five-agent
    # teams).  Under TeamRun.cost, which counts each link in both agents' k(x), c = 2 does
    # better instead (15 of 16): the small gain is the parameters', not a scaling bug.
    import sdc_guidance.sim.team_run as team_run
    from sdc_guidance.smoothing.path_integral import Correction

    rng = np.random.default_rng(7)
    n = 4
    start = np.zeros((n, 2, 4))
    sep, ang = rng.uniform(1.5, 12.0, n), rng.uniform(-np.pi, np.pi, n)
    start[:, 1, 0], start[:, 1, 1] = sep * np.cos(ang), sep * np.sin(ang)
    start[:, :, 2] = rng.uniform(-np.pi, np.pi, (n, 1)) + rng.uniform(-0.5, 0.5, (n, 2))
    start[:, :, 3] = 1.0
    pair = np.array([[0.0, 5.0], [5.0, 0.0]])
    original = team_run.control
    cost = {}
    for c in (0.5, 1.0, 2.0):
        monkeypatch.setattr(team_run, 'control',
                            lambda *a, c=c, **k: Correction(c * original(*a, **k).u))
        # 10 s carry 99.3 % of the discounted weight
        cost[c] = simulate_team('ih', start, pair, 10.0, P, noise=False).link_cost
    assert np.all(cost[1.0] < cost[0.5]) and np.all(cost[1.0] < cost[2.0])


def test_linearised_noise_spread_matches_the_reference_law():
    # The bound of the next test comes from team_linear: check its distance-error spread
    # against 200 seeded noisy runs of the reference law from an exact pentagon at 1 m/s.
    # The sample std of n runs has relative SE 1/sqrt(2(n − 1)) = 5 %; allow 4 SE.
    n, steps = 200, 100
    pos = regular_polygon(5, 5.0)
    run = simulate_team('reference', settled_start(pos, 1.0, n), D, steps * P.dt, P, seed=7)
    e = team_distances(run.states[:, -1]) - D
    predicted = distance_error_std(pos, D, 0.0, 1.0, P.gains, P.dt, P.sigma_theta, P.sigma_v,
                                   steps)
    iu = np.triu_indices(5, 1)
    ratio = e.std(0)[iu] / predicted[iu]
    assert np.all(np.abs(ratio - 1) < 4 / np.sqrt(2 * (n - 1)))
    # the union bound at α = 0.01 is exceeded in ≤ 1 % of runs (+ 3 binomial SE)
    bound = union_bound(predicted, 0.01)
    assert np.mean(np.abs(e[:, iu[0], iu[1]]).max(1) > bound) < 0.01 + 3 * np.sqrt(0.01 / n)


def test_ih_keeps_the_pentagon_within_the_noise_spread():
    # Seed §6.5: IH at 1 m/s keeps the pentagon.  From an exact pentagon the noise alone
    # spreads the distances; under the reference law, linearised, max |r − δ| after 10 s
    # exceeds the union bound b(α = 0.01) = 0.22 m with probability ≤ 1 %, and the IH
    # correction only adds stiffness (30 s / 20 runs: test_formation_monte_carlo.py).  Only
    # distances are bounded: the common speed and heading are neutral random walks (the
    # reference law conserves the mean velocity; the cost sees differences only).
    pos = regular_polygon(5, 5.0)
    steps = 100
    bound = union_bound(distance_error_std(pos, D, 0.0, 1.0, P.gains, P.dt, P.sigma_theta,
                                           P.sigma_v, steps), 0.01)
    run = simulate_team('ih', settled_start(pos, 1.0), D, steps * P.dt, P, seed=5)
    assert run.error()[0, -1] < bound


def test_morph_to_a_line_without_the_reference_reaches_the_formation_set():
    # Fig. 6.9: from the pentagon, δ_mn = 5|m − n| and the reference control dropped (as the
    # seed does).  Without noise in the truth (the agents' model keeps σ_θ, σ_v) CUF enters
    # (6.63) at 12.4 s; with noise the spread of ~0.07–0.1 m per pair makes entry a matter of
    # chance (slow test).  With the reference kept the error is still > 0.6 m at 40 s (its
    # long-link stiffness k_p·4/δ² is weak against the k_v damping: bench).
    p = FormationParameters(gains=FlockingGains(k_p=0.0, k_v=0.0))
    run = simulate_team('cuf', settled_start(regular_polygon(5, 5.0), 1.0), line_distances(),
                        15.0, p, noise=False)
    assert run.reach_time[0] < 15.0
    assert run.min_distance[0] > 0.5


def test_schedule_switches_the_nominal_distances():
    start = random_starts(1, 5, np.random.default_rng(13), 2.5)
    line = line_distances(5, 5.0)
    run = simulate_team('reference', start, D, 1.0, P, schedule=[(0.5, line)], noise=False)
    assert np.array_equal(run.distances, line)
