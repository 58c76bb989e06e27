"""Base of the lockstep sources: the nodes that own sim time and publish ``/clock``.

``simulator``, ``team_simulator``, ``sampled_plant`` and ``replay`` each step a run (a
simulation, a plant, a bag) and publish its time on ``/clock``, which every other node of the
run follows with ``use_sim_time``.  :class:`ClockSource` does what they share: it declares the
node's parameters (live ones applied as they are set), refuses ``use_sim_time`` (a source
that followed ``/clock`` would wait for itself) and makes it read-only, creates the ``/clock``
and ``/diagnostics`` publishers, builds the :class:`~sdc_guidance.nodes.start_gate.StartGate`
from the ``start_timeout`` and ``start_triggers`` parameters and publishes the counters.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any, ClassVar, Optional

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from sdc_guidance import contract
from sdc_guidance.nodes.messages import contract_qos, diagnostics_qos, make_diagnostics
from sdc_guidance.nodes.parameters import (ParameterError, Spec, apply_live, declare,
                                           use_sim_time_read_only)
from sdc_guidance.nodes.start_gate import StartGate

__all__ = ['ClockSource']


class ClockSource(Node):
    """A node that is the source of ``/clock`` and steps a run in lockstep with its peers.

    Parameters
    ----------
    node_name : str
    parameters : sequence of Spec
        The node's parameters: declared, their values in :attr:`params`; with
        ``start_timeout`` and ``start_triggers`` for :meth:`make_start_gate`, and optionally
        ``publish_clock`` (false: no ``/clock`` publisher, :attr:`clock_pub` is ``None``).
    **kwargs
        Forwarded to :class:`rclpy.node.Node` (e.g. ``context``).

    Raises
    ------
    ParameterError
        An invalid parameter, or ``use_sim_time`` true.

    Notes
    -----
    The subclass names itself in :attr:`source` and keeps its counters in ``self.counts``
    (with ``lockstep_timeouts``), read by :meth:`publish_counters`.
    """

    #: The node as the refusal of ``use_sim_time`` names it (``'the simulator'``); each
    #: subclass sets it.
    source: ClassVar[str]

    @classmethod
    def sim_time_reason(cls) -> str:
        """Why ``use_sim_time`` is false and read-only (also in docs/parameters.md)."""
        return f'{cls.source} is the source of /clock'

    def __init__(self, node_name: str, parameters: Sequence[Spec], **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params = declare(self, parameters)
        if self.get_parameter('use_sim_time').value:
            raise ParameterError(f"parameter 'use_sim_time' must be false: "
                                 f'{self.sim_time_reason()}')
        use_sim_time_read_only(self, self.sim_time_reason())
        apply_live(self, parameters, self.params)
        # volatile, as every output of a source: the start gate checks their matching from
        # this (the writer) side
        self.clock_pub = self.create_publisher(Clock, contract.CLOCK, contract_qos()) \
            if self.params.get('publish_clock', True) else None
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              diagnostics_qos())
        self.start_gate: Optional[StartGate] = None

    def make_start_gate(self, subscribers: Mapping[str, int],
                        own_publishers: Mapping[str, object],
                        answering_inputs: Optional[Mapping[str, object]] = None,
                        extra_triggers: Iterable[str] = ()) -> StartGate:
        """Set :attr:`start_gate`: wait ``start_timeout`` for ``subscribers``, the
        ``answering_inputs``' publishers and True on ``start_triggers`` and
        ``extra_triggers`` (see :class:`~sdc_guidance.nodes.start_gate.StartGate`)."""
        self.start_gate = StartGate(self, self.params['start_timeout'], subscribers,
                                    own_publishers, answering_inputs or {},
                                    [*self.params['start_triggers'], *extra_triggers])
        return self.start_gate

    def publish_counters(self, stamp: Time, what: str, values: Mapping[str, Any],
                         ok_message: str = 'running') -> None:
        """One report on ``/diagnostics`` named ``'<node>: <what>'``: OK with ``ok_message``
        while no lockstep step timed out, else WARN counting the timeouts."""
        late = self.counts['lockstep_timeouts']
        name = self.get_fully_qualified_name()
        level = DiagnosticStatus.OK if late == 0 else DiagnosticStatus.WARN
        self.diag_pub.publish(make_diagnostics(
            stamp, f'{name}: {what}', name, level[0],
            ok_message if late == 0 else f'{late} lockstep timeouts', dict(values)))
