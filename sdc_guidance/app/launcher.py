"""Start several nodes as separate processes without `ros2 launch` (pip installs have none).

Each node runs as ``python -u -m sdc_guidance.nodes <name> --ros-args ...`` (what
``ros2 run sdc_guidance <name>`` runs: :mod:`sdc_guidance.nodes.entry`, which handles a stop
signal from the first instant) with its own log file, in the environment lockstep runs
between processes need (:func:`lockstep_environment`); the group stops them in reverse start
order with SIGINT, then SIGKILL after a grace period.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from typing import Any, Optional, Sequence

import yaml

from sdc_guidance.errors import (NodeStartError, RunFailedError,  # noqa: F401 (re-exported)
                                 USAGE_EXIT_CODE)
from sdc_guidance.nodes.entry import blocked_stop_signals

#: The module ``python -m`` runs a node with (``sdc_guidance/nodes/__main__.py``).
NODE_RUNNER = 'sdc_guidance.nodes'


#: Environment variables naming a Fast DDS XML profiles file (2.x reads the first; 3.x the
#: second): a user's own file is left in charge.
PROFILES_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def lockstep_environment(env: Optional[dict] = None) -> dict:
    """``env`` (default this process's) with what lockstep nodes in separate processes need,
    where the user set nothing else: the shipped Fast DDS profile (``config/fastdds_lockstep.xml``:
    a reliable subscriber acknowledges within 50 ms, not 3 s, so a source's final wait for
    acknowledgements is short) and synchronous publication (a source's messages of one
    instant leave in call order).  The launch files set the same."""
    from sdc_guidance.app.resources import share_directory
    from sdc_guidance.launch_environment import lockstep_variables

    env = dict(os.environ if env is None else env)
    wanted = lockstep_variables(os.path.join(share_directory(), 'config'))
    env.setdefault('RMW_FASTRTPS_PUBLICATION_MODE', wanted['RMW_FASTRTPS_PUBLICATION_MODE'])
    if not any(env.get(name) for name in PROFILES_VARIABLES):
        env[PROFILES_VARIABLES[0]] = wanted[PROFILES_VARIABLES[0]]
    return env


def node_command(node: str, args: Sequence[str] = ()) -> list[str]:
    """The command line :meth:`ProcessGroup.start` runs the node executable ``node``
    (e.g. ``'tracker'``) with: ``python -u -m sdc_guidance.nodes <node> <args...>``.

    See Also
    --------
    node_of : the node of such a command line.
    """
    return [sys.executable, '-u', '-m', NODE_RUNNER, node, *args]


def node_of(argv: Sequence[str]) -> str:
    """The node executable a command line :func:`node_command` built runs (also the older
    ``python -m sdc_guidance.nodes.<node>``); '' for another command line.

    Examples
    --------
    >>> node_of(['python', '-u', '-m', 'sdc_guidance.nodes', 'tracker', '--ros-args'])
    'tracker'
    """
    argv = list(argv)
    if '-m' not in argv or argv.index('-m') + 1 >= len(argv):
        return ''
    at = argv.index('-m') + 1
    if argv[at] == NODE_RUNNER:
        return argv[at + 1] if at + 1 < len(argv) else ''
    package, _, node = argv[at].rpartition('.')
    return node if package == NODE_RUNNER else ''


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


def fatal_lines(log: str) -> list[str]:
    """The ``[FATAL]`` lines a node printed into its log ``log`` (none if unreadable)."""
    try:
        with open(log, errors='replace') as f:
            return [line.strip() for line in f if '[FATAL]' in line]
    except OSError:
        return []


def interrupt(proc: subprocess.Popen, grace: float) -> int:
    """SIGINT ``proc`` unless it has ended, SIGKILL it if it is still there ``grace`` s
    later; its exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


@dataclass
class ProcessGroup:
    """Node processes sharing one environment (ROS domain, discovery range)."""

    log_dir: str
    env: dict = field(default_factory=lambda: dict(os.environ))
    processes: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self.env = lockstep_environment(self.env)

    def start(self, node: str, args: Sequence[str] = (),
              name: Optional[str] = None) -> subprocess.Popen:
        os.makedirs(self.log_dir, exist_ok=True)
        label = name or node
        log = open(os.path.join(self.log_dir, f'{label}.log'), 'w')
        # blocked until the node's entry has its handlers: a stop signal sent while the
        # interpreter starts waits for them, pending, instead of killing it without a word
        mask = blocked_stop_signals()
        try:
            proc = subprocess.Popen(node_command(node, args), stdout=log,
                                    stderr=subprocess.STDOUT, env=self.env)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        self.processes.append((label, proc, log))
        return proc

    def check_alive(self) -> None:
        """Raise if any process has already exited with an error.

        Raises
        ------
        NodeStartError
            A node exited with code 2: it refused a parameter (its FATAL lines say which).
        RunFailedError
            A node exited with another error code.
        """
        for label, proc, _ in self.processes:
            if proc.poll() == USAGE_EXIT_CODE:
                log = self.log_path(label)
                raise NodeStartError(label, USAGE_EXIT_CODE, log, fatal_lines(log))
        for label, proc, _ in self.processes:
            code = proc.poll()
            if code not in (None, 0):
                raise RunFailedError(f'{label} exited with code {code}; see '
                                     f'{self.log_path(label)}')

    def stop(self, grace: float = 10.0, keep: Sequence[str] = ()) -> dict[str, int]:
        """SIGINT every process (last started first) except those labelled in ``keep``,
        wait, SIGKILL stragglers; exit codes."""
        codes = {}
        for label, proc, log in reversed(self.processes):
            if label in keep:
                continue
            codes[label] = interrupt(proc, grace)
            log.close()
        self.processes[:] = [entry for entry in self.processes if entry[0] in keep]
        return codes

    def log_path(self, label: str) -> str:
        return os.path.join(self.log_dir, label + '.log')

    def __enter__(self) -> 'ProcessGroup':
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
