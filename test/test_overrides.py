"""`--set node.name=value` and scenario parameter blocks are checked against the nodes' own
parameter specs before anything starts: one line naming the parameter, as errors.UsageError."""
import pytest

from sdc_guidance.app.overrides import (check_overrides, check_parameter_block, node_parameters,
                                        parse_value)
from sdc_guidance.errors import UsageError

NODES = {'tracker': 'tracker', 'simulator': 'simulator', 'agent1': 'formation_agent',
         'replay': 'replay'}


def checked(*items, default='tracker'):
    """The values set, without the labels nothing was set on."""
    return {label: values for label, values in check_overrides(items, NODES, default).items()
            if values}


def refused(*items, default='tracker') -> str:
    with pytest.raises(UsageError) as info:
        check_overrides(items, NODES, default)
    message = str(info.value)
    assert '\n' not in message
    return message


def test_the_specs_are_the_nodes_own():
    from sdc_guidance.nodes import formation_agent, tracker

    specs = node_parameters('tracker')
    assert {s.name for s in tracker.PARAMETERS} <= set(specs)
    assert specs['speed'] is next(s for s in tracker.PARAMETERS if s.name == 'speed')
    # a lifecycle node also has autostart; every rclpy node has use_sim_time
    assert {'autostart', 'use_sim_time'} <= set(specs)
    assert 'autostart' not in node_parameters('simulator')
    assert set(node_parameters('formation_agent')) == \
        {s.name for s in formation_agent.PARAMETERS} | {'autostart', 'use_sim_time'}
    # one Spec class: the nodes declare with the ROS-free one the checks use
    from sdc_guidance import parameter_spec
    from sdc_guidance.nodes import parameters

    assert parameters.Spec is parameter_spec.Spec


def test_unknown_name_is_refused_with_the_closest_match():
    assert refused('tracker.sped=12') == \
        "--set tracker.sped=12: no parameter 'sped' on tracker; did you mean 'speed'?"
    message = refused('nosuchparam=1', default='simulator')
    assert message.startswith("--set nosuchparam=1: no parameter 'nosuchparam' on simulator")
    assert 'did you mean' not in message and 'sdc_guidance/nodes/simulator.py' in message
    # a label and its module differ: both are named
    assert "on agent1 (formation_agent); did you mean 'neighbours'" in \
        refused('agent1.neighbors=[agent2]')


def test_a_misspelt_node_is_named():
    assert refused('trackr.speed=12') == \
        "--set trackr.speed=12: no node 'trackr' in this run; did you mean 'tracker'?"


def test_an_int_is_accepted_for_a_float_and_converted():
    values = checked('speed=12')
    assert values == {'tracker': {'speed': 12.0}}
    assert type(values['tracker']['speed']) is float
    # also in a float array
    distances = checked('agent1.nominal_distances=[5, 5.5]')['agent1']['nominal_distances']
    assert distances == [5.0, 5.5] and all(type(d) is float for d in distances)


def test_a_number_must_be_a_number_of_the_parameter_type():
    assert refused('tracker.speed=fast') == \
        "--set tracker.speed=fast: parameter 'speed' must be a finite number, got 'fast'"
    assert "parameter 'seed' must be an integer, got 1.5" in refused('simulator.seed=1.5')
    assert 'must be a finite number' in refused('tracker.speed=.nan')
    assert checked('speed=1e3') == {'tracker': {'speed': 1000.0}}     # rcl reads 1e3 as 1000.0


def test_ranges_are_checked():
    assert "parameter 'seed' must be >= 0, got -1" in refused('simulator.seed=-1')
    assert "parameter 'speed' must be > 0.0, got 0.0" in refused('speed=0.0')
    assert checked('simulator.seed=0') == {'simulator': {'seed': 0}}


def test_choices_are_checked():
    assert checked('simulator.target_model=sinusoidal') == \
        {'simulator': {'target_model': 'sinusoidal'}}
    message = refused('simulator.target_model=circle')
    assert "parameter 'target_model' must be one of" in message and "'sinusoidal'" in message


def test_bools_are_yaml_bools_only():
    assert checked('tracker.transient_local=true', 'agent1.publish_path=False') == \
        {'tracker': {'transient_local': True}, 'agent1': {'publish_path': False}}
    assert "parameter 'transient_local' must be true or false, got 1" in \
        refused('tracker.transient_local=1')
    # and a bool is no number
    assert 'must be a finite number, got True' in refused('speed=true')


def test_lists_are_checked_element_by_element():
    assert checked('agent1.neighbours=[agent2, agent3]') == \
        {'agent1': {'neighbours': ['agent2', 'agent3']}}
    assert checked('replay.topics=[/odom]') == {'replay': {'topics': ['/odom']}}
    assert "parameter 'neighbours' must be a list, got 'agent2'" in \
        refused('agent1.neighbours=agent2')
    assert 'must be a list of doubles' in refused('agent1.nominal_distances=[5, far]')


def test_read_only_parameters_are_fine_at_start_up():
    spec = node_parameters('simulator')['seed']
    assert spec.read_only
    assert checked('simulator.seed=7') == {'simulator': {'seed': 7}}
    assert checked('tracker.autostart=false') == {'tracker': {'autostart': False}}


def test_node_dot_name_and_bare_name():
    every = check_overrides(['seed=3', 'tracker.speed=11', 'replay.burst.num_messages=4'],
                            NODES, 'simulator')
    assert every == {'tracker': {'speed': 11.0}, 'simulator': {'seed': 3}, 'agent1': {},
                     'replay': {'burst.num_messages': 4}}
    # a dotted parameter name of the default node is no node label
    assert check_overrides(['burst.num_messages=2'], NODES, 'replay')['replay'] == \
        {'burst.num_messages': 2}
    # the last item for a name wins, as on a ROS command line
    assert checked('speed=11', 'speed=12') == {'tracker': {'speed': 12.0}}


def test_yaml_quoting_makes_a_string():
    assert checked("tracker.frame_id='1'") == {'tracker': {'frame_id': '1'}}
    assert checked('tracker.frame_id="true"') == {'tracker': {'frame_id': 'true'}}
    assert "parameter 'frame_id' must be a string, got 1" in refused('tracker.frame_id=1')
    assert "parameter 'frame_id' must be a string, got True" in refused('tracker.frame_id=true')
    assert parse_value("'1'") == '1' and parse_value('1') == 1 and parse_value('true') is True
    assert parse_value('') == ''


def test_malformed_items():
    assert refused('speed') == '--set speed: expected NODE.NAME=VALUE or NAME=VALUE'
    assert refused('=3').startswith('--set =3: expected')
    assert "--set speed=[1,: '[1,' is not a YAML value" == refused('speed=[1,')
    assert 'not a parameter value' in refused('speed={a: 1}')


def test_scenario_blocks_are_checked_the_same_way():
    assert check_parameter_block('tracker', {'speed': 12, 'policy_table': 'builtin:x'}, NODES,
                                 'config/x.yaml') == {'speed': 12.0, 'policy_table': 'builtin:x'}
    assert check_parameter_block('simulator', None, NODES) == {}
    with pytest.raises(UsageError, match=r"^config/x\.yaml: tracker\.sped: no parameter 'sped' "
                                         r"on tracker; did you mean 'speed'\?$"):
        check_parameter_block('tracker', {'sped': 12}, NODES, 'config/x.yaml')
    with pytest.raises(UsageError, match=r"^config/x\.yaml: simulator\.seed: parameter 'seed' "
                                         r"must be >= 0, got -2$"):
        check_parameter_block('simulator', {'seed': -2}, NODES, 'config/x.yaml')
    with pytest.raises(UsageError, match='must map parameter names to values'):
        check_parameter_block('tracker', [1, 2], NODES, 'config/x.yaml')


def test_the_shipped_scenarios_pass():
    """Every node-parameter block of the shipped tracking scenarios is valid."""
    import yaml

    from sdc_guidance.app.resources import config_file

    for name in ('demo_observation_loss.yaml', 'demo_alternating_observation.yaml'):
        scenario = yaml.safe_load(open(config_file(name)))
        for label in ('simulator', 'tracker'):
            check_parameter_block(label, scenario.get(label), NODES, name)
    wind = yaml.safe_load(open(config_file('demo_wind_w2.yaml')))
    check_parameter_block('simulator', wind['simulator'], NODES, 'demo_wind_w2.yaml')
    check_parameter_block('guidance', wind['guidance'], {'guidance': 'wind_guidance'},
                          'demo_wind_w2.yaml')


def test_the_recorder_is_checked_like_every_node():
    assert check_overrides(['recorder.compression=zstd'], {'recorder': 'recorder'},
                           'recorder') == {'recorder': {'compression': 'zstd'}}
    with pytest.raises(UsageError, match="parameter 'compression' must be one of"):
        check_overrides(['recorder.compression=gzip'], {'recorder': 'recorder'}, 'recorder')


def test_only_a_missing_node_module_is_no_such_node():
    """declared_specs: a node that does not exist is a UsageError; a node whose own import
    fails (a dependency not installed) keeps its ModuleNotFoundError, not 'no node'."""
    import subprocess
    import sys

    from sdc_guidance.app import node_specs

    for missing in ('trackr', 'tracker.speed'):
        with pytest.raises(UsageError, match='no node'):
            node_specs.declared_specs.__wrapped__(missing)
    code = ('import sys; sys.modules["rclpy"] = None\n'      # rclpy not importable
            'from sdc_guidance.app.node_specs import declared_specs\n'
            'try:\n    declared_specs("tracker")\n'
            'except ModuleNotFoundError as exc:\n    print(exc.name)\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split()[0].partition('.')[0] == 'rclpy', done.stdout
