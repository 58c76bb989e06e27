"""Entry points: every node executable `ros2 run sdc_guidance X` needs is installed, runnable
and launches its entry function (sdc_guidance.nodes.entry), as setup.py's console_scripts
declare.
"""
import configparser
import os
import re

import pytest

from packaging_helpers import NODE_EXECUTABLES, PACKAGE, _parse_setup_py


@pytest.mark.parametrize('name', sorted(NODE_EXECUTABLES))
def test_node_executable_installed_for_ros2_run(colcon_install, name):
    exe = colcon_install.prefix / 'lib' / PACKAGE / name
    assert exe.is_file(), f'{exe} missing: `ros2 run {PACKAGE} {name}` would fail'
    assert os.access(exe, os.X_OK), f'{exe} is not executable'
    text = exe.read_text()
    shebang = text.splitlines()[0]
    assert re.fullmatch(r'#!(\S*/)?(env\s+)?python[0-9.]*\s*', shebang), shebang
    interpreter = shebang[2:].split()[0]
    assert os.access(interpreter, os.X_OK), f'shebang interpreter {interpreter} not executable'

    module, _, function = NODE_EXECUTABLES[name].partition(':')
    direct = re.search(r'from\s+' + re.escape(module) + r'\s+import\s+' + function + r'\b',
                       text)
    # setuptools' easy-install wrapper resolves the entry point through the installed metadata
    by_entry_point = re.search(
        r"load_entry_point\(\s*'[^']+'\s*,\s*'console_scripts'\s*,\s*'" + re.escape(name) + "'",
        text)
    assert direct or by_entry_point, f'{exe} does not launch {module}:\n{text}'
    if by_entry_point:
        assert _installed_entry_points(colcon_install).get(name) == NODE_EXECUTABLES[name]


def _installed_entry_points(colcon_install):
    files = (sorted(colcon_install.site.glob('*.egg-info/entry_points.txt'))
             + sorted(colcon_install.site.glob('*.dist-info/entry_points.txt')))
    assert len(files) == 1, f'expected one entry_points.txt in {colcon_install.site}: {files}'
    parser = configparser.ConfigParser(delimiters=('=',))
    parser.optionxform = str
    parser.read(files[0])
    return dict(parser['console_scripts'])


def test_installed_entry_points_match_setup_py(colcon_install):
    _, _, scripts = _parse_setup_py()
    assert _installed_entry_points(colcon_install) == scripts
    for name, target in NODE_EXECUTABLES.items():
        assert scripts.get(name) == target, f'setup.py console_scripts: {scripts}'


