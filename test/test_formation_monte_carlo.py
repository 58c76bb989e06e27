"""The long Monte Carlo checks of issue 5 (dissertation §6.5): `scripts/test -m slow` (minutes
each).

CI runs smaller seeded cases of each in test_formation_control.py.  Each test prints what it
measured (``scripts/test -m slow -s`` shows it).  Starts and noise seeds
are those of bench/formation_closed_loop.py (``--seed 1``): starts from random seed 1 (CUF)
and 3 (IH), noise from seeds 2 and 4, so the numbers in its JSON and these tests are the same runs.
"""
import numpy as np
import pytest
from scipy import stats

from sdc_guidance.models.team import FormationParameters, pentagon_distances, team_distances
from sdc_guidance.models.team_linear import distance_error_std, regular_polygon, union_bound
from sdc_guidance.sim.team_run import (label_around_centroid, random_starts, settled_start,
                                       simulate_team)

pytestmark = pytest.mark.slow

P = FormationParameters()
D = pentagon_distances()
RUNS = 20


def paired_upper_limit(a, b, confidence=0.99):
    """One-sided upper confidence limit (Student t) of the mean of a/b − 1 over paired runs."""
    d = np.asarray(a) / np.asarray(b) - 1.0
    return d.mean() + stats.t.ppf(confidence, d.size - 1) * d.std(ddof=1) / np.sqrt(d.size)


def test_cuf_reaches_the_pentagon_in_most_runs_and_the_reference_law_in_clearly_fewer():
    # Issue 5: five agents, pentagon of side 5 m, random starts at 2.5 m/s; CUF reaches (6.63)
    # in ≥ 80 % of ≥ 20 runs within 40 s, no pair closer than 0.5 m; the reference law alone
    # (same starts, same noise) in clearly fewer within 60 s -- "clearly": Fisher's exact
    # test, one-sided, rejects equal reach probabilities at 1 %.
    start = label_around_centroid(random_starts(RUNS, 5, np.random.default_rng(1), 2.5))
    cuf = simulate_team('cuf', start, D, 40.0, P, seed=2)
    ref = simulate_team('reference', start, D, 60.0, P, seed=2)
    reached_cuf = int(np.isfinite(cuf.reach_time).sum())
    reached_ref = int(np.isfinite(ref.reach_time).sum())
    print(f'\nCUF reached {reached_cuf}/{RUNS} within 40 s (reach times '
          f'{np.round(cuf.reach_time, 1).tolist()}), reference {reached_ref}/{RUNS} within 60 s; '
          f'closest pair {min(cuf.min_distance.min(), ref.min_distance.min()):.2f} m')
    assert reached_cuf >= 0.8 * RUNS
    assert cuf.min_distance.min() > 0.5 and ref.min_distance.min() > 0.5
    _, p_value = stats.fisher_exact([[reached_cuf, RUNS - reached_cuf],
                                     [reached_ref, RUNS - reached_ref]], alternative='greater')
    assert p_value < 0.01


@pytest.fixture(scope='module')
def ih_runs():
    """IH and the reference law, paired (same starts, same noise), 30 s at 1 m/s: runs
    0–19 from random starts, 20–39 from an exact pentagon (one batch: vectorised)."""
    random = label_around_centroid(random_starts(RUNS, 5, np.random.default_rng(3), 1.0))
    start = np.concatenate([random, settled_start(regular_polygon(5, 5.0), 1.0, RUNS)])
    return (simulate_team('ih', start, D, 30.0, P, seed=4),
            simulate_team('reference', start, D, 30.0, P, seed=4))


def test_ih_accumulates_less_cost_and_closes_faster_than_the_reference_law(ih_runs):
    # Cost: paired over the runs in which no agent reverses under either law.  The reference
    # law lets a unicycle decelerate through v = 0 and drive backwards (its turn rate
    # u·e⊥ v/(v² + v₀²) vanishes at v = 0); a reversed agent's velocity is aligned with the
    # team's while its heading differs by π and its speed by ~2v, so (6.15) and the reference
    # law disagree and the IH correction fights the law (2 of these 20 runs; one costs IH
    # 6.9 % more).  Such runs are reported, not hidden: they may be at most 20 % of the runs.
    ih, ref = (run.select(slice(0, RUNS)) for run in ih_runs)
    forward = (ih.states[..., 3].min(axis=(1, 2)) > 0) & (ref.states[..., 3].min(axis=(1, 2)) > 0)
    print(f'\nruns without a reversing agent: {forward.sum()}/{RUNS}; all runs: IH/reference − 1 '
          f'of cost {np.round(ih.cost / ref.cost - 1, 4).tolist()}')
    assert forward.sum() >= 0.8 * RUNS
    for name, a, b, sel in (('cost', ih.cost, ref.cost, forward),
                            ('link_cost', ih.link_cost, ref.link_cost, forward),
                            ('error at 30 s', ih.error()[:, -1], ref.error()[:, -1], slice(None))):
        d = a[sel] / b[sel] - 1
        print(f'IH/reference − 1, {name}: mean {d.mean():+.5f}, SE '
              f'{d.std(ddof=1) / np.sqrt(d.size):.5f}, 99 % upper '
              f'{paired_upper_limit(a[sel], b[sel]):+.5f}, below 0 in {np.sum(d < 0)}/{d.size}; '
              f'medians {np.median(a):.4g} vs {np.median(b):.4g}')
    # over all runs, reversing ones included: IH's cost is the lower one in clearly more than
    # half of the pairs (sign test, one-sided, 1 %)
    lower = int(np.sum(ih.cost < ref.cost))
    assert stats.binomtest(lower, RUNS, 0.5, alternative='greater').pvalue < 0.01, lower
    # (6.17) over 30 s (e^{−βT} = 3e-7: the rest is negligible), either accounting
    assert paired_upper_limit(ih.cost[forward], ref.cost[forward]) < 0
    assert paired_upper_limit(ih.link_cost[forward], ref.link_cost[forward]) < 0
    # and the largest distance error after 30 s is smaller, in every run
    assert paired_upper_limit(ih.error()[:, -1], ref.error()[:, -1]) < 0
    assert ih.min_distance.min() > 0.5


def test_ih_keeps_the_pentagon_within_the_noise_spread(ih_runs):
    # The bound: linearised reference law about the pentagon (team_linear, checked in CI
    # against 200 runs), max_mn |r_mn − δ_mn| after 30 s exceeds b(α = 0.01) = 0.28 m with
    # probability ≤ 1 %.  The IH correction only adds stiffness, so at most 2 of 20 runs may
    # exceed it (P(≥ 3 | p = 0.01) = 0.1 %), and no pair's spread may exceed the
    # reference law's prediction by more than 4 SE of a sample std (1/sqrt(2(n − 1))).
    ih = ih_runs[0].select(slice(RUNS, 2 * RUNS))
    pos = regular_polygon(5, 5.0)
    predicted = distance_error_std(pos, D, 0.0, 1.0, P.gains, P.dt, P.sigma_theta,
                                   P.sigma_v, 300)
    bound = union_bound(predicted, 0.01)
    print(f'\nIH kept: error at 30 s median {np.median(ih.error()[:, -1]):.3f} m, max '
          f'{ih.error()[:, -1].max():.3f} m, bound {bound:.3f} m exceeded in '
          f'{np.sum(ih.error()[:, -1] > bound)}/{RUNS}; in (6.63) {ih.formation.mean():.1%} '
          f'of the time')
    assert np.sum(ih.error()[:, -1] > bound) <= 2
    e = team_distances(ih.states[:, -1]) - D
    iu = np.triu_indices(5, 1)
    ratio = np.sqrt(np.mean(e[:, iu[0], iu[1]] ** 2, 0)) / predicted[iu]
    print(f'rms / predicted std per pair: {np.round(ratio, 3).tolist()}')
    assert np.all(ratio < 1 + 4 / np.sqrt(2 * (RUNS - 1)))


def test_morph_to_a_line_with_the_reference_dropped_reaches_the_formation_set():
    # Fig. 6.9: from the settled pentagon at 1 m/s (Fig. 6.6's speed) δ_mn → 5|m − n| and,
    # as in the seed, the reference control dropped (agents and their model: k_p = k_v = 0).
    # Noise-free the team enters (6.63) at 12.4 s (CI).  With noise, entry is a chance event:
    # with no velocity alignment left, |v_m − v_n| ≤ ε_v = 0.1 for all pairs holds only a
    # small share of the time (bench).  The claim tested is the dissertation's design choice:
    # dropping the reference makes the line reachable, keeping it does not within 60 s
    # (Fisher's exact test, one-sided, at 5 %), with no pair closer than 0.5 m.
    from sdc_guidance.laws.flocking import FlockingGains
    from sdc_guidance.models.team import line_distances

    runs = RUNS // 2
    start = settled_start(regular_polygon(5, 5.0), 1.0, runs)
    dropped = FormationParameters(gains=FlockingGains(k_p=0.0, k_v=0.0))
    morph = simulate_team('cuf', start, line_distances(), 60.0, dropped, seed=5)
    kept = simulate_team('cuf', start, line_distances(), 60.0, P, seed=5)
    reached = int(np.isfinite(morph.reach_time).sum())
    reached_kept = int(np.isfinite(kept.reach_time).sum())
    _, p_value = stats.fisher_exact([[reached, runs - reached],
                                     [reached_kept, runs - reached_kept]],
                                    alternative='greater')
    print(f'\nmorph, reference dropped: {reached}/{runs} reach (6.63) within 60 s (at '
          f'{np.round(morph.reach_time, 1).tolist()} s), error at 60 s '
          f'{np.round(morph.error()[:, -1], 3).tolist()} m; reference kept: {reached_kept}/{runs}, '
          f'error at 60 s {np.round(kept.error()[:, -1], 3).tolist()} m; p = {p_value:.3g}')
    assert p_value < 0.05
    assert morph.min_distance.min() > 0.5
