"""`sdc-guidance solve | plot | summarize` as a user runs them, and the shipped table."""
import subprocess
import sys

import numpy as np
import pytest
import yaml

from sdc_guidance.models.tracking import tracking_problem
from sdc_guidance.policy.defaults import (DEFAULT_TRACKING, default_tracking_table_path,
                                          load_default_tracking_table)
from sdc_guidance.policy.solve import compute_table
from sdc_guidance.policy.table import PolicyTable
from sdc_guidance.app.resources import config_file


def cli(*args):
    return subprocess.run([sys.executable, '-m', 'sdc_guidance.app.cli', *args],
                          capture_output=True,
                          text=True, timeout=300)


@pytest.fixture
def small_config(tmp_path):
    config = yaml.safe_load(open(config_file('tracking_solve.yaml')))
    config['parameters'].update(n_r=41, n_phi=32, n_controls=11, control_penalty=1.0)
    path = tmp_path / 'small.yaml'
    path.write_text(yaml.safe_dump(config))
    return path


def test_solve_then_plot(small_config, tmp_path, empty_table_store):
    out = tmp_path / 'eps1.npz'
    result = cli('solve', 'tracking', '--config', str(small_config), '--output', str(out))
    assert result.returncode == 0, result.stderr
    assert 'residual' in result.stdout and str(out) in result.stdout
    assert 'iter' in result.stderr  # the tqdm progress bar
    table = PolicyTable.load(out)
    assert table.grid.shape == (41, 32)
    assert table.parameters['control_penalty'] == 1.0
    assert table.solver['residual'] <= 1e-6 and table.solver['converged']
    png = tmp_path / 'fig43.png'
    result = cli('plot', str(out), default_tracking_table_path(), '--output', str(png))
    assert result.returncode == 0, result.stderr
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_solve_refuses_bad_parameters(small_config, tmp_path, empty_table_store):
    config = yaml.safe_load(small_config.read_text())
    config['parameters']['nominal_distance'] = 200.0   # outside [r_min, r_max]
    small_config.write_text(yaml.safe_dump(config))
    result = cli('solve', 'tracking', '--config', str(small_config), '--output',
                 str(tmp_path / 'x.npz'))
    assert result.returncode == 2
    assert 'nominal_distance' in result.stderr
    assert not (tmp_path / 'x.npz').exists()


def test_plot_refuses_a_corrupted_table(tmp_path):
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(b'not a table')
    result = cli('plot', str(bad), '--output', str(tmp_path / 'p.png'))
    assert result.returncode == 2
    assert 'not a readable .npz' in result.stderr


def test_shipped_table_is_the_default_problem_solved_now():
    table, path = load_default_tracking_table()
    assert path == default_tracking_table_path()
    expected = DEFAULT_TRACKING.to_dict()
    assert {k: table.parameters[k] for k in expected} == expected
    fresh = compute_table(tracking_problem(DEFAULT_TRACKING))
    np.testing.assert_allclose(table.value, fresh.value, rtol=0, atol=1e-6)
    assert np.mean(table.control == fresh.control) > 0.999
