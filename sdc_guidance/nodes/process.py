"""The process life cycle of every node of this package, alone or composed.

One sequence for all nine executables and for a composition of several nodes in one
process (:mod:`sdc_guidance.nodes.composition`):

1. **init** -- the stop signals are handled from the process's first instant
   (:mod:`sdc_guidance.nodes.entry`); while the nodes are being built (imports, a policy
   table, compiled kernels: seconds under load) a SIGINT or SIGTERM interrupts the build;
2. **build** the nodes, each added to one :class:`~rclpy.executors.SingleThreadedExecutor`;
3. **spin** -- until a stop signal, an external shutdown of the context, or, for a node that
   drives its own loop (a lockstep source), the loop's end.  From here on a stop signal only
   sets :data:`~sdc_guidance.nodes.entry.stop_requested`: every wait polls it at least every
   :data:`~sdc_guidance.nodes.spin.STOP_POLL_S`, so no callback is ever interrupted half-way
   (a bag chunk being written, a message being converted);
4. **stop** -- each node's ``finish(executor)``, if it has one (the recorder takes what DDS
   delivered and closes its bag), then, bounded, the acknowledgements its reliable
   subscribers still owe (:func:`wait_for_acknowledgements`: a writer destroyed with samples
   in flight loses them), then its report (``shutdown_report()``) on stdout;
5. **destroy** the nodes (last built first) and **shut down** the context;
6. **exit**.

The whole stop, from the moment it begins to the process's end, takes at most
:data:`STOP_DEADLINE_S`; a process still there then prints every thread's stack and exits 1.

No rclpy signal handler is ever installed: rclpy's own handler wakes executors from a
thread of its own, which read freed memory when a stopping process destroyed them under it
(a SIGSEGV after the report, seen under load), and needs the interpreter's teardown to
stop.  The process ends at once once its participant is destroyed (:func:`os._exit`; the
interpreter's teardown takes about 0.5 s, 2 s under load, and does nothing a node needs):
without Fast DDS's shared-memory transport (a composed recorded run: discovery off,
``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``) at once, with it (any node discovering on localhost:
rmw_fastrtps then adds shared memory whatever that variable says) once the transport's
watchdog thread is asleep, holding no peer's lock (docs/shutdown.md).
"""
from __future__ import annotations

import faulthandler
import gc
import os
import platform
import signal
import sys
import time
from collections.abc import Callable, Sequence
from typing import Optional

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from sdc_guidance.errors import USAGE_EXIT_CODE
from sdc_guidance.nodes import entry
from sdc_guidance.nodes.parameters import ParameterError
from sdc_guidance.nodes.spin import STOP_POLL_S, spin_until

__all__ = ['ACK_WAIT_S', 'STOP_ACK_WAIT_S', 'STOP_DEADLINE_S', 'run_node', 'run_nodes',
           'wait_for_acknowledgements']

#: Seconds from the beginning of a stop (a signal, an external shutdown, the end of a
#: driven loop) to the process's end at the latest.
STOP_DEADLINE_S = 2.0

#: Seconds a node whose driven loop ran to its end gives its reliable subscribers to
#: acknowledge what it sent (a lockstep source's last states), before its writers go.
ACK_WAIT_S = 1.0

#: The same after a stop signal, within :data:`STOP_DEADLINE_S`.
STOP_ACK_WAIT_S = 0.3

Factory = Callable[[], Node]
#: ``drive(nodes, executor)``: the loop of a node that drives the run (a lockstep source);
#: returning from it ends the process normally.
Drive = Callable[[list, SingleThreadedExecutor], None]


def run_node(factory: Factory, args: Optional[list] = None,
             drive: Optional[Callable[[Node], None]] = None) -> int:
    """Run one node through the process life cycle (see the module docstring).

    Parameters
    ----------
    factory : callable
        Builds the node (its class).
    args : list of str, optional
        The rclpy command line (``--ros-args ...``); ``None``: this process's, and the process
        is the node's (it ends as the module docstring says).  An in-process caller (a test)
        passes a list and gets the exit code back.
    drive : callable, optional
        ``drive(node)``: the node's own loop (a lockstep source's ``run``), which spins the
        node's executor (``node.executor``); its end ends the process normally.  Default:
        spin until stopped.

    Returns
    -------
    int
        0 for a clean stop, 2 (:data:`~sdc_guidance.errors.USAGE_EXIT_CODE`) for a
        :class:`~sdc_guidance.nodes.parameters.ParameterError` at construction (its message
        on stderr, no traceback), 1 for a ``TimeoutError`` of the driven loop (its peers never
        matched; logged).
    """
    return run_nodes([factory], args,
                     None if drive is None else lambda nodes, executor: drive(nodes[0]))


def run_nodes(factories: Sequence[Factory], args: Optional[list] = None,
              drive: Optional[Drive] = None) -> int:
    """Run several nodes in one process on one executor, built in order: the life cycle of
    :func:`run_node`, for a composition (:mod:`sdc_guidance.nodes.composition`).

    Parameters
    ----------
    factories : sequence of callable
        Build the nodes, in order (a recorder first, so that it hears everything the others
        publish from their first message).
    args : list of str, optional
        As :func:`run_node`.
    drive : callable, optional
        ``drive(nodes, executor)``; default: spin until stopped.

    Returns
    -------
    int
        As :func:`run_node`.
    """
    process = args is None
    previous = entry.install(process=process)
    nodes: list[Node] = []
    executor: Optional[SingleThreadedExecutor] = None
    code = 0
    completed = False
    try:
        if entry.stop_requested.is_set():
            raise KeyboardInterrupt('a stop signal during the imports')
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        executor = SingleThreadedExecutor()
        for factory in factories:
            node = factory()
            nodes.append(node)
            executor.add_node(node)
        if entry.stop_requested.is_set():
            # the signal's interrupt was swallowed inside a construction (a bare except)
            raise KeyboardInterrupt('a stop signal during construction')
        entry.running()
        if drive is None:
            spin_until(executor, lambda: False, float('inf'))
        else:
            drive(nodes, executor)
            completed = not entry.stop_requested.is_set() and executor.context.ok()
    except ParameterError as exc:
        print(f'[FATAL] {exc}', file=sys.stderr)
        code = USAGE_EXIT_CODE
    except TimeoutError as exc:
        # a driven loop whose peers never matched (a lockstep source's start gate)
        (nodes[-1].get_logger() if nodes else rclpy.logging.get_logger('node')).error(str(exc))
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        if len(nodes) < len(factories):
            _say_stopped_during_start_up(factories[len(nodes)])
    except Exception:
        # an interrupt raised inside rclpy's C++ during the build comes out as another type
        # (pybind11's RuntimeError, RCLError), and so does a wait on a context shut down
        # from outside: after a stop signal or an external shutdown that is the stop
        shut_down = executor is not None and not executor.context.ok()
        if not (entry.stop_requested.is_set() or shut_down):
            raise
        if len(nodes) < len(factories):
            _say_stopped_during_start_up(factories[len(nodes)])
    finally:
        entry.stop_begun()      # a signal from now on is redundant: ignored
        if process:
            faulthandler.dump_traceback_later(STOP_DEADLINE_S, exit=True)
        _stop(nodes, executor, completed)
        if not nodes:
            # a node interrupted while being built is garbage in reference cycles; collected
            # now, its DDS participant is destroyed (and says goodbye), not killed at the exit
            gc.collect()
        rclpy.try_shutdown()
        if process:
            # the stop has begun: a later signal is redundant.  Ignored, not handled: the
            # interpreter's teardown resets Python-level handlers to the default, and a
            # SIGINT 20 ms after a SIGTERM then ended the process by SIGINT (exit -2)
            for s in previous:
                signal.signal(s, signal.SIG_IGN)
        else:
            for s, handler in previous.items():
                signal.signal(s, handler)
            entry.reset()       # an in-process caller may run a node again
    if process:
        _end_process(code)
    return code


def _stop(nodes: list, executor: Optional[SingleThreadedExecutor], completed: bool) -> None:
    """Step 4 and 5 of the life cycle for ``nodes`` (see the module docstring)."""
    for node in nodes:
        finish = getattr(node, 'finish', None)
        if finish is not None and executor is not None and executor.context.ok():
            finish(executor)
    if executor is not None and executor.context.ok():
        wait_for_acknowledgements(nodes, ACK_WAIT_S if completed else STOP_ACK_WAIT_S)
    for node in nodes:
        report = getattr(node, 'shutdown_report', None)
        if report is not None:
            # rosout may already be gone during shutdown: print as well
            print(f'[{node.get_name()}] {report()}', flush=True)
    if executor is not None:
        executor.shutdown(timeout_sec=0)
    for node in reversed(nodes):
        node.destroy_node()


def wait_for_acknowledgements(nodes: Node | Sequence[Node], timeout: float,
                              poll: float = 0.1) -> bool:
    """Wait until every reliable subscriber of every publisher of ``nodes`` has acknowledged
    every message, at most ``timeout`` s; whether they all did.

    A lockstep run is over within a fraction of a second of wall time: a source that then
    destroyed its writers at once lost for good the samples a subscriber had not received
    yet (3 of 143 recorded runs missed the simulator's last messages; docs/bags.md).
    ``Publisher.wait_for_all_acked`` blocks in the middleware, so it is called in slices of
    ``poll`` s.  A reliable subscriber acknowledges when the writer's heartbeat asks, every
    3 s by default; the Fast DDS profile the launcher sets (``config/fastdds_lockstep.xml``,
    50 ms) makes that at once.

    Parameters
    ----------
    nodes : rclpy.node.Node or sequence of them
        The nodes whose publishers are waited for (best-effort ones return at once).
    timeout : float
        Upper bound of the wait, s.
    poll : float, optional
        Longest single middleware wait, s.

    Returns
    -------
    bool
        True if every subscriber acknowledged everything (or there is none).
    """
    from rclpy.duration import Duration
    nodes = [nodes] if isinstance(nodes, Node) else list(nodes)
    deadline = time.monotonic() + timeout
    pending = [p for node in nodes for p in node.publishers if p.get_subscription_count() > 0]
    while pending:
        remaining = deadline - time.monotonic()
        if remaining <= 0 or not all(node.context.ok() for node in nodes):
            return False
        wait = Duration(seconds=min(poll, remaining, STOP_POLL_S))
        pending = [p for p in pending if not p.wait_for_all_acked(wait)]
    return True


def _say_stopped_during_start_up(factory: Factory) -> None:
    """Print ``[<node>] stopped during start-up``: the executable's name for a node module
    of this package (also run as ``python -m``, whose module is ``__main__``), else the
    factory's name."""
    module = sys.modules.get(getattr(factory, '__module__', ''))
    spec = getattr(module, '__spec__', None)
    package, _, name = (spec.name if spec else '').rpartition('.')
    if package != __package__ or name not in entry.NODES:
        name = getattr(factory, '__name__', 'node')
    print(f'[{name}] stopped during start-up', flush=True)


def _end_process(code: int) -> None:
    """End the node's process (step 6) at once (:func:`os._exit`) unless Fast DDS still
    runs something that must end cleanly; else return, and the interpreter's teardown
    (about 0.5 s with this package's imports) ends it."""
    # the participant leaves the graph now, not at the interpreter's teardown
    rclpy.get_default_context().destroy()
    sys.stdout.flush()
    sys.stderr.flush()
    left = _threads_named(_FAST_DDS_THREAD)
    # A participant that outlived its node ('dds.ev.', ...) says goodbye only in the
    # teardown.  The one thread that may remain otherwise, on localhost, is Fast DDS's
    # shared-memory watchdog ('dds.shm.wdog', a process-wide singleton that only the C++
    # static destructors stop): every period it locks its peers' ports, mutexes in shared
    # memory, one after the other, and killed inside one it would leave it taken (every
    # peer would then wait 1 s on each send to that port).  Asleep between two periods it
    # holds none.
    if not left or (left == _threads_named(_SHM_WATCHDOG) and _watchdog_asleep(left[0])):
        os._exit(code)


#: The prefix of the names of Fast DDS's threads, and its shared-memory watchdog's name.
_FAST_DDS_THREAD = 'dds.'
_SHM_WATCHDOG = 'dds.shm.wdog'
#: futex(2)'s number in ``/proc/<pid>/task/<tid>/syscall`` (x86-64; arm64: 98).
_SYS_FUTEX = {'x86_64': '202', 'aarch64': '98'}.get(platform.machine())
#: Longest wait for the watchdog to be asleep, s.
_WATCHDOG_WAIT_S = 0.3


def _watchdog_asleep(task: str) -> bool:
    """Whether the watchdog thread ``task`` is, or within :data:`_WATCHDOG_WAIT_S` falls,
    asleep in a futex outside shared memory (its wait for the next period; a port lock is in
    ``/dev/shm``).  False where ``/proc`` does not tell."""
    deadline = time.monotonic() + _WATCHDOG_WAIT_S
    while True:
        try:
            with open(f'/proc/self/task/{task}/syscall') as f:
                call = f.read().split()
            if _SYS_FUTEX is not None and len(call) > 1 and call[0] == _SYS_FUTEX:
                address = int(call[1], 16)
                with open('/proc/self/maps') as f:
                    if not any(_in_shared_memory(line, address) for line in f):
                        return True
        except (OSError, ValueError):
            return False
        if time.monotonic() > deadline:
            return False
        time.sleep(0.001)


def _in_shared_memory(maps_line: str, address: int) -> bool:
    """Whether a line of ``/proc/self/maps`` maps ``/dev/shm`` and holds ``address``."""
    if '/dev/shm/' not in maps_line:
        return False
    low, high = (int(a, 16) for a in maps_line.split(None, 1)[0].split('-'))
    return low <= address < high


def _threads_named(prefix: str) -> list[str]:
    """Ids of this process's threads whose name starts with ``prefix`` (Linux ``/proc``;
    elsewhere none)."""
    found = []
    try:
        tasks = os.listdir('/proc/self/task')
    except OSError:
        return found
    for task in tasks:
        try:
            with open(f'/proc/self/task/{task}/comm') as comm:
                if comm.read().startswith(prefix):
                    found.append(task)
        except OSError:     # the thread ended meanwhile
            pass
    return found
