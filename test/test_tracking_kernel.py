"""The compiled tracking Monte Carlo equals the NumPy reference on the same noise.

Both backends of :func:`simulate_tracking` draw the same random numbers from the same seed, so
every recorded array must agree to round-off: the bound is 1e-12 (m, rad, rad/s) on every
sample of every run, and the seen flags are identical.  Covered: the shipped continuous table
and synthetic tables with rough random controls (every cell a different command, so a wrong
cell, weight or wrap shows at once), both interpolations, (r, phi) and (r, phi, tau) tables
(tau beyond the table's tau_max included), the approach and evade regimes, Brownian,
sinusoidal and stationary targets, and the four observation processes; and, over the full
200-s horizon, equality bit for bit.
"""
import numpy as np
import pytest

from sdc_guidance.mca.grid import Axis, Boundary, Grid
from sdc_guidance.policy.defaults import load_default_tracking_table
from sdc_guidance.policy.table import PolicyTable
from sdc_guidance.policy.tracking_law import TrackingLaw
from sdc_guidance.sim import backend as mc_backend
from sdc_guidance.sim.observation import (AlternatingObservation, ExponentialObservation,
                                          ObservedOnlyAtStart)
from sdc_guidance.sim.targets import BrownianTarget, SinusoidalTarget, StationaryTarget
from sdc_guidance.sim.tracking_run import simulate_tracking, table_controller

pytest.importorskip('numba')
if mc_backend.numba_problem() is not None:      # an older numba: the NumPy path runs
    pytest.skip(mc_backend.numba_problem(), allow_module_level=True)

TOLERANCE = 1e-12
FIELDS = ('time', 'vehicle_x', 'vehicle_y', 'heading', 'target_x', 'target_y', 'distance',
          'distance_to_last_seen', 'turn_rate')


def _synthetic_table(with_tau: bool, seed: int) -> PolicyTable:
    """A tracking-shaped table, r in [10, 90] m, with random controls in [-1, 1] rad/s."""
    axes = [Axis('r', 10.0, 90.0, 41, unit='m'), Axis.periodic_angle('phi', 36)]
    if with_tau:
        axes.append(Axis('tau', 0.0, 20.0, 11, Boundary.REFLECTIVE, Boundary.REFLECTIVE, 's'))
    grid = Grid(axes)
    control = np.random.default_rng(seed).uniform(-1.0, 1.0, grid.shape)
    return PolicyTable(grid=grid, control=control, value=np.zeros(grid.shape),
                       control_set=np.linspace(-1.0, 1.0, 11), problem='tracking',
                       parameters={'max_turn_rate': 1.0}, solver={})


@pytest.fixture(scope='module')
def tables():
    return {'shipped': load_default_tracking_table()[0],
            'random_2d': _synthetic_table(False, 1), 'random_3d': _synthetic_table(True, 2)}


def _both(law, target, observation=None, n_runs=60, duration=40.0, seed=0, **kw):
    runs = {}
    for backend in ('numpy', 'compiled'):
        runs[backend] = simulate_tracking(table_controller(law), target, n_runs, duration, 10.0,
                                          1.0, observation=observation, seed=seed,
                                          backend=backend, **kw)
    return runs['numpy'], runs['compiled']


def _assert_equal(reference, compiled):
    for name in FIELDS:
        a, b = getattr(reference, name), getattr(compiled, name)
        assert a.shape == b.shape, name
        assert np.all(np.isfinite(b)), name
        assert np.max(np.abs(a - b), initial=0.0) <= TOLERANCE, name
    assert compiled.seen.dtype == bool
    np.testing.assert_array_equal(reference.seen, compiled.seen)


SCENARIOS = {
    # name: table, target, observation, initial distance (m), duration (s), seed
    'brownian_far_approach': ('shipped', BrownianTarget(5.0), None, 120.0, 40.0, 1),
    'brownian_near_evade': ('shipped', BrownianTarget(5.0), None, 3.0, 30.0, 2),
    'sinusoidal': ('shipped', SinusoidalTarget(), None, 80.0, 40.0, 3),
    'holding_last_observation': ('shipped', BrownianTarget(5.0),
                                 ExponentialObservation(0.1, 0.3), 50.0, 60.0, 4),
    'random_2d_alternating': ('random_2d', SinusoidalTarget(4.0),
                              AlternatingObservation(3.0, 2.0), 60.0, 40.0, 5),
    'random_3d_loss': ('random_3d', BrownianTarget(5.0), ExponentialObservation(0.2, 0.3),
                       50.0, 60.0, 6),
    'random_3d_beyond_tau_max': ('random_3d', StationaryTarget(), ObservedOnlyAtStart(),
                                 50.0, 40.0, 7),
}


@pytest.mark.parametrize('interpolation', ['linear', 'nearest'])
@pytest.mark.parametrize('name', list(SCENARIOS))
def test_compiled_equals_numpy(tables, name, interpolation):
    table, target, observation, distance, duration, seed = SCENARIOS[name]
    law = TrackingLaw(tables[table], interpolation)
    reference, compiled = _both(law, target, observation, duration=duration, seed=seed,
                                initial_distance=distance)
    _assert_equal(reference, compiled)
    # the scenario reaches the regime it is named for
    r = compiled.distance_to_last_seen
    if 'approach' in name:
        assert np.any(r > law.r_max)
    if 'evade' in name:
        assert np.any(r < law.r_min)
    if 'loss' in name or 'holding' in name or 'alternating' in name:
        assert 0.1 < compiled.seen.mean() < 0.9
    if 'beyond_tau_max' in name:
        assert compiled.time[-1] > law.tau_max and not compiled.seen[1:].any()


@pytest.mark.parametrize('seed', [11, 12, 13])
def test_seeds_record_every_and_fixed_heading(tables, seed):
    law = TrackingLaw(tables['random_3d'], 'linear', max_turn_rate=0.7)
    reference, compiled = _both(law, BrownianTarget(8.0), ExponentialObservation(0.1, 0.2),
                                n_runs=37, duration=30.0, seed=seed, record_every=7,
                                initial_heading=0.4)
    assert compiled.time.size == int(30.0 / 0.05) // 7 + 1
    _assert_equal(reference, compiled)


def test_auto_uses_the_kernel_only_where_it_applies(tables):
    law = TrackingLaw(tables['shipped'])
    args = (BrownianTarget(5.0), 20, 5.0, 10.0, 1.0)
    plain = lambda r, phi, tau: law.command(r, phi, tau)[0]          # noqa: E731
    # an arbitrary callable runs on the NumPy path under 'auto' ...
    auto = simulate_tracking(plain, *args, seed=3)
    _assert_equal(simulate_tracking(plain, *args, seed=3, backend='numpy'), auto)
    # ... and is refused, with the reason, under 'compiled'
    with pytest.raises(ValueError, match='table_controller'):
        simulate_tracking(plain, *args, backend='compiled')

    class Drifting(BrownianTarget):
        pass
    with pytest.raises(ValueError, match='unknown target model Drifting'):
        simulate_tracking(table_controller(law), Drifting(), 20, 5.0, 10.0, 1.0,
                          backend='compiled')
    with pytest.raises(ValueError, match='backend must be'):
        simulate_tracking(table_controller(law), *args, backend='fast')


def test_environment_default_is_checked(monkeypatch):
    monkeypatch.setenv(mc_backend.BACKEND_ENV, 'gpu')
    with pytest.raises(ValueError, match=mc_backend.BACKEND_ENV):
        mc_backend._default()
    monkeypatch.setenv(mc_backend.BACKEND_ENV, 'NumPy ')
    assert mc_backend._default() == 'numpy'


def test_without_numba_auto_falls_back(tables, monkeypatch):
    """Where the kernel cannot be imported, 'auto' runs the NumPy path and 'compiled' says why."""
    from sdc_guidance.sim import tracking_run

    def missing():
        raise ImportError('No module named numba')
    monkeypatch.setattr(tracking_run, '_kernel', missing)
    law = TrackingLaw(tables['shipped'])
    args = (table_controller(law), BrownianTarget(5.0), 10, 2.0, 10.0, 1.0)
    _assert_equal(simulate_tracking(*args, seed=4, backend='numpy'),
                  simulate_tracking(*args, seed=4))
    with pytest.raises(ImportError, match='needs numba'):
        simulate_tracking(*args, backend='compiled')
    # SDC_GUIDANCE_MONTE_CARLO=numpy: 'auto' never asks for the kernel
    monkeypatch.setattr(mc_backend, 'DEFAULT', 'numpy')
    monkeypatch.setattr(tracking_run, '_kernel', lambda: pytest.fail('kernel imported'))
    _assert_equal(simulate_tracking(*args, seed=4, backend='numpy'),
                  simulate_tracking(*args, seed=4))


@pytest.mark.parametrize('table, observation', [
    ('shipped', None), ('random_3d', ExponentialObservation(0.05, 0.5))])
def test_full_horizon_bit_for_bit(tables, table, observation):
    """200 s at 20 Hz, the horizon of the campaigns: a 1-ulp difference in one bearing grows to
    ~1e-9 m over it through the closed loop, so here the paths must agree in every bit (both
    take arctan2, sin, cos and hypot from sdc_guidance.sim.elementary)."""
    law = TrackingLaw(tables[table], 'linear')
    reference, compiled = _both(law, BrownianTarget(5.0), observation, n_runs=40,
                                duration=200.0, seed=21)
    assert compiled.time[-1] == pytest.approx(200.0)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(reference, name), getattr(compiled, name), name)
    np.testing.assert_array_equal(reference.seen, compiled.seen)


def test_more_runs_than_a_tile(tables):
    """The kernel advances the runs a tile at a time; a second, partial tile changes nothing."""
    from sdc_guidance.sim.tracking_kernel import TILE
    law = TrackingLaw(tables['random_3d'], 'linear')
    reference, compiled = _both(law, BrownianTarget(5.0), ExponentialObservation(0.2, 0.3),
                                n_runs=TILE + 37, duration=10.0, seed=31)
    _assert_equal(reference, compiled)


@pytest.mark.parametrize('brownian, markov', [(True, False), (False, True), (True, True)])
def test_compiled_draws_are_numpys(brownian, markov):
    """The kernel draws the noise itself with numba's Generator on the caller's generator: the
    numbers of NumPy's calls in the NumPy path's order (per step the x normals of every run,
    the y normals, then the uniforms), bit for bit, and the caller's generator left where
    NumPy's calls leave it."""
    from sdc_guidance.sim.tracking_kernel import draw_noise
    n, moves = 300, 7
    compiled, reference = np.random.default_rng(5), np.random.default_rng(5)
    normals, uniforms = np.full((moves + 2, 2, n), np.nan), np.full((moves + 2, n), np.nan)
    draw_noise(compiled, brownian, markov, normals, uniforms, moves)
    for j in range(moves):
        if brownian:
            np.testing.assert_array_equal(normals[j, 0], reference.standard_normal(n))
            np.testing.assert_array_equal(normals[j, 1], reference.standard_normal(n))
        if markov:
            np.testing.assert_array_equal(uniforms[j], reference.random(n))
    assert compiled.bit_generator.state == reference.bit_generator.state
    # rows past ``moves`` and the kinds not drawn stay untouched
    assert np.isnan(normals[moves:]).all() and np.isnan(uniforms[moves:]).all()
    assert np.isnan(normals).all() != brownian and np.isnan(uniforms).all() != markov


def _plain_layout_table() -> PolicyTable:
    """An (r, phi) table whose phi axis is not periodic: a layout without a kernel of its own
    (tracking_kernel.SPECIALIZED), run by run_any_layout."""
    grid = Grid([Axis('r', 10.0, 90.0, 41, unit='m'), Axis('phi', -np.pi, np.pi, 37)])
    control = np.random.default_rng(8).uniform(-1.0, 1.0, grid.shape)
    return PolicyTable(grid=grid, control=control, value=np.zeros(grid.shape),
                       control_set=np.linspace(-1.0, 1.0, 11), problem='tracking',
                       parameters={'max_turn_rate': 1.0}, solver={})


@pytest.mark.parametrize('table, interpolation, n_runs', [
    ('shipped', 'linear', 'tile + 37'), ('random_3d', 'linear', 'tile + 37'),
    ('plain_layout', 'linear', 50), ('plain_layout', 'linear', 'tile + 37')])
def test_specialized_and_generic_layouts(tables, table, interpolation, n_runs):
    """The specialized kernels (the table layout a compile-time constant) and the generic one
    equal the NumPy path, with one tile of runs and with more (the noise of a block is drawn
    for every run before the tiles run)."""
    from sdc_guidance.sim import tracking_kernel
    grid_table = _plain_layout_table() if table == 'plain_layout' else tables[table]
    law = TrackingLaw(grid_table, interpolation)
    layout = tracking_kernel.table_layout(grid_table.grid, tracking_kernel.LINEAR)
    assert (layout in tracking_kernel.SPECIALIZED) == (table != 'plain_layout')
    n = tracking_kernel.TILE + 37 if n_runs == 'tile + 37' else n_runs
    reference, compiled = _both(law, BrownianTarget(5.0), None, n_runs=n, duration=8.0,
                                seed=41)
    _assert_equal(reference, compiled)
