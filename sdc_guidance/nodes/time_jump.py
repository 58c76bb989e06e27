"""Backward jumps of a node's ROS clock: a simulator reset, a looped bag, a second scenario.

With ``use_sim_time`` the clock follows /clock, and a /clock that starts again from t = 0
would leave every input gate waiting for stamps later than the old run's: nothing would be
admitted (out of order) for the whole second run.  Nodes register :func:`watch_backward_jumps`
and reset their run state when the clock went back behind their inputs
(:meth:`sdc_guidance.input_gate.InputGate.ahead_of`); they check the same before admitting
each input, which catches a jump the callback did not report.  Stamps alone never reset a run:
one late sample is out of order or stale, not a new run.
"""
from __future__ import annotations

from typing import Callable

from rclpy.clock import JumpHandle, JumpThreshold, TimeJump
from rclpy.duration import Duration
from rclpy.node import Node

from sdc_guidance.input_gate import BACKWARD_JUMP
from sdc_guidance.stamps import ns_to_seconds, seconds_to_ns


def watch_backward_jumps(node: Node, callback: Callable[[float], None]) -> JumpHandle:
    """Call ``callback(now_s)`` after the node clock jumped back by more than
    :data:`~sdc_guidance.input_gate.BACKWARD_JUMP` s; ``now_s`` is the clock after the jump.

    The callback runs in the executor thread that serves /clock (rclpy's time source), so it
    needs no lock against the node's other callbacks in a single-threaded executor.  Keep the
    returned handle: the callback lives as long as it does.

    See Also
    --------
    rclpy.clock.Clock.create_jump_callback
    """
    clock = node.get_clock()

    def after(jump: TimeJump) -> None:
        callback(ns_to_seconds(clock.now().nanoseconds))

    return clock.create_jump_callback(
        JumpThreshold(min_forward=None,
                      min_backward=Duration(nanoseconds=-seconds_to_ns(BACKWARD_JUMP)),
                      on_clock_change=False),
        post_callback=after)
