"""`sdc-guidance demo` runs made once per test run and shared between test modules.

A demo run costs seconds of processes (the formation agents' smoother tens of seconds), so
the modules that check one kind's numbers and test_scenario_run.py, which checks every kind's
run folder, look at the same run when they ask for the same command line -- also when
pytest-xdist runs those modules in different worker processes: the run is made by the first
worker that asks, under a file lock in the folder the workers share, and read back by the
others.
"""
from __future__ import annotations

import fcntl
import hashlib
import json
import os
import subprocess
import sys
from dataclasses import asdict, dataclass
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


def _shared_folder(tmp_path_factory) -> Path:
    """The folder every worker of this test run sees: the base temporary folder, or under
    pytest-xdist its parent (the workers' own folders are ``popen-gw<N>`` in it)."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get('PYTEST_XDIST_WORKER') else base


def demo_run(tmp_path_factory, *args: str, timeout: float = 900.0) -> DemoRun:
    """``sdc-guidance demo ARGS --output <folder>``, run on first use in this test run and
    shared by ``args`` (a later caller, in this process or another worker, gets the same
    run)."""
    key = hashlib.sha256(json.dumps(args).encode()).hexdigest()[:16]
    root = _shared_folder(tmp_path_factory) / 'demo-runs' / key
    root.mkdir(parents=True, exist_ok=True)
    with open(root.with_suffix('.lock'), 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)     # released when closed, or when the worker dies
        record = root.with_suffix('.json')     # beside the --output folder, not in it
        if not record.exists():
            done = subprocess.run(
                [sys.executable, '-m', 'sdc_guidance.app.cli', 'demo', *args,
                 '--output', str(root)], capture_output=True, text=True, timeout=timeout)
            run = DemoRun(done.returncode, done.stdout, done.stderr, root)
            record.write_text(json.dumps({**asdict(run), 'root': str(root)}))
        saved = json.loads(record.read_text())
    return DemoRun(saved['returncode'], saved['stdout'], saved['stderr'], Path(saved['root']))
