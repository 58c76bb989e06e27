"""The linter runs as a test, as ament_flake8 does in ROS packages (config: ruff.toml)."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing():
    result = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache', '.'],
                            cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_linter_would_see_a_fault(tmp_path):
    bad = tmp_path / 'bad.py'
    bad.write_text('import os\nx = "double quotes"\n')
    result = subprocess.run([sys.executable, '-m', 'ruff', 'check', '--no-cache',
                             '--config', str(ROOT / 'ruff.toml'), str(bad)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert 'F401' in result.stdout and 'Q000' in result.stdout
