"""What a lockstep source waits for before its first step.

A simulator (or a replayed bag) must not start before its peers can hear it and answer it:
DDS discovery takes a moment, and matching is not symmetric, so the source waits until

* each of its outputs has enough matched subscriptions (``required_subscribers``; own
  publishers are counted from the writer side, other topics from the graph),
* each input that answers it has a matched publisher, and
* each latched std_msgs/Bool ready topic (``start_triggers``) has said True,

all bounded by ``start_timeout`` of wall time: discovery is waited for, never slept.

The gate also marks when the run began (:meth:`StartGate.earlier_run`): a controller that
outlives a run and publishes transient-local hands its history to the next run's source
the moment they match; those messages are told apart by when they were written, not by
their stamps, which a restarted run repeats.
"""
from __future__ import annotations

import time
from functools import partial
from typing import Callable, Iterable, Mapping, Optional

from rclpy.node import Node
from std_msgs.msg import Bool

from sdc_guidance.nodes.messages import ready_signal_qos, source_timestamp
from sdc_guidance.nodes.parameters import ParameterError
from sdc_guidance.nodes.spin import running, spin_once_of, spin_until

__all__ = ['StartGate', 'parse_required_subscribers']


def parse_required_subscribers(entries: list[str]) -> dict[str, int]:
    """``['odom=2', 'cmd_vel=2']`` -> ``{'odom': 2, 'cmd_vel': 2}``: the ``required_subscribers``
    parameter of every source that has one (simulator, sampled_plant, replay).

    Raises
    ------
    ParameterError
        Naming the parameter, for an entry that is not ``topic=count`` (count >= 0).
    """
    required = {}
    for entry in entries:
        topic, _, count = entry.partition('=')
        if not topic.strip() or not count.strip().isdigit():
            raise ParameterError(f"parameter 'required_subscribers': entry {entry!r} is not "
                                 "'topic=count'")
        required[topic.strip()] = int(count)
    return required


class StartGate:
    """Start conditions of one source node.

    Parameters
    ----------
    node : Node
        The source; the gate subscribes its ready topics.
    timeout : float
        Wall time to wait, s.
    subscribers : mapping of str to int
        Topic -> subscriptions it needs.
    own_publishers : mapping of str to Publisher
        The node's publishers by topic as given in ``subscribers``: their matched
        subscriptions are counted (a reader this writer has matched will get the data); other
        topics are counted on the graph.
    answering_inputs : mapping of str to Subscription
        Label -> an input that must have a matched publisher (e.g. the controller's cmd_vel).
    triggers : iterable of str
        Latched std_msgs/Bool topics that must say True; empty names are ignored.
    """

    def __init__(self, node: Node, timeout: float,
                 subscribers: Optional[Mapping[str, int]] = None,
                 own_publishers: Optional[Mapping[str, object]] = None,
                 answering_inputs: Optional[Mapping[str, object]] = None,
                 triggers: Iterable[str] = ()):
        self.node, self.timeout = node, timeout
        self.subscribers = dict(subscribers or {})
        self.own_publishers = dict(own_publishers or {})
        self.answering_inputs = dict(answering_inputs or {})
        self.waiting_for = {t for t in triggers if t}
        self.started_ns: Optional[int] = None   # when the run began (system clock), ns
        for topic in sorted(self.waiting_for):
            node.create_subscription(Bool, topic, partial(self._on_trigger, topic),
                                     ready_signal_qos())

    def _on_trigger(self, topic: str, msg: Bool) -> None:
        if msg.data:
            self.waiting_for.discard(topic)

    def subscriber_count(self, topic: str) -> int:
        """Matched subscriptions of our own publisher on ``topic``, else the graph's count."""
        if topic in self.own_publishers:
            return self.own_publishers[topic].get_subscription_count()
        return self.node.count_subscribers(self.node.resolve_topic_name(topic))

    def missing(self) -> dict[str, tuple[int, int]]:
        """What is still missing: label -> (have, need)."""
        missing = {}
        for topic, need in self.subscribers.items():
            have = self.subscriber_count(topic)
            if have < need:
                missing[topic] = (have, need)
        for label, subscription in self.answering_inputs.items():
            if subscription.get_publisher_count() == 0:
                missing[f'{label} publishers'] = (0, 1)
        for topic in sorted(self.waiting_for):
            missing[f'True on {topic}'] = (0, 1)
        return missing

    def wait(self, spin_once: Optional[Callable[[float], None]] = None,
             while_waiting: Optional[Callable[[], None]] = None) -> None:
        """Block until nothing is missing; TimeoutError naming what is after ``timeout`` s.

        ``spin_once(timeout_s)`` serves the node (default its executor's); ``while_waiting()``
        runs at every poll (replay keeps /clock at the bag's start).  A stop signal ends the
        wait without an error.
        """
        if spin_once is None:
            spin_once = spin_once_of(self.node)

        def started() -> bool:
            if while_waiting is not None:
                while_waiting()
            return not self.missing()

        if spin_until(spin_once, started, self.timeout, poll=0.05, context=self.node.context) \
                or not running(self.node):
            self.started_ns = time.time_ns()
            return
        raise TimeoutError(f'after {self.timeout:g} s still waiting for ' + ', '.join(
            f'{label}: {have} of {need}' for label, (have, need) in self.missing().items()))

    def earlier_run(self, info) -> bool:
        """Whether a received message (the ``MessageInfo`` rclpy passes to a two-argument
        callback) was written before this run began, or the run has not begun: it answers
        no state of this run.  A message without a source timestamp counts as this run's."""
        if self.started_ns is None:
            return True
        return 0 < source_timestamp(info) < self.started_ns
