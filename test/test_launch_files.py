"""Launch files: installed, they compile, import only exec_depends, use only declared
executables and existing config files, and (run against stand-ins of `launch`/`launch_ros`
with the real Jazzy signatures, since launch is not installable from PyPI) build the
intended launch description.
"""
import ast
import py_compile
import re
import sys
import types
from pathlib import Path

import pytest

from packaging_helpers import (KNOWN_ROS_PACKAGES, LAUNCH_FILES, LAUNCH_PACKAGES, PACKAGE, REPO,
                               _assert_installed_matches_sources, _exec_depends, _parse_setup_py,
                               _ros_imports, _source_files)


@pytest.mark.parametrize('name', LAUNCH_FILES)
def test_launch_file_installed(colcon_install, name):
    assert (colcon_install.prefix / 'share' / PACKAGE / 'launch' / name).is_file()


def test_every_source_launch_file_installed(colcon_install):
    share = colcon_install.prefix / 'share' / PACKAGE
    _assert_installed_matches_sources(
        colcon_install, 'launch', _source_files('*.launch.py', share / 'launch'))


@pytest.mark.parametrize('name', LAUNCH_FILES)
def test_launch_file_imports_are_exec_depends(name):
    exec_depends = _exec_depends()
    path = REPO / 'launch' / name
    used = _ros_imports(path.read_text(), str(path)) & (KNOWN_ROS_PACKAGES | LAUNCH_PACKAGES)
    assert 'launch' in used and 'launch_ros' in used
    missing = {dep for dep in used - exec_depends
               if not (dep in LAUNCH_PACKAGES and 'ros2launch' in exec_depends)}
    assert not missing, f'{name} imports {sorted(missing)}, not <exec_depend> in package.xml'


@pytest.mark.parametrize('name', LAUNCH_FILES)
def test_launch_file_compiles(name, tmp_path):
    py_compile.compile(str(REPO / 'launch' / name), cfile=str(tmp_path / (name + 'c')),
                       doraise=True)


def _string_constants(tree):
    """Module-level NAME = 'string' assignments."""
    return {node.targets[0].id: node.value.value for node in tree.body
            if isinstance(node, ast.Assign) and len(node.targets) == 1
            and isinstance(node.targets[0], ast.Name)
            and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)}


def _launch_nodes(path):
    """(package, executable) of every `Node(...)` call, resolving module-level constants."""
    tree = ast.parse(path.read_text(), filename=str(path))
    constants = _string_constants(tree)

    def resolve(expr):
        if isinstance(expr, ast.Constant):
            return expr.value
        if isinstance(expr, ast.Name) and expr.id in constants:
            return constants[expr.id]
        raise AssertionError(f'{path.name}:{expr.lineno}: not a literal: {ast.dump(expr)}')

    nodes = []
    for call in ast.walk(tree):
        if not isinstance(call, ast.Call):
            continue
        func = call.func
        func_name = func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', None)
        if func_name != 'Node':
            continue
        kwargs = {kw.arg: kw.value for kw in call.keywords if kw.arg}
        nodes.append((resolve(kwargs['package']), resolve(kwargs['executable'])))
    return nodes, tree


@pytest.mark.parametrize('name, executables', [
    ('tracker_demo.launch.py', {'simulator', 'tracker', 'recorder'}),
    ('tracker.launch.py', {'tracker'}),
    ('formation_demo.launch.py', {'team_simulator', 'formation_agent', 'recorder'}),
    ('self_trigger_demo.launch.py', {'sampled_plant', 'self_trigger', 'recorder'}),
])
def test_launch_file_uses_declared_executables(name, executables):
    _, _, scripts = _parse_setup_py()
    nodes, _ = _launch_nodes(REPO / 'launch' / name)
    assert {pkg for pkg, _ in nodes} == {PACKAGE}
    used = {exe for _, exe in nodes}
    assert used == executables
    assert used <= set(scripts), f'not in setup.py console_scripts: {used - set(scripts)}'


@pytest.mark.parametrize('name, configs', [
    ('tracker_demo.launch.py', {'simulator.yaml', 'tracker.yaml'}),
    ('tracker.launch.py', {'tracker.yaml'}),
    ('self_trigger_demo.launch.py', {'sampled_plant.yaml', 'self_trigger.yaml'}),
    ('formation_demo.launch.py', {'formation_agent.yaml', 'formation_team_simulator.yaml'}),
])
def test_launch_file_references_existing_configs(name, configs):
    _, tree = _launch_nodes(REPO / 'launch' / name)
    referenced = {node.value for node in ast.walk(tree)
                  if isinstance(node, ast.Constant) and isinstance(node.value, str)
                  and re.search(r'\.ya?ml$', node.value)}
    assert referenced == configs
    for ref in referenced:
        assert (REPO / 'config' / Path(ref).name).is_file(), ref


# Stand-ins for the Jazzy `launch` / `launch_ros` API: same module paths, names and signatures
# (keyword-only where the real ones are), recording what the launch file builds.

_EXECUTE_PROCESS_KWARGS = frozenset({  # ExecuteProcess / ExecuteLocal / Action keywords
    'prefix', 'cwd', 'env', 'additional_env', 'shell', 'sigterm_timeout', 'sigkill_timeout',
    'emulate_tty', 'output', 'output_format', 'cached_output', 'log_cmd', 'on_exit',
    'respawn', 'respawn_delay', 'respawn_max_retries', 'condition',
})


class _Stub:
    created = []

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs
        _Stub.created.append(self)

    def __repr__(self):
        return f'{type(self).__name__}({self.args!r}, {self.kwargs!r})'


class LaunchDescription(_Stub):
    def __init__(self, initial_entities=None, *, deprecated_reason=None):
        super().__init__(initial_entities)
        self.entities = list(initial_entities or [])


class DeclareLaunchArgument(_Stub):
    def __init__(self, name, *, default_value=None, description=None, choices=None, **kwargs):
        super().__init__(name, default_value=default_value, description=description,
                         choices=choices, **kwargs)
        self.name, self.default_value = name, default_value


class Shutdown(_Stub):
    def __init__(self, *, reason='reason not given', **kwargs):
        super().__init__(reason=reason, **kwargs)


class GroupAction(_Stub):
    def __init__(self, actions, *, scoped=True, forwarding=True, launch_configurations=None,
                 **kwargs):
        super().__init__(actions, **kwargs)
        self.actions = list(actions)


class LogInfo(_Stub):
    def __init__(self, *, msg, **kwargs):
        super().__init__(msg=msg, **kwargs)


class SetEnvironmentVariable(_Stub):
    def __init__(self, name, value, **kwargs):
        super().__init__(name, value, **kwargs)
        self.name, self.value = name, value


class EnvironmentVariable(_Stub):
    def __init__(self, name, *, default_value=''):
        super().__init__(name, default_value=default_value)
        self.name, self.default_value = name, default_value


class LaunchConfiguration(_Stub):
    def __init__(self, variable_name, *, default=None):
        super().__init__(variable_name, default=default)
        self.variable_name = variable_name

    def __eq__(self, other):
        return isinstance(other, LaunchConfiguration) and \
            other.variable_name == self.variable_name

    def __hash__(self):
        return hash(self.variable_name)


class PythonExpression(_Stub):
    def __init__(self, expression):
        super().__init__(expression)


class TextSubstitution(_Stub):
    def __init__(self, *, text):
        super().__init__(text=text)


class PathJoinSubstitution(_Stub):
    def __init__(self, substitutions):
        super().__init__(substitutions)


class IfCondition(_Stub):
    def __init__(self, predicate_expression):
        super().__init__(predicate_expression)
        self.predicate = predicate_expression


class UnlessCondition(IfCondition):
    pass


class Node(_Stub):
    def __init__(self, *, executable, package=None, name=None, namespace=None, exec_name=None,
                 parameters=None, remappings=None, ros_arguments=None, arguments=None,
                 **kwargs):
        unknown = set(kwargs) - _EXECUTE_PROCESS_KWARGS
        if unknown:
            raise TypeError(f'Node() got unexpected keyword arguments {sorted(unknown)}')
        super().__init__(executable=executable, package=package, name=name,
                         namespace=namespace, parameters=parameters, remappings=remappings,
                         **kwargs)
        self.executable, self.package, self.namespace = executable, package, namespace
        self.parameters = list(parameters or [])
        self.remappings = list(remappings or [])
        self.condition = kwargs.get('condition')


class PushROSNamespace(_Stub):
    def __init__(self, namespace):
        super().__init__(namespace)


class ParameterValue(_Stub):
    def __init__(self, value, *, value_type=None):
        super().__init__(value, value_type=value_type)
        self.value, self.value_type = value, value_type


class ParameterFile(_Stub):
    def __init__(self, param_file, *, allow_substs=False):
        super().__init__(param_file, allow_substs=allow_substs)
        self.param_file = param_file


class FindPackageShare(_Stub):
    def __init__(self, package):
        super().__init__(package)


_STUB_MODULES = {
    'launch': {'LaunchDescription': LaunchDescription},
    'launch.actions': {c.__name__: c for c in (
        DeclareLaunchArgument, Shutdown, GroupAction, LogInfo, SetEnvironmentVariable)},
    'launch.substitutions': {c.__name__: c for c in (
        EnvironmentVariable, LaunchConfiguration, PythonExpression, TextSubstitution,
        PathJoinSubstitution)},
    'launch.conditions': {c.__name__: c for c in (IfCondition, UnlessCondition)},
    'launch_ros': {},
    'launch_ros.actions': {c.__name__: c for c in (Node, PushROSNamespace)},
    'launch_ros.parameter_descriptions': {c.__name__: c for c in (ParameterValue, ParameterFile)},
    'launch_ros.descriptions': {c.__name__: c for c in (ParameterValue, ParameterFile)},
    'launch_ros.substitutions': {'FindPackageShare': FindPackageShare},
}


def _load_launch_description(name, colcon_install, monkeypatch):
    """Run generate_launch_description() against the stand-ins and the built install."""
    import importlib.util
    for mod_name, attrs in _STUB_MODULES.items():
        module = types.ModuleType(mod_name)
        module.__dict__.update(attrs)
        if '.' not in mod_name:
            module.__path__ = []
        monkeypatch.setitem(sys.modules, mod_name, module)
    for mod_name in _STUB_MODULES:
        if '.' in mod_name:
            parent, _, child = mod_name.rpartition('.')
            monkeypatch.setattr(sys.modules[parent], child, sys.modules[mod_name], raising=False)
    # the real ament_index_python resolves the package in the colcon install
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(colcon_install.prefix))
    monkeypatch.setattr(sys, 'dont_write_bytecode', True)
    _Stub.created = []
    spec = importlib.util.spec_from_file_location(
        '_launch_' + name.replace('.', '_'), REPO / 'launch' / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    assert isinstance(description, LaunchDescription)

    def flatten(entities):
        for entity in entities:
            yield entity
            if isinstance(entity, GroupAction):
                yield from flatten(entity.actions)

    entities = list(flatten(description.entities))
    arguments = {e.name: e.default_value for e in entities
                 if isinstance(e, DeclareLaunchArgument)}
    nodes = {}
    for e in entities:
        if isinstance(e, Node):
            nodes.setdefault(e.executable, []).append(e)
    used = {s.variable_name for s in _Stub.created if isinstance(s, LaunchConfiguration)}
    assert used <= set(arguments), f'LaunchConfiguration never declared: {used - set(arguments)}'
    return arguments, nodes


def _param_dicts(node):
    merged = {}
    for entry in node.parameters:
        if isinstance(entry, dict):
            merged.update(entry)
    return {k: (v.value if isinstance(v, ParameterValue) else v) for k, v in merged.items()}


def _param_files(node):
    files = []
    for entry in node.parameters:
        if isinstance(entry, ParameterFile):
            entry = entry.param_file
        if not isinstance(entry, dict):
            files.append(entry)
    return files


def _predicate(condition):
    predicate = condition.predicate
    return predicate if isinstance(predicate, list) else [predicate]


def _demo_launch(name, colcon_install, monkeypatch, arguments, executables, namespaced=True):
    """Load a demo's launch description; check its arguments, its executables, all of this
    package, and (``namespaced``) each in the ``namespace`` argument's namespace.

    Returns the nodes by executable and the installed config directory."""
    declared, nodes = _load_launch_description(name, colcon_install, monkeypatch)
    assert declared == arguments
    assert set(nodes) == executables
    # the Fast DDS settings of lockstep between processes, each unless the user set it
    config = colcon_install.prefix / 'share' / PACKAGE / 'config'
    settings = {a.name: a.value for a in _Stub.created if isinstance(a, SetEnvironmentVariable)}
    assert {name: (v.name, v.default_value) for name, v in settings.items()} == {
        'FASTRTPS_DEFAULT_PROFILES_FILE': ('FASTRTPS_DEFAULT_PROFILES_FILE',
                                           str(config / 'fastdds_lockstep.xml')),
        'RMW_FASTRTPS_PUBLICATION_MODE': ('RMW_FASTRTPS_PUBLICATION_MODE', 'SYNCHRONOUS')}
    assert (config / 'fastdds_lockstep.xml').is_file()
    for exe, variants in nodes.items():
        for node in variants:
            assert node.package == PACKAGE
            if namespaced:
                assert node.namespace == LaunchConfiguration('namespace'), exe
    return nodes, config


def _recorded_and_plain(variants, config_file, recorded_waits, plain_lacks):
    """The scenario source, launched once per value of `record`: both read ``config_file``;
    the recorded one waits for the recorder (``recorded_waits`` among its parameters), the
    plain one has no ``plain_lacks`` parameter.  Returns (recorded, plain)."""
    by_condition = {type(n.condition): n for n in variants}
    assert set(by_condition) == {IfCondition, UnlessCondition}
    recorded, plain = by_condition[IfCondition], by_condition[UnlessCondition]
    for node in (recorded, plain):
        assert _param_files(node) == [str(config_file)]
        assert LaunchConfiguration('record') in _predicate(node.condition)
    assert recorded_waits.items() <= _param_dicts(recorded).items()
    assert plain_lacks not in _param_dicts(plain)
    return recorded, plain


def _check_controller(node, config_file, recorded):
    """The controller always runs, on sim time, reading its installed ``config_file``
    (which exists, as does the recorded source's).  Returns its parameters."""
    assert _param_files(node) == [str(config_file)]
    for path in _param_files(recorded) + _param_files(node):
        assert Path(path).is_file()
    assert node.condition is None
    params = _param_dicts(node)
    assert params['use_sim_time'] is True
    return params


def _check_recorder(recorder_node, topics):
    """The recorder runs only when `record` is true, on sim time, into the `bag` argument,
    recording ``topics``."""
    condition = recorder_node.condition
    assert isinstance(condition, IfCondition) and not isinstance(condition, UnlessCondition)
    assert LaunchConfiguration('record') in _predicate(condition)
    recorder = _param_dicts(recorder_node)
    assert recorder['use_sim_time'] is True
    assert recorder['output'] == LaunchConfiguration('bag')
    assert recorder['topics'] == topics


def test_tracker_demo_launch_description(colcon_install, monkeypatch):
    from sdc_guidance.contract import RECORDED_RUN_SIMULATOR, TRACKING_TOPICS

    nodes, config = _demo_launch(
        'tracker_demo.launch.py', colcon_install, monkeypatch,
        {'namespace': '', 'policy_table': '', 'record': 'true', 'bag': 'runs/latest/bag'},
        {'simulator', 'tracker', 'recorder'})
    # one simulator per value of `record`: the recorded one waits for the recorder
    recorded, plain = _recorded_and_plain(nodes['simulator'], config / 'simulator.yaml',
                                          RECORDED_RUN_SIMULATOR, 'start_triggers')
    for simulator in (recorded, plain):
        assert _param_dicts(simulator)['use_sim_time'] is False
    (tracker_node,), (recorder_node,) = nodes['tracker'], nodes['recorder']
    tracker = _check_controller(tracker_node, config / 'tracker.yaml', recorded)
    assert tracker['transient_local'] is True
    assert tracker['policy_table'] == LaunchConfiguration('policy_table')
    _check_recorder(recorder_node, TRACKING_TOPICS)


def test_tracker_launch_description(colcon_install, monkeypatch):
    arguments, nodes = _load_launch_description('tracker.launch.py', colcon_install,
                                                monkeypatch)
    installed_params = colcon_install.prefix / 'share' / PACKAGE / 'config' / 'tracker.yaml'
    assert arguments == {
        'namespace': '', 'params_file': str(installed_params), 'use_sim_time': 'false',
        'odom_topic': 'odom', 'cmd_vel_topic': 'cmd_vel',
        'observation_topic': 'target/observation',
    }
    assert installed_params.is_file()
    assert set(nodes) == {'tracker'}
    (node,) = nodes['tracker']
    assert node.package == PACKAGE
    assert node.namespace == LaunchConfiguration('namespace')
    assert _param_files(node) == [LaunchConfiguration('params_file')]
    assert _param_dicts(node)['use_sim_time'] == LaunchConfiguration('use_sim_time')
    assert dict(node.remappings) == {
        'odom': LaunchConfiguration('odom_topic'),
        'cmd_vel': LaunchConfiguration('cmd_vel_topic'),
        'target/observation': LaunchConfiguration('observation_topic'),
    }
    assert node.condition is None


def test_vehicle_launch_description(colcon_install, monkeypatch):
    """vehicle:=mavros|ardupilot_dds starts the chosen node once, with its own parameter file
    then the vehicle's installed profile, and the stack's remaps."""
    from sdc_guidance.vehicle_interface import VEHICLE_NODES, VEHICLES
    arguments, nodes = _load_launch_description('vehicle.launch.py', colcon_install,
                                                monkeypatch)
    config = colcon_install.prefix / 'share' / PACKAGE / 'config'
    assert arguments['vehicle'] == 'mavros' and arguments['node'] == 'tracker'
    assert set(VEHICLE_NODES) == {'tracker', 'wind_guidance'}
    (variants,) = nodes.values()           # executable: the `node` argument
    assert {n.executable for n in variants} == {LaunchConfiguration('node')}
    assert len(variants) == len(VEHICLES) == 2
    expected = {
        'mavros': {'odom': '/mavros/local_position/odom',
                   'cmd_vel': '/mavros/setpoint_velocity/cmd_vel'},
        'ardupilot_dds': {'pose': '/ap/pose/filtered', 'twist': '/ap/twist/filtered',
                          'cmd_vel': '/ap/cmd_vel'}}
    seen = set()
    for node in variants:
        assert node.package == PACKAGE
        files = _param_files(node)
        assert files[0] == LaunchConfiguration('params_file')
        (name,) = [v for v in expected if files[1] == str(config / 'vehicles' / f'{v}.yaml')]
        assert Path(files[1]).is_file()
        remaps = dict(node.remappings)
        assert expected[name].items() <= remaps.items()
        assert remaps['target/observation'] == LaunchConfiguration('observation_topic')
        assert isinstance(node.condition, IfCondition)
        assert name in repr(node.condition.predicate)
        seen.add(name)
    assert seen == set(expected)


def test_self_trigger_demo_launch_description(colcon_install, monkeypatch):
    from sdc_guidance.contract import (RECORDED_SELF_TRIGGER, RECORDED_SELF_TRIGGER_PLANT,
                                       SELF_TRIGGER_TOPICS)

    nodes, config = _demo_launch(
        'self_trigger_demo.launch.py', colcon_install, monkeypatch,
        {'namespace': '', 'system': 'cart', 'rule': 'ab', 'record': 'true',
         'bag': 'runs/latest_self_trigger/bag'},
        {'sampled_plant', 'self_trigger', 'recorder'})
    # one plant per value of `record`: the recorded one waits for the recorder
    recorded, plain = _recorded_and_plain(nodes['sampled_plant'], config / 'sampled_plant.yaml',
                                          RECORDED_SELF_TRIGGER_PLANT, 'required_subscribers')
    for plant in (recorded, plain):
        params = _param_dicts(plant)
        assert params['use_sim_time'] is False and params['transient_local'] is True
        assert params['system'] == LaunchConfiguration('system')
    (trigger_node,), (recorder_node,) = nodes['self_trigger'], nodes['recorder']
    trigger = _check_controller(trigger_node, config / 'self_trigger.yaml', recorded)
    assert RECORDED_SELF_TRIGGER.items() <= trigger.items()
    assert trigger['rule'] == LaunchConfiguration('rule')
    _check_recorder(recorder_node, SELF_TRIGGER_TOPICS)


def test_formation_demo_launch_description(colcon_install, monkeypatch):
    """The team simulator starts stepping only once the recorder and all five agents are
    ready: it always waits for every agent's latched formation_agent/ready, and the recorded
    variant also for the recorder's latched ready and for the recorder on every odom."""
    import yaml

    from sdc_guidance.contract import formation_topics, recorded_formation_simulator
    from sdc_guidance.models.team import pentagon_distances

    nodes, config = _demo_launch(
        'formation_demo.launch.py', colcon_install, monkeypatch,
        {'mode': 'cuf', 'record': 'true', 'bag': 'runs/formation/bag', 'seed': '1'},
        {'team_simulator', 'formation_agent', 'recorder'}, namespaced=False)

    # five agents agent0 … agent4, each seeing the four others at the pentagon's distances
    names = [f'agent{i}' for i in range(5)]
    agents = {node.namespace: node for node in nodes['formation_agent']}
    assert sorted(agents) == names
    D = pentagon_distances()
    for i, name in enumerate(names):
        node = agents[name]
        assert node.condition is None
        assert _param_files(node) == [str(config / 'formation_agent.yaml')]
        params = _param_dicts(node)
        others = [j for j in range(5) if j != i]
        assert params['neighbours'] == [names[j] for j in others]
        assert params['nominal_distances'] == pytest.approx([D[i, j] for j in others])
        assert params['use_sim_time'] is True and params['transient_local'] is True
        assert params['mode'] == LaunchConfiguration('mode')

    # one team simulator per value of `record`
    sim_yaml = config / 'formation_team_simulator.yaml'
    recorded, plain = _recorded_and_plain(nodes['team_simulator'], sim_yaml,
                                          recorded_formation_simulator(5), 'start_triggers')
    defaults = yaml.safe_load(sim_yaml.read_text())['/**']['ros__parameters']
    for simulator in (recorded, plain):
        assert simulator.namespace is None
        params = _param_dicts(simulator)
        assert params['use_sim_time'] is False and params['agents'] == 5
        # the agents' ready topics the simulator always waits for are these agents'
        prefix = params.get('namespace_prefix', defaults['namespace_prefix'])
        assert [f'{prefix}{i}' for i in range(params['agents'])] == names
    waits = _param_dicts(recorded)
    assert waits['odom_subscribers'] == 5 + 1          # agent, its 4 neighbours, recorder

    # ... and the trigger is this recorder's latched ~/ready (both in the root namespace)
    (recorder_node,) = nodes['recorder']
    assert recorder_node.namespace is None
    assert waits['start_triggers'] == ['recorder/ready']
    _check_recorder(recorder_node, formation_topics(names, predicted_path=True))
    for name in names:
        assert {f'/{name}/odom', f'/{name}/cmd_vel'} <= set(_param_dicts(recorder_node)['topics'])
