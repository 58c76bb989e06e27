"""A ROS domain of the run's own: choose a free ``ROS_DOMAIN_ID``, watch it, check the bag.

A demo's nodes talk over DDS; another ROS process on the same domain (another demo, a test
session, a robot stack) would put its messages into the run's bag.  So the runners

1. choose the domain with :func:`choose_domain_id` -- unless the user set one -- taking the
   first candidate on which, after a bounded wait for discovery, no other ROS node is seen;
2. follow the run with a :class:`RunWatch`: a hidden node on that domain that reads the sim
   time from ``/diagnostics`` for a progress bar and samples the graph: every publisher of
   a recorded topic must belong to a node the run started;
3. check after the run (:meth:`RunWatch.check`) that the graph showed no other publisher and
   that the bag's clock and odometry stamps only move forward, as one simulator's do
   (:func:`sdc_guidance.bag.checks.stamp_reversals`); otherwise the run fails with a
   :class:`ForeignPublisherError` that says so.

rclpy is imported only inside the functions: the runners that import this module stay
importable without ROS.
"""
from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from typing import Optional

from sdc_guidance.errors import DomainError, ForeignPublisherError  # noqa: F401 (re-exported)
from sdc_guidance.nodes.spin import spin_until
from sdc_guidance.stamps import stamp_to_seconds

__all__ = ['DISCOVERY_WAIT_S', 'DomainError', 'ForeignPublisherError', 'RunWatch',
           'check_domain_id', 'choose_domain_id', 'domain_nodes', 'isolated_environment']

#: Wall time to wait for the participants already on a domain to be discovered, s.  On one
#: host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) Fast DDS often finds a running node within
#: 0.2-0.6 s, but measured on this (loaded) machine it took up to 3.1 s in 25 looks: a reply
#: missed at the start waits for the next periodic announcement, 3 s later.  So 4 s.
DISCOVERY_WAIT_S = 4.0
#: Domains tried: 1-101 are valid on Linux with the default port mapping; 0 is left to the
#: user's own stack.
DOMAIN_RANGE = range(1, 102)
#: The largest domain id with valid ports (7400 + 250 d + 11 <= 65535).
MAX_DOMAIN_ID = 232
#: The watch node's name: a leading underscore hides it from ``ros2 node list``.
WATCH_NODE = '_sdc_guidance_run_watch'
#: What rmw reports as the node of an endpoint whose participant is not fully discovered yet.
_UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
#: Environment variables that decide whom a participant discovers.
_DISCOVERY_VARIABLES = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
                        'ROS_LOCALHOST_ONLY', 'RMW_IMPLEMENTATION')


@contextlib.contextmanager
def _discovery_environment(env: Optional[dict]) -> Iterator[None]:
    """``os.environ`` with ``env``'s discovery settings while a context is created (rmw
    reads them then), restored afterwards."""
    saved = {k: os.environ.get(k) for k in _DISCOVERY_VARIABLES}
    try:
        for key in _DISCOVERY_VARIABLES:
            if env is not None and key in env:
                os.environ[key] = env[key]
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def check_domain_id(domain_id: int) -> int:
    """``domain_id`` if DDS can use it (0-232), else :class:`DomainError`.

    With the default port mapping, domain d listens on ports from 7400 + 250 d; above 232
    they pass 65535, and Fast DDS ends the process without an error message.
    """
    if not 0 <= int(domain_id) <= MAX_DOMAIN_ID:
        raise DomainError(f'ROS domain {domain_id} has no valid ports: use 0-{MAX_DOMAIN_ID} '
                          '(0-101 avoids the ephemeral ports on Linux)')
    return int(domain_id)


class _GraphNode:
    """A hidden rclpy node in a context of its own on one domain."""

    def __init__(self, domain_id: int, env: Optional[dict] = None) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.domain_id = check_domain_id(domain_id)
        self.context = rclpy.context.Context()
        with _discovery_environment(env):
            rclpy.init(context=self.context, domain_id=self.domain_id)
        self.node = rclpy.create_node(WATCH_NODE, context=self.context, enable_rosout=False,
                                      start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin(self, seconds: float) -> None:
        """Handle callbacks for up to ``seconds`` of wall time."""
        spin_until(self.executor, None, seconds, poll=0.05)

    def nodes(self) -> list[str]:
        """Fully qualified names of the other ROS nodes on the domain."""
        return sorted(_qualified(ns, name) for name, ns in
                      self.node.get_node_names_and_namespaces() if name != WATCH_NODE)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _qualified(namespace: str, name: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"


def domain_nodes(domain_id: int, wait: float = DISCOVERY_WAIT_S,
                 env: Optional[dict] = None) -> list[str]:
    """The ROS nodes present on a domain.

    Parameters
    ----------
    domain_id : int
        ROS domain to look at.
    wait : float
        Longest wall time to wait for discovery, s; returns as soon as a node is seen.
    env : dict, optional
        Environment whose discovery settings (``ROS_AUTOMATIC_DISCOVERY_RANGE``, ...) the
        look uses, i.e. the one the run's processes will get; default ``os.environ``.

    Returns
    -------
    list of str
        Fully qualified node names (a node twice if two have the same name), ``[]`` if none.

    See Also
    --------
    choose_domain_id : the first domain without any.
    """
    probe = _GraphNode(domain_id, env)
    try:
        found: list[str] = []

        def seen() -> bool:
            found[:] = probe.nodes()
            return bool(found)

        spin_until(probe.spin, seen, wait, poll=0.05)
        return found
    finally:
        probe.close()


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


def candidate_domains(domains: Sequence[int] = DOMAIN_RANGE) -> list[int]:
    """Every domain of ``domains`` in the order a process tries them: from a place derived
    from its process id, in steps of 7, so that processes started at the same time try
    different domains first."""
    start = os.getpid() % len(domains)
    return [domains[(start + 7 * k) % len(domains)] for k in range(len(domains))]


def choose_domain_id(candidates: Optional[Iterable[int]] = None, wait: float = DISCOVERY_WAIT_S,
                     attempts: int = 8, env: Optional[dict] = None, log=_stderr) -> int:
    """A ROS domain on which no other ROS node is present.

    Parameters
    ----------
    candidates : iterable of int, optional
        Domains to try in order; default: :func:`candidate_domains` of :data:`DOMAIN_RANGE`.
    wait : float
        Discovery wait per candidate, s (see :func:`domain_nodes`).
    attempts : int
        Most candidates tried.
    env : dict, optional
        Environment of the run's processes (its discovery settings count).
    log : callable
        Receives one line when the look starts, one per occupied domain skipped and one for
        the domain chosen (default: stderr).

    Returns
    -------
    int

    Raises
    ------
    DomainError
        If every candidate tried has other nodes on it.
    """
    if candidates is None:
        candidates = candidate_domains()
    tried = []
    log(f'looking for a free ROS domain ({wait:g} s per candidate; set ROS_DOMAIN_ID to '
        'choose one yourself)')
    for domain_id in list(candidates)[:attempts]:
        found = domain_nodes(domain_id, wait, env)
        if not found:
            log(f'ROS domain {domain_id}: no other node seen, the run uses it')
            return int(domain_id)
        shown = ', '.join(found[:4]) + (', ...' if len(found) > 4 else '')
        log(f'ROS domain {domain_id} is in use ({shown}); trying another')
        tried.append(domain_id)
    raise DomainError(f'no free ROS domain among {tried}: set ROS_DOMAIN_ID (or --domain-id) '
                      'to one that no other ROS process uses')


def isolated_environment(domain_id: Optional[int] = None) -> dict:
    """Environment for a run's processes: a ROS domain of its own, discovery on this machine.

    The domain is ``domain_id``, else the user's ``ROS_DOMAIN_ID``, else one on which no
    other ROS node is present (:func:`sdc_guidance.app.domain.choose_domain_id`, which looks
    before the run starts); discovery stays on this machine unless the user chose otherwise.
    Every run (the scenario runner, rerun) takes its domain from here.
    """
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('PYTHONUNBUFFERED', '1')
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(check_domain_id(domain_id))
    elif not env.get('ROS_DOMAIN_ID', '').strip():
        env['ROS_DOMAIN_ID'] = str(choose_domain_id(env=env))
    return env


class RunWatch:
    """Follows a run on its domain: sim-time progress bar and the recorded topics' publishers.

    Parameters
    ----------
    env : dict
        The run's environment (``ROS_DOMAIN_ID`` and discovery settings).
    topics : sequence of str
        The recorded topics, as the recorder is given them (``name`` or ``name:type``;
        relative names are taken in the root namespace).
    duration : float
        Simulated seconds of the run, the progress bar's total.
    label : str
        Progress bar description.

    Notes
    -----
    The sim time comes from the ``/diagnostics`` stamps (every node stamps them with sim
    time; the simulators publish once per simulated second), not from ``/clock``: a
    ``/clock`` subscription would count in the simulators' ``required_subscribers`` start
    handshake, which is meant for the tracker and the recorder only.  The subscription is
    reliable: :attr:`reports` and :attr:`diagnostics_seen` tell the scenario runner what
    the recorder must hold before it is stopped, so none may be lost; a reliable keep-last
    writer does not wait for it, so it never slows a node down.  :attr:`diagnostics_seen`
    counts the reports written once the recorder said it matched every publisher (the
    latched ``/recorder/ready``): a managed node reports its configuration and activation
    before the run starts, when the recorder may not have discovered it yet (seen: a bag
    lacking two such reports, and the run failed though it recorded every step).  Which
    were written after is told by the writers' source timestamps (every node of a run is on
    this host, one clock), not by when they arrive here: this process spins only once the
    nodes are started, and then takes the reports queued before the ready signal in either
    order with it (seen under load: 8 counted, 5 in a bag that held every step).
    """

    def __init__(self, env: dict, topics: Sequence[str], duration: float,
                 label: str = 'sim time') -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Bool
        from tqdm import tqdm

        from sdc_guidance.contract import RECORDER_READY
        from sdc_guidance.nodes.messages import ready_signal_qos

        self.topics = sorted({_topic_name(t) for t in topics})
        self.duration = float(duration)
        self.foreign: dict[str, set[str]] = {}
        self.sim_time = 0.0
        #: the last /diagnostics values seen of each node (hardware_id) and how many arrays
        #: were seen: what the recorder must hold at least before it is stopped
        self.reports: dict[str, dict] = {}
        #: source timestamps (ns, system clock) of the /diagnostics arrays and of the
        #: recorder's ready signal (None until it says True)
        self._diagnostics_written: list[int] = []
        self._recorder_ready_written: Optional[int] = None
        self._graph = _GraphNode(int(env['ROS_DOMAIN_ID']), env)
        # reliable: the run's counters are read from here to know when the recorder has
        # everything; a reliable keep-last writer never blocks, so no node is slowed down
        self._graph.node.create_subscription(
            DiagnosticArray, '/diagnostics', self._on_diagnostics,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self._graph.node.create_subscription(Bool, '/' + RECORDER_READY, self._on_recorder_ready,
                                             ready_signal_qos())
        self.label = label
        # until the first stamp: the nodes are starting (and the simulator waits for them)
        self.bar = tqdm(total=round(self.duration, 3), desc=f'{label} (starting nodes)',
                        unit='sim s', mininterval=0.5,
                        bar_format='{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:g} sim s '
                                   '[{elapsed}<{remaining}]')

    @property
    def recorder_matched(self) -> bool:
        """Whether the recorder said it matched every publisher (latched /recorder/ready)."""
        return self._recorder_ready_written is not None

    @property
    def diagnostics_seen(self) -> int:
        """/diagnostics arrays seen that were written once the recorder had matched every
        publisher: those it must hold."""
        if self._recorder_ready_written is None:
            return 0
        return sum(written >= self._recorder_ready_written
                   for written in self._diagnostics_written)

    def _on_recorder_ready(self, msg, info) -> None:
        from sdc_guidance.nodes.messages import source_timestamp

        if msg.data and self._recorder_ready_written is None:
            self._recorder_ready_written = source_timestamp(info)

    def _on_diagnostics(self, msg, info) -> None:
        from sdc_guidance.bag.diagnostics import status_values
        from sdc_guidance.nodes.messages import source_timestamp

        self._diagnostics_written.append(source_timestamp(info))
        for status in msg.status:
            self.reports[status.hardware_id] = status_values(status)
        stamp = stamp_to_seconds(msg.header.stamp)
        if stamp > self.sim_time:
            if self.sim_time == 0.0:
                self.bar.set_description_str(self.label, refresh=False)
            self.sim_time = stamp
            # update() redraws at most every mininterval: cheap however often nodes report
            self.bar.update(min(round(stamp, 3), self.bar.total) - self.bar.n)

    def sample(self, ours: Counter) -> None:
        """Note every publisher of a recorded topic that is not one of ``ours`` (node base
        name -> how many of them the run started)."""
        for topic in self.topics:
            # an endpoint is discovered a moment before its node's name: skip it until then
            endpoints = [_qualified(info.node_namespace, info.node_name)
                         for info in self._graph.node.get_publishers_info_by_topic(topic)
                         if info.node_name != _UNKNOWN_NODE]
            # one publisher per topic and node: more than the run started is a stranger's
            per_name = Counter(node.rpartition('/')[2] for node in endpoints)
            for node in endpoints:
                name = node.rpartition('/')[2]
                if name != WATCH_NODE and per_name[name] > ours.get(name, 0):
                    self.foreign.setdefault(topic, set()).add(node)

    def wait(self, process: subprocess.Popen, group, timeout: float) -> int:
        """Wait for ``process`` to end like ``process.wait(timeout)``, meanwhile updating the
        bar and sampling the publishers of the recorded topics.

        Parameters
        ----------
        process : subprocess.Popen
            The node that ends the run (the simulator).
        group : sdc_guidance.app.launcher.ProcessGroup
            The run's processes: the nodes they run are the expected publishers.
        timeout : float
            Wall seconds.

        Raises
        ------
        subprocess.TimeoutExpired
            As ``Popen.wait``.
        """
        from sdc_guidance.app.launcher import check_started

        ours = Counter(_node_of(proc) for _, proc, _ in group.processes)

        def ended() -> bool:
            if process.poll() is not None:
                return True
            # a node that refused its parameters ends the run now, not when the simulator
            # gives up waiting for it
            check_started(group)
            self.sample(ours)
            return False

        if not spin_until(self._graph.spin, ended, timeout, poll=0.25):
            raise subprocess.TimeoutExpired(process.args, timeout)
        self.sample(ours)
        return process.returncode

    def deactivate(self, nodes: Sequence[str], timeout: float = 10.0) -> list[str]:
        """Deactivate the lifecycle nodes ``nodes`` (fully qualified names), as
        ``ros2 lifecycle set NODE deactivate`` does, and wait for their answers.

        A managed sdc_guidance node publishes its /diagnostics on deactivation, so its final
        counters (commands sent, updates, inputs dropped) reach the bag after its last
        command, which its periodic report on the stopped sim time would not.

        Returns
        -------
        list of str
            The nodes that did not confirm within ``timeout`` wall seconds.
        """
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        deadline = time.monotonic() + timeout
        pending = {}
        for name in nodes:
            client = self._graph.node.create_client(ChangeState, f'{name}/change_state')
            if spin_until(self._graph.spin, client.service_is_ready,
                          deadline - time.monotonic(), poll=0.05):
                pending[name] = client.call_async(ChangeState.Request(
                    transition=Transition(id=Transition.TRANSITION_DEACTIVATE)))
        spin_until(self._graph.spin, lambda: all(f.done() for f in pending.values()),
                   deadline - time.monotonic(), poll=0.05)
        return [name for name in nodes
                if name not in pending or not pending[name].done()
                or not pending[name].result().success]

    def drain(self, quiet: float = 0.3, timeout: float = 5.0) -> None:
        """Handle the /diagnostics still in flight: spin until none came for ``quiet``
        wall seconds (at most ``timeout``)."""
        seen = [-1]

        def quiet_for_a_while() -> bool:
            if seen[0] == self.diagnostics_seen:
                return True
            seen[0] = self.diagnostics_seen
            return False

        spin_until(self._graph.spin, quiet_for_a_while, timeout, poll=quiet)

    def close(self) -> None:
        self.bar.close()
        self._graph.close()

    def __enter__(self) -> 'RunWatch':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @contextlib.contextmanager
    def checking(self, bag: str | os.PathLike[str]) -> Iterator[None]:
        """Around the block that stops a run: :meth:`check` the bag once the block is done,
        and also when it failed, since a stranger on the domain is then the likelier cause
        (its :class:`ForeignPublisherError` replaces the failure)."""
        try:
            yield
        except Exception:
            self.check(bag)
            raise
        self.check(bag)

    def check(self, bag: str | os.PathLike[str]) -> None:
        """Fail the run if another process published on its topics.

        Raises
        ------
        ForeignPublisherError
            If the graph showed a publisher of a recorded topic that the run did not start,
            or the bag's clock or odometry goes back in time (two sources interleaved).
            Called before a failed node is reported: a stranger is the likelier cause.
        """
        from sdc_guidance.bag.checks import stamp_reversals

        problems = [f"{topic} published by {', '.join(sorted(nodes))}"
                    for topic, nodes in sorted(self.foreign.items())]
        try:
            reversals = stamp_reversals(bag)
        except (OSError, ValueError):
            reversals = {}      # no readable bag (a node failed): the graph has to tell
        problems += [f'{topic} goes back in time {count} times'
                     for topic, count in sorted(reversals.items())]
        if problems:
            raise ForeignPublisherError(
                f"the bag {os.fspath(bag)} is not this run's alone: another process on ROS "
                f"domain {self._graph.domain_id} published on its topics "
                f"({'; '.join(problems)}); run again on a free domain (unset ROS_DOMAIN_ID "
                'to let the demo choose one)')


def _topic_name(entry: str) -> str:
    name = entry.partition(':')[0]
    return name if name.startswith('/') else '/' + name


def _node_of(process: subprocess.Popen) -> str:
    """Node base name of a :class:`~sdc_guidance.app.launcher.ProcessGroup` process
    (``python -u -m sdc_guidance.nodes <node> ...``: each node module names its node so)."""
    from sdc_guidance.app.launcher import node_of

    return node_of(process.args)
