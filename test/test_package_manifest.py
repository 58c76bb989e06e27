"""The package manifest: package.xml (format 3, ament_python, exec_depends cover the ROS
imports) agrees with setup.py, and colcon builds it as a ROS ament_python package whose
install holds the ament index marker, every module and the shipped data files.
"""
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from packaging_helpers import (DEFAULT_TABLE, KNOWN_ROS_PACKAGES, PACKAGE, REPO, SRC_PACKAGE,
                               _assert_installed_matches_sources, _exec_depends, _parse_setup_py,
                               _ros_imports, _source_files)


def test_build_writes_nothing_into_the_source_tree(colcon_install):
    created = colcon_install.artifacts_after - colcon_install.artifacts_before
    assert not created, f'colcon build wrote {sorted(created)} into {REPO}'


def test_colcon_built_it_as_ros_ament_python(colcon_install):
    share = colcon_install.prefix / 'share'
    assert (share / 'colcon-core' / 'packages' / PACKAGE).is_file()
    # the AMENT_PREFIX_PATH hook is only generated for ROS (ament_python) packages
    assert (share / PACKAGE / 'hook' / 'ament_prefix_path.dsv').is_file()


def test_ament_index_marker_and_package_xml_installed(colcon_install):
    share = colcon_install.prefix / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    installed = share / PACKAGE / 'package.xml'
    assert installed.is_file()
    assert ET.parse(installed).getroot().findtext('name') == PACKAGE


def test_python_package_importable_from_install(colcon_install):
    env = dict(os.environ, PYTHONPATH=str(colcon_install.site), PYTHONDONTWRITEBYTECODE='1')
    proc = subprocess.run(
        [sys.executable, '-c', 'import sdc_guidance; print(sdc_guidance.__file__)'],
        cwd=colcon_install.tmp, env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    imported = Path(proc.stdout.strip().splitlines()[-1]).resolve()
    assert imported == (colcon_install.site / PACKAGE / '__init__.py').resolve()


def test_every_source_module_installed(colcon_install):
    # a module missing here is typically in a sub-package without __init__.py
    _assert_installed_matches_sources(
        colcon_install, 'modules', _source_files('**/*.py', colcon_install.site / PACKAGE))


def test_default_policy_table_installed_iff_shipped(colcon_install):
    table = str(DEFAULT_TABLE)
    installed = (colcon_install.site / PACKAGE / DEFAULT_TABLE).is_file()
    if table in colcon_install.sources_before['npz'] & colcon_install.sources_after['npz']:
        assert installed, f'{table} is in the source tree but not installed (package_data?)'
    if table not in colcon_install.sources_before['npz'] | colcon_install.sources_after['npz']:
        assert not installed, f'{table} is installed but not in the source tree'
    _assert_installed_matches_sources(
        colcon_install, 'npz', _source_files('data/*.npz', colcon_install.site / PACKAGE))


def test_package_xml_format_name_build_type():
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == PACKAGE
    assert root.findtext('export/build_type') == 'ament_python'

    from catkin_pkg.package import parse_package
    warnings = []
    pkg = parse_package(str(REPO / 'package.xml'), warnings=warnings)
    assert not warnings, warnings
    assert pkg.package_format == 3
    assert pkg.name == PACKAGE
    assert pkg.get_build_type() == 'ament_python'


def test_package_xml_agrees_with_setup_py():
    from catkin_pkg.package import parse_package
    pkg = parse_package(str(REPO / 'package.xml'))
    name, version, _ = _parse_setup_py()
    assert (name, version) == (pkg.name, pkg.version)


def test_ros_import_scanner():
    source = (
        'import rclpy\nimport rclpy.node\nfrom nav_msgs.msg import Odometry\n'
        'import numpy as np, geometry_msgs.msg\nfrom . import std_msgs\n'
        'from .sensor_msgs import x\nimport rclpyx\n'
        'def f():\n    from diagnostic_msgs.msg import DiagnosticArray\n')
    assert _ros_imports(source) & KNOWN_ROS_PACKAGES == {
        'rclpy', 'nav_msgs', 'geometry_msgs', 'diagnostic_msgs'}


def test_ros_imports_are_exec_depends():
    exec_depends = _exec_depends()
    missing = {}
    for path in sorted(SRC_PACKAGE.rglob('*.py')):
        used = _ros_imports(path.read_text(), str(path)) & KNOWN_ROS_PACKAGES
        for dep in sorted(used - exec_depends):
            missing.setdefault(dep, []).append(str(path.relative_to(REPO)))
    assert not missing, f'imported but not <exec_depend> in package.xml: {missing}'


