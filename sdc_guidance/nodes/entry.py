"""Process entry of every node: a stop signal ends it cleanly from the first instant.

While a node starts (imports, construction) a SIGINT or SIGTERM interrupts it: the handler
raises :class:`KeyboardInterrupt`.  Once it runs (:func:`running`) the handler only sets
:data:`stop_requested`, which every wait polls (:mod:`sdc_guidance.nodes.spin`), so no
callback is interrupted half-way; the stop is :mod:`sdc_guidance.nodes.process`'s.

``ros2 run sdc_guidance <node>`` (setup.py's console scripts: :func:`tracker`, ...) and
``python -m sdc_guidance.nodes <node> --ros-args ...`` (:func:`main`, which the app launcher
uses) come here.  Importing a node module (rclpy, numpy, numba, the policy tables) takes
0.5 s on an idle machine and 1-1.5 s under load; before, SIGINT in that time printed a
``KeyboardInterrupt`` traceback and SIGTERM killed the process without a word.  This module
imports only the standard library, installs :func:`interrupt_start_up` for SIGINT and
SIGTERM, and only then imports the node module and calls its ``main``.  A signal before the
node takes over (``nodes/process.run_node`` installs the same handler, so none falls between
the two) ends the process with one line, ``[<node>] stopped during start-up``, exit 0.

The one stop signal that counts is the first: while its interrupt is on its way, and once a
stop has begun (:func:`stop_begun`: a signal, or the node ending for another reason), later
signals are ignored, so a second Ctrl-C cannot raise out of the shutdown (``run_node``'s
stop deadline bounds it) nor print the start-up line after a node has run.  An interrupt
Python swallowed is delivered again (:func:`_quiet_interrupts`).

``python -m sdc_guidance.nodes.<node>`` still runs a node, with these handlers only from
``run_node`` on (after the imports).
"""
from __future__ import annotations

import importlib
import os
import signal
import sys
import threading

from sdc_guidance.errors import USAGE_EXIT_CODE

#: The node executables, each a module ``sdc_guidance.nodes.<node>`` with a ``main``.
NODES = ('simulator', 'tracker', 'recorder', 'replay', 'self_trigger', 'sampled_plant',
         'formation_agent', 'team_simulator', 'wind_guidance')

#: The signals that stop a node.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

#: Set by the first SIGINT/SIGTERM: an error the executor raises afterwards is part of
#: stopping, and a start-up that swallowed the interrupt still stops.
stop_requested = threading.Event()

#: Set once the process is stopping (:func:`stop_begun`: the node's shutdown path runs):
#: further stop signals are redundant.
_stopping = threading.Event()

#: Set once the nodes are built and running (:func:`running`): a stop signal then only sets
#: :data:`stop_requested`.
_running = threading.Event()

#: The signal whose interrupt is on its way (raised, not yet swallowed), or None.
_interrupting: list = [None]


def interrupt_start_up(signum: int, frame) -> None:
    """Stop-signal handler: sets :data:`stop_requested`; during start-up it also raises
    :class:`KeyboardInterrupt` in the main thread (between two Python steps: an import or a
    node's construction stops there), once: while that interrupt is on its way, or once a
    stop has begun, signals are ignored."""
    if _stopping.is_set() or _interrupting[0] is not None:
        return
    stop_requested.set()
    if _running.is_set():
        return
    _interrupting[0] = signum
    raise KeyboardInterrupt(signal.Signals(signum).name)


def install(process: bool = True) -> dict:
    """Install :func:`interrupt_start_up` for :data:`STOP_SIGNALS` and unblock them.

    The app launcher starts a node with them blocked (:func:`blocked_stop_signals`), so that
    one sent during the interpreter's own start-up waits, pending, until here.

    Parameters
    ----------
    process : bool
        The process is the node's (not an in-process caller's, e.g. a test): the interrupt
        is also kept quiet where Python swallows it (see :func:`_quiet_interrupts`).

    Returns
    -------
    dict
        Signal -> the handler it had (for an in-process caller to restore).
    """
    if process and not getattr(sys.unraisablehook, 'quiet_interrupts', False):
        sys.unraisablehook = _quiet_interrupts(sys.unraisablehook)
    previous = {}
    for s in STOP_SIGNALS:
        previous[s] = signal.signal(s, interrupt_start_up)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    return previous


def _quiet_interrupts(hook):
    """``sys.unraisablehook`` that, for the stop signal's :class:`KeyboardInterrupt`, delivers
    the signal again instead of printing it, and passes anything else to ``hook``.

    Raised inside a weakref callback or a ``__del__`` (seen in importlib's module-lock
    callback during a node module's import), the interrupt cannot propagate: Python prints
    it as "Exception ignored" with a traceback and carries on, maybe for a minute (a table
    solved in the constructor).  Delivered again, it is raised in the next Python step,
    outside that callback.  (Should that too swallow it, the entry after the import and
    ``run_node`` still look at :data:`stop_requested`.)
    """
    def quiet(unraisable) -> None:
        signum = _interrupting[0]
        if not (issubclass(unraisable.exc_type, KeyboardInterrupt) and signum is not None):
            hook(unraisable)
        elif not _stopping.is_set():
            _interrupting[0] = None
            # sent by another thread once this hook is done: sent from here, its handler
            # would run (and raise) inside this hook, still in the callback
            done = threading.Event()
            threading.Thread(target=_send_when, args=(done, signum), daemon=True).start()
            done.set()      # the hook's last call: no Python step after it checks signals
    quiet.quiet_interrupts = True
    return quiet


def _send_when(done: threading.Event, signum: int) -> None:
    done.wait()
    os.kill(os.getpid(), signum)


def blocked_stop_signals() -> set:
    """Block :data:`STOP_SIGNALS` in the calling thread (a process started now inherits the
    mask; :func:`install` unblocks it) and return the previous mask, for
    ``signal.pthread_sigmask(signal.SIG_SETMASK, previous)``."""
    return signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)


def running() -> None:
    """Mark the nodes as built and running: a stop signal from now on only sets
    :data:`stop_requested`."""
    _running.set()


def stop_begun() -> None:
    """Mark the process as stopping: later stop signals are ignored."""
    _stopping.set()


def reset() -> None:
    """Forget a stop (an in-process caller that runs a node again, e.g. a test)."""
    _stopping.clear()
    _running.clear()
    stop_requested.clear()
    _interrupting[0] = None


def run(node: str, args: list | None = None) -> int:
    """Run the node ``node`` (one of :data:`NODES`) with stop signals handled from now on.

    Parameters
    ----------
    node : str
        The executable's name, e.g. ``'tracker'``.
    args : list of str, optional
        Command line for rclpy (``--ros-args ...``); this process's when ``None``.

    Returns
    -------
    int
        The node's exit code (stopped during start-up, the process ends here, exit 0).
    """
    try:
        install()
        try:
            main = importlib.import_module(f'{__package__}.{node}').main
        except Exception:
            # an interrupt raised inside an extension module's initialisation comes out as
            # its ImportError ('initialization failed', seen with rclpy's)
            if stop_requested.is_set():
                raise KeyboardInterrupt('a stop signal during the imports') from None
            raise
        if stop_requested.is_set():
            raise KeyboardInterrupt('a stop signal during the imports')
        return main(args)
    except KeyboardInterrupt:
        # only before the node took over: a stop begun ignores further signals
        print(f'[{node}] stopped during start-up', flush=True)
        sys.stderr.flush()
        # No DDS participant exists yet, so nothing is left to say goodbye.  The
        # interpreter's teardown would end the process by SIGINT (exit -2) when the interrupt
        # was raised inside code an extension module ran while being imported (CPython then
        # flags it "unhandled" for good), and it takes time for nothing.
        os._exit(0)


def main() -> int:
    """``python -m sdc_guidance.nodes NODE [--ros-args ...]``: run NODE as
    ``ros2 run sdc_guidance NODE`` does; exit code 2 for an unknown NODE."""
    if len(sys.argv) < 2 or sys.argv[1] not in NODES:
        got = repr(sys.argv[1]) if len(sys.argv) > 1 else 'nothing'
        print(f'[FATAL] argument NODE: expected one of {", ".join(NODES)}, got {got} '
              '(python -m sdc_guidance.nodes NODE [--ros-args ...])', file=sys.stderr)
        return USAGE_EXIT_CODE
    node = sys.argv.pop(1)      # rclpy reads the rest of this process's command line
    return run(node)


def _executable(node: str):
    """The console script of ``node``: :func:`run` of it, named after it."""
    def script() -> int:
        return run(node)
    script.__name__ = script.__qualname__ = node
    script.__doc__ = f'``ros2 run sdc_guidance {node}``.'
    return script


# setup.py's console scripts, one per name of NODES
simulator = _executable('simulator')
tracker = _executable('tracker')
recorder = _executable('recorder')
replay = _executable('replay')
self_trigger = _executable('self_trigger')
sampled_plant = _executable('sampled_plant')
formation_agent = _executable('formation_agent')
team_simulator = _executable('team_simulator')
wind_guidance = _executable('wind_guidance')
