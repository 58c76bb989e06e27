"""Policy-table files (save, load, validation) and the tracker's table-backed feedback law."""
from __future__ import annotations

import json

import numpy as np
import pytest

from sdc_guidance.mca.grid import Axis, Boundary, Grid
from sdc_guidance.models.tracking import TrackingParameters, tracking_problem
from sdc_guidance.policy.solve import compute_table
from sdc_guidance.policy.table import FORMAT_VERSION, PolicyTable, PolicyTableError
from sdc_guidance.policy.tracking_law import Regime, TrackingLaw

PARAMS = TrackingParameters(n_r=41, n_phi=32)


@pytest.fixture(scope='module')
def table() -> PolicyTable:
    """A real (coarse) tracking table, epsilon = 0."""
    return compute_table(tracking_problem(PARAMS))


@pytest.fixture
def absorbing_table() -> PolicyTable:
    """A synthetic table with NaN controls (absorbing cells) and a 3-D grid."""
    grid = Grid([Axis('x', 0.0, 1.0, 5, Boundary.ABSORBING, Boundary.REFLECTIVE, 'm'),
                 Axis.periodic_angle('th', 6), Axis('tau', 0.0, 60.0, 4, unit='s')])
    rng = np.random.default_rng(0)
    control = rng.uniform(-1, 1, grid.shape)
    control[0] = np.nan
    return PolicyTable(grid=grid, control=control, value=rng.normal(size=grid.shape),
                       control_set=np.linspace(-1, 1, 5), problem='synthetic',
                       parameters={'speed': 1.0, 'name_like': 3}, solver={'method': 'test'})


def _rewrite(path, **changes):
    """Rewrite an npz file with some entries replaced (None deletes), keeping the rest."""
    with np.load(path, allow_pickle=False) as data:
        contents = {k: data[k] for k in data.files}
    for key, value in changes.items():
        if value is None:
            del contents[key]
        else:
            contents[key] = value
    np.savez_compressed(path, **contents)


def _assert_tables_equal(a: PolicyTable, b: PolicyTable) -> None:
    assert a.grid == b.grid
    np.testing.assert_array_equal(a.control, b.control)   # NaNs compare equal here
    np.testing.assert_array_equal(a.value, b.value)
    np.testing.assert_array_equal(a.control_set, b.control_set)
    assert a.problem == b.problem
    assert a.parameters == b.parameters
    assert a.solver == b.solver
    assert a.created == b.created
    assert a.checksum() == b.checksum()


# ---------------------------------------------------------------------------------------------
# file format
# ---------------------------------------------------------------------------------------------
def test_round_trip_keeps_every_field(table, tmp_path):
    path = table.save(tmp_path / 'tracking')
    assert path.endswith('tracking.npz')
    loaded = PolicyTable.load(path)
    _assert_tables_equal(table, loaded)
    assert loaded.solver['converged'] and loaded.solver['residual'] <= 1e-6
    assert loaded.parameters['speed'] == 10.0 and loaded.parameters['max_turn_rate'] == 1.0


def test_round_trip_with_nan_controls_and_three_axes(absorbing_table, tmp_path):
    loaded = PolicyTable.load(absorbing_table.save(tmp_path / 'synthetic.npz'))
    _assert_tables_equal(absorbing_table, loaded)
    assert np.all(np.isnan(loaded.control[0]))
    assert loaded.grid.axes[0].lower_boundary is Boundary.ABSORBING


def test_checksum_detects_modified_value(table, tmp_path):
    path = table.save(tmp_path / 't.npz')
    value = table.value.copy()
    value[7, 3] += 1e-3
    _rewrite(path, value=value)                     # old checksum kept
    with pytest.raises(PolicyTableError, match='checksum'):
        PolicyTable.load(path)


def test_checksum_detects_modified_metadata(table, tmp_path):
    path = table.save(tmp_path / 't.npz')
    meta = table.metadata()
    meta['parameters'] = dict(meta['parameters'], target_noise=6.0)
    _rewrite(path, metadata=np.array(json.dumps(meta, sort_keys=True)))
    with pytest.raises(PolicyTableError, match='checksum'):
        PolicyTable.load(path)


def test_unknown_format_version_refused(table, tmp_path):
    path = table.save(tmp_path / 't.npz')
    meta = table.metadata()
    meta['format_version'] = FORMAT_VERSION + 1
    _rewrite(path, metadata=np.array(json.dumps(meta, sort_keys=True)))
    with pytest.raises(PolicyTableError, match=f'format version {FORMAT_VERSION + 1}'):
        PolicyTable.load(path)


@pytest.mark.parametrize('key', ['value', 'control', 'control_set', 'checksum', 'metadata'])
def test_missing_array_refused(table, tmp_path, key):
    path = table.save(tmp_path / 't.npz')
    _rewrite(path, **{key: None})
    with pytest.raises(PolicyTableError, match=f"lacks '{key}'"):
        PolicyTable.load(path)


def test_missing_file_refused(tmp_path):
    missing = tmp_path / 'nowhere' / 'table.npz'
    with pytest.raises(PolicyTableError, match='does not exist') as info:
        PolicyTable.load(missing)
    assert str(missing) in str(info.value)


def test_not_an_npz_refused(tmp_path):
    path = tmp_path / 'junk.npz'
    path.write_text('not a zip file')
    with pytest.raises(PolicyTableError, match='not a readable .npz'):
        PolicyTable.load(path)


@pytest.mark.parametrize('axis_key, points', [
    ('axis_r', lambda p: p + 0.5),                 # shifted
    ('axis_phi', lambda p: p[:-1]),                # one point short
])
def test_axis_points_mismatch_refused(table, tmp_path, axis_key, points):
    path = table.save(tmp_path / 't.npz')
    with np.load(path) as data:
        stored = data[axis_key]
    _rewrite(path, **{axis_key: points(stored)})
    name = axis_key[len('axis_'):]
    with pytest.raises(PolicyTableError, match=f"axis '{name}' points do not match"):
        PolicyTable.load(path)


def test_constructor_rejects_bad_arrays(table):
    with pytest.raises(PolicyTableError, match='shape'):
        PolicyTable(grid=table.grid, control=table.control[:-1], value=table.value,
                    control_set=table.control_set, problem='x', parameters={}, solver={})
    with pytest.raises(PolicyTableError, match='leaves the range'):
        PolicyTable(grid=table.grid, control=table.control * 2, value=table.value,
                    control_set=table.control_set, problem='x', parameters={}, solver={})
    bad = table.value.copy()
    bad[0, 0] = np.inf
    with pytest.raises(PolicyTableError, match='non-finite'):
        PolicyTable(grid=table.grid, control=table.control, value=bad,
                    control_set=table.control_set, problem='x', parameters={}, solver={})


# ---------------------------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------------------------
def test_check_parameters_refuses_mismatched_speed(table):
    with pytest.raises(PolicyTableError, match='speed') as info:
        table.check_parameters({'target_noise': 5.0, 'speed': 12.0})
    assert '10' in str(info.value) and '12' in str(info.value)


def test_check_parameters_accepts_matching(table):
    table.check_parameters({'speed': 10.0, 'target_noise': 5.0, 'nominal_distance': 50.0,
                            'max_turn_rate': 1.0, 'control_penalty': 0.0})
    table.check_parameters({'speed': 10.0 * (1 + 1e-9)})  # within rtol


def test_check_parameters_refuses_unknown_name(table):
    with pytest.raises(PolicyTableError, match='wind_speed'):
        table.check_parameters({'wind_speed': 0.5})


# ---------------------------------------------------------------------------------------------
# TrackingLaw
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize('method', ['linear', 'nearest'])
def test_inside_domain_commands_are_table_lookups(table, method):
    law = TrackingLaw(table, interpolation=method)
    rng = np.random.default_rng(1)
    r = rng.uniform(PARAMS.r_min, PARAMS.r_max, 400)
    phi = rng.uniform(-3 * np.pi, 3 * np.pi, 400)
    r[:2] = [PARAMS.r_min, PARAMS.r_max]       # the bounds belong to the table
    u, regime = law.command(r, phi)
    np.testing.assert_array_equal(regime, Regime.TABLE)
    np.testing.assert_array_equal(u, table.control_at(np.stack([r, phi]), method))
    assert np.mean(np.abs(u) > 0.5) > 0.5     # the table is not trivially zero
    # on grid nodes both methods read the stored control
    rr, pp = np.meshgrid(*[a.points for a in table.grid.axes], indexing='ij')
    np.testing.assert_allclose(law.command(rr, pp)[0], table.control, atol=1e-12)


def test_command_from_positions_matches_relative_state(table):
    law = TrackingLaw(table)
    # vehicle at the origin heading +x, target 50 m away on the left (+y): phi = +pi/2
    u_pos, regime = law.command_from_positions(0.0, 0.0, 0.0, 0.0, 50.0)
    u_rel, _ = law.command(50.0, np.pi / 2)
    assert regime == Regime.TABLE and u_pos == u_rel


def test_beyond_r_max_approaches_the_target(table):
    """dphi/dt = (v/r) sin phi - u: to bring a small phi > 0 to 0 the law must turn left
    (u > 0), and right for phi < 0."""
    law = TrackingLaw(table)
    phi = np.array([0.05, 0.3, 2.0, -0.05, -0.3, -2.0, 0.0])
    u, regime = law.command(np.full(phi.shape, PARAMS.r_max + 5.0), phi)
    np.testing.assert_array_equal(regime, Regime.APPROACH)
    assert np.all(u[:3] > 0) and np.all(u[3:6] < 0) and u[6] == 0.0
    np.testing.assert_allclose(u[[2, 5]], [1.0, -1.0])        # saturated far off the bearing
    # the closed loop really reduces |phi|: dphi/dt has the opposite sign of phi
    dphi = PARAMS.speed / (PARAMS.r_max + 5.0) * np.sin(phi[:6]) - u[:6]
    assert np.all(np.sign(dphi) == -np.sign(phi[:6]))


def test_below_r_min_evades(table):
    """Too close: turn away from the target, i.e. drive phi toward pi (u < 0 for small phi > 0)."""
    law = TrackingLaw(table)
    phi = np.array([0.05, 1.0, -0.05, -1.0, np.pi - 0.05, -np.pi + 0.05])
    u, regime = law.command(np.full(phi.shape, PARAMS.r_min - 2.0), phi)
    np.testing.assert_array_equal(regime, Regime.EVADE)
    assert u[0] < 0 and u[1] < 0 and u[2] > 0 and u[3] > 0
    assert u[4] < 0 and u[5] > 0               # near pi: small correction, still toward pi
    assert np.all(np.abs(u[4:]) < 1.0)
    dphi = PARAMS.speed / (PARAMS.r_min - 2.0) * np.sin(phi) - u
    assert np.all(np.sign(dphi) == np.sign(phi))               # |phi| grows toward pi


@pytest.mark.parametrize('method', ['linear', 'nearest'])
@pytest.mark.parametrize('max_turn_rate', [None, 0.4])
def test_commands_bounded_and_finite(table, method, max_turn_rate):
    law = TrackingLaw(table, interpolation=method, max_turn_rate=max_turn_rate)
    bound = 1.0 if max_turn_rate is None else max_turn_rate
    rng = np.random.default_rng(2)
    r = np.concatenate([rng.uniform(0.0, 200.0, 2000), [0.0, 1e-12, 1e9, 10.0, 90.0]])
    phi = np.concatenate([rng.uniform(-50.0, 50.0, 2000), [0.0, np.pi, -np.pi, 1e6, -1e6]])
    u, regime = law.command(r, phi)
    assert np.all(np.isfinite(u))
    assert np.all(np.abs(u) <= bound)
    assert np.any(np.abs(u) == bound)
    assert set(np.unique(regime)) == {Regime.TABLE, Regime.APPROACH, Regime.EVADE}
    # scalars in, scalars out
    u0, reg0 = law.command(50.0, 0.3)
    assert np.shape(u0) == () and np.isfinite(u0)


def test_law_rejects_bad_configuration(table, absorbing_table):
    with pytest.raises(ValueError, match='interpolation'):
        TrackingLaw(table, interpolation='cubic')
    with pytest.raises(PolicyTableError, match=r'axes \(r, phi\)'):
        TrackingLaw(absorbing_table)
