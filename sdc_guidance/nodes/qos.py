"""QoS of node inputs: a reader that matches the publishers of other people's stacks.

A best-effort reader matches reliable and best-effort writers alike (DDS request/offer: the
reader may ask for less than the writer offers), so it is the default: sensor drivers, PX4's
uXRCE-DDS bridge and ArduPilot publish ``qos_profile_sensor_data`` (best effort), which a
reliable reader never matches.  A reliable reader is the explicit choice where every sample
must arrive: lockstep runs through our own simulator, whose results must equal their
off-line twin (``sdc_guidance.contract`` and the launch files choose it).

The stream a node answers (odometry; self_trigger's state) keeps only the newest few samples
(keep-last, depth 10): in real time a node answers recent odometry rather than working through
a queue of old ones (the old 200-deep queue made a 1-kHz flood answered 200-430 ms late; depth
10 answers it with a p99 of 15 ms at load average 12), yet a 20-Hz stream survives a 0.5-s
stall of the publisher or the node without losing a message (depth 1 lost 2-6 % on this
loaded machine; depth 5 lost 1-6.5 % of a sensor-data stream whose publisher stalled 0.35 s
and then sent its backlog at once); in lockstep the source publishes a step only after the
previous one was answered, so at most one sample per topic is in flight and nothing is
overwritten unread.  bench/tracker_flood.py measures it.  Other inputs (observations, wind,
neighbours' odometry, commands) keep
a few samples, so a burst is still admitted and counted sample by sample.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from sdc_guidance.nodes.parameters import ParameterError, Spec

#: Values of every node's ``qos`` parameter.
QOS_CHOICES = ('auto', 'best_effort', 'reliable')

#: Keep-last depth of the answered stream (see the module docstring).
NEWEST_DEPTH = 10
#: Keep-last depth of the other inputs.
INPUT_DEPTH = 20


def qos_spec() -> Spec:
    """The ``qos`` parameter every node with input subscriptions declares (read-only: the
    subscriptions are created with it)."""
    return Spec('qos', 'auto', "reliability of the input subscriptions: 'best_effort' matches "
                "reliable and best-effort (sensor-data) publishers; 'reliable' matches only "
                "reliable ones and repairs losses (lockstep runs); 'auto' = best_effort, or "
                'reliable for a transient-local input, whose history needs it (with '
                "best_effort, wind_guidance's latched goal is volatile: goals sent after "
                'its start only)',
                choices=QOS_CHOICES, read_only=True)


def input_qos(choice: str, transient_local: bool = False, newest: bool = False) -> QoSProfile:
    """QoS of an input subscription for the ``qos`` parameter value ``choice``.

    Parameters
    ----------
    choice : {'auto', 'best_effort', 'reliable'}
        The node's ``qos`` parameter.
    transient_local : bool
        The input is transient-local (it also receives what the writer sent before matching):
        that history is delivered to reliable readers only, so 'auto' is reliable then.
    newest : bool
        The stream the node answers: keep the newest :data:`NEWEST_DEPTH` samples only.

    Raises
    ------
    ParameterError
        ``best_effort`` asked for a transient-local input.

    See Also
    --------
    sdc_guidance.nodes.messages.contract_qos : the QoS of the outputs.
    """
    if choice not in QOS_CHOICES:
        raise ParameterError(f"parameter 'qos' must be one of {list(QOS_CHOICES)}, got {choice!r}")
    if transient_local and choice == 'best_effort':
        raise ParameterError("parameter 'qos': best_effort cannot receive a transient-local "
                             "input's history; use reliable or auto (or transient_local false)")
    reliable = choice == 'reliable' or (choice == 'auto' and transient_local)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=NEWEST_DEPTH if newest else INPUT_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local
        else DurabilityPolicy.VOLATILE)
