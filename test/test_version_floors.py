"""requirements.txt admits the library versions of a ROS 2 Jazzy install on Ubuntu 24.04
(requirements-floors.txt), and with exactly those the package works: scripts/check-floors
installs them into a second venv and runs the ROS-free tests, a demo and a campaign there.
That takes minutes (a venv of its own, numba 0.58's slow compiles of the smoother), so it is
marked slow: ``scripts/test -m slow test/test_version_floors.py``."""
import os
import subprocess
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]


def _requirements(path: Path) -> dict:
    """{name: Requirement} of a requirements file (no -r includes, no options)."""
    found = {}
    for line in path.read_text().splitlines():
        line = line.split('#')[0].strip()
        if line and not line.startswith('-'):
            requirement = Requirement(line)
            found[requirement.name.lower()] = requirement
    return found


def test_the_floors_are_the_issue_20_versions():
    floors = {name: str(r.specifier) for name, r in _requirements(
        ROOT / 'requirements-floors.txt').items()}
    assert floors == {'numpy': '==1.26.4', 'scipy': '==1.11.4', 'matplotlib': '==3.6.3',
                      'numba': '==0.58.1'}


def test_requirements_admit_the_floors():
    required = _requirements(ROOT / 'requirements.txt')
    for name, floor in _requirements(ROOT / 'requirements-floors.txt').items():
        pinned = Version(next(iter(floor.specifier)).version)
        assert name in required, f'{name} is not in requirements.txt'
        assert required[name].specifier.contains(pinned), (
            f'requirements.txt: {required[name]} refuses {name} {pinned}, the version of a ROS '
            'install (requirements-floors.txt)')


def test_the_check_would_see_a_floor_refused(tmp_path):
    strict = tmp_path / 'requirements.txt'
    strict.write_text('numba>=0.60  # a comment\nnumpy>=1.26\n')
    required = _requirements(strict)
    assert not required['numba'].specifier.contains(Version('0.58.1'))
    assert required['numpy'].specifier.contains(Version('1.26.4'))


@pytest.mark.slow
def test_the_floors_install_and_the_package_works_with_them():
    result = subprocess.run([str(ROOT / 'scripts' / 'check-floors'), '-x'], cwd=ROOT,
                            env=dict(os.environ), capture_output=True, text=True,
                            timeout=3600)
    tail = '\n'.join((result.stdout + result.stderr).splitlines()[-40:])
    assert result.returncode == 0, tail
    assert 'check-floors: installed numpy 1.26.4, scipy 1.11.4, matplotlib 3.6.3, ' \
           'numba 0.58.1' in result.stdout
    for step in ('ROS-free tests passed', 'demo finished', 'campaign finished', 'passed'):
        assert f'check-floors: {step}' in result.stdout, tail
