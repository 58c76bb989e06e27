"""Every bad command-line input is refused before anything starts: one line on stderr naming
the argument, exit code 2, no traceback, no run folder left behind."""
import subprocess
import sys

import pytest
import yaml

from sdc_guidance.app import cli
from sdc_guidance.app.resources import config_file
from sdc_guidance.errors import ParameterError


def refused(capsys, argv, *named):
    """Run ``sdc-guidance argv`` in-process: exit 2 and one stderr line holding ``named``."""
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith('error: ') and 'Traceback' not in captured.err
    for text in named:
        assert text in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def runs(tmp_path):
    """The demo's runs directory: it must not exist after a refused demo."""
    yield tmp_path / 'runs'
    assert not (tmp_path / 'runs').exists()


def scenario(tmp_path, content) -> str:
    path = tmp_path / 'scenario.yaml'
    path.write_text(content if isinstance(content, str) else yaml.safe_dump(content))
    return str(path)


@pytest.mark.parametrize('args, named', [
    (['--duration', '-5'], ['--duration', "got '-5'"]),
    (['--duration', '0'], ['--duration', '> 0']),
    (['--duration', 'inf'], ['--duration', 'finite']),
    (['--duration', 'long'], ['--duration', "got 'long'"]),
    (['--scenario', 'config/nosuch.yaml'], ['--scenario', "'config/nosuch.yaml' does not exist"]),
    (['--domain-id', '233'], ['--domain-id', '0-232']),
    (['--domain-id', '-1'], ['--domain-id', "got '-1'"]),
    (['--policy-table', 'builtin:nope'], ['--policy-table', "no built-in table 'nope'"]),
    (['--policy-table', 'nosuch.npz'], ['--policy-table', "'nosuch.npz' does not exist"]),
    (['--set', 'nosuchparam=1'], ["--set nosuchparam=1: no parameter 'nosuchparam' on "
                                  'simulator']),
    (['--set', 'speed=fast'], ["--set speed=fast: parameter 'speed' must be a finite number, "
                               "got 'fast'"]),
    (['--set', 'seed=-1'], ["parameter 'seed' must be >= 0, got -1"]),
    (['--set', 'target_modle=sinusoidal'], ["did you mean 'target_model', "]),
    (['--set', 'speed'], ['--set speed: expected NODE.NAME=VALUE']),
])
def test_demo_arguments(capsys, runs, args, named):
    refused(capsys, ['demo', '--output', str(runs), *args], *named)


@pytest.mark.parametrize('content, named', [
    ({'duration': 10.0, 'simulatr': {}}, ['unknown key(s) simulatr']),
    ({'kind': 'cart'}, ["kind 'cart' is not one of formation, self_trigger, tracking, wind"]),
    ({'duration': -1.0}, ['duration: must be a finite number of seconds > 0']),
    ({'tracker': {'sped': 12.0}}, ["tracker.sped: no parameter 'sped' on tracker; did you mean "
                                   "'speed'?"]),
    ({'simulator': {'seed': 'one'}}, ["simulator.seed: parameter 'seed' must be an integer"]),
    ({'kind': 'wind', 'guidance': {'law': 'fastest'}}, ["guidance.law: parameter 'law' must be "
                                                        'one of']),
    ({'kind': 'wind', 'tracker': {}}, ['unknown key(s) tracker']),
    ({'kind': 'formation', 'guidance': {'mode': 'best'}}, ["guidance.mode: parameter 'mode'"]),
    ({'simulator': [1, 2]}, ['simulator must map parameter names to values']),
    ('duration: [1,\n', ['not a YAML file']),
    ('- a list\n', ['a scenario maps kind', 'got list']),
])
def test_demo_scenario_files(capsys, runs, tmp_path, content, named):
    path = scenario(tmp_path, content)
    refused(capsys, ['demo', '--output', str(runs), '--scenario', path], path, *named)


def test_a_formation_set_reaches_the_agents_it_names(capsys, runs):
    refused(capsys, ['demo', '--output', str(runs), '--scenario',
                     config_file('formation_demo.yaml'), '--set', 'agent1.mode=best'],
            "--set agent1.mode=best: parameter 'mode' must be one of")


@pytest.mark.parametrize('argv, named', [
    (['rerun', 'runs/latest', '--set', 'sped=1'], ["no parameter 'sped' on tracker; did you "
                                                   "mean 'speed'?"]),
    (['rerun', 'runs/latest', '--tolerance', '-1'], ['--tolerance', '>= 0']),
    (['rerun', 'runs/latest', '--tracker-params', 'nosuch.yaml'], ['--tracker-params']),
    (['trigger-figures', '--runs', '0'], ['--runs', 'an integer >= 1', "got '0'"]),
    (['trigger-figures', '--seed', '-1'], ['--seed', 'random seed', "got '-1'"]),
    (['trigger-figures', '--seed', '1.5'], ['--seed', "got '1.5'"]),
    (['trigger-figures', '--horizon', '0'], ['--horizon', '> 0']),
    (['campaign', 'nosuch.yaml'], ["argument config: 'nosuch.yaml' does not exist"]),
    (['campaign', config_file('campaigns/fig5_5.yaml'), '--workers', '-1'],
     ['--workers', 'an integer >= 0']),
    (['solve', 'tracking', '--config', 'nosuch.yaml'], ['--config', 'does not exist']),
    (['plot', 'nosuch.npz'], ['argument tables', "'nosuch.npz' does not exist"]),
    (['replay', 'bag', '--rate', '0'], ['--rate', '> 0']),
    (['replay', 'bag', '--delay', '-1'], ['--delay', '>= 0']),
    (['summarize', 'bag', '--steady-start', '-3'], ['--steady-start', '>= 0']),
    (['analyze', 'bag', '--target-radius', '0'], ['--target-radius', '> 0']),
    (['nosuchcommand'], ["invalid choice: 'nosuchcommand'"]),
    (['demo', '--bogus'], ['unrecognized arguments: --bogus']),
    (['solve', 'tracking'], ['the following arguments are required: --config']),
])
def test_other_commands(capsys, argv, named):
    refused(capsys, argv, *named)


def test_a_good_set_reaches_the_demo_with_its_type():
    """An int for a float parameter passes and becomes a float (the node would refuse 12)."""
    args = cli.build_parser().parse_args(['demo', '--set', 'speed=12', '--set',
                                          'target_model=sinusoidal', '--set', "frame_id='1'",
                                          '--set', 'tracker.interpolation=nearest'])
    kind, overrides, duration = cli._plan_demo(args)
    assert (kind, duration) == ('tracking', 200.0)
    assert overrides == {'simulator': {'speed': 12.0, 'target_model': 'sinusoidal',
                                       'frame_id': '1'},
                         'tracker': {'interpolation': 'nearest'}}
    assert isinstance(overrides['simulator']['speed'], float)


def test_the_shipped_scenarios_pass_the_checks():
    for name, kind in (('demo_observation_loss.yaml', 'tracking'),
                       ('demo_alternating_observation.yaml', 'tracking'),
                       ('demo_wind_w2.yaml', 'wind'), ('formation_demo.yaml', 'formation'),
                       ('self_trigger_demo.yaml', 'self_trigger')):
        args = cli.build_parser().parse_args(['demo', '--scenario', config_file(name)])
        assert cli._plan_demo(args)[0] == kind


def test_a_usage_error_inside_a_command_is_one_line(capsys, monkeypatch):
    def bad(args):
        raise ParameterError("parameter 'speed' must be > 0.0, got -1.0")

    monkeypatch.setattr(cli, '_trigger_figures', bad)
    refused(capsys, ['trigger-figures'], "parameter 'speed' must be > 0.0")


def test_an_unexpected_exception_keeps_its_traceback(monkeypatch):
    """A bug is not bad input: main does not turn it into an exit code."""
    def bug(args):
        raise KeyError('a bug')

    monkeypatch.setattr(cli, '_trigger_figures', bug)
    with pytest.raises(KeyError):
        cli.main(['trigger-figures'])


def test_no_traceback_from_the_command_line(tmp_path):
    """The installed entry point as a user runs it: one line, exit 2, no run folder."""
    runs = tmp_path / 'runs'
    result = subprocess.run([sys.executable, '-m', 'sdc_guidance.app.cli', 'demo', '--output',
                             str(runs), '--set', 'speed=fast', '--duration', '5'],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert 'Traceback' not in result.stderr
    assert result.stderr.strip() == ("error: --set speed=fast: parameter 'speed' must be a "
                                     "finite number, got 'fast'")
    assert not runs.exists()
