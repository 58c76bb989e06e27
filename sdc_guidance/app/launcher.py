"""Start several nodes as separate processes without `ros2 launch` (pip installs have none).

Each node runs as ``python -u -m sdc_guidance.nodes <name> --ros-args ...`` (what
``ros2 run sdc_guidance <name>`` runs: :mod:`sdc_guidance.nodes.entry`, which handles a stop
signal from the first instant) with its own log file; the group stops them in reverse start
order with SIGINT, then SIGKILL after a grace period.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Sequence

import yaml

from sdc_guidance.errors import (NodeStartError, RunFailedError,  # noqa: F401 (re-exported)
                                 USAGE_EXIT_CODE)
from sdc_guidance.nodes.entry import blocked_stop_signals
from sdc_guidance.nodes.spin import spin_until

#: The module ``python -m`` runs a node with (``sdc_guidance/nodes/__main__.py``).
NODE_RUNNER = 'sdc_guidance.nodes'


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


@dataclass
class ProcessGroup:
    """Node processes sharing one environment (ROS domain, discovery range)."""

    log_dir: str
    env: dict = field(default_factory=lambda: dict(os.environ))
    processes: list = field(default_factory=list)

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
        check_started(self)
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
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=grace)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            codes[label] = proc.returncode
            log.close()
        self.processes[:] = [entry for entry in self.processes if entry[0] in keep]
        return codes

    def log_path(self, label: str) -> str:
        return os.path.join(self.log_dir, label + '.log')

    def __enter__(self) -> 'ProcessGroup':
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def check_started(group: ProcessGroup) -> None:
    """Raise :class:`NodeStartError` if a process of ``group`` refused its parameters (exit
    code 2); other exits are left to whoever stops the run (a dead recorder's bag is
    repaired there, :func:`finish_recorded_run`)."""
    for label, proc, _ in group.processes:
        if proc.poll() == USAGE_EXIT_CODE:
            log = os.path.join(group.log_dir, label + '.log')
            raise NodeStartError(label, USAGE_EXIT_CODE, log, fatal_lines(log))


def wait_for_file(path: str, timeout: float, group: Optional[ProcessGroup] = None) -> None:
    """Wait (bounded) until ``path`` exists, failing early if a group process dies."""

    def appeared() -> bool:
        if os.path.exists(path):
            return True
        if group is not None:
            group.check_alive()
        return False

    if not spin_until(time.sleep, appeared, timeout, poll=0.05):
        raise TimeoutError(f'{path} did not appear within {timeout} s')


def bag_message_counts(bag: str) -> dict[str, int]:
    """Messages per topic a bag's ``metadata.yaml`` lists (the recorder keeps it current
    while recording, at every flush); ``{}`` while it names none."""
    try:
        with open(os.path.join(bag, 'metadata.yaml')) as f:
            info = yaml.safe_load(f)['rosbag2_bagfile_information']
        return {e['topic_metadata']['name']: int(e['message_count'])
                for e in info['topics_with_message_count']}
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return {}


def _shortfall(recorded: dict[str, int], expected: dict[str, int]) -> dict[str, tuple[int, int]]:
    return {topic: (recorded.get(topic, 0), n) for topic, n in expected.items()
            if recorded.get(topic, 0) < n}


#: Seconds :func:`finish_recorded_run` lets the run's live publishers repair what the bag
#: misses (two heartbeat periods of Fast DDS's default 3 s, and the recorder's flush).
REPAIR_WAIT_S = 7.0


def finish_recorded_run(group: ProcessGroup, bag: str,
                        published: Callable[[], dict[str, int]], recorder: str = 'recorder',
                        timeout: float = 30.0,
                        say: Callable[[str], None] = print) -> dict[str, int]:
    """Stop a recorded run so that its bag holds everything that was published.

    ``published()`` returns what the other processes sent, by topic (the scenario runner
    takes it from the nodes' /diagnostics, once their run is over).  While they still live,
    the bag is first given up to :data:`REPAIR_WAIT_S` to list as many: a reliable writer
    resends a sample lost in transit only at its next heartbeat (Fast DDS: every 3 s), and
    only while it exists (seen: a tracker's two periodic reports missing from a bag that
    held its later final one, under load).  Then they are stopped (last started first), so
    their publishing is over and their reports are final, and the recorder is stopped only
    once its bag lists at least as many (bounded by ``timeout``).  A recorder that died is
    reported and its bag repaired (:func:`sdc_guidance.bag.repair.repair_bag`).  Finally the
    bag is counted.

    Returns
    -------
    dict
        Exit codes by process label.

    Raises
    ------
    RunFailedError
        If a process exited with an error, the recorder died, or the bag holds fewer
        messages on a topic than were published -- such a run is never a success.
    """
    from sdc_guidance.bag.reader import topic_info
    from sdc_guidance.bag.repair import bag_needs_repair, repair_bag

    alive = [proc for label, proc, _ in group.processes if label == recorder]

    def wait_for_bag(expected: Callable[[], dict[str, int]], seconds: float) -> None:
        """Until the bag lists ``expected()`` or the recorder is gone, at most ``seconds``."""
        spin_until(time.sleep, lambda: not alive or alive[0].poll() is not None or
                   not _shortfall(bag_message_counts(bag), expected()), seconds, poll=0.05)

    wait_for_bag(published, REPAIR_WAIT_S)
    codes = group.stop(keep=(recorder,))
    logs = group.log_dir
    expected = published()
    wait_for_bag(lambda: expected, timeout)
    codes.update(group.stop())
    problems = [f'{label} exited with code {code}' for label, code in codes.items() if code != 0]
    if os.path.isdir(bag) and bag_needs_repair(bag):
        report = repair_bag(bag)
        say(f'the recorder did not close the bag (exit code {codes.get(recorder)}); '
            + report.describe())
    if problems:
        raise RunFailedError(f"{'; '.join(problems)}; logs in {logs}")
    recorded = {name: info.message_count for name, info in topic_info(bag).items()}
    missing = _shortfall(recorded, expected)
    if missing:
        detail = ', '.join(f'{topic}: {got} of {n}' for topic, (got, n) in missing.items())
        raise RunFailedError(f'the bag misses published messages ({detail}); bag {bag}, '
                             f'logs in {logs}')
    return codes
