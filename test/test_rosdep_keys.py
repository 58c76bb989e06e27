"""Every dependency key in package.xml resolves with rosdep on ROS 2 Jazzy / Ubuntu 24.04, and
every third-party library the package imports comes with one of those keys or is optional.

The keys that resolve are checked in (test/rosdep_keys_jazzy_noble.txt, listed by rosdep from
a named ros/rosdistro commit; scripts/rosdep-keys regenerates it), so a key that rosdep
cannot resolve (``rosdep install --from-paths src`` stops at the first one) fails here, with
no network.
"""
import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from packaging_helpers import KNOWN_ROS_PACKAGES, LAUNCH_PACKAGES, REPO, SRC_PACKAGE

KEYS_FILE = REPO / 'test' / 'rosdep_keys_jazzy_noble.txt'

#: The key that installs each third-party library imported under sdc_guidance/, or None for
#: an optional library, whose feature says in one line that it is missing (docs/install.md).
#: mcap comes with mcap-ros2-support (its pip requirement), zstandard and lz4 with mcap.
LIBRARY_KEYS = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'numba': 'python3-numba',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'tqdm': 'python3-tqdm',
    'filterpy': 'python3-filterpy-pip',
    'mcap': 'mcap-ros2-support',
    'mcap_ros2': 'mcap-ros2-support',
    'zstandard': 'mcap-ros2-support',
    'lz4': 'mcap-ros2-support',
    'dask': None,           # campaigns: inline without it (sdc_guidance.app.campaign.engine)
    'distributed': None,
}


def resolvable_keys(path: Path = KEYS_FILE) -> tuple[set, str]:
    """The keys of a checked-in list and the rosdistro commit it names."""
    lines = path.read_text(encoding='utf-8').splitlines()
    header = ' '.join(line for line in lines if line.startswith('#'))
    commit = re.search(r'ros/rosdistro ([0-9a-f]{40})', header)
    assert commit, f'{path.name} names no rosdistro commit'
    return {line.strip() for line in lines if line.strip() and not line.startswith('#')}, \
        commit.group(1)


def package_keys(path: Path = REPO / 'package.xml') -> list[str]:
    """Every dependency key of a package.xml (any <*depend> element), in order."""
    return [element.text.strip() for element in ET.parse(path).getroot()
            if element.tag.endswith('depend')]


def unresolvable(keys, known) -> list[str]:
    return [key for key in keys if key not in known]


def third_party_imports(root: Path = SRC_PACKAGE) -> dict[str, list[str]]:
    """Top-level modules imported anywhere under ``root`` (lazily too) that are neither the
    standard library, this package, nor ROS packages: {module: [files]}."""
    found = {}
    for path in sorted(root.rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top in sys.stdlib_module_names or top == root.name \
                        or top in KNOWN_ROS_PACKAGES | LAUNCH_PACKAGES:
                    continue
                found.setdefault(top, []).append(str(path.relative_to(REPO)))
    return found


def test_the_key_list_is_rosdeps_for_jazzy_on_noble():
    known, commit = resolvable_keys()
    assert len(commit) == 40
    # ROS packages (jazzy/distribution.yaml), apt rules and pip rules are all listed ...
    assert {'rclpy', 'nav_msgs', 'launch_ros', 'python3-numpy', 'python3-numba',
            'python3-filterpy-pip', 'mcap-ros2-support'} <= known
    # ... and keys without an ubuntu:noble rule are not: the five, and one whose
    # noble entry is null in base.yaml
    assert not known & {'python3-zstandard', 'python3-lz4', 'python3-distributed',
                        'python3-mcap-pip', 'python3-mcap-ros2-support-pip', 'libopen3d-dev'}
    assert len(known) > 3000


def test_every_package_xml_key_resolves_on_jazzy_noble():
    known, commit = resolvable_keys()
    keys = package_keys()
    assert len(keys) > 20
    missing = unresolvable(keys, known)
    assert not missing, (
        f'package.xml keys that rosdep cannot resolve on Jazzy / ubuntu:noble (rosdistro '
        f'{commit}): {missing}; use an existing key, or make the library optional or a '
        'documented pip step (docs/install.md), and regenerate the list with '
        'scripts/rosdep-keys if rosdistro gained the key')


def test_an_unresolvable_key_is_caught(tmp_path):
    manifest = tmp_path / 'package.xml'
    manifest.write_text(
        '<package format="3"><name>x</name><exec_depend>rclpy</exec_depend>'
        '<exec_depend>python3-lz4</exec_depend><test_depend>python3-pytest</test_depend>'
        '<depend>python3-mcap-pip</depend></package>')
    known, _ = resolvable_keys()
    assert unresolvable(package_keys(manifest), known) == ['python3-lz4', 'python3-mcap-pip']


def test_every_imported_library_has_its_key_or_is_optional():
    keys = set(package_keys())
    imports = third_party_imports()
    unmapped = {name: files for name, files in imports.items() if name not in LIBRARY_KEYS}
    assert not unmapped, (f'imported but neither given a rosdep key nor declared optional in '
                          f'{Path(__file__).name}: {unmapped}')
    without = {name: key for name, key in LIBRARY_KEYS.items()
               if name in imports and key is not None and key not in keys}
    assert not without, f'imported libraries whose key is not in package.xml: {without}'
    assert {'numpy', 'mcap', 'dask'} <= set(imports)    # the scanner sees lazy imports too
