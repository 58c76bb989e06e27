"""scripts/setup says what it installs before the long pip step."""
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _describe(requirements: str) -> str:
    # the script's own functions, run on its requirement files (no venv, no pip)
    script = (ROOT / 'scripts' / 'setup').read_text()
    functions = script[script.index('requirement_names() {'):script.index('stamp="$venv')]
    result = subprocess.run(
        ['bash', '-c', f'set -euo pipefail\n{functions}\nvenv=/tmp/venv\n'
                       f'requirements={ROOT / requirements}\ndescribe_install'],
        capture_output=True, text=True, timeout=30, check=True)
    return result.stdout


def test_setup_names_the_requirement_file_and_main_packages():
    for requirements, extra in (('requirements.txt', None), ('requirements-test.txt', 'pytest')):
        line = _describe(requirements)
        assert line.count('\n') == 1, line
        assert f'from {requirements}:' in line and '(log: /tmp/venv/pip.log)' in line
        ros = [n for n in (ROOT / 'requirements.txt').read_text().split()
               if n.startswith('ros-jazzy-')]
        assert f'and {len(ros) - 1} ROS message packages' in line
        for name in ('numpy', 'scipy', 'numba', 'mcap', 'matplotlib', 'tqdm', extra):
            assert name is None or f' {name},' in line or f' {name};' in line, (name, line)
    # the script prints it before the installer runs
    script = (ROOT / 'scripts' / 'setup').read_text()
    assert script.index('describe_install >&2') < script.index('install_requirements > ')
