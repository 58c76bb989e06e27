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

pytestmark = pytest.mark.timing   # pytest.ini: a session of their own, one at a time

EXIT_BUDGET_S = 2.0
#: After Popen: 0 and 0.05 s fall in the interpreter's start-up or the entry's imports, 0.3 s
#: in the node module's imports, 0.8 s in its imports or construction (or later, when idle).
DELAYS_S = (0.0, 0.05, 0.3, 0.8)
#: A console script started by hand has no launcher to block the signals while the
#: interpreter starts (40 ms idle, mostly the site imports): its delays run from the moment
#: its SIGTERM handler appears, which must be before rclpy is loaded (checked in _check).
CONSOLE_DELAYS_S = (0.0, 0.3, 0.8)

#: node -> parameters that keep it running once built (a simulator waits for its subscriber,
#: a replay plays slowly); '{tmp}' and '{k}' are filled in per start
NODES = {
    'tracker': {},
    'recorder': {'output': '{tmp}/bag_{k}', 'topics': ['/odom']},
    'simulator': {'required_subscribers': ['odom=9']},
    'wind_guidance': {'law': 'gpp'},
    'formation_agent': {'mode': 'reference', 'neighbours': ['other'],
                        'nominal_distances': [5.0]},
    'self_trigger': {},
    'sampled_plant': {'required_subscribers': ['state=9']},
    'team_simulator': {'agents': 2, 'required_subscribers': ['agent0/odom=9']},
    'replay': {'bag': '{tmp}/replay_bag', 'rate': 0.01},
}


def _report_line(node: str, log: str) -> bool:
    """Whether ``log`` holds the report of a node built before the signal came: the life
    cycle's ``[<node>] ...`` line (the recorder's says what it recorded)."""
    return any(line.startswith(f'[{node}] ') and 'stopped during start-up' not in line
               for line in log.splitlines())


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


def _stop_early(tmp_path, env: dict, how: str, plan: list, again: float | None = None
                ) -> list[tuple]:
    """Start a process per (node, signal, delay) of ``plan``, all at once (the machine is
    loaded by the others' imports), signal each at its delay (and, with ``again``, send the
    other stop signal that many seconds later); (node, signal, delay, exit, seconds from the
    signal to the exit, log, whether a console script's handler was seen before rclpy was
    loaded) per start."""
    group = ProcessGroup(str(tmp_path / 'logs'), env)
    (tmp_path / 'logs').mkdir()
    # written before any start: rewritten while a process reads it, a script can be empty
    scripts = {node: _console_script(tmp_path, node) for node, _, _ in plan}
    runs, early = [], {}
    try:
        for k, (node, sig, delay) in enumerate(plan):
            params = {name: value.format(tmp=tmp_path, k=k) if isinstance(value, str) else value
                      for name, value in NODES[node].items()}
            args = ros_args({'use_sim_time': False, **params})
            label = f'{node}_{sig.name}_{delay}'
            if how == 'launcher':
                proc = group.start(node, args, name=label)
            else:
                log = open(tmp_path / 'logs' / f'{label}.log', 'w')
                proc = subprocess.Popen([sys.executable, '-u', scripts[node], *args],
                                        stdout=log, stderr=subprocess.STDOUT, env=env)
                group.processes.append((label, proc, log))
            started = time.monotonic()
            # the delay's origin: Popen for the launcher, which blocks the stop signals
            # until the entry's handler; a console script's handler otherwise
            runs.append([node, sig, delay, proc, started if how == 'launcher' else None, None,
                         None])
        # one loop signals each process when due and notes when each has ended
        while any(run[6] is None for run in runs):
            now = time.monotonic()
            for run in runs:
                _, sig, delay, proc, origin, sent, ended = run[:7]
                if origin is None:
                    if _catches_sigterm(proc.pid):
                        early[proc.pid] = not _rclpy_loaded(proc.pid)
                        run[4] = now
                    elif proc.poll() is not None or now > started + 30.0:
                        run[4] = now     # the checks below fail
                elif sent is None and now >= origin + delay:
                    proc.send_signal(sig)
                    run[5] = time.monotonic()
                elif sent is not None and ended is None:
                    if again is not None and len(run) == 7 and now >= sent + again:
                        other, = set(entry.STOP_SIGNALS) - {sig}
                        proc.send_signal(other)
                        run.append(other)
                    if proc.poll() is not None:
                        run[6] = time.monotonic()
                    elif now > sent + 10.0:
                        proc.kill()
                        proc.wait()
                        run[6] = time.monotonic()
            time.sleep(0.001)
    finally:
        group.stop(grace=1.0)
    return [(node, sig, delay, proc.returncode, ended - sent,
             (tmp_path / 'logs' / f'{node}_{sig.name}_{delay}.log').read_text(),
             early.get(proc.pid, False))
            for node, sig, delay, proc, _, sent, ended, *_ in runs]


def _check(how: str, results: list) -> int:
    """Every start exited 0 within the budget, printed one start-up line or its report,
    and no traceback; returns how many stopped during start-up."""
    print(', '.join(f'{node} {sig.name} {delay} s: {code} in {seconds:.2f} s'
                    + (' (start-up)' if 'stopped during start-up' in log else '')
                    for node, sig, delay, code, seconds, log, _ in results))
    if how == 'console script':
        # the entry installs the handler before the node module's imports: 30-150 ms before
        # rclpy is loaded (idle); this test's polling, starved by the starts, may miss that
        # in some starts, never in all (the node's own handler comes after every import)
        assert any(early for *_, early in results), \
            'the stop handlers came only after the imports in every start'
    start_up = 0
    for node, sig, delay, code, seconds, log, _ in results:
        what = (f'{how}, {node}, {sig.name} {delay} s after start: exit {code} after '
                f'{seconds:.2f} s\n{log}')
        assert code == 0, what
        assert seconds <= EXIT_BUDGET_S, what
        assert 'Traceback' not in log, what
        stopped = [line for line in log.splitlines()
                   if line == f'[{node}] stopped during start-up']
        assert len(stopped) == 1 or (not stopped and _report_line(node, log)), what
        start_up += len(stopped)
    return start_up


@pytest.mark.parametrize('how', ['launcher', 'console script'])
@pytest.mark.parametrize('node', ['recorder', 'simulator', 'tracker'])
def test_a_signal_in_the_first_second_stops_the_node_cleanly(tmp_path, ros_domain_env, node,
                                                             how):
    delays = DELAYS_S if how == 'launcher' else CONSOLE_DELAYS_S
    plan = [(node, sig, delay) for sig in entry.STOP_SIGNALS for delay in delays]
    # a delay of 0 is always before the node is built: the start-up path was exercised
    assert _check(how, _stop_early(tmp_path, ros_domain_env, how, plan)) >= 2


@pytest.mark.parametrize('how', ['launcher', 'console script'])
def test_every_node_stops_cleanly_during_its_imports(tmp_path, ros_domain_env, how):
    """All nine executables at once, SIGINT and SIGTERM alternately, 0.3 s after the
    start (launcher) or their handler (console script): in their imports on this machine,
    or, built already, with their report."""
    _replay_bag(tmp_path / 'replay_bag')
    plan = [(node, entry.STOP_SIGNALS[i % 2], 0.3) for i, node in enumerate(sorted(NODES))]
    _check(how, _stop_early(tmp_path, ros_domain_env, how, plan))


def test_a_second_signal_is_neither_doubled_nor_raised(tmp_path, ros_domain_env):
    """Ctrl-C then SIGTERM 20 ms later, in the imports (0.05-0.3 s) and once built (1.5 s:
    during the shutdown): only the first counts; one line, exit 0, no traceback."""
    plan = [('tracker', sig, delay) for sig in entry.STOP_SIGNALS for delay in (0.05, 0.3, 1.5)]
    _check('launcher', _stop_early(tmp_path, ros_domain_env, 'launcher', plan, again=0.02))


def _replay_bag(path) -> None:
    """A bag of 10 s of odometry for the replay node to play."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    from sdc_guidance.bag import McapBagWriter
    from sdc_guidance.nodes.messages import seconds_to_stamp

    with McapBagWriter(path) as writer:
        writer.add_topic('/odom', 'nav_msgs/msg/Odometry')
        for k in range(100):
            msg = Odometry()
            msg.header.stamp = seconds_to_stamp(0.1 * k)
            writer.write('/odom', serialize_message(msg), int(0.1 * k * 1e9))


def test_the_entry_imports_nothing_heavy():
    """The entry's point is to handle signals before the heavy imports."""
    heavy = ('rclpy', 'numpy', 'yaml', 'numba', 'sdc_guidance.nodes.process')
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


def test_an_interrupt_python_swallows_is_delivered_again():
    """Raised inside a weakref callback (importlib's module locks, during an import), the
    interrupt is printed as 'Exception ignored' and swallowed; the entry delivers the signal
    again, so it is raised in the next Python step outside the callback, quietly."""
    code = '\n'.join([
        'import os, signal, time, weakref',
        'from sdc_guidance.nodes import entry',
        'entry.install()',
        'class Thing: pass',
        'thing = Thing()',
        'def callback(ref):',
        '    os.kill(os.getpid(), signal.SIGTERM)',
        '    time.sleep(0.05)           # the handler runs here, inside the callback',
        'ref = weakref.ref(thing, callback)',
        'try:',
        '    del thing',
        '    end = time.monotonic() + 5.0',
        '    while time.monotonic() < end:',
        '        pass',
        "    print('not interrupted')",
        'except KeyboardInterrupt:',
        "    print('interrupted after the callback')"])
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=30)
    assert result.stdout.strip() == 'interrupted after the callback', result
    assert 'Exception ignored' not in result.stderr and 'Traceback' not in result.stderr, \
        result.stderr
