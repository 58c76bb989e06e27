"""QoS of the nodes: their inputs, and the profiles of recorded and replayed topics.

Inputs: a reader that matches the publishers of other people's stacks.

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

Bags: the recorder subscribes with :func:`subscription_qos` and stores what the publishers
offered with :func:`qos_profiles_to_yaml`; replay publishes with :func:`publisher_qos`.  These
are the conversions between rclpy's ``QoSProfile`` and the ROS-free
:class:`sdc_guidance.bag.qos.QosSpec`, which holds rosbag2's rules.
"""
from __future__ import annotations

from collections.abc import Sequence

from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)

from sdc_guidance.bag.qos import QosSpec, offered_qos_yaml, policy_code, policy_name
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


# ---------------------------------------------------------- bags: recorded and replayed QoS

def publisher_qos(qos: QosSpec) -> QoSProfile:
    """The rclpy profile of a :class:`~sdc_guidance.bag.qos.QosSpec` (a replayed topic's)."""
    # rclpy's enums have rmw's values, which rosbag2 stores as the codes
    profile = QoSProfile(history=HistoryPolicy(policy_code('history', qos.history)),
                         depth=qos.depth,
                         reliability=ReliabilityPolicy(policy_code('reliability',
                                                                   qos.reliability)),
                         durability=DurabilityPolicy(policy_code('durability', qos.durability)),
                         liveliness=LivelinessPolicy(policy_code('liveliness', qos.liveliness)),
                         avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)
    # 0 leaves rclpy's default (unspecified: the middleware's, infinite)
    for name in ('deadline', 'lifespan', 'liveliness_lease_duration'):
        value = getattr(qos, f'{name}_ns')
        if value:
            setattr(profile, name, Duration(nanoseconds=value))
    return profile


def spec_of_profile(profile: QoSProfile) -> QosSpec:
    """A publisher's rclpy profile (e.g. from ``get_publishers_info_by_topic``) as a
    :class:`~sdc_guidance.bag.qos.QosSpec`, every policy kept (durations in ns as rclpy has
    them, also the "infinite" ones the graph reports)."""
    return QosSpec(
        reliability=policy_name('reliability', int(profile.reliability)),
        durability=policy_name('durability', int(profile.durability)),
        depth=int(profile.depth),
        history=policy_name('history', int(profile.history)),
        deadline_ns=profile.deadline.nanoseconds,
        lifespan_ns=profile.lifespan.nanoseconds,
        liveliness=policy_name('liveliness', int(profile.liveliness)),
        liveliness_lease_duration_ns=profile.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def qos_profiles_to_yaml(profiles: Sequence[QoSProfile]) -> str:
    """Publishers' rclpy profiles in the ``offered_qos_profiles`` form of rosbag2's
    ``metadata.yaml`` (version 8, :func:`sdc_guidance.bag.qos.offered_qos_yaml`)."""
    return offered_qos_yaml([spec_of_profile(p) for p in profiles])


def subscription_qos(offered: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """QoS to record a topic with: reliable keep-last, adapted to what is offered.

    A reliable subscription cannot match a best-effort publisher, so one best-effort
    publisher makes the subscription best effort; when every publisher is transient
    local the subscription is too, so latched data published before start-up is kept.
    rosbag2 adapts the same way.

    Parameters
    ----------
    offered : sequence of rclpy.qos.QoSProfile
        Profiles of the topic's current publishers (may be empty).
    depth : int
        Keep-last depth.

    Returns
    -------
    rclpy.qos.QoSProfile
    """
    best_effort = any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in offered)
    latched = bool(offered) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )
