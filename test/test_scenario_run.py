"""The scenario runner: every demo kind leaves the same run folder, named on the last line.

Each kind runs once through `sdc-guidance demo` (short: a few seconds of sim time; the
formation, observation-loss and wind runs are the ones their own test modules check, shared
through demo_runs.py).  For each: bag/, logs/ and params/ with one file per node, a
non-empty summary.png, runs/latest, the last printed line, the parameters each node read and
the counters of the bag's own /diagnostics in summary.json.  A node that refuses its
parameters fails the run with its FATAL line and exit code 2.
"""
from __future__ import annotations

import json
import math
import os

import pytest
import yaml

from demo_runs import demo_run
from sdc_guidance.app.resources import config_file
from sdc_guidance.app.scenario_run import _losses
from sdc_guidance.bag.reader import read_messages, topic_info
from sdc_guidance.errors import UsageError

#: kind -> the demo's arguments.  The formation, observation-loss and wind runs are those of
#: test_dds_formation.py, test_dds_observation_loss.py and test_wind_guidance_node.py.
RUNS = {
    'tracking': ('--duration', '3'),
    'alternating_observation': ('--scenario', config_file('demo_alternating_observation.yaml'),
                                '--duration', '3'),
    'observation_loss': ('--scenario', config_file('demo_observation_loss.yaml'),
                         '--duration', '100.0'),
    'wind': ('--scenario', config_file('demo_wind_w2.yaml')),
    'formation': ('--scenario', config_file('formation_demo.yaml'), '--duration', '3'),
    'self_trigger': ('--scenario', config_file('self_trigger_demo.yaml'), '--duration', '2'),
}
KINDS = {'tracking': 'tracking', 'alternating_observation': 'tracking',
         'observation_loss': 'tracking', 'wind': 'wind', 'formation': 'formation',
         'self_trigger': 'self_trigger'}


@pytest.fixture(scope='module', params=sorted(RUNS))
def run(request, tmp_path_factory):
    if request.param in ('observation_loss', 'alternating_observation'):
        request.getfixturevalue('loss_tables')      # solved once per session, not by the run
    if request.param == 'formation':
        # the agents then load the compiled smoother instead of compiling it (conftest.py)
        from sdc_guidance.smoothing.path_integral import warm_up
        warm_up()
    done = demo_run(tmp_path_factory, *RUNS[request.param])
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return request.param, done


def _raw_final_diagnostics(bag) -> dict[str, dict[str, str]]:
    """The last /diagnostics values of each node as recorded (strings, unconverted)."""
    last = {}
    for _, _, msg in read_messages(bag, ['/diagnostics']):
        for status in msg.status:
            last[status.hardware_id] = {kv.key: kv.value for kv in status.values}
    return last


def _same(value, raw: str) -> bool:
    """A summary value equals its recorded diagnostic string (numbers as %.6g, NaN -> null)."""
    if value is None:
        return raw.lower() in ('nan', 'inf', '-inf')
    if isinstance(value, bool) or isinstance(value, str):
        return str(value) == raw
    return math.isclose(float(raw), value, rel_tol=0, abs_tol=0)


def test_the_run_folder_has_the_same_layout_for_every_kind(run):
    name, done = run
    run_dir = done.run_dir
    summary = done.summary
    assert summary['status'] == 'ok' and summary['kind'] == KINDS[name]
    assert summary['run_dir'] == str(run_dir)
    assert {'bag', 'logs', 'params', 'summary.json', 'summary.png'} <= set(os.listdir(run_dir))
    labels = set(summary['parameters'])
    assert set(os.listdir(run_dir / 'params')) == {f'{label}.yaml' for label in labels
                                                   | {'recorder', 'members'}}
    # one process ran them all, recorder first, the run's source last
    members = yaml.safe_load((run_dir / 'params' / 'members.yaml').read_text())
    assert [m['label'] for m in members['members']] == ['recorder', *summary['parameters']]
    assert members['source'] == list(summary['parameters'])[-1]
    assert os.listdir(run_dir / 'logs') == ['run.log']
    png = (run_dir / 'summary.png').read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 10_000
    assert os.readlink(done.root / 'latest') == run_dir.name
    # the last line names the summary and the picture of this run
    assert done.stdout.rstrip('\n').split('\n')[-1] == \
        f"summary: {run_dir / 'summary.json'}, picture: {run_dir / 'summary.png'}"


def test_summary_holds_the_parameters_each_node_read_with_units(run):
    name, done = run
    summary = done.summary
    for label, params in summary['parameters'].items():
        stored = yaml.safe_load((done.run_dir / 'params' / f'{label}.yaml').read_text())
        given = stored['/**']['ros__parameters']
        assert {k: params[k] for k in given} == given, label
    assert set(summary['units']) == set(summary['parameters'])
    if KINDS[name] == 'tracking':
        # what the run forces over config/tracker.yaml ('auto') is what summary.json says
        trk = summary['tracker_parameters']
        assert trk['qos'] == 'reliable' and trk['pair_observations'] is False
        assert summary['units']['simulator']['speed'] == 'm/s'
        assert summary['units']['tracker']['lost_after'] == 's'
        assert summary['units']['simulator']['target_noise'] == 'm/sqrt(s)'
        # a parameter no file gives runs at its declared default, and is listed with it
        assert 'wind_model' not in yaml.safe_load(
            (done.run_dir / 'params' / 'simulator.yaml').read_text())['/**']['ros__parameters']
        assert summary['simulator_parameters']['wind_model'] == 'none'
        assert summary['tracker_parameters']['autostart'] is True   # ManagedNode's own


def test_counters_are_those_of_the_bags_diagnostics(run):
    name, done = run
    summary = done.summary
    bag = summary['bag']
    raw = _raw_final_diagnostics(bag)
    counts = {t: info.message_count for t, info in topic_info(bag).items()}
    node_names = {label: (f'/{label}/formation_agent' if label.startswith('agent')
                          else f'/{label}') for label in summary['parameters']}
    for label, reported in summary['diagnostics'].items():
        recorded = raw[node_names[label]]
        assert {k for k in reported if not k.startswith('_')} == set(recorded), label
        for key, text in recorded.items():
            assert _same(reported[key], text), (label, key, reported[key], text)
    # the run's source (listed last) marked its report after the last step, and it is here
    source = list(summary['parameters'])[-1]
    assert raw[node_names[source]]['run_complete'] == 'True', source
    kind = KINDS[name]
    if kind == 'tracking':
        trk = raw['/tracker']
        assert summary['commands_published'] == int(trk['commands_sent']) == \
            summary['commands_recorded'] == counts['/cmd_vel']
        assert summary['command_updates'] == int(trk['command_updates'])
        assert summary['lockstep_timeouts'] == int(raw['/simulator']['lockstep_timeouts']) == 0
        # the tracker's final report comes after its last command: it was deactivated
        assert trk['lifecycle_state'] == 'inactive'
        assert int(raw['/simulator']['steps']) + 1 == counts['/odom']
    elif kind == 'wind':
        assert summary['commands_published'] == int(raw['/wind_guidance']['commands_sent']) \
            == counts['/cmd_vel']
    elif kind == 'formation':
        for label, n in summary['commands_published'].items():
            assert n == int(raw[f'/{label}/formation_agent']['commands_sent']) == \
                counts[f'/{label}/cmd_vel']
    elif kind == 'self_trigger':
        assert summary['updates_reported'] == int(raw['/self_trigger']['updates']) == \
            summary['samples'] == counts['/control']
        assert summary['lockstep_timeouts'] == int(raw['/sampled_plant']['lockstep_timeouts'])


@pytest.mark.parametrize('counters, says', [
    ({'simulator': {'steps': 20, 'run_complete': False, '_stamp': 1.0}},
     'its last report is of t = 1 s'),
    ({}, 'none of its reports')])
def test_a_bag_without_the_sources_final_report_fails_the_run(counters, says, monkeypatch):
    """The end of a run lost with its reports (the simulator's last periodic report says
    fewer steps than ran) must not pass the published-against-recorded check."""
    import sdc_guidance.bag.reader
    monkeypatch.setattr(sdc_guidance.bag.reader, 'topic_info', lambda bag: {})
    (lost,) = _losses('bag', 'simulator', counters, {})
    assert 'no final report of simulator' in lost and says in lost
    assert _losses('bag', 'simulator', {'simulator': {'run_complete': True}}, {}) == []
    assert _losses('bag', 'simulator', {'simulator': {'run_complete': True}},
                   {'/odom': 3}) == ['the bag misses published messages (/odom: 0 of 3)']


def test_what_each_kind_published_is_read_from_its_nodes_final_counters():
    """The counts the bag is checked against: a lockstep source's steps + 1 states on each
    state topic, the controllers' commands_sent (0 without a number), the plant's samples
    and the trigger's updates, the rerun's replayed inputs."""
    from sdc_guidance.app.rerun import rerun_scenario
    from sdc_guidance.app.scenarios import SCENARIOS

    published = {kind: scenario.published for kind, scenario in SCENARIOS.items()}
    assert published['tracking']({'simulator': {'steps': 40},
                                  'tracker': {'commands_sent': 41}}, {}) == \
        {'/odom': 41, '/target/ground_truth': 41, '/cmd_vel': 41}
    # no final count of steps: no states to expect; a controller without a count: none
    assert published['tracking']({'tracker': {'commands_sent': 3.0}}, {}) == {'/cmd_vel': 3}
    assert published['wind']({'simulator': {'steps': 9}, 'wind_guidance': {}}, {}) == \
        {'/odom': 10, '/cmd_vel': 0}
    team = {'team_simulator': {'steps': 5}, 'agent0': {'commands_sent': 6},
            'agent1': {'commands_sent': 5}}
    assert published['formation'](team, {}) == {'/agent0/cmd_vel': 6, '/agent0/odom': 6,
                                                '/agent1/cmd_vel': 5, '/agent1/odom': 6}
    assert published['self_trigger']({'sampled_plant': {'samples': 12},
                                      'self_trigger': {'updates': True}}, {}) == \
        {'/state': 12, '/control': 0}
    assert rerun_scenario().published({'tracker': {'commands_sent': 7}},
                                      {'inputs_replayed': {'/odom': 7}}) == \
        {'/odom': 7, '/cmd_vel': 7}


def test_absolute_topic_resolves_relative_names_in_a_namespace():
    from sdc_guidance.app.scenario import NodeLaunch
    from sdc_guidance.contract import absolute_topic

    assert absolute_topic('odom') == '/odom'
    assert absolute_topic('odom', 'agent0') == absolute_topic('odom', '/agent0/') == \
        '/agent0/odom'
    assert absolute_topic('/clock', 'agent0') == '/clock'
    assert absolute_topic('target/observation', '') == '/target/observation'
    assert NodeLaunch('agent1', 'formation_agent', {}, namespace='agent1').name == \
        '/agent1/formation_agent'
    assert NodeLaunch('tracker', 'tracker', {}).name == '/tracker'


def test_a_node_that_refuses_its_parameters_fails_the_run(tmp_path_factory):
    """The tracker accepts a standoff of 5 m as a number but refuses it: no table can be
    solved inside the vehicle's smallest turn (10 m).  Its FATAL line on the terminal, exit
    code 2, the folder marked failed, no traceback."""
    done = demo_run(tmp_path_factory, '--duration', '2', '--set', 'tracker.nominal_distance=5')
    assert done.returncode == 2, done.stderr[-2000:]
    err = done.stderr.replace('\r', '\n')
    assert 'Traceback' not in err
    fatal = [line for line in err.splitlines() if line.startswith('[FATAL]')]
    assert len(fatal) == 1 and "parameter 'nominal_distance'" in fatal[0] and '5 m' in fatal[0]
    assert err.rstrip('\n').split('\n')[-1].startswith('error: tracker did not start')
    (run_dir,) = [p for p in done.root.iterdir()]
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert summary['status'] == 'failed' and summary['failed_node'] == 'tracker'
    assert summary['exit_code'] == 2 and summary['fatal'] == fatal
    assert not (run_dir / 'summary.png').exists()
    assert not (done.root / 'latest').exists()     # latest: complete runs only


# ------------------------------------------------------------------ without processes
def test_scenario_sections_and_set_items_address_the_runs_nodes():
    import argparse

    from sdc_guidance.app.cli import _overrides
    from sdc_guidance.app.scenario import scenario_overrides
    from sdc_guidance.app.scenarios import SCENARIOS

    formation = SCENARIOS['formation']
    nodes = formation.nodes({'team_simulator': {'agents': 3}})
    assert nodes == {'team_simulator': 'team_simulator', 'agent0': 'formation_agent',
                     'agent1': 'formation_agent', 'agent2': 'formation_agent'}
    assert scenario_overrides(formation, {'guidance': {'mode': 'ih'}}, nodes) == \
        {f'agent{i}': {'mode': 'ih'} for i in range(3)}
    with pytest.raises(ValueError, match="section 'tracker'"):
        scenario_overrides(formation, {'tracker': {}}, nodes)
    args = argparse.Namespace(set=['seed=3', 'agent1.mode=reference'])
    assert _overrides(args, formation, nodes) == {'team_simulator': {'seed': 3},
                                                  'agent1': {'mode': 'reference'}}
    with pytest.raises(UsageError, match='agent7'):
        _overrides(argparse.Namespace(set=['agent7.mode=ih']), formation, nodes)
    with pytest.raises(UsageError, match='expected'):
        _overrides(argparse.Namespace(set=['seed']), SCENARIOS['tracking'])


def test_latest_is_replaced_not_followed(tmp_path):
    from sdc_guidance.app.run_folder import point_latest

    for name in ('a', 'b'):
        (tmp_path / name).mkdir()
        point_latest(str(tmp_path), str(tmp_path / name))
        assert os.readlink(tmp_path / 'latest') == name
    assert sorted(os.listdir(tmp_path)) == ['a', 'b', 'latest']


def test_diagnostic_values_come_back_as_what_they_were():
    from sdc_guidance.bag.diagnostics import diagnostic_value

    assert [diagnostic_value(v) for v in ('41', '0.05', '20.3333', 'True', 'False', 'nan',
                                          'inactive', '/tmp/x.npz')] == \
        [41, 0.05, 20.3333, True, False, None, 'inactive', '/tmp/x.npz']
    assert isinstance(diagnostic_value('41'), int)


@pytest.mark.parametrize('argv, says', [
    (['--scenario', 'config/nosuch.yaml'], "--scenario: 'config/nosuch.yaml' does not exist"),
    (['--scenario', '{scenario}', '--set', 'nosuchnode.x=1'], 'nosuchnode'),
    (['--set', 'speed'], '--set speed: expected NODE.NAME=VALUE'),
    (['--scenario', '{other_kind}'], "kind 'juggling' is not one of"),
    (['--scenario', '{scenario}', '--policy-table', '{table}'], 'a formation run has no tracker'),
])
def test_a_bad_demo_argument_is_one_line_exit_2_and_no_run_folder(argv, says, tmp_path, capsys):
    from sdc_guidance.app import cli

    (tmp_path / 'other.yaml').write_text('kind: juggling\n')
    from sdc_guidance.policy.defaults import default_tracking_table_path

    argv = [a.format(scenario=config_file('formation_demo.yaml'),
                     table=default_tracking_table_path(),
                     other_kind=str(tmp_path / 'other.yaml')) for a in argv]
    assert cli.main(['demo', *argv, '--output', str(tmp_path / 'runs')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('error: ') and says in err, err
    assert not (tmp_path / 'runs').exists()
