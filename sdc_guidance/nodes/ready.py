"""Latched readiness signals: "this node now hears its inputs" (std_msgs/Bool True).

DDS matching is one-sided: a simulator seeing a controller's reader does not mean that reader
already sees the simulator, so a controller announces when *its* side is matched and the
simulator's ``start_triggers`` wait for it.  The condition is polled on the steady clock,
because on sim time nothing ticks before the simulator starts.  A managed node
(:mod:`sdc_guidance.nodes.managed`) is ready only while active: deactivating it publishes
False and waits to be active again.
"""
from __future__ import annotations

from typing import Callable, Iterable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Bool

from sdc_guidance.nodes.messages import ready_signal_qos

POLL_PERIOD = 0.02   # s of steady time between checks


class ReadySignal:
    """Publish True once, latched, on ``topic`` as soon as ``matched()`` holds.

    Parameters
    ----------
    node : Node
    topic : str
        e.g. ``contract.TRACKER_READY``.
    matched : callable
        ``matched() -> bool``: e.g. :func:`inputs_matched` of the node's subscriptions.
    """

    def __init__(self, node: Node, topic: str, matched: Callable[[], bool]):
        self._node = node
        self._publisher = node.create_publisher(Bool, topic, ready_signal_qos())
        self._matched = matched
        self._timer = node.create_timer(POLL_PERIOD, self._poll,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _poll(self) -> None:
        if getattr(self._node, 'active', True) and self._matched():
            self._publisher.publish(Bool(data=True))
            self._timer.cancel()

    def withdraw(self) -> None:
        """Publish False (latched) and poll again for True."""
        self._publisher.publish(Bool(data=False))
        self._timer.reset()


def inputs_matched(subscriptions: Iterable) -> Callable[[], bool]:
    """Condition: every subscription has at least one matched publisher."""
    subscriptions = list(subscriptions)
    return lambda: all(sub.get_publisher_count() > 0 for sub in subscriptions)
