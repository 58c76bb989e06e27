"""Dask distributed is optional (it has no rosdep key on ROS 2 Jazzy): without it a campaign
runs inline and says so in one line; a ``--scheduler`` cannot be reached without it and is
refused in one line with exit code 2."""
from __future__ import annotations

import sys

import pytest
import yaml

from sdc_guidance.app import cli
from sdc_guidance.app.campaign.engine import DASK_MISSING, cluster_client
from sdc_guidance.errors import SchedulerConnectionError


@pytest.fixture
def no_dask(monkeypatch):
    """An interpreter without Dask distributed: importing it raises ImportError."""
    for name in [m for m in sys.modules if m == 'distributed' or m.startswith(
            ('distributed.', 'dask.distributed'))]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, 'dask.distributed', None)
    monkeypatch.setitem(sys.modules, 'distributed', None)
    with pytest.raises(ImportError):
        from dask.distributed import Client  # noqa: F401


def _small_campaign(tmp_path) -> str:
    path = tmp_path / 'c.yaml'
    path.write_text(yaml.safe_dump({
        'scenario': 'tracking', 'laws': ['shipped'], 'runs': 4, 'chunk_runs': 2,
        'duration': 5.0, 'seed': 3, 'table_cache': str(tmp_path / 'tables'),
        'parameters': {'target_noise': [4.0], 'steady_start': 1.0}}))
    return str(path)


def test_without_dask_the_cluster_is_inline_and_says_so_once(no_dask):
    lines = []
    with cluster_client(workers=2, log=lines.append) as client:
        assert client is None
    assert len(lines) == 1 and lines[0].startswith('WARN: Dask distributed is not installed')
    assert "pip install 'dask[distributed]" in lines[0] and 'inline' in lines[0]


def test_without_dask_a_scheduler_is_refused(no_dask):
    with pytest.raises(SchedulerConnectionError, match='not installed'):
        with cluster_client('tcp://127.0.0.1:8786', log=lambda line: None):
            pass


def test_without_dask_the_campaign_command_runs_inline(no_dask, tmp_path, capsys):
    assert cli.main(['campaign', _small_campaign(tmp_path), '--output',
                     str(tmp_path / 'out')]) == 0
    out = capsys.readouterr().out
    assert sum(DASK_MISSING in line for line in out.splitlines()) == 1
    assert (tmp_path / 'out' / 'results.json').is_file()


def test_without_dask_the_scheduler_option_is_one_line_and_exit_2(no_dask, tmp_path, capsys):
    assert cli.main(['campaign', _small_campaign(tmp_path), '--scheduler',
                     'tcp://127.0.0.1:8786', '--output', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('error: --scheduler:') and 'pip install' in err[0]
