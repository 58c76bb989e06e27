"""Several nodes of this package in one process, on one executor: a composed run.

As a ROS 2 component container runs nodes, ``python -m sdc_guidance.nodes.composition FILE``
builds the nodes a members file lists, in its order (the recorder first), adds them to one
:class:`~rclpy.executors.SingleThreadedExecutor` and lets the run's source (a lockstep
simulator, or replay) drive it; then the life cycle of every node
(:mod:`sdc_guidance.nodes.process`) stops them.  Every recorded run of this package is
composed (:mod:`sdc_guidance.app.scenario_run`), because in one process two things hold by
construction that over DDS between processes only timing made likely:

* **A recording holds everything published.**  Endpoints of one participant are matched
  the moment the later of the two is created, on both sides (there is no discovery between
  them), and a sample is in every local reader's history before ``publish`` returns
  (intra-process delivery).  The recorder is built first and subscribes every listed
  topic at once, so it hears every node from its first message; :func:`check_matched` says
  so before the first step, with no wait.
* **The run is the same every time.**  One thread runs everything: the source publishes a
  step's messages (the observation before the odometry), which are all in their readers
  when it next spins, and the executor serves ready subscriptions in a fixed order (the
  tracker's observation subscription before its odometry subscription), so the controller
  sees the step as its off-line twin does (:mod:`sdc_guidance.sim.tracking_twin`), whatever
  the machine's load.

The members file (YAML)::

    members:              # built in this order
      - {label: recorder, node: recorder, params_file: params/recorder.yaml}
      - {label: tracker, node: tracker, params_file: params/tracker.yaml, namespace: ''}
      - {label: simulator, node: simulator, params_file: params/simulator.yaml}
    source: simulator     # the label of the member whose loop drives the run

At the end of the source's loop the lifecycle members are deactivated, which makes them
publish their final /diagnostics after their last command; the recorder then takes what is
in its readers and closes the bag.  Standard output carries the orchestrator's protocol,
one line each: ``progress <sim seconds>`` every :data:`PROGRESS_PERIOD_S` of wall time and
``foreign <topic> <node>`` for a publisher of a recorded topic that is not a member (only
possible when the environment lets the process discover others:
``ROS_AUTOMATIC_DISCOVERY_RANGE`` other than ``OFF``); the nodes' reports follow at the end.
"""
from __future__ import annotations

import importlib
import os
import sys
from collections import Counter
from dataclasses import dataclass
from typing import Optional

import yaml
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from sdc_guidance.errors import USAGE_EXIT_CODE
from sdc_guidance.nodes import entry
from sdc_guidance.nodes.managed import ManagedNode
from sdc_guidance.nodes.parameters import ParameterError
from sdc_guidance.nodes.process import run_nodes

__all__ = ['Member', 'PROGRESS_PERIOD_S', 'check_matched', 'main', 'read_members']

#: The node class of each executable (:data:`sdc_guidance.nodes.entry.NODES`).
NODE_CLASSES = {'simulator': 'SimulatorNode', 'tracker': 'TrackerNode', 'recorder': 'Recorder',
                'replay': 'ReplayNode', 'self_trigger': 'SelfTriggerNode',
                'sampled_plant': 'SampledPlantNode', 'formation_agent': 'FormationAgentNode',
                'team_simulator': 'TeamSimulatorNode', 'wind_guidance': 'WindGuidanceNode'}
#: The loop of each node that can drive a run.
SOURCE_LOOPS = {'simulator': 'run', 'team_simulator': 'run', 'sampled_plant': 'run',
                'replay': 'play'}
#: Wall seconds between two ``progress`` lines.
PROGRESS_PERIOD_S = 0.5


@dataclass(frozen=True)
class Member:
    """One node of a composition.

    Attributes
    ----------
    label : str
        Its name in the run (the orchestrator's).
    node : str
        The executable (a key of :data:`NODE_CLASSES`).
    params_file : str
        The ROS 2 parameter file it reads.
    namespace : str
        Its namespace ('' = root).
    """

    label: str
    node: str
    params_file: str
    namespace: str = ''

    def build(self) -> Node:
        """The node, with its parameter file and namespace as node arguments."""
        module = importlib.import_module(f'sdc_guidance.nodes.{self.node}')
        args = ['--ros-args', '--params-file', self.params_file]
        if self.namespace.strip('/'):
            args += ['-r', f'__ns:=/{self.namespace.strip("/")}']
        try:
            return getattr(module, NODE_CLASSES[self.node])(cli_args=args)
        except ParameterError as exc:
            # the orchestrator names the member that refused (its [FATAL] line)
            raise ParameterError(f'{self.label}: {exc}') from None


def read_members(path: str) -> tuple[list[Member], str]:
    """The members and the source's label of a members file (see the module docstring).

    Raises
    ------
    ValueError
        A malformed file, an unknown node, or a source that is no member or cannot drive.
    """
    with open(path) as f:
        data = yaml.safe_load(f) or {}
    try:
        members = [Member(str(m['label']), str(m['node']), str(m['params_file']),
                          str(m.get('namespace') or '')) for m in data['members']]
        source = str(data['source'])
    except (KeyError, TypeError) as exc:
        raise ValueError(f'{path}: not a members file ({exc!r} missing)') from None
    for member in members:
        if member.node not in NODE_CLASSES:
            raise ValueError(f'{path}: unknown node {member.node!r}; expected one of '
                             f"{', '.join(NODE_CLASSES)}")
    by_label = {m.label: m for m in members}
    if source not in by_label or by_label[source].node not in SOURCE_LOOPS:
        raise ValueError(f'{path}: source {source!r} is not a member that drives a run '
                         f"({', '.join(SOURCE_LOOPS)})")
    return members, source


def check_matched(recorder: Node, others: list[Node]) -> None:
    """Raise RuntimeError unless every publisher of ``others`` on a topic ``recorder``
    subscribes is matched with its subscription on both sides (no wait: in one
    participant matching is immediate, so a miss is a defect, not a delay)."""
    local = Counter(pub.topic_name for node in others for pub in node.publishers)
    unmatched = []
    for sub in recorder.subscriptions:
        mine = local.get(sub.topic_name, 0)
        if sub.get_publisher_count() < mine:
            unmatched.append(f'{sub.topic_name}: the recorder matched '
                             f'{sub.get_publisher_count()} of {mine} publishers')
    recorded = {sub.topic_name for sub in recorder.subscriptions}
    for node in others:
        for pub in node.publishers:
            if pub.topic_name in recorded and pub.get_subscription_count() == 0:
                unmatched.append(f'{pub.topic_name} of {node.get_fully_qualified_name()}: '
                                 'not matched with the recorder')
    if unmatched:
        raise RuntimeError('composition: ' + '; '.join(unmatched))


class _Progress:
    """Prints ``progress <sim s>`` (and ``foreign ...`` lines) on a wall-time timer."""

    def __init__(self, nodes: list[Node], recorder: Optional[Node]):
        self.clock_node = next((n for n in nodes if n.get_parameter('use_sim_time').value),
                               None)
        self.recorder = recorder
        self.ours = Counter(n.get_name() for n in nodes)
        self.foreign: set[tuple[str, str]] = set()
        # discovery of other processes is off unless the orchestrator asked for a domain
        self.look_for_strangers = recorder is not None and \
            os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '') != 'OFF'
        host = nodes[0]
        self.timer = host.create_timer(PROGRESS_PERIOD_S, self.report,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def report(self) -> None:
        if self.clock_node is not None:
            t = self.clock_node.get_clock().now().nanoseconds / 1e9
            print(f'progress {t:.3f}', flush=True)
        if self.look_for_strangers:
            self.sample()

    def sample(self) -> None:
        """Note every publisher of a recorded topic whose node is not a member (one
        publisher per topic and node name: more than the members have is a stranger's)."""
        for sub in self.recorder.subscriptions:
            infos = [i for i in self.recorder.get_publishers_info_by_topic(sub.topic_name)
                     if i.node_name != '_NODE_NAME_UNKNOWN_']
            per_name = Counter(i.node_name for i in infos)
            for info in infos:
                if per_name[info.node_name] > self.ours.get(info.node_name, 0):
                    name = f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                    if (sub.topic_name, name) not in self.foreign:
                        self.foreign.add((sub.topic_name, name))
                        print(f'foreign {sub.topic_name} {name}', flush=True)


def compose(members: list[Member], source: str, args: Optional[list] = None) -> int:
    """Run ``members`` in one process, driven by the member labelled ``source``.

    Returns
    -------
    int
        The exit code of :func:`sdc_guidance.nodes.process.run_nodes`; 1 if the recorder is
        not matched with every publisher (a defect, never a timing).
    """
    labels = [m.label for m in members]

    def drive(nodes: list[Node], executor) -> None:
        by_label = dict(zip(labels, nodes))
        recorders = [n for m, n in zip(members, nodes) if m.node == 'recorder']
        if recorders:
            check_matched(recorders[0], [n for n in nodes if n is not recorders[0]])
        progress = _Progress(nodes, recorders[0] if recorders else None)
        src = next(m for m in members if m.label == source)
        getattr(by_label[source], SOURCE_LOOPS[src.node])()
        if not entry.stop_requested.is_set():
            # their final /diagnostics, after their last command (ManagedNode.on_deactivate)
            for node in nodes:
                if isinstance(node, ManagedNode) and node.active:
                    node.trigger_deactivate()
        progress.report()
        progress.timer.cancel()

    return run_nodes([m.build for m in members], args, drive)


def main(argv: Optional[list] = None) -> int:
    """``python -m sdc_guidance.nodes.composition MEMBERS_FILE``; exit 2 for a bad file."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print('[FATAL] usage: python -m sdc_guidance.nodes.composition MEMBERS_FILE',
              file=sys.stderr)
        return USAGE_EXIT_CODE
    try:
        members, source = read_members(argv[0])
    except (OSError, ValueError) as exc:
        print(f'[FATAL] {exc}', file=sys.stderr)
        return USAGE_EXIT_CODE
    del sys.argv[1:]          # rclpy reads this process's command line: nothing for it
    return compose(members, source)


if __name__ == '__main__':
    sys.exit(main())
