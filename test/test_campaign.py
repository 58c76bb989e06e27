"""Campaigns (issue 15): config checks, determinism inline vs Dask, resume, a killed worker.

The determinism checks are exact (bit for bit): every chunk's random stream is fixed by
(master seed, point, chunk) and the aggregate is computed from the stored chunks in a fixed
order, so no tolerance is needed -- any difference is a bug.  The campaigns are tiny
(tens of runs of tens of seconds) because what is tested is the plumbing, not the statistics.
"""
from __future__ import annotations

import json
import os
import signal

import numpy as np
import pytest
import yaml

from sdc_guidance.app import cli
from sdc_guidance.app.campaign.config import CampaignConfigError, parse_campaign
from sdc_guidance.app.campaign.engine import cluster_client, run_campaign
from sdc_guidance.app.campaign.store import ChunkStore
from sdc_guidance.app.campaign.tasks import chunk_seed, expand


def _tracking_config(cache, **changes) -> dict:
    config = {'scenario': 'tracking', 'laws': ['shipped', 'table'], 'runs': 12,
              'chunk_runs': 4, 'duration': 30.0, 'seed': 7, 'table_cache': str(cache),
              'parameters': {'target_noise': [4.0, 6.0], 'n_r': 41, 'n_phi': 32,
                             'steady_start': 10.0}}
    config.update(changes)
    return config


def _shared_store() -> str:
    """The test sessions' shared table store (conftest.py): for campaigns whose tables are not
    under test (solving and storing are test_table_store's and the config tests' subject)."""
    return os.environ['SDC_GUIDANCE_TABLE_STORE']


def _files(folder) -> dict:
    return {name: open(os.path.join(folder, name), 'rb').read()
            for name in ('results.json', 'results.csv', 'differences.csv', 'runs.csv')}


@pytest.fixture(scope='module')
def inline(tmp_path_factory):
    """The reference: the small tracking campaign run inline, without a cluster."""
    root = tmp_path_factory.mktemp('campaign')
    campaign = parse_campaign(_tracking_config(_shared_store()))
    run_campaign(campaign, str(root / 'inline'), None, progress=False)
    return campaign, root, _files(root / 'inline')


@pytest.fixture(scope='module')
def client():
    with cluster_client(workers=2, log=lambda message: None) as c:
        yield c


# ---- config -------------------------------------------------------------------------------------
@pytest.mark.parametrize('change, message', [
    ({'parameters': {'target_sigma': [1.0, 2.0]}}, "unknown parameter 'target_sigma'"),
    ({'parameters': {'target_noise': []}}, "parameter 'target_noise': empty grid"),
    ({'parameters': {'target_noise': {'start': 5.0, 'stop': 1.0, 'step': 1.0}}},
     "parameter 'target_noise': empty grid"),
    ({'laws': ['table', 'gpp']}, "unknown law 'gpp'"),
    ({'scenario': 'trackng'}, "unknown scenario 'trackng'"),
    ({'runs': 0}, "'runs' must be a positive integer"),
    ({'parameters': {'target_noise': 'loud'}}, "parameter 'target_noise' must be a float"),
    ({'parameters': {'n_r': 2}}, 'parameters of the tracking table'),
    ({'extra': 1}, "unknown key 'extra'"),
])
def test_bad_config_is_refused_before_any_task_runs(tmp_path, capsys, change, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(_tracking_config(tmp_path / 'tables', **change)))
    output = tmp_path / 'out'
    assert cli.main(['campaign', str(path), '--workers', '0', '--output', str(output)]) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert len(err.strip().splitlines()) == 1, err       # one line, no traceback
    assert not output.exists()                           # nothing ran, nothing written
    assert not (tmp_path / 'tables').exists()            # no table solved


def test_grid_expands_lists_ranges_and_zipped_lists(tmp_path):
    campaign = parse_campaign({
        'scenario': 'observation-loss', 'runs': 10, 'table_cache': str(tmp_path),
        'parameters': {'loss_rate': [0.01, 0.05], 'recovery_rate': [0.1, 0.5],
                       'target_noise': {'start': 4.0, 'stop': 6.0, 'step': 1.0}},
        'zip': [['loss_rate', 'recovery_rate']]})
    pairs = [(p['loss_rate'], p['recovery_rate'], p['target_noise']) for p in campaign.points]
    assert pairs == [(0.01, 0.1, 4.0), (0.01, 0.1, 5.0), (0.01, 0.1, 6.0),
                     (0.05, 0.5, 4.0), (0.05, 0.5, 5.0), (0.05, 0.5, 6.0)]
    assert campaign.swept == ('loss_rate', 'recovery_rate', 'target_noise')
    with pytest.raises(CampaignConfigError, match='differ in length'):
        parse_campaign({'scenario': 'observation-loss', 'table_cache': str(tmp_path),
                        'parameters': {'loss_rate': [0.01, 0.05], 'recovery_rate': [0.1]},
                        'zip': [['loss_rate', 'recovery_rate']]})


def test_one_table_task_per_distinct_table_and_paired_streams(tmp_path):
    campaign = parse_campaign(_tracking_config(tmp_path))
    tables, chunks = expand(campaign)
    # two sigmas -> two solved tables; the shipped table once, shared by both points
    assert sorted(t.kind for t in tables.values()) == ['shipped-tracking', 'tracking',
                                                       'tracking']
    assert len(chunks) == 2 * 2 * 3
    a, b = campaign.points
    # paired: the stream depends on (seed, point, chunk), not on the law
    draw = [np.random.default_rng(chunk_seed(7, p, k)).random(3) for p in (a, b)
            for k in range(2)]
    assert len({tuple(d) for d in draw}) == 4
    np.testing.assert_array_equal(np.random.default_rng(chunk_seed(7, a, 1)).random(3), draw[1])


# ---- determinism, resume, worker loss -----------------------------------------------------------
def test_two_worker_cluster_equals_inline_bit_for_bit(inline, client, tmp_path):
    campaign, _, reference = inline
    result = run_campaign(campaign, str(tmp_path / 'cluster'), client, progress=False)
    assert _files(tmp_path / 'cluster') == reference
    rows = {(r['point'], r['law']): r for r in result['results']}
    assert rows[(0, 'table')]['metrics']['mean_distance']['runs'] == 12
    assert os.path.isfile(tmp_path / 'cluster' / 'plots' / 'rms_error.png')


def test_interrupted_campaign_resumes_to_the_same_result(inline, tmp_path):
    campaign, _, reference = inline
    folder = str(tmp_path / 'resumed')

    def interrupt(task, done):
        if done == 5:
            raise KeyboardInterrupt      # what Ctrl-C does between two chunks
    with pytest.raises(KeyboardInterrupt):
        run_campaign(campaign, folder, None, progress=False, on_chunk=interrupt)
    assert len(os.listdir(os.path.join(folder, 'chunks'))) == 5
    computed = []
    run_campaign(campaign, folder, None, progress=False,
                 on_chunk=lambda task, done: computed.append(task.key))
    _, chunks = expand(campaign)
    assert len(computed) == len(chunks) - 5              # finished chunks were skipped
    assert _files(folder) == reference


def test_killed_worker_mid_campaign_loses_nothing(inline, client, tmp_path):
    campaign, _, reference = inline
    pids = client.run(os.getpid)
    killed = []

    def kill_one(task, done):
        if not killed:
            pid = next(iter(pids.values()))
            os.kill(pid, signal.SIGKILL)   # the nanny restarts it; its task is re-run
            killed.append(pid)
    folder = str(tmp_path / 'killed')
    run_campaign(campaign, folder, client, progress=False, on_chunk=kill_one)
    assert killed
    assert _files(folder) == reference
    store = ChunkStore(folder)
    assert all(store.has(c) for c in expand(campaign)[1])


# ---- every scenario runs through its simulator ------------------------------------------------
SMALL = {
    'observation-loss': {'laws': ['anticipating', 'holding'], 'duration': 60.0,
                         'parameters': {'n_r': 21, 'n_phi': 16, 'tau_max': 10.0,
                                        'tau_step': 1.0, 'loss_rate': 0.1,
                                        'recovery_rate': 0.5, 'steady_start': 5.0}},
    'wind-w2': {'laws': ['table', 'opn'], 'duration': 5.0, 'parameters': {'initial_r': 0.5}},
    'formation': {'laws': ['reference', 'cuf'], 'duration': 1.0, 'runs': 2, 'chunk_runs': 1},
    'self-trigger': {'laws': ['ab', 'cd'], 'duration': 0.5},
}


@pytest.mark.parametrize('name', list(SMALL))
def test_each_scenario_runs_and_reports_its_metrics(name, tmp_path):
    config = {'scenario': name, 'runs': 6, 'chunk_runs': 3, 'seed': 2,
              'table_cache': _shared_store(), **SMALL[name]}
    campaign = parse_campaign(config)
    result = run_campaign(campaign, str(tmp_path / 'out'), None, progress=False)
    runs = campaign.runs
    for row in result['results']:
        for metric in campaign.scenario.metrics:
            e = row['metrics'][metric.name]
            assert e['runs'] <= runs
            if metric.kind == 'proportion':
                assert 0.0 <= e['value'] <= 1.0 and e['ci_low'] <= e['value'] <= e['ci_high']
    rows = {r['law']: r['metrics'] for r in result['results']}
    if name == 'observation-loss':
        # 60 s at loss rate 0.1, recovery 0.5: the target is lost ~1/6 of the time
        assert 0.0 < rows['holding']['lost_fraction']['value'] < 0.6
        # paired: the observation process is the same under both laws, run by run
        per_run = result['per_run']
        np.testing.assert_array_equal(per_run[(0, 'holding')]['lost_fraction'],
                                      per_run[(0, 'anticipating')]['lost_fraction'])
    if name == 'self-trigger':
        assert rows['ab']['updates_per_second']['value'] > 1.0 / 0.5
        assert rows['ab']['mean_tau']['value'] > 0.0
    if name == 'formation':
        assert rows['cuf']['min_distance']['value'] > 0.5
    if name == 'wind-w2':
        assert rows['table']['hit']['runs'] == runs


@pytest.mark.slow      # two cluster start-ups in subprocesses: ~20 s idle, ~1 min loaded
def test_ctrl_c_on_the_command_leaves_a_resumable_folder(tmp_path):
    """SIGINT to ``sdc-guidance campaign`` on a 2-worker LocalCluster: exit 130, the chunks
    stored so far stay, and the same command then finishes with the uninterrupted result."""
    import subprocess
    import sys
    import time
    # 24 short chunks, so the signal lands while most are still to come
    config = _tracking_config(_shared_store(), duration=60.0, chunk_runs=2)
    path = tmp_path / 'c.yaml'
    path.write_text(yaml.safe_dump(config))
    campaign = parse_campaign(config)
    total = len(expand(campaign)[1])
    run_campaign(campaign, str(tmp_path / 'reference'), None, progress=False)
    reference = _files(tmp_path / 'reference')
    folder = tmp_path / 'out'
    command = [sys.executable, '-m', 'sdc_guidance.app.cli', 'campaign', str(path), '--workers',
               '2', '--output', str(folder)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    chunks = folder / 'chunks'
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and process.poll() is None:
        if chunks.is_dir() and len(list(chunks.glob('*.npz'))) >= 1:
            break
        time.sleep(0.02)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    stored = len(list(chunks.glob('*.npz')))
    if process.returncode == 0:           # it finished before the signal: nothing to test
        pytest.skip('campaign finished before the interrupt')
    assert process.returncode == 130, err
    assert 'run the same command again to resume' in err, err
    # a signal that lands late (aggregating, closing the cluster) finds every chunk stored
    assert 1 <= stored <= total, (stored, err)
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f'{stored} of {total} chunks already in' in done.stdout, done.stdout
    assert _files(folder) == reference


def test_shipped_campaign_configs_are_valid():
    folder = os.path.join(os.path.dirname(__file__), '..', 'config', 'campaigns')
    names = sorted(os.listdir(folder))
    assert names == ['adaptive_tracking_sigma.yaml', 'adaptive_tracking_sigma1.yaml',
                     'adaptive_tracking_switch.yaml', 'fig5_5.yaml', 'formation_reach.yaml',
                     'observation_loss_gain.yaml', 'tracking_standoff_sigma.yaml']
    from sdc_guidance.app.campaign.config import load_campaign
    swept = {name: load_campaign(os.path.join(folder, name)).swept for name in names}
    assert swept['fig5_5.yaml'] == ('wind_intensity',)
    assert swept['observation_loss_gain.yaml'] == ('recovery_rate',)
    assert swept['tracking_standoff_sigma.yaml'] == ('target_noise',)
    assert swept['adaptive_tracking_sigma.yaml'] == ('target_noise',)
    assert swept['adaptive_tracking_switch.yaml'] == ()


def test_estimates_and_intervals():
    from sdc_guidance.app.campaign.results import estimate
    # Wilson interval of 0 hits in 20: [0, z^2 / (n + z^2)] = [0, 0.161]
    e = estimate(np.zeros(20), 'proportion')
    assert e['value'] == 0.0 and e['ci_low'] == pytest.approx(0.0, abs=1e-15)
    assert e['ci_high'] == pytest.approx(1.959963984540054 ** 2 / (20 + 1.959963984540054 ** 2))
    m = estimate(np.array([1.0, 2.0, 3.0, np.nan]), 'mean')
    assert (m['value'], m['runs']) == (2.0, 3) and m['se'] == pytest.approx(1 / np.sqrt(3))
    s = estimate(np.array([1.0, 2.0, 3.0]), 'spread')
    assert s['value'] == pytest.approx(1.0) and s['se'] == pytest.approx(0.5)


def test_attach_to_a_running_scheduler_by_address(inline, client, tmp_path, capsys):
    """``--scheduler ADDRESS``: the same campaign on an existing cluster, same result."""
    _, _, reference = inline
    path = tmp_path / 'c.yaml'
    path.write_text(yaml.safe_dump(_tracking_config(_shared_store())))
    address = client.scheduler.address
    assert cli.main(['campaign', str(path), '--scheduler', address, '--output',
                     str(tmp_path / 'attached')]) == 0
    assert _files(tmp_path / 'attached') == reference


def test_unreachable_scheduler_is_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / 'c.yaml'
    path.write_text(yaml.safe_dump(_tracking_config(tmp_path / 'tables')))
    assert cli.main(['campaign', str(path), '--scheduler', 'no-port-here', '--output',
                     str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('error: --scheduler:') and len(err.strip().splitlines()) == 1


#: docs/wind.md's Fig. 5.5 row: P(hit <= 10 s) at sigma_W = 0.1 ... 2.0 from
#: ``bench/wind_monte_carlo.py --sections fig55 --runs 10000`` (its own random seeds).
FIG5_5_DOCUMENTED = {0.1: 1.000, 0.3: 0.944, 0.5: 0.885, 0.8: 0.860, 1.2: 0.799, 2.0: 0.701}
FIG5_5_DOCUMENTED_RUNS = 10000


def test_the_shipped_fig5_5_campaign_reproduces_the_documented_values(client, tmp_path):
    """The shipped config, unchanged but for the table cache (the tests' shared store: its
    solves are test_table_store's and the wind tests' subject), on a 2-worker LocalCluster:
    each point within 3 SE of the documented value.  (That a cluster gives the inline result
    bit for bit is test_two_worker_cluster_equals_inline_bit_for_bit's assertion.)

    SE is that of the difference of two independent binomial estimates (the campaign's runs and
    the bench's, the documented value rounded to 3 decimals adds at most 5e-4); |z| < 3 at all
    six points fails by chance with probability 1 - 0.9973^6 = 1.6 %."""
    docs = open(os.path.join(os.path.dirname(__file__), '..', 'docs', 'wind.md')).read()
    assert '/'.join(f'{p:.3f}' for p in FIG5_5_DOCUMENTED.values()) in docs
    path = os.path.join(os.path.dirname(__file__), '..', 'config', 'campaigns', 'fig5_5.yaml')
    config = yaml.safe_load(open(path))
    config['table_cache'] = _shared_store()
    campaign = parse_campaign(config)
    run_campaign(campaign, str(tmp_path / 'cluster'), client, progress=False)
    results = json.load(open(tmp_path / 'cluster' / 'results.json'))['results']
    found = {row['parameters']['wind_intensity']: (row['metrics']['hit_within']['value'],
                                                   row['metrics']['hit_within']['runs'])
             for row in results if row['law'] == 'table'}
    assert sorted(found) == sorted(FIG5_5_DOCUMENTED)
    for sigma, documented in FIG5_5_DOCUMENTED.items():
        p, runs = found[sigma]
        assert runs == config['runs']
        se = np.sqrt(p * (1 - p) / runs + documented * (1 - documented) / FIG5_5_DOCUMENTED_RUNS)
        assert abs(p - documented) <= 3 * se + 5e-4, (sigma, p, documented, se)
