"""A stop signal from the first instant of a node process ends it cleanly (issue 13, item 8).

Importing a node module takes 0.5-1.5 s; a SIGINT then printed a KeyboardInterrupt
traceback and a SIGTERM killed the process without a word.  Now both the app launcher's
command line (``python -u -m sdc_guidance.nodes <node>``, started with the stop signals
blocked until the entry has its handler) and setup.py's console scripts (what
``ros2 run`` executes) go through ``sdc_guidance/nodes/entry.py``: every signal, at any
delay, ends the process within 2 s, exit 0, one ``[<node>] ...`` line (``stopped during
start-up``, or the node's own report once it is built), no traceback.
"""
from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from packaging_helpers import NODE_EXECUTABLES
from sdc_guidance.app.launcher import ProcessGroup, node_command, node_of, ros_args
from sdc_guidance.nodes import entry

EXIT_BUDGET_S = 2.0
#: After Popen: 0 and 0.05 s fall in the interpreter's start-up or the entry's imports, 0.3 s
#: in the node module's imports, 0.8 s in its imports or construction (or later, when idle).
DELAYS_S = (0.0, 0.05, 0.3, 0.8)
#: A console script started by hand has no launcher to block the signals while the
#: interpreter starts (40 ms idle, mostly the site imports): its delays run from the moment
#: its SIGTERM handler appears, which must be before rclpy is loaded.
CONSOLE_DELAYS_S = (0.0, 0.3, 0.8)

#: node -> parameters that keep it running once built (a simulator waits for its subscriber)
NODES = {
    'tracker': {},
    'recorder': {'output': '{tmp}/bag_{k}', 'topics': ['/odom']},
    'simulator': {'required_subscribers': ['odom=9']},
}

#: What a node built before the signal prints instead of the start-up line: its report.
REPORTS = {'tracker': '[tracker] published ', 'simulator': '[simulator] ',
           'recorder': ': recorded '}


def _console_script(tmp_path, node: str) -> str:
    """A console script as pip and colcon write it for setup.py's ``node`` entry point."""
    module, _, function = NODE_EXECUTABLES[node].partition(':')
    path = tmp_path / node
    path.write_text(f'import sys\nfrom {module} import {function}\n'
                    "if __name__ == '__main__':\n"
                    f'    sys.exit({function}())\n')
    return str(path)


def _catches_sigterm(pid: int) -> bool:
    """Whether process ``pid`` catches SIGTERM (``SigCgt`` in /proc): a handler of ours is
    installed (the interpreter itself catches only SIGINT)."""
    try:
        with open(f'/proc/{pid}/status') as f:
            caught = next(line for line in f if line.startswith('SigCgt:'))
    except (OSError, StopIteration):
        return False
    return bool(int(caught.split()[1], 16) >> (signal.SIGTERM - 1) & 1)


def _rclpy_loaded(pid: int) -> bool:
    """Whether process ``pid`` has loaded rclpy's extension module (its node module's
    imports are well under way)."""
    try:
        with open(f'/proc/{pid}/maps') as f:
            return '_rclpy_pybind11' in f.read()
    except OSError:
        return False


def _stop_early(tmp_path, env: dict, node: str, how: str) -> list[tuple]:
    """Start ``node`` once per (signal, delay), all at once (the machine is loaded by the
    others' imports), signal each at its delay; (signal, delay, exit, seconds, log)."""
    group = ProcessGroup(str(tmp_path / 'logs'), env)
    (tmp_path / 'logs').mkdir()
    script = _console_script(tmp_path, node)
    runs = []
    try:
        delays = DELAYS_S if how == 'launcher' else CONSOLE_DELAYS_S
        for k, (sig, delay) in enumerate((s, d) for s in entry.STOP_SIGNALS for d in delays):
            params = {name: value.format(tmp=tmp_path, k=k) if isinstance(value, str) else value
                      for name, value in NODES[node].items()}
            args = ros_args({'use_sim_time': False, **params})
            label = f'{node}_{sig.name}_{delay}'
            if how == 'launcher':
                proc = group.start(node, args, name=label)
            else:
                log = open(tmp_path / 'logs' / f'{label}.log', 'w')
                proc = subprocess.Popen([sys.executable, '-u', script, *args], stdout=log,
                                        stderr=subprocess.STDOUT, env=env)
                group.processes.append((label, proc, log))
            # the delay's origin: Popen for the launcher, which blocks the stop signals
            # until the entry's handler; a console script's interpreter start otherwise
            started = time.monotonic()
            runs.append([sig, delay, proc, started if how == 'launcher' else None, None,
                         None])
        # one loop signals each process when due and notes when each has ended
        while any(run[5] is None for run in runs):
            now = time.monotonic()
            for run in runs:
                sig, delay, proc, origin, sent, ended = run
                if origin is None:
                    if _catches_sigterm(proc.pid):
                        assert not _rclpy_loaded(proc.pid), \
                            f'{how}: the stop handlers came only after the imports'
                        run[3] = now
                    elif proc.poll() is not None or now > started + 30.0:
                        run[3] = now     # the checks below fail
                elif sent is None and now >= origin + delay:
                    proc.send_signal(sig)
                    run[4] = time.monotonic()
                elif sent is not None and ended is None:
                    if proc.poll() is not None:
                        run[5] = time.monotonic()
                    elif now > sent + 10.0:
                        proc.kill()
                        proc.wait()
                        run[5] = time.monotonic()
            time.sleep(0.001)
    finally:
        group.stop(grace=1.0)
    return [(sig, delay, proc.returncode, ended - sent,
             (tmp_path / 'logs' / f'{node}_{sig.name}_{delay}.log').read_text())
            for sig, delay, proc, _, sent, ended in runs]


@pytest.mark.parametrize('how', ['launcher', 'console script'])
@pytest.mark.parametrize('node', sorted(NODES))
def test_a_signal_in_the_first_second_stops_the_node_cleanly(tmp_path, ros_domain_env, node,
                                                             how):
    start_up = 0
    results = _stop_early(tmp_path, ros_domain_env, node, how)
    print(', '.join(f'{sig.name} {delay} s: {code} in {seconds:.2f} s'
                    + (' (start-up)' if 'stopped during start-up' in log else '')
                    for sig, delay, code, seconds, log in results))
    for sig, delay, code, seconds, log in results:
        what = f'{how}, {sig.name} {delay} s after start: exit {code} after {seconds:.2f} s\n{log}'
        assert code == 0, what
        assert seconds <= EXIT_BUDGET_S, what
        assert 'Traceback' not in log, what
        stopped = [line for line in log.splitlines()
                   if line == f'[{node}] stopped during start-up']
        assert len(stopped) == 1 or (not stopped and REPORTS[node] in log), what
        start_up += len(stopped)
    # a delay of 0 is always before the node is built: the start-up path was exercised
    assert start_up >= 2


def test_the_entry_imports_nothing_heavy():
    """The entry's point is to handle signals before the heavy imports."""
    heavy = ('rclpy', 'numpy', 'yaml', 'numba', 'sdc_guidance.nodes.runner')
    code = ('import sys; import sdc_guidance.nodes.entry; '
            f'print(sorted(m for m in {heavy!r} if m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == '[]', out


def test_an_unknown_node_is_refused_with_one_line():
    result = subprocess.run([*node_command('trackerr'), '--ros-args'], capture_output=True,
                            text=True, timeout=30)
    assert result.returncode == 2, result
    assert result.stderr.count('\n') == 1 and 'NODE' in result.stderr \
        and "'trackerr'" in result.stderr, result.stderr


def test_every_executable_has_an_entry_function():
    assert set(NODE_EXECUTABLES) == set(entry.NODES)
    for node in entry.NODES:
        assert callable(getattr(entry, node))
        assert node_of(node_command(node, ['--ros-args'])) == node
    assert node_of([sys.executable, '-m', 'sdc_guidance.nodes.tracker']) == 'tracker'
    assert node_of([sys.executable, '-m', 'sdc_guidance.app.cli', 'demo']) == ''
