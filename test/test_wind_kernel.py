"""The compiled wind Monte Carlo equals the NumPy reference on the same noise.

Both backends of :func:`simulate_wind` draw the same random numbers from the same seed (a
block of ``NOISE_BLOCK`` steps at a time; the cases run over many blocks, with runs hitting
within them and a last, partial block), so hitting times (s) and recorded positions (m) must
agree to 1e-12, with the same runs hitting,
the same first-pass flags and the same work (vehicle-steps).  Covered: the shipped W1 and W2
tables (nearest and multilinear, r beyond r_max where the far law steers, starts inside the
disc), a synthetic W1 table with random controls (a wrong cell or weight shows at once), GPP
and GPN, the Brownian bridge on and off, and several seeds.
"""
import numpy as np
import pytest

from sdc_guidance.mca.grid import Grid
from sdc_guidance.models.wind import WindW1Parameters, WindW2Parameters
from sdc_guidance.policy.table import PolicyTable
from sdc_guidance.policy.wind_law import AnalyticWindLaw, TableWindLaw, load_default_wind_table
from sdc_guidance.sim import backend as mc_backend
from sdc_guidance.sim.wind_run import simulate_wind

pytest.importorskip('numba')
if mc_backend.numba_problem() is not None:      # an older numba: the NumPy path runs
    pytest.skip(mc_backend.numba_problem(), allow_module_level=True)

TOLERANCE = 1e-12


@pytest.fixture(scope='module')
def tables():
    w1 = load_default_wind_table('wind_w1')[0]
    # same parameters and axes as the shipped W1 table, random controls in [-1, 1]
    control = np.random.default_rng(3).uniform(-1.0, 1.0, w1.grid.shape)
    rough = PolicyTable(grid=Grid(list(w1.grid.axes)), control=control, value=w1.value,
                        control_set=w1.control_set, problem=w1.problem,
                        parameters=w1.parameters, solver={})
    return {'w1': w1, 'w2': load_default_wind_table('wind_w2')[0], 'w1_rough': rough}


def _starts(ndim: int, n: int, seed: int, r_max: float) -> np.ndarray:
    """Random starts from inside the disc to beyond the table's r_max."""
    rng = np.random.default_rng(seed)
    rows = [rng.uniform(0.05, r_max + 1.0, n), rng.uniform(-np.pi, np.pi, n)]
    if ndim == 3:
        rows.append(rng.uniform(-np.pi, np.pi, n))
    rows[0][:3] = 0.05, 0.09, r_max + 0.5            # two inside the disc, one beyond r_max
    return np.stack(rows)


def _assert_equal(reference, compiled):
    hit = reference.hit
    np.testing.assert_array_equal(hit, compiled.hit)
    assert np.max(np.abs(reference.hitting_time[hit] - compiled.hitting_time[hit]),
                  initial=0.0) <= TOLERANCE
    np.testing.assert_array_equal(reference.first_pass, compiled.first_pass)
    assert reference.vehicle_steps == compiled.vehicle_steps
    np.testing.assert_array_equal(np.isnan(reference.x), np.isnan(compiled.x))
    for name in ('x', 'y'):
        a, b = getattr(reference, name), getattr(compiled, name)
        assert np.nanmax(np.abs(a - b), initial=0.0) <= TOLERANCE
    np.testing.assert_array_equal(reference.time, compiled.time)


def _both(law, wind, state, n, **kw):
    return [simulate_wind(law, wind, state, n, backend=backend, **kw)
            for backend in ('numpy', 'compiled')]


CASES = {
    # name: table or analytic law, wind, interpolation, runs, horizon (s), bridge
    'w1_nearest': ('w1', WindW1Parameters(), 'nearest', 300, 20.0, True),
    'w1_linear': ('w1', WindW1Parameters(), 'linear', 300, 20.0, True),
    'w1_rough_linear': ('w1_rough', WindW1Parameters(), 'linear', 200, 5.0, True),
    'w1_rough_nearest_no_bridge': ('w1_rough', WindW1Parameters(), 'nearest', 200, 5.0, False),
    'w2_nearest': ('w2', WindW2Parameters(), 'nearest', 150, 15.0, False),
    'w2_linear': ('w2', WindW2Parameters(), 'linear', 150, 15.0, False),
    'gpp_gusty': ('gpp', WindW1Parameters(wind_intensity=0.5), None, 300, 10.0, True),
    'gpn': ('gpn', WindW2Parameters(), None, 150, 15.0, False),
}


@pytest.mark.parametrize('seed', [1, 2])
@pytest.mark.parametrize('name', list(CASES))
def test_compiled_equals_numpy(tables, name, seed):
    source, wind, interpolation, n, horizon, bridge = CASES[name]
    if source in ('gpp', 'gpn'):
        law = AnalyticWindLaw(source)
        r_max = 3.0
    else:
        law = TableWindLaw(tables[source], interpolation)
        r_max = law.r_max
    ndim = 3 if isinstance(wind, WindW2Parameters) else 2
    state = _starts(ndim, n, seed, r_max)
    reference, compiled = _both(law, wind, state, n, horizon=horizon, seed=seed, record=25,
                                bridge=bridge)
    _assert_equal(reference, compiled)
    # the scenario exercises what it claims: hits in flight (most of them but with the rough
    # table, which mostly flies on to the horizon), starts beyond r_max and inside the disc
    assert np.any(compiled.hitting_time > 0.0)
    assert 'rough' in name or compiled.hit.mean() > 0.5
    assert np.any(state[0] > r_max) and np.any(compiled.hitting_time == 0.0)


def test_single_start_broadcast_and_record_all(tables):
    law = TableWindLaw(tables['w1'])
    reference, compiled = _both(law, WindW1Parameters(), (0.5, -0.45), 64, horizon=30.0,
                                seed=7, record=64)
    _assert_equal(reference, compiled)


def test_auto_falls_back_and_compiled_refuses(tables):
    opp = AnalyticWindLaw('opp')
    auto = simulate_wind(opp, WindW1Parameters(), (1.0, 0.5), 50, horizon=5.0, seed=1)
    reference = simulate_wind(opp, WindW1Parameters(), (1.0, 0.5), 50, horizon=5.0, seed=1,
                              backend='numpy')
    _assert_equal(reference, auto)
    with pytest.raises(ValueError, match=r"AnalyticWindLaw\('opp'\)"):
        simulate_wind(opp, WindW1Parameters(), (1.0, 0.5), 50, backend='compiled')
    # a W2 table in W1 wind is the NumPy path's error, whichever backend is asked for
    with pytest.raises(ValueError):
        simulate_wind(TableWindLaw(tables['w2']), WindW1Parameters(), (1.0, 0.5, 0.0), 5)
