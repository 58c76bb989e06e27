"""Everything outside ``nodes/`` runs without ROS: every such module, found by glob, imports with
rclpy (and the ROS message packages) made unimportable."""
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / 'sdc_guidance'
ROS_MODULES = ('rclpy', 'rclpy.node', 'rosidl_runtime_py', 'std_msgs', 'nav_msgs',
               'geometry_msgs', 'diagnostic_msgs', 'lifecycle_msgs', 'std_srvs')


def ros_free_modules() -> list[str]:
    """Dotted names of every module of the package outside ``nodes/``."""
    names = []
    for path in sorted(PACKAGE.rglob('*.py')):
        relative = path.relative_to(PACKAGE.parent).with_suffix('')
        if 'nodes' in relative.parts:
            continue
        parts = relative.parts[:-1] if relative.name == '__init__' else relative.parts
        names.append('.'.join(parts))
    return names


def test_the_glob_finds_the_core_and_the_application_layer():
    modules = ros_free_modules()
    for expected in ('sdc_guidance.mca.solver', 'sdc_guidance.bag.checks',
                     'sdc_guidance.app.cli', 'sdc_guidance.app.campaign.engine'):
        assert expected in modules
    assert not any('.nodes' in m for m in modules)


def test_every_module_outside_nodes_imports_without_ros():
    code = ('import sys\n'
            f'for name in {ROS_MODULES!r}:\n'
            '    sys.modules[name] = None  # any import of it now raises ImportError\n'
            + ''.join(f'import {m}\n' for m in ros_free_modules()))
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=180)
    assert result.returncode == 0, result.stderr
