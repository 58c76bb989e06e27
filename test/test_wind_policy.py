"""Wind policy tables (dissertation Figs. 5.4, 5.9): the first-exit solver, the shipped tables,
their
metadata and the table-backed law, and the `sdc-guidance solve | plot` commands for them.

The shipped tables are the dissertation's cases at the dissertation's grids (W1 sigma_W = 0.1: 246 x
252
cells; W2: 50 x 78 x 52 cells; 21 controls each).  The W1 sigma_W = 0.5 table is solved
here (about 2-6 s).
"""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import yaml
from scipy import ndimage

from sdc_guidance.laws import dubins
from sdc_guidance.mca.first_exit import evaluate, proper_policy, reaches_target, solve_first_exit
from sdc_guidance.mca.solver import ConvergenceError, value_iteration
from sdc_guidance.mca.transitions import build_chain
from sdc_guidance.models.wind import WindW1Parameters, WindW2Parameters, w1_problem, w2_problem
from sdc_guidance.policy.defaults import default_tracking_table_path
from sdc_guidance.policy.table import PolicyTable, PolicyTableError
from sdc_guidance.policy.wind_law import (AnalyticWindLaw, TableWindLaw, compute_wind_table,
                                          default_wind_parameters, load_default_wind_table,
                                          load_wind_law)
from sdc_guidance.app.resources import config_file


@pytest.fixture(scope='module')
def w1_table():
    return load_default_wind_table('wind_w1')[0]


@pytest.fixture(scope='module')
def w2_table():
    return load_default_wind_table('wind_w2')[0]


@pytest.fixture(scope='module')
def w1_sigma05():
    return compute_wind_table(WindW1Parameters(wind_intensity=0.5))


def _mesh(table):
    return np.meshgrid(*[a.points for a in table.grid.axes], indexing='ij')


# ---- solver -------------------------------------------------------------------------------------
def test_improper_policy_is_repaired():
    """On the deterministic W2 chain (sigma_theta = 0) 'fly straight' never reaches the
    target from cells heading away: the policy matrix is singular.  proper_policy changes
    only the cells that cannot reach the target, after which the evaluation is finite."""
    problem = w2_problem(WindW2Parameters(direction_intensity=0.0, r_step=0.2, phi_step=0.2,
                                          gamma_step=0.25, n_controls=5))
    chain = build_chain(problem)
    straight = np.full(chain.n_active, 2)                      # u = 0
    reach = reaches_target(chain, straight)
    assert 0.05 < np.mean(~reach) < 0.95
    repaired, changed = proper_policy(chain, straight)
    assert changed == np.sum(~reach)
    np.testing.assert_array_equal(repaired[reach], straight[reach])
    assert reaches_target(chain, repaired).all()
    value = evaluate(chain, repaired, 'direct')
    assert np.all(np.isfinite(value)) and np.all(value > 0)
    with pytest.raises(ConvergenceError, match='singular'):
        evaluate(chain, straight, 'direct')


@pytest.mark.parametrize('model', ['w1', 'w2'])
def test_policy_iteration_matches_value_iteration(model):
    """Coarse grids: value iteration (the dissertation's method) and proper policy iteration agree
    to
    the value-iteration error bound (a stopping residual rho leaves up to rho E[steps])."""
    if model == 'w1':
        problem = w1_problem(WindW1Parameters(r_step=0.1, phi_step=0.1, n_controls=5))
        seed = lambda x: dubins.opp_control(x[0], x[1])          # noqa: E731
    else:
        problem = w2_problem(WindW2Parameters(r_step=0.25, phi_step=0.25, gamma_step=0.3,
                                              n_controls=5))
        seed = lambda x: dubins.opn_control(*x)                  # noqa: E731
    chain, fast = solve_first_exit(problem, seed, tolerance=1e-9, coarse_levels=1, min_cells=100)
    slow = value_iteration(build_chain(problem), tolerance=1e-9)
    assert fast.converged and slow.converged and fast.iterations < 20 < slow.iterations
    np.testing.assert_allclose(fast.value, slow.value, atol=1e-5)


def test_refuses_a_non_converged_solve():
    with pytest.raises(ConvergenceError, match='wind_w1'):
        compute_wind_table(WindW1Parameters(r_step=0.1, phi_step=0.1), tolerance=1e-300)


# ---- shipped tables: metadata and the law -------------------------------------------------------
@pytest.mark.parametrize('model', ['wind_w1', 'wind_w2'])
def test_shipped_tables(model, w1_table, w2_table):
    table = w1_table if model == 'wind_w1' else w2_table
    params = default_wind_parameters(model).to_dict()
    assert table.problem == model
    assert {k: table.parameters[k] for k in params} == params
    assert table.solver['converged'] and table.solver['residual'] <= 1e-6
    assert table.grid.shape == ((246, 252) if model == 'wind_w1' else (50, 78, 52))
    np.testing.assert_array_equal(table.value[0], 0.0)           # V = 0 on the target circle
    assert np.all(np.isnan(table.control[0]))
    assert np.all(table.value[1:] > 0)


def test_law_refuses_mismatching_parameters(w1_table, w2_table, tmp_path):
    TableWindLaw(w1_table, expected={'speed': 1.0, 'min_turn_radius': 1.0,
                                     'wind_intensity': 0.1, 'target_radius': 0.1})
    with pytest.raises(PolicyTableError, match='wind_intensity = 0.1'):
        TableWindLaw(w1_table, expected={'wind_intensity': 0.5})
    with pytest.raises(PolicyTableError, match='wind_speed'):
        TableWindLaw(w2_table, expected={'wind_speed': 0.3})
    with pytest.raises(PolicyTableError, match='direction_intensity'):
        TableWindLaw(w1_table, expected={'direction_intensity': 0.1})   # a W1 table has none
    path = w2_table.save(tmp_path / 'w2.npz')
    with pytest.raises(PolicyTableError, match='speed'):
        load_wind_law(path, expected={'speed': 2.0})
    with pytest.raises(PolicyTableError, match='not a wind policy table'):
        TableWindLaw(PolicyTable.load(default_tracking_table_path()))


def test_tracking_table_still_loads():
    """The wind tables use the existing format (version 1, parameters in the metadata): the
    shipped tracking table is untouched and loads."""
    table = PolicyTable.load(default_tracking_table_path())
    assert table.problem == 'tracking' and table.grid.names == ('r', 'phi')


def test_table_law_edges(w1_table, w2_table):
    law = TableWindLaw(w1_table)
    dr = w1_table.grid.axes[0].spacing
    phi = np.array([0.3, -0.3, 2.0])
    # inside the disc: done; just outside: the first solved ring's control
    np.testing.assert_array_equal(law.command(np.stack([np.full(3, 0.05), phi])), 0.0)
    np.testing.assert_array_equal(law.command(np.stack([np.full(3, 0.1 + 0.3 * dr), phi])),
                                  law.command(np.stack([np.full(3, 0.1 + dr), phi])))
    # beyond r_max: pure pursuit; the time-to-go extends by the straight flight
    far = np.stack([np.full(3, 7.0), phi])
    np.testing.assert_array_equal(law.command(far), dubins.gpp_control(phi))
    np.testing.assert_allclose(law.time_to_go(far) - law.time_to_go(np.stack([np.full(3, 5.0),
                                                                              phi])), 2.0)
    assert law.time_to_go(np.array([0.05, 1.0])) == 0.0
    # time to go toward the target straight ahead: about (r - delta) / v, the wind adds a little
    t = law.time_to_go(np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]]))
    assert np.all(np.diff(t) == pytest.approx(1.0, abs=0.05))
    linear = TableWindLaw(w1_table, interpolation='linear')
    u = linear.command(np.stack([np.full(200, 1.0), np.linspace(-3, 3, 200)]))
    assert np.all(np.abs(u) <= 1) and np.any((np.abs(u) < 1) & (u != 0))
    w2 = TableWindLaw(w2_table)
    assert w2.command(np.zeros((3, 4)) + [[7.0], [0.5], [0.0]]).tolist() == [-1.0] * 4
    assert law.turn_rate(np.array([2.0, 0.5])) == -1.0     # u v / rho_min with v = rho_min = 1


def test_analytic_laws_share_the_interface():
    x1 = np.array([[0.5, 2.0], [0.6, 0.6]])
    np.testing.assert_array_equal(AnalyticWindLaw('opp').command(x1), [1.0, -1.0])
    np.testing.assert_array_equal(AnalyticWindLaw('gpp').command(x1), [-1.0, -1.0])
    assert AnalyticWindLaw('opp').time_to_go(np.array([2.0, 0.0])) == pytest.approx(2.0)
    x2 = np.array([[1.0], [0.5], [np.pi]])
    assert AnalyticWindLaw('gpn').command(x2).shape == (1,)
    assert AnalyticWindLaw('opn').command(x2).shape == (1,)
    with pytest.raises(ValueError, match='rows'):
        AnalyticWindLaw('opn').command(x1)
    with pytest.raises(ValueError, match='must be one of'):
        AnalyticWindLaw('pure_pursuit')


# ---- Fig. 5.4 -----------------------------------------------------------------------------------
def _regions(mask: np.ndarray) -> list[int]:
    """Sizes of the 4-connected regions of a (r, phi) mask, phi periodic, largest first."""
    labels, n = ndimage.label(mask)
    parent = np.arange(n + 1)

    def root(a):
        while parent[a] != a:
            a = parent[a]
        return a
    for a, b in zip(labels[:, 0], labels[:, -1]):
        if a and b:
            parent[root(a)] = root(b)
    roots = np.array([root(k) for k in range(n + 1)])
    sizes = np.bincount(roots[labels[mask]])
    return sorted(sizes[sizes > 0].tolist(), reverse=True)


def test_fig_5_4a_four_bang_bang_regions_near_opp(w1_table):
    """sigma_W = 0.1 (Fig. 5.4a): bang-bang with a singular arc, two regions turning left and
    two turning right, the 'turn away' ones inside OPP's C+- but shifted, as the dissertation says.

    Measured at the dissertation's grid, r in (delta, 3]: 99.1 % of cells at |u| = 1; regions of
    11 880 and 6 252 cells for each sign (plus one tie cell); 85 % of the u = +1 cells with
    phi > 0 lie in C+; agreement with OPP 83 %."""
    R, P = _mesh(w1_table)
    u = w1_table.control
    domain = (R > 0.1) & (R <= 3.0)
    assert np.mean(np.abs(u[domain]) == 1.0) >= 0.98
    singular = domain & (P == 0.0) & (R > 0.5)
    assert np.mean(u[singular] == 0.0) >= 0.9                  # S_0: straight at the target
    for sign in (1.0, -1.0):
        sizes = _regions(domain & (u == sign))
        assert sizes[1] >= 5000, sizes                          # two big regions of each sign
        assert sum(sizes[:2]) >= 0.999 * sum(sizes), sizes
    turn_away = domain & (u == 1.0) & (P > 0)
    c_plus = dubins.in_c_plus(R, P)
    assert np.sum(turn_away & c_plus) >= 0.8 * turn_away.sum()
    opp = dubins.opp_control(R, P)
    assert 0.75 <= np.mean((u == opp)[domain]) <= 0.95         # similar, not identical
    # mirror symmetry u(r, -phi) = -u(r, phi), off the seam phi = pi
    n = u.shape[1]
    mirrored = u[:, (n - np.arange(n)) % n]
    off_seam = domain & (np.abs(P) < np.pi - 1e-9)
    assert np.mean((mirrored == -u)[off_seam]) >= 0.99


def test_fig_5_4b_large_noise_gives_gpp(w1_sigma05):
    """sigma_W = 0.5 (Fig. 5.4b): the policy is GPP (5.5) away from the target -- measured
    99.96 % of the cells with r >= 0.3 m (ten cells from the disc)."""
    assert w1_sigma05.solver['converged']
    R, P = _mesh(w1_sigma05)
    away = R >= 0.3
    agree = w1_sigma05.control[away] == dubins.gpp_control(P[away])
    assert agree.mean() >= 0.99


def test_fig_5_9_w2_slices(w2_table):
    """W2 (Fig. 5.9): tailwind gamma = 0 is GPN but for vestiges; headwind gamma = pi keeps a
    large 'turn away' region, as OPN does; u(r, -phi, -gamma) = -u(r, phi, gamma).

    Measured, r in [0.3, 3]: tailwind agrees with GPN on 99.6 % of cells (8 of 2106 differ),
    headwind on 68 % (674 cells turn away), with OPN on 91 % and 82 %."""
    R, P, G = _mesh(w2_table)
    u = np.sign(w2_table.control)
    gamma = w2_table.grid.axes[2].points
    tail, head = int(np.argmin(np.abs(gamma))), 0
    assert gamma[head] == -np.pi
    band = (R[:, :, 0] >= 0.3) & (R[:, :, 0] <= 3.0)
    gpn = dubins.gpn_control(P, G)
    assert np.mean((u[:, :, tail] == gpn[:, :, tail])[band]) >= 0.98
    away = (u[:, :, head] != gpn[:, :, head]) & band
    assert 400 <= away.sum() <= 0.5 * band.sum()
    opn = dubins.opn_control(R, P, G)
    assert np.mean((u[:, :, head] == opn[:, :, head])[band]) >= 0.75
    n1, n2 = u.shape[1:]
    mirrored = u[:, (n1 - np.arange(n1)) % n1][:, :, (n2 - np.arange(n2)) % n2]
    assert np.mean((mirrored == -u)[1:]) >= 0.99


def test_shipped_w1_table_is_a_fresh_solve(w1_table):
    fresh = compute_wind_table(default_wind_parameters('wind_w1'))
    np.testing.assert_allclose(fresh.value, w1_table.value, atol=1e-6)
    assert np.mean(np.isclose(fresh.control, w1_table.control, atol=0)[1:]) >= 0.999


@pytest.mark.slow
def test_shipped_w2_table_is_a_fresh_solve(w2_table):
    """About 20-100 s on two cores."""
    fresh = compute_wind_table(default_wind_parameters('wind_w2'))
    np.testing.assert_allclose(fresh.value, w2_table.value, atol=1e-5)
    assert np.mean(np.isclose(fresh.control, w2_table.control, atol=0)[1:]) >= 0.999


# ---- command line -------------------------------------------------------------------------------
def cli(*args):
    return subprocess.run([sys.executable, '-m', 'sdc_guidance.app.cli', *args],
                          capture_output=True,
                          text=True, timeout=300)


@pytest.fixture
def small_w1_config(tmp_path):
    config = yaml.safe_load(open(config_file('wind_w1_sigma05_solve.yaml')))
    config['parameters'].update(r_step=0.1, phi_step=0.1, n_controls=5)
    path = tmp_path / 'w1.yaml'
    path.write_text(yaml.safe_dump(config))
    return path


def test_cli_solve_and_plot_wind(small_w1_config, tmp_path, w2_table, empty_table_store):
    out = tmp_path / 'w1.npz'
    result = cli('solve', 'wind-w1', '--config', str(small_w1_config), '--output', str(out))
    assert result.returncode == 0, result.stderr
    assert 'convergence' in result.stdout and 'residual' in result.stdout
    assert 'improvement' in result.stderr                    # the tqdm bar
    table = PolicyTable.load(out)
    assert table.problem == 'wind_w1' and table.parameters['wind_intensity'] == 0.5
    w2 = w2_table.save(tmp_path / 'w2.npz')
    png = tmp_path / 'fig.png'
    result = cli('plot', str(out), str(w2), '--output', str(png), '--gamma', '0', '3.14159')
    assert result.returncode == 0, result.stderr
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    result = cli('plot', str(out), default_tracking_table_path(), '--output', str(png))
    assert result.returncode == 2 and 'wind tables' in result.stderr


def test_cli_refuses_unconverged_and_bad_configs(small_w1_config, tmp_path,
                                                  empty_table_store):
    config = yaml.safe_load(small_w1_config.read_text())
    config['solver']['tolerance'] = 1e-300
    small_w1_config.write_text(yaml.safe_dump(config))
    out = tmp_path / 'x.npz'
    result = cli('solve', 'wind-w1', '--config', str(small_w1_config), '--output', str(out))
    assert result.returncode == 1 and 'not converged, no table written' in result.stderr
    assert not out.exists()
    config['parameters']['wind_speed'] = 0.5               # not a W1 parameter
    small_w1_config.write_text(yaml.safe_dump(config))
    result = cli('solve', 'wind-w1', '--config', str(small_w1_config), '--output', str(out))
    assert result.returncode == 2 and 'wind_speed' in result.stderr
    result = cli('solve', 'wind-w2', '--config', config_file('wind_w1_solve.yaml'))
    assert result.returncode == 2 and "describes problem 'wind-w1'" in result.stderr


def test_shipped_configs_describe_the_shipped_tables():
    for name, model in (('wind_w1_solve.yaml', 'wind_w1'), ('wind_w2_solve.yaml', 'wind_w2')):
        config = yaml.safe_load(open(config_file(name)))
        params = (WindW1Parameters if model == 'wind_w1' else WindW2Parameters)(
            **config['parameters'])
        assert params == default_wind_parameters(model)
    sigma05 = yaml.safe_load(open(config_file('wind_w1_sigma05_solve.yaml')))
    assert WindW1Parameters(**sigma05['parameters']).wind_intensity == 0.5
