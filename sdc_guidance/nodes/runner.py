"""Process entry point shared by the nodes: init, build, spin, clean shutdown, exit code."""
from __future__ import annotations

import faulthandler
import gc
import os
import platform
import signal
import sys
import time
from typing import Callable, Optional

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import (SignalHandlerOptions, install_signal_handlers,
                           uninstall_signal_handlers)

from sdc_guidance.errors import USAGE_EXIT_CODE
from sdc_guidance.nodes import entry
from sdc_guidance.nodes.messages import source_timestamp
from sdc_guidance.nodes.parameters import ParameterError


#: Seconds from the start of a stop (the spin ended: a signal, an error, the loop's end) to
#: the process's end at the latest.  A stop takes 0.1-0.4 s on a loaded 2-core machine; this
#: leaves a stop signal's 2-s budget room for its delivery.
STOP_DEADLINE_S = 1.5

#: Seconds :func:`_exit_process` waits for the shared-memory watchdog to be idle.
_WATCHDOG_IDLE_WAIT_S = 0.3


def run_node(factory: Callable[[], rclpy.node.Node], args: Optional[list] = None,
             spin: Optional[Callable[[rclpy.node.Node], None]] = None) -> int:
    """Create the node and spin it until shutdown (SIGINT/SIGTERM).

    A :class:`ParameterError` at construction stops the process with a message naming the
    parameter and exit code 2.  ``spin`` replaces ``rclpy.spin`` for nodes that drive their own
    loop (the lockstep simulator); returning from it ends the process normally.

    Signals: rclpy's handlers shut the context down from a thread of their own, at any moment.
    Arriving while the node is being built (creating its DDS participant, loading a table,
    compiling kernels: seconds under load) that raced the construction, and a node could hang
    in a futex ignoring SIGINT.  So while the node is built a SIGINT or SIGTERM raises
    :class:`KeyboardInterrupt` in this thread, between two Python steps, and stops start-up
    cleanly; rclpy's handlers, which wake a waiting executor, are installed only once the node
    exists.  The handler is :func:`sdc_guidance.nodes.entry.interrupt_start_up`, which the
    process's entry installed already, before the node module's imports: a signal before
    this call is handled there (or, had an import swallowed its interrupt, here), and only the
    first signal of a process counts.

    With ``args`` None the command line is this process's, so the process is the node's: once
    the report is printed and the DDS participant destroyed, it ends at once
    (:func:`os._exit`) rather than tearing the interpreter down, which took 0.5-1 s (over 2 s
    with several nodes stopping together on a loaded machine) and does nothing a node needs.
    It ends at a moment Fast DDS's shared-memory watchdog holds no lock of a peer's port (see
    :func:`_exit_process`), and at the latest :data:`STOP_DEADLINE_S` after the stop began:
    then, stuck in the middleware, it prints where (:mod:`faulthandler`) and exits 1.  (A
    Python thread could not end it: the stuck rmw call holds the GIL.)
    """
    previous = entry.install(process=args is None)
    node = None
    code = 0
    try:
        if entry.stop_requested.is_set():
            raise KeyboardInterrupt('a stop signal during the imports')
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        node = factory()
        if entry.stop_requested.is_set():
            # the signal's interrupt was swallowed inside the construction (a bare except)
            raise KeyboardInterrupt('a stop signal during construction')
        # rclpy's handlers chain to these, so a signal also raises KeyboardInterrupt later,
        # as SIGINT always did (it stops the spin at once; waiting for rclpy's signal thread
        # to shut the context down took over 2 s under load)
        install_signal_handlers(SignalHandlerOptions.ALL)
        (spin or rclpy.spin)(node)
    except ParameterError as exc:
        print(f'[FATAL] {exc}', file=sys.stderr)
        code = USAGE_EXIT_CODE
    except (KeyboardInterrupt, ExternalShutdownException):
        if node is None:
            _say_stopped_during_start_up(factory)
    except Exception:
        # SIGINT/SIGTERM shut the context down while the executor was building its wait set:
        # rclpy then raises RCLError ('context is not valid'), not ExternalShutdownException.
        # That is a normal stop, as is any error after a stop signal: a KeyboardInterrupt
        # raised while rclpy's C++ calls back into Python (converting a message) comes out as
        # pybind11's RuntimeError ('Unable to convert call argument'), seen as exit 1 on
        # SIGINT under CPU load, with the context still up.  Anything else is not.
        if rclpy.ok() and not entry.stop_requested.is_set():
            raise
        if node is None:
            _say_stopped_during_start_up(factory)
    finally:
        entry.stop_begun()      # a signal from now on is redundant: ignored
        if args is None:
            faulthandler.dump_traceback_later(STOP_DEADLINE_S, exit=True)
        # rclpy's signal thread may still be triggering the executors' guard conditions for
        # the signal that stopped the spin; freed under it (the executor's shutdown), they
        # crashed the process (SIGSEGV after its report, seen under load).  Its join, here,
        # waits for that.
        uninstall_signal_handlers()
        if node is not None:
            report = getattr(node, 'shutdown_report', None)
            if report is not None:
                # rosout may already be gone during shutdown: print as well
                print(f'[{node.get_name()}] {report()}', flush=True)
            if rclpy.ok():
                # rclpy.spin / spin_once's executor may be stopped mid-way with its generator
                # suspended inside a wait that holds the entities' handles; destroyed in use
                # they are only marked, and the participant can outlive the node.  (Once the
                # context is shut down, rclpy has shut this executor down already.)
                rclpy.get_global_executor().shutdown(timeout_sec=0)
            node.destroy_node()
        else:
            # a node interrupted while being built is garbage in reference cycles; collected
            # now, its DDS participant is destroyed (and says goodbye), not killed at the exit
            gc.collect()
        if rclpy.ok():
            rclpy.shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
        if args is not None:
            entry.reset()       # an in-process caller may run a node again
    if args is None:
        # the participant leaves the graph now, not at the interpreter's teardown
        rclpy.get_default_context().destroy()
        sys.stdout.flush()
        sys.stderr.flush()
        if not _threads_named(_PARTICIPANT_THREAD):
            _exit_process(code)
        # A participant outlived its node (1 of 84 node exits measured, cause not found).
        # Killed by os._exit it would leave no goodbye (a ghost on the peers' graph for its
        # 20-s lease) and maybe a peer's port lock taken; the interpreter's teardown
        # destroys it.
    return code


def earlier_run(info: Optional[dict], run_start_ns: Optional[int]) -> bool:
    """Whether a message a lockstep source receives (its ``MessageInfo``, as rclpy passes to a
    two-argument callback) was written before the source's run started at ``run_start_ns``
    (system clock, ns; ``None``: not started): the transient-local history of a controller
    that outlived an earlier run, which answers no state of this one.  A message without a
    source timestamp (an rmw that gives none) counts as this run's."""
    if run_start_ns is None:
        return True
    source = source_timestamp(info)
    return 0 < source < run_start_ns


def _say_stopped_during_start_up(factory: Callable) -> None:
    """Print ``[<node>] stopped during start-up``: the executable's name for a node module
    of this package (also run as ``python -m``, whose module is ``__main__``), else the
    factory's name."""
    module = sys.modules.get(getattr(factory, '__module__', ''))
    spec = getattr(module, '__spec__', None)
    package, _, name = (spec.name if spec else '').rpartition('.')
    if package != __package__ or name not in entry.NODES:
        name = getattr(factory, '__name__', 'node')
    print(f'[{name}] stopped during start-up', flush=True)


def run_lockstep_source(factory: Callable[[], rclpy.node.Node], args: Optional[list] = None,
                        loop: str = 'run') -> int:
    """:func:`run_node` for a node that drives its own loop (``node.<loop>()``) and is the
    source of the messages a lockstep peer answers (simulators, replay).

    Fast DDS publishes asynchronously by default: a writer thread sends, so the messages of
    one instant on different topics (an observation and its odometry, /clock and a sample) can
    reach a subscriber in either order, and a lockstep run would depend on timing; synchronous
    publication sends in call order.  A ``TimeoutError`` from the loop (the peers never
    matched) is logged and exits 1.  A loop that ran to its end then waits (bounded,
    :data:`ACK_WAIT_S`) until its reliable subscribers acknowledged every message
    (:func:`wait_for_acknowledgements`): its writers are destroyed right after.  Its
    writers send heartbeats every 50 ms (an XML profile, unless the user names one), so the
    acknowledgements come at once.
    """
    os.environ.setdefault('RMW_FASTRTPS_PUBLICATION_MODE', 'SYNCHRONOUS')
    if not any(os.environ.get(name) for name in _PROFILES_VARIABLES):
        os.environ[_PROFILES_VARIABLES[0]] = _heartbeat_profiles_file()

    def spin(node: rclpy.node.Node) -> None:
        try:
            getattr(node, loop)()
        except TimeoutError as exc:
            node.get_logger().error(str(exc))
            raise SystemExit(1) from exc
        if node.context.ok() and not entry.stop_requested.is_set():
            if not wait_for_acknowledgements(node, ACK_WAIT_S):
                node.get_logger().warning(
                    f'subscribers did not acknowledge every message within {ACK_WAIT_S:g} s')
    return run_node(factory, args, spin)


#: Environment variables naming a Fast DDS XML profiles file (2.x reads the first; 3.x the
#: second): a user's own file is left in charge.
_PROFILES_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')

#: A reliable subscriber acknowledges only when a writer's heartbeat asks, every 3 s by
#: default, so a source's wait for acknowledgements took 0.5-2.8 s (measured) and every
#: lockstep run 3 s longer; with 50 ms it took 0.04-0.05 s.  Data and QoS are unchanged.
_HEARTBEAT_PROFILES = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="sdc_guidance_lockstep_source" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""


def _heartbeat_profiles_file() -> str:
    """Path of a Fast DDS profiles file giving writers :data:`_HEARTBEAT_PROFILES`'s
    heartbeat period, written once per user in the temporary directory (atomically: several
    sources may start at once)."""
    import tempfile
    path = os.path.join(tempfile.gettempdir(),
                        f'sdc_guidance_lockstep_source_{os.getuid()}.xml')
    try:
        with open(path) as existing:
            if existing.read() == _HEARTBEAT_PROFILES:
                return path
    except OSError:
        pass
    partial = f'{path}.{os.getpid()}'
    with open(partial, 'w') as f:
        f.write(_HEARTBEAT_PROFILES)
    os.replace(partial, path)
    return path


#: Seconds a lockstep source that finished its run waits at most for its reliable subscribers
#: (a recorder) to acknowledge what it sent, before its writers are destroyed.  A sample lost
#: in transit is repaired only after the writer's next heartbeat (:data:`_HEARTBEAT_PROFILES`),
#: and only while the writer exists.
ACK_WAIT_S = 5.0


def wait_for_acknowledgements(node: rclpy.node.Node, timeout: float, poll: float = 0.1) -> bool:
    """Wait until every reliable subscriber of every publisher of ``node`` has acknowledged
    every message, at most ``timeout`` s; whether they all did.

    A lockstep run is over within a fraction of a second of wall time: a source that then
    destroyed its writers at once lost for good the samples a subscriber had not received
    yet (3 of 143 recorded runs missed the simulator's messages from some step on, the
    recorder draining for 30 s in vain; docs/bags.md).  ``Publisher.wait_for_all_acked`` blocks
    in the middleware, so it is called in slices of ``poll`` s and the wait ends early on a
    stop (SIGINT/SIGTERM must still stop the node within 2 s).

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose publishers are waited for (best-effort ones return at once).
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
    deadline = time.monotonic() + timeout
    pending = [p for p in node.publishers if p.get_subscription_count() > 0]
    while pending:
        remaining = deadline - time.monotonic()
        if remaining <= 0 or not node.context.ok() or entry.stop_requested.is_set():
            return False
        wait = Duration(seconds=min(poll, remaining))
        pending = [p for p in pending if not p.wait_for_all_acked(wait)]
    return True


def _exit_process(code: int) -> None:
    """End the process now (:func:`os._exit`), at a moment no middleware thread holds a lock
    another process needs.

    Once the participant is destroyed, the one middleware thread left is Fast DDS's
    shared-memory watchdog (``dds.shm.wdog``, a process-wide singleton that only the C++
    static destructors stop).  Every period it locks, one after the other, the ports of the
    peers this process sent to, which are mutexes in shared memory (seen in its backtraces).
    Ended while holding one, it would leave that lock taken, and every peer would wait 1 s
    (Fast DDS's lock timeout) on each send to that port until it gives the port up: the
    stall that a participant killed alive caused (see ``ManagedNode.destroy_node``).  Idle
    is asleep in a futex outside shared memory (its wait for the next period); a port lock
    is in shared memory.  It could still wake between the look and the exit, a window of
    microseconds in a period of a second.
    """
    deadline = time.monotonic() + _WATCHDOG_IDLE_WAIT_S
    while not _shared_memory_watchdog_idle() and time.monotonic() < deadline:
        time.sleep(0.001)
    os._exit(code)


def _shared_memory_watchdog_idle() -> bool:
    """Whether Fast DDS's shared-memory watchdog thread is absent or asleep outside shared
    memory (Linux ``/proc``; elsewhere, or unreadable: True)."""
    try:
        watchdog = _threads_named('dds.shm.wdog')
        if not watchdog:
            return True
        # "202 0x<uaddr> ...": in futex(2) on that address; "running" or another call: busy
        syscall = _read(f'/proc/self/task/{watchdog[0]}/syscall').split()
        if len(syscall) < 2 or syscall[0] != _SYS_FUTEX:
            return False
        address = int(syscall[1], 16)
        for line in _read('/proc/self/maps').splitlines():
            if '/dev/shm/' in line:
                low, high = (int(a, 16) for a in line.split(None, 1)[0].split('-'))
                if low <= address < high:
                    return False
        return True
    except (OSError, ValueError):
        return True


#: futex(2)'s number in ``/proc/<pid>/task/<tid>/syscall`` (x86-64 and, as 98, arm64).
_SYS_FUTEX = {'x86_64': '202', 'aarch64': '98'}.get(platform.machine(), '202')


#: The name of the thread every Fast DDS participant runs its timed events on.
_PARTICIPANT_THREAD = 'dds.ev.'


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
            if _read(f'/proc/self/task/{task}/comm').startswith(prefix):
                found.append(task)
        except OSError:     # the thread ended meanwhile
            pass
    return found


def _read(path: str) -> str:
    with open(path) as fh:
        return fh.read()
