"""Start a recorded run as one composed process and follow it: progress, strangers, reports.

Every recorded run (a demo, a rerun, the recorded tests) runs its nodes, recorder included,
in one process on one executor (:mod:`sdc_guidance.nodes.composition`): completeness of the
bag and determinism hold there by construction, not by timing (docs/runner.md).  This
module starts that process, with

* an environment that keeps the run to itself (:func:`run_environment`): discovery ``OFF``
  -- nothing outside the process sees it or is seen -- unless a ROS domain is asked for, to
  watch the run with other tools; then discovery on localhost and every publisher of a
  recorded topic that is not one of the run's nodes is reported (``foreign`` lines);
* Fast DDS over UDP only (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``): no shared-memory segments
  or port locks are left behind by a process that is killed (docs/shutdown.md).  With a
  domain asked for, discovery is on localhost, where rmw_fastrtps adds shared memory anyway;

and reads its standard output: ``progress <sim s>`` for the progress bar, ``foreign <topic>
<node>`` lines, and the nodes' reports, which go to the run's log with its standard error.

rclpy is not imported here: the nodes are the other process's.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from typing import Mapping, Optional, Sequence

import yaml

from sdc_guidance.app.domain import check_domain_id
from sdc_guidance.app.launcher import interrupt
from sdc_guidance.nodes.entry import blocked_stop_signals

__all__ = ['COMPOSITION', 'CompositionResult', 'run_composition', 'run_environment',
           'write_members_file']

#: The module that runs a composition (``python -m``).
COMPOSITION = 'sdc_guidance.nodes.composition'
#: Wall seconds given to the composition to stop after SIGINT (its own deadline is 2 s,
#: :data:`sdc_guidance.nodes.process.STOP_DEADLINE_S`) before it is killed.
STOP_GRACE_S = 5.0


def run_environment(domain_id: Optional[int] = None,
                    base: Optional[Mapping[str, str]] = None) -> dict:
    """The environment of a composed run's process.

    Parameters
    ----------
    domain_id : int, optional
        ``None``: ``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF``, the run is invisible to and
        untouched by every other ROS process, whatever domain they use.  An id: the run
        is on that ROS domain, discovery on this machine, so that ``ros2 topic echo`` and
        the like see it (and strangers are reported).
    base : mapping, optional
        The environment to start from; default this process's.

    Returns
    -------
    dict
        The environment (also ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``, ``PYTHONUNBUFFERED``).

    Raises
    ------
    DomainError
        ``domain_id`` has no valid DDS ports.
    """
    env = dict(os.environ if base is None else base)
    if domain_id is None:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
        env.pop('ROS_STATIC_PEERS', None)
    else:
        env['ROS_DOMAIN_ID'] = str(check_domain_id(domain_id))
        if env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF') in ('', 'OFF'):
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def write_members_file(path: str, members: Sequence[Mapping[str, str]], source: str) -> str:
    """Write a members file (:mod:`sdc_guidance.nodes.composition`): ``members`` as
    ``{label, node, params_file, namespace}`` mappings in build order, ``source`` the label
    of the one that drives the run; returns ``path``."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w') as f:
        yaml.safe_dump({'members': [dict(m) for m in members], 'source': source}, f,
                       sort_keys=False)
    return path


@dataclass
class CompositionResult:
    """How a composed run's process ended.

    Attributes
    ----------
    code : int or None
        Its exit code; ``None`` if it was killed for exceeding the timeout.
    log : str
        Its log (standard error and the nodes' reports).
    foreign : list of (str, str)
        ``(topic, node)`` of every stranger publishing a recorded topic.
    last_progress : float
        The last simulated time reported, s.
    timed_out : bool
        Killed after ``timeout`` wall seconds.
    """

    code: Optional[int]
    log: str
    foreign: list = field(default_factory=list)
    last_progress: float = 0.0
    timed_out: bool = False


def run_composition(members_file: str, log: str, env: Mapping[str, str],
                    duration: float = 0.0, description: str = 'run',
                    timeout: float = 900.0) -> CompositionResult:
    """Run ``python -m sdc_guidance.nodes.composition members_file`` to its end.

    Parameters
    ----------
    members_file : str
        The composition's members file (:func:`write_members_file`).
    log : str
        File for its standard error and its reports.
    env : mapping
        Its environment (:func:`run_environment`).
    duration : float
        Simulated seconds of the run, the progress bar's total (0: no total).
    description : str
        The progress bar's label.
    timeout : float
        Wall seconds after which it is stopped (SIGINT, then killed).

    Returns
    -------
    CompositionResult

    Raises
    ------
    KeyboardInterrupt
        After stopping the process (SIGINT, bounded), when this process was interrupted.
    """
    from tqdm import tqdm

    os.makedirs(os.path.dirname(os.path.abspath(log)), exist_ok=True)
    result = CompositionResult(None, log)
    with open(log, 'w') as log_file:
        # blocked until the composition's entry has its handlers: a stop signal sent while
        # the interpreter starts waits for them instead of killing it without a word
        mask = blocked_stop_signals()
        try:
            proc = subprocess.Popen([sys.executable, '-u', '-m', COMPOSITION, members_file],
                                    stdout=subprocess.PIPE, stderr=log_file, env=dict(env),
                                    text=True, errors='replace')
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        timer = threading.Timer(timeout, _stop, (proc, result))
        timer.daemon = True
        timer.start()
        bar = tqdm(total=duration or None, desc=description, unit='sim s', leave=False,
                   bar_format='{l_bar}{bar}| {n:.1f}/{total_fmt} sim s [{elapsed}]'
                   if duration else None)
        try:
            for line in proc.stdout:
                _read_line(line, result, bar, log_file)
            proc.wait()
        except KeyboardInterrupt:
            _stop(proc, result, timed_out=False)
            raise
        finally:
            timer.cancel()
            bar.close()
            if proc.poll() is None:
                _stop(proc, result, timed_out=False)
    result.code = None if result.timed_out else proc.returncode
    return result


def _read_line(line: str, result: CompositionResult, bar, log_file) -> None:
    """One line of the composition's standard output."""
    word, _, rest = line.strip().partition(' ')
    if word == 'progress':
        try:
            t = float(rest)
        except ValueError:
            t = result.last_progress
        if bar.total:
            t = min(t, bar.total)
        bar.update(max(0.0, t - bar.n))
        result.last_progress = t
        return
    if word == 'foreign':
        topic, _, node = rest.partition(' ')
        result.foreign.append((topic, node))
    log_file.write(line)
    log_file.flush()


def _stop(proc: subprocess.Popen, result: CompositionResult, timed_out: bool = True) -> None:
    """SIGINT, then SIGKILL after :data:`STOP_GRACE_S`."""
    result.timed_out = result.timed_out or timed_out
    interrupt(proc, STOP_GRACE_S)
