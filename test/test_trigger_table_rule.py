"""The §3.4 self-trigger rule for policy tables (dissertation eq. 3.21, Fig. 3.3).

Checked against a literal re-implementation of the dissertation's graph (explicit node †, heap-based
Dijkstra over a dictionary of edges) on a small tracking table, for positivity on the shipped
tracker table, for the terminal cells of a first-exit problem, and in closed loop: a tracker
that updates only at the scheduled times.
"""
import heapq
import math

import numpy as np
import pytest

from sdc_guidance.mca.grid import Axis, Boundary, Grid
from sdc_guidance.mca.problem import ControlledDiffusion
from sdc_guidance.mca.transitions import upwind_probabilities
from sdc_guidance.models.tracking import TrackingParameters, tracking_problem
from sdc_guidance.policy.defaults import load_default_tracking_table
from sdc_guidance.policy.solve import compute_table
from sdc_guidance.policy.table import PolicyTableError
from sdc_guidance.policy.tracking_law import TrackingLaw
from sdc_guidance.sim.targets import BrownianTarget
from sdc_guidance.sim.tracking_run import simulate_tracking
from sdc_guidance.trigger.schedule import UpdateSchedule, self_triggered_tracking
from sdc_guidance.trigger.table_rule import TableTrigger, problem_for_table


@pytest.fixture(scope='module')
def small():
    """A coarse tracking table (21 x 16 cells, 5 controls): solved in well under a second."""
    problem = tracking_problem(TrackingParameters(n_r=21, n_phi=16, n_controls=5))
    return problem, compute_table(problem, coarse_levels=0)


@pytest.fixture(scope='module')
def shipped():
    table, _ = load_default_tracking_table()
    return problem_for_table(table), table


def reference_interval(problem, table, state, control, tolerance):
    """The dissertation's construction, literally: nodes = grid cells + '†'; edges cell -> adjacent
    cell of length dt(cell, control) where the chain can move; zero-length edges to '†' from
    cells meeting (3.21) (not from the start cell) and from terminal cells."""
    grid = problem.grid
    h = grid.spacing
    V, U = table.value, table.control

    def wrap(index):
        out = []
        for i, axis in zip(index, grid.axes):
            if axis.periodic:
                out.append(i % axis.n)
            elif 0 <= i < axis.n:
                out.append(i)
            else:
                return None
        return tuple(out)

    def inward(index):
        """Reflective boundary cells stand for their inward neighbour (as in the chain)."""
        out = list(index)
        for d, axis in enumerate(grid.axes):
            if axis.lower_boundary is Boundary.REFLECTIVE and out[d] == 0:
                out[d] = 1
            if axis.upper_boundary is Boundary.REFLECTIVE and out[d] == axis.n - 1:
                out[d] = axis.n - 2
        return tuple(out)

    def point(index):
        return np.array([[axis.points[i]] for axis, i in zip(grid.axes, index)])

    def f(index, u):
        return np.asarray(problem.drift(point(index), np.array([[u]])), float).reshape(-1)

    start = inward(tuple(int(np.rint((s - a.lower) / a.spacing)) % a.n if a.periodic else
                         int(np.clip(np.rint((s - a.lower) / a.spacing), 0, a.n - 1))
                         for s, a in zip(state, grid.axes)))
    counter = iter(range(10**9))     # heap tie-breaker: nodes themselves do not compare
    dist, heap, done = {start: 0.0}, [(0.0, next(counter), start)], set()
    while heap:
        d, _, node = heapq.heappop(heap)
        if node == '†':
            return d
        if node in done:
            continue
        done.add(node)
        # (3.21) with central differences of V, the table's control at the cell
        grad = np.array([(V[wrap(tuple(i + (k == j) for k, i in enumerate(node)))] -
                          V[wrap(tuple(i - (k == j) for k, i in enumerate(node)))]) / (2 * h[j])
                         for j in range(grid.ndim)])
        u_star = U[node]
        lhs = (f(node, control) - f(node, u_star)) @ grad
        k = float(np.asarray(problem.running_cost(point(node), np.array([[u_star]]))).ravel()[0])
        if node != start and lhs >= k + tolerance:
            heapq.heappush(heap, (d, next(counter), '†'))
            continue
        drift = f(node, control)[:, None, None]
        diffusion = np.asarray(problem.diffusion(point(node), np.array([[control]])), float)
        p, dt = upwind_probabilities(drift, diffusion.reshape(-1, 1, 1), h, problem.max_interval)
        for j in range(grid.ndim):
            for sign, move in ((1, 2 * j), (-1, 2 * j + 1)):
                if p[0, 0, move] <= 0:
                    continue
                nxt = wrap(tuple(i + sign * (k == j) for k, i in enumerate(node)))
                if nxt is None:
                    continue
                nxt = inward(nxt)
                if nxt == node:
                    continue
                nd = d + float(dt[0, 0])
                if nd < dist.get(nxt, math.inf):
                    dist[nxt] = nd
                    heapq.heappush(heap, (nd, next(counter), nxt))
    return math.inf


@pytest.mark.parametrize('tolerance', [0.0, 50.0])
def test_matches_literal_construction_of_the_seed(small, tolerance):
    problem, table = small
    trigger = TableTrigger(problem, table, tolerance=tolerance)
    law = TrackingLaw(table, 'linear')
    rng = np.random.default_rng(4)
    for _ in range(25):
        state = np.array([rng.uniform(12.0, 88.0), rng.uniform(-np.pi, np.pi)])
        # the law's own (interpolated) command, and an arbitrary held command
        for control in (float(law.command(*state)[0]), float(rng.uniform(-1.0, 1.0))):
            expected = reference_interval(problem, table, state, control, tolerance)
            got = trigger.interval(state, control)
            assert got == pytest.approx(expected, rel=1e-12, abs=0), (state, control)


def test_interval_positive_and_at_least_the_time_in_the_first_cell(shipped):
    """The dissertation's argument: the path to † leaves the start cell, which takes dt(x̄, ū) >
    0."""
    problem, table = shipped
    trigger = TableTrigger(problem, table, tolerance=0.0, horizon=5.0)
    law = TrackingLaw(table, 'linear')
    rng = np.random.default_rng(5)
    h = problem.grid.spacing
    for _ in range(60):
        state = np.array([rng.uniform(10.0, 90.0), rng.uniform(-np.pi, np.pi)])
        control = float(law.command(*state)[0]) if rng.random() < 0.5 else \
            float(rng.uniform(-1, 1))
        decision = trigger.decide(state, control)
        cell = np.unravel_index(decision.start_cell, problem.grid.shape)
        cell = (min(max(cell[0], 1), problem.grid.shape[0] - 2), cell[1])   # reflective r
        axes = problem.grid.axes
        x = np.array([[axes[0].points[cell[0]]], [axes[1].points[cell[1]]]])
        _, dt = upwind_probabilities(problem.drift(x, np.array([[control]])),
                                     problem.diffusion(x, np.array([[control]])), h)
        assert decision.first_interval == pytest.approx(float(dt[0, 0]), rel=1e-12)
        assert decision.first_interval > 0
        assert decision.interval >= decision.first_interval


def test_larger_tolerance_never_shortens_the_interval(shipped):
    problem, table = shipped
    law = TrackingLaw(table, 'linear')
    triggers = [TableTrigger(problem, table, tolerance=t, horizon=5.0) for t in (0, 30, 100)]
    rng = np.random.default_rng(6)
    for _ in range(20):
        state = np.array([rng.uniform(30.0, 70.0), rng.uniform(-np.pi, np.pi)])
        control = float(law.command(*state)[0])
        intervals = [t.interval(state, control) for t in triggers]
        assert intervals == sorted(intervals)
    # the dissertation's rule (tolerance 0) at the standoff circle: the cost k = (r - d)^2 vanishes
    # at r = d, so one cell on asks for an update (why the tracker's default is 100 m^2)
    state = np.array([50.0, 1.5])
    control = float(law.command(*state)[0])
    assert triggers[0].interval(state, control) < 0.02 < triggers[2].interval(state, control)


def _first_exit_problem():
    """1-D: dx = u dt + 0.1 dw on [0, 1], absorbing (the target) at 0, reflective at 1,
    minimum expected time (k = 1, beta = 0)."""
    grid = Grid([Axis('x', 0.0, 1.0, 21, Boundary.ABSORBING, Boundary.REFLECTIVE, 'm')])
    return ControlledDiffusion(
        grid=grid, controls=np.array([-1.0, 0.0, 1.0]),
        drift=lambda x, u: np.broadcast_to(u, (u.shape[0], x.shape[1]))[None],
        diffusion=lambda x, u: np.full((1, 1, x.shape[1]), 0.01),
        running_cost=lambda x, u: np.ones((u.shape[0], x.shape[1])), discount=0.0,
        name='first_exit_1d')


def test_terminal_cells_are_sinks_in_a_first_exit_problem():
    """With (3.21) switched off (huge tolerance) the only sink is the target set, so the
    interval is the time the chain needs to walk straight into it: the sum of the intervals
    of the cells it leaves (stochastic shortest path, the dissertation's §3.4)."""
    problem = _first_exit_problem()
    table = compute_table(problem, coarse_levels=0)
    trigger = TableTrigger(problem, table, tolerance=1e9)
    h = problem.grid.spacing[0]
    for control in (-1.0, 0.0, 0.5):
        # |f| / h + g^2 / h^2 is the same on every cell: dt = 1 / (|u| / h + 0.01 / h^2)
        dt = 1.0 / (abs(control) / h + 0.01 / h ** 2)
        for k in (1, 5, 13):
            decision = trigger.decide([k * h], control)
            assert decision.interval == pytest.approx(k * dt, rel=1e-12)
            assert decision.sink_cell == 0
    # the start cell in the target set: nothing left to hold for
    assert trigger.interval([0.0], -1.0) == math.inf


def test_problem_for_table_and_mismatches(small, shipped):
    problem, table = shipped
    assert problem.grid.to_list() == table.grid.to_list()
    with pytest.raises(PolicyTableError, match='grid'):
        TableTrigger(small[0], table)
    other = small[1]
    other.problem = 'formation'
    with pytest.raises(PolicyTableError, match='no self-trigger rule'):
        problem_for_table(other)
    other.problem = 'tracking'
    with pytest.raises(ValueError):
        TableTrigger(*small, tolerance=-1.0)


def test_update_schedule_is_conservative():
    """Updates at the last sample no later than the scheduled time (20 Hz samples)."""
    s = UpdateSchedule()
    assert s.due(0.0)
    s.scheduled(0.0, 0.12)
    due = [s.due(k * 0.05) for k in range(1, 5)]
    # 0.05, 0.10 hold; 0.10 + 0.05 > 0.12, so the sample at 0.10 updates
    assert due == [False, True, True, True]
    s.scheduled(0.10, 0.10)
    assert [s.due(t) for t in (0.15, 0.20)] == [False, True]


def test_self_triggered_tracker_holds_commands_between_updates(shipped):
    """Closed loop (ROS-free), 2 runs x 40 s: the command changes only at scheduled updates,
    and at the default tolerance there are several times fewer updates than samples."""
    problem, table = shipped
    law = TrackingLaw(table, 'linear')
    trigger = TableTrigger(problem, table, tolerance=100.0, horizon=1.0)
    controller, counts = self_triggered_tracking(law, trigger, 0.05, 1.0)
    runs = simulate_tracking(controller, BrownianTarget(5.0), 2, 40.0, 10.0, 1.0,
                             initial_distance=50.0, seed=7)
    changes = np.count_nonzero(np.diff(runs.turn_rate, axis=0), axis=0)
    assert np.all(changes < counts['updates'])
    steps = runs.time.size
    # measured 6.0-6.3 per s over 16 runs of 100 s; here over 2 runs of 40 s: < 8 per s
    assert np.all(counts['updates'] < 8.0 * 40.0) and np.all(counts['updates'] > steps / 20)
    assert min(counts['intervals']) > 0
    assert np.all(np.abs(runs.distance[runs.time >= 10] - 50.0).mean(axis=0) < 10.0)


@pytest.mark.slow
def test_self_triggered_tracker_monte_carlo_16_runs(shipped):
    """16 runs x 100 s from 80 m, common random numbers for both loops: the mean distance
    differs by +0.05 m (sd 0.42 m over runs) at 6.1 updates per second against 20 (measured).
    Asserted: the mean difference within 1 m (> 5 standard errors of 0.1 m) and >= 3x fewer
    updates."""
    problem, table = shipped
    law = TrackingLaw(table, 'linear')
    means, rates = [], []
    for trigger in (None, TableTrigger(problem, table, tolerance=100.0, horizon=1.0)):
        controller, counts = self_triggered_tracking(law, trigger, 0.05, 1.0)
        runs = simulate_tracking(controller, BrownianTarget(5.0), 16, 100.0, 10.0, 1.0,
                                 initial_distance=80.0, seed=3)
        means.append(runs.distance.mean(axis=0))
        rates.append(counts['updates'].mean() / 100.0)
    diff = means[1] - means[0]
    assert abs(diff.mean()) < 1.0
    assert rates[0] == pytest.approx(20.01, rel=1e-3) and rates[1] * 3 <= rates[0]


@pytest.mark.slow
def test_self_triggered_twin_paired_monte_carlo(shipped):
    """The DDS scenario (sim.tracking_twin: start at (-80, 0) m, Brownian target, lockstep
    20 Hz), 150 s, seeds 101-124 (not the DDS test's seed 1), each seed run by both loops
    (common random numbers).  Reports the mean and sd of the paired difference of the
    whole-run mean distance and the updates per second; asserts the mean within 1 m (with 5
    standard errors to spare), >= 3x fewer updates, and the sd below 0.35 m, so that
    test_dds_self_trigger.py's single-run 1 m tolerance stays ~3 sd or more.  Measured:
    +0.070 m (sd 0.297 m, SE 0.061 m) at 6.05 updates per second (3.18x fewer at worst); the
    sd is 0.82 / 0.51 / 0.30 / 0.30 m at 50 / 100 / 150 / 200 s (same 24 seeds)."""
    from sdc_guidance.sim.tracking_twin import tracking_twin_run
    problem, table = shipped
    law = TrackingLaw(table, 'linear', 1.0)
    trigger = TableTrigger(problem, table, tolerance=100.0, horizon=1.0)
    seeds, duration = range(101, 125), 150.0
    diff, rate = [], []
    for seed in seeds:
        fixed = tracking_twin_run(law, None, duration, seed)
        triggered = tracking_twin_run(law, trigger, duration, seed)
        diff.append(triggered.mean_distance - fixed.mean_distance)
        rate.append(triggered.updates_per_second / fixed.updates_per_second)
    diff, rate = np.array(diff), np.array(rate)
    mean, sd = diff.mean(), diff.std(ddof=1)
    se = sd / math.sqrt(diff.size)
    print(f'paired difference {mean:+.3f} m (sd {sd:.3f} m, SE {se:.3f} m), updates '
          f'{20.0 * rate.mean():.2f} per s against 20 ({1 / rate.max():.2f}x fewer at worst)')
    assert abs(mean) + 5 * se < 1.0
    assert sd < 0.35
    assert np.all(3.0 * rate <= 1.0)


@pytest.mark.parametrize('model', ['w1', 'w2'])
def test_wind_tables_first_exit_rule(model):
    """The shipped wind tables (dissertation ch. 5, minimum time to the target disc, beta = 0): the
    rule is rebuilt from the table alone, is positive, and the target circle is a sink: from
    the cell next to it, with (3.21) switched off, the loop closes after one interval."""
    from importlib import resources

    from sdc_guidance.policy.table import PolicyTable
    path = str(resources.files('sdc_guidance') / 'data' / f'wind_{model}_default.npz')
    table = PolicyTable.load(path)
    problem = problem_for_table(table)
    trigger = TableTrigger(problem, table, horizon=20.0)
    rng = np.random.default_rng(8)
    ndim = table.grid.ndim
    for _ in range(4 if model == 'w1' else 2):
        state = np.array([rng.uniform(0.3, 3.0)] + list(rng.uniform(-np.pi, np.pi, ndim - 1)))
        control = float(table.control_at(state[:, None], 'nearest')[0])
        decision = trigger.decide(state, control)
        assert decision.interval >= decision.first_interval > 0
    r_axis = table.grid.axes[0]
    near = np.array([r_axis.points[1]] + [0.0] * (ndim - 1))   # phi = 0: heading at the target
    only_target = TableTrigger(problem, table, tolerance=1e9)
    decision = only_target.decide(near, 1.0)
    assert decision.interval == pytest.approx(decision.first_interval, rel=1e-12)
    assert np.unravel_index(decision.sink_cell, table.grid.shape)[0] == 0
