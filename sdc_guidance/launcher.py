"""Start several nodes as separate processes without `ros2 launch` (pip installs have none).

Each node runs as ``python -m sdc_guidance.nodes.<name> --ros-args ...`` with its own log file;
the group stops them in reverse start order with SIGINT, then SIGKILL after a grace period.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Optional, Sequence

import yaml


def ros_args(params: dict | None = None, params_file: Optional[str] = None,
             remap: dict | None = None, namespace: str = '') -> list[str]:
    """``--ros-args`` command-line for parameters, a parameter file, remappings, namespace."""
    args = ['--ros-args']
    if params_file:
        args += ['--params-file', params_file]
    for name, value in (params or {}).items():
        args += ['-p', f'{name}:={parameter_value(value)}']
    for old, new in (remap or {}).items():
        args += ['-r', f'{old}:={new}']
    if namespace:
        args += ['-r', f'__ns:=/{namespace.strip("/")}']
    return args


def parameter_value(value: Any) -> str:
    """``value`` as the YAML that rcl parses a ``-p name:=value`` value as, so it arrives with
    its type: the string '1' stays a string, 'true' is not a bool, 'a: b' not a map, quotes
    and lists survive.

    Examples
    --------
    >>> parameter_value('1'), parameter_value(True), parameter_value(["it's", 'b'])
    ("'1'", 'true', '["it\'s", b]')
    """
    if isinstance(value, tuple):
        value = list(value)
    text = yaml.safe_dump(value, default_flow_style=True, width=math.inf, allow_unicode=True)
    if text.endswith('\n...\n'):       # the document end marker after a plain scalar
        text = text[:-len('\n...\n')]
    return text.strip()


@dataclass
class ProcessGroup:
    """Node processes sharing one environment (ROS domain, discovery range)."""

    log_dir: str
    env: dict = field(default_factory=lambda: dict(os.environ))
    processes: list = field(default_factory=list)

    def start(self, node: str, args: Sequence[str] = (), name: Optional[str] = None) -> subprocess.Popen:
        os.makedirs(self.log_dir, exist_ok=True)
        label = name or node
        log = open(os.path.join(self.log_dir, f'{label}.log'), 'w')
        proc = subprocess.Popen([sys.executable, '-u', '-m', f'sdc_guidance.nodes.{node}', *args],
                                stdout=log, stderr=subprocess.STDOUT, env=self.env)
        self.processes.append((label, proc, log))
        return proc

    def check_alive(self) -> None:
        """Raise if any process has already exited with an error."""
        for label, proc, _ in self.processes:
            code = proc.poll()
            if code not in (None, 0):
                raise RuntimeError(f'{label} exited with code {code}; see '
                                   f'{os.path.join(self.log_dir, label + ".log")}')

    def stop(self, grace: float = 10.0) -> dict[str, int]:
        """SIGINT every process (last started first), wait, SIGKILL stragglers; exit codes."""
        codes = {}
        for label, proc, log in reversed(self.processes):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=grace)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            codes[label] = proc.returncode
            log.close()
        self.processes.clear()
        return codes

    def __enter__(self) -> 'ProcessGroup':
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def wait_for_file(path: str, timeout: float, group: Optional[ProcessGroup] = None) -> None:
    """Wait (bounded) until ``path`` exists, failing early if a group process dies."""
    deadline = time.monotonic() + timeout
    while not os.path.exists(path):
        if group is not None:
            group.check_alive()
        if time.monotonic() > deadline:
            raise TimeoutError(f'{path} did not appear within {timeout} s')
        time.sleep(0.05)
