"""The off-line twin of the adaptive tracker (sim/adaptive_twin.py), the piecewise target,
and the adaptive-tracking campaign scenario; ROS-free.  The node side (the same watch deciding
at the same sighting, a swap reproduced) is test_tracker_resolve_lockstep.py."""
import numpy as np
import pytest

from sdc_guidance.policy.defaults import load_default_tracking_table
from sdc_guidance.policy.store import TableStore
from sdc_guidance.policy.tracking_law import TrackingLaw
from sdc_guidance.sim.adaptive_twin import TableSource, adaptive_twin_run
from sdc_guidance.sim.targets import BrownianTarget, PiecewiseBrownianTarget
from sdc_guidance.sim.tracking_twin import tracking_twin_run

DURATION_S = 60.0


@pytest.fixture(scope='module')
def tables(tmp_path_factory):
    return TableSource.shipped(TableStore(str(tmp_path_factory.mktemp('store'))))


def test_one_piece_draws_as_brownian_and_pieces_switch():
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    one = PiecewiseBrownianTarget(((0.0, 2.0),))
    assert one.step(np.zeros(4), np.zeros(4), 1.0, 0.05, a)[0].tolist() == \
        BrownianTarget(2.0).step(np.zeros(4), np.zeros(4), 1.0, 0.05, b)[0].tolist()
    two = PiecewiseBrownianTarget(((0.0, 1.0), (100.0, 5.0)))
    assert (two.noise_at(0.0), two.noise_at(99.99), two.noise_at(100.0)) == (1.0, 1.0, 5.0)
    with pytest.raises(ValueError):
        PiecewiseBrownianTarget(((5.0, 1.0),))


def test_fixed_is_the_tracking_twin_and_adaptive_is_it_with_its_swaps(tables):
    table, _ = load_default_tracking_table()
    law = TrackingLaw(table, 'linear', 1.0)
    fixed = adaptive_twin_run(tables, 1.0, DURATION_S, seed=7, mode='fixed')
    twin = tracking_twin_run(law, duration=DURATION_S, seed=7, target_noise=1.0)
    assert fixed.turn_rate.tolist() == twin.turn_rate.tolist() and fixed.swaps == []
    adaptive = adaptive_twin_run(tables, 1.0, DURATION_S, seed=7, delay=2.0)
    assert len(adaptive.swaps) >= 1
    swaps = [(ns, tables.law(sigma), None) for ns, sigma in adaptive.swaps]
    replay = tracking_twin_run(law, duration=DURATION_S, seed=7, target_noise=1.0,
                               swaps=swaps)
    assert adaptive.turn_rate.tolist() == replay.turn_rate.tolist()
    # the decision waits for 50 triples (5 s at 20 Hz), the table 2 s more
    first_ns, sigma = adaptive.swaps[0]
    assert 7.0 - 1e-9 <= first_ns * 1e-9 <= 9.0 and 0.75 <= sigma <= 1.25
    assert adaptive.turn_rate[:round(7.0 / 0.05)].tolist() == \
        fixed.turn_rate[:round(7.0 / 0.05)].tolist()


def test_a_switching_target_is_followed_and_matched_is_an_oracle(tables):
    pieces = [(0.0, 1.0), (30.0, 5.0)]
    run = adaptive_twin_run(tables, pieces, DURATION_S, seed=5)
    sigmas = [sigma for _, sigma in run.swaps]
    assert len(sigmas) >= 2 and sigmas[0] < 1.3 and sigmas[-1] > 3.5
    assert all(ns * 1e-9 > 30.0 for ns, sigma in run.swaps if sigma > 3.5)
    matched = adaptive_twin_run(tables, pieces, DURATION_S, seed=5, mode='matched')
    assert [(round(ns * 1e-9, 6), sigma) for ns, sigma in matched.swaps] == [(30.0, 5.0)]
    assert matched.solved_for[0] == 1.0
    with pytest.raises(ValueError, match='mode'):
        adaptive_twin_run(tables, 1.0, 1.0, mode='oracle')


def test_the_campaign_scenario_reports_the_adaptation():
    from sdc_guidance.app.campaign.scenarios import SCENARIOS
    scenario = SCENARIOS['adaptive-tracking']
    point = {**scenario.parameters, 'target_noise': 1.0, 'delay': 0.0}
    seed = np.random.SeedSequence(11)
    raw = {law: scenario.simulate(law, point, 2, DURATION_S, seed, None)
           for law in scenario.laws}
    adaptive = scenario.per_run(raw['adaptive'], point, DURATION_S)
    fixed = scenario.per_run(raw['fixed'], point, DURATION_S)
    assert np.all(adaptive['swaps'] >= 1) and np.all(fixed['swaps'] == 0)
    assert np.all(np.abs(adaptive['table_ratio'] - 1.0) <= 0.25)
    assert np.all(adaptive['estimate_within_25'])
    assert np.all(fixed['table_ratio'] == 5.0)
    assert np.all(np.isnan(adaptive['rms_before_switch']))      # no switch: no phases
    switching = {**point, 'switch_time': 30.0, 'target_noise_after': 5.0}
    phases = scenario.per_run(scenario.simulate('matched', switching, 1, DURATION_S, seed,
                                                None), switching, DURATION_S)
    assert phases['swaps'][0] == 1 and np.isfinite(phases['rms_after_switch'][0])
    assert np.isnan(phases['rms_before_switch'][0])   # steady_start 30 = the switch: empty
    with pytest.raises(ValueError, match='delay'):
        scenario.check({**point, 'delay': -1.0})


def test_the_switching_curve_steepens_with_sigma(tables):
    from sdc_guidance.app.policy_shape import shape_numbers
    calm, erratic = (shape_numbers(tables.law(s)) for s in (1.0, 10.0))
    assert calm['saturated'] > 0.95 and erratic['saturated'] > 0.95      # bang-bang
    # an erratic target: the policy turns in from farther ahead and out sooner behind
    assert erratic['switch_ahead'] > calm['switch_ahead'] + 3.0
    assert erratic['switch_behind'] < calm['switch_behind'] - 3.0
    assert abs(calm['switch_abeam'] - 50.0) <= 1.0
