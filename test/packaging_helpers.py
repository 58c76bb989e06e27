"""What the packaging tests share: the package's expected executables, config and launch
files, readers of setup.py and package.xml, and the session's colcon build (the
``colcon_install`` fixture, imported by conftest so that one build serves every file).

Nothing is written into the source tree: colcon's build/install/log bases live in tmp.
"""
import ast
import os
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'sdc_guidance'
SRC_PACKAGE = REPO / PACKAGE
DEFAULT_TABLE = Path('data') / 'tracking_default.npz'  # relative to the python package

# executables `ros2 run sdc_guidance X` must find -> their entry point: the light process
# entry (sdc_guidance/nodes/entry.py), which handles stop signals before importing the node
NODE_EXECUTABLES = {name: f'sdc_guidance.nodes.entry:{name}' for name in (
    'simulator', 'tracker', 'recorder', 'self_trigger', 'sampled_plant', 'formation_agent',
    'team_simulator', 'replay', 'wind_guidance')}
CONFIG_FILES = ('simulator.yaml', 'tracker.yaml', 'tracking_solve.yaml', 'wind_guidance.yaml',
                'tracking_loss_0.01_0.1.yaml', 'demo_observation_loss.yaml', 'demo_wind_w2.yaml',
                'self_trigger.yaml', 'sampled_plant.yaml')
LAUNCH_FILES = ('tracker_demo.launch.py', 'tracker.launch.py', 'formation_demo.launch.py',
                'self_trigger_demo.launch.py', 'vehicle.launch.py')

# ROS packages whose import must be matched by an <exec_depend> in package.xml
KNOWN_ROS_PACKAGES = frozenset({
    'rclpy', 'std_msgs', 'geometry_msgs', 'nav_msgs', 'sensor_msgs', 'diagnostic_msgs',
    'visualization_msgs', 'rosgraph_msgs', 'builtin_interfaces', 'rcl_interfaces', 'std_srvs',
    'ament_index_python', 'lifecycle_msgs',
})
# launch files may also import these; ros2launch (the `ros2 launch` command) exec_depends on both
LAUNCH_PACKAGES = frozenset({'launch', 'launch_ros'})

ARTIFACT_DIRS = ('build', 'install', 'log')



def _colcon_command():
    script = Path(sys.executable).with_name('colcon')
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)]
    return [sys.executable, '-m', 'colcon']


def _repo_artifacts():
    """Build products that a build could leave in the source tree."""
    found = {name for name in ARTIFACT_DIRS if (REPO / name).exists()}
    found |= {str(p.relative_to(REPO)) for p in REPO.rglob('*.egg-info')
              if '.venv' not in p.relative_to(REPO).parts}
    return found


def _source_files(pattern, base):
    return sorted(str(p.relative_to(base)) for p in base.glob(pattern)
                  if '__pycache__' not in p.parts)


def _parse_setup_py():
    """Return (name, version, {script name: 'module:func'}) from setup.py, without running it."""
    tree = ast.parse((REPO / 'setup.py').read_text(), filename='setup.py')
    constants = {}
    for node in tree.body:
        if (isinstance(node, ast.Assign) and len(node.targets) == 1
                and isinstance(node.targets[0], ast.Name)
                and isinstance(node.value, ast.Constant)):
            constants[node.targets[0].id] = node.value.value

    def value(expr):
        if isinstance(expr, ast.Name):
            return constants[expr.id]
        return ast.literal_eval(expr)

    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id == 'setup'):
            kwargs = {kw.arg: kw.value for kw in node.keywords if kw.arg}
            entry_points = value(kwargs['entry_points'])
            scripts = {}
            for spec in entry_points.get('console_scripts', []):
                name, _, target = spec.partition('=')
                scripts[name.strip()] = target.strip()
            return value(kwargs['name']), value(kwargs['version']), scripts
    raise AssertionError('no setup() call in setup.py')


def _ros_imports(source, filename='<string>'):
    """Top-level names of absolute imports in `source` that are known ROS packages."""
    found = set()
    for node in ast.walk(ast.parse(source, filename=filename)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found |= {n.split('.')[0] for n in names}
    return found


def _exec_depends():
    from catkin_pkg.package import parse_package
    pkg = parse_package(str(REPO / 'package.xml'))
    pkg.evaluate_conditions(os.environ)
    return {d.name for d in pkg.exec_depends if d.evaluated_condition is not False}


def _source_snapshot():
    return {
        'modules': set(_source_files('**/*.py', SRC_PACKAGE)),
        'npz': set(_source_files('data/*.npz', SRC_PACKAGE)),
        'config': set(_source_files('*.yaml', REPO / 'config')),
        'launch': set(_source_files('*.launch.py', REPO / 'launch')),
    }


def _assert_installed_matches_sources(colcon_install, kind, installed):
    """Installed files == source files at build time; others may edit the tree concurrently,
    so a file that appeared (or vanished) while colcon ran may go either way."""
    installed = set(installed)
    before = colcon_install.sources_before[kind]
    after = colcon_install.sources_after[kind]
    missing = sorted((before & after) - installed)
    extra = sorted(installed - (before | after))
    assert not missing, f'{kind}: in the source tree but not installed: {missing}'
    assert not extra, f'{kind}: installed but not in the source tree: {extra}'


@pytest.fixture(scope='session')
def colcon_install(tmp_path_factory):
    """One colcon build of the package into tmp per session (conftest imports it), shared
    by test_package_manifest, test_entry_points, test_config_files and test_launch_files."""
    tmp = tmp_path_factory.mktemp('colcon')
    before = _repo_artifacts()
    sources_before = _source_snapshot()
    env = dict(os.environ)
    env.pop('COLCON_DEFAULTS_FILE', None)
    env.update({
        'COLCON_HOME': str(tmp / 'colcon_home'),  # no user defaults (e.g. symlink-install)
        'COLCON_LOG_PATH': str(tmp / 'log'),
        'PYTHONDONTWRITEBYTECODE': '1',
    })
    cmd = _colcon_command() + [
        '--log-base', str(tmp / 'log'),
        'build',
        '--base-paths', str(REPO),
        '--packages-select', PACKAGE,
        '--build-base', str(tmp / 'build'),
        '--install-base', str(tmp / 'install'),
    ]
    start = time.monotonic()
    proc = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, timeout=300)
    elapsed = time.monotonic() - start
    sources_after = _source_snapshot()
    print(f'colcon build took {elapsed:.1f} s')
    assert proc.returncode == 0, (
        f'colcon build failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}')
    assert 'Finished <<< ' + PACKAGE in proc.stdout + proc.stderr, proc.stdout
    prefix = tmp / 'install' / PACKAGE
    site = sorted(prefix.glob('lib/python3.*/site-packages'))
    assert len(site) == 1, f'expected one site-packages under {prefix}/lib, got {site}'
    return types.SimpleNamespace(
        tmp=tmp, prefix=prefix, site=site[0],
        sources_before=sources_before, sources_after=sources_after,
        artifacts_before=before, artifacts_after=_repo_artifacts(), elapsed=elapsed,
    )


