"""`sdc-guidance demo` runs made once per test session and shared between test modules.

A demo run costs seconds of processes (the formation agents' smoother tens of seconds), so
the modules that check one kind's numbers and test_app_runner.py, which checks every kind's
run folder, look at the same run when they ask for the same command line.
"""
from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class DemoRun:
    """One finished ``sdc-guidance demo`` process and its run folder."""

    returncode: int
    stdout: str
    stderr: str
    root: Path           # the --output folder

    @property
    def run_dir(self) -> Path:
        return (self.root / 'latest').resolve()

    @property
    def summary(self) -> dict:
        return json.loads((self.run_dir / 'summary.json').read_text())


_RUNS: dict[tuple, DemoRun] = {}


def demo_run(tmp_path_factory, *args: str, timeout: float = 900.0) -> DemoRun:
    """``sdc-guidance demo ARGS --output <new folder> --domain-id <the session's>``, run on
    first use and cached by ``args``."""
    if args not in _RUNS:
        root = tmp_path_factory.mktemp('demo')
        done = subprocess.run(
            [sys.executable, '-m', 'sdc_guidance.app.cli', 'demo', *args, '--output', str(root)],
            capture_output=True, text=True, timeout=timeout)
        _RUNS[args] = DemoRun(done.returncode, done.stdout, done.stderr, root)
    return _RUNS[args]
