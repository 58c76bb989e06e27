"""``recorder`` node: record ROS 2 topics into a rosbag2 MCAP bag without ``ros2 bag``.

Subscriptions are raw, so the serialized CDR bytes go into the bag untouched and
topics of any type installed here can be recorded without deserialising them.

Parameters
----------
output : str
    Bag directory to create (required).
topics : string array
    Topics to record; relative names resolve in the node namespace.  An entry may
    name its type, ``odom:nav_msgs/msg/Odometry`` (quote such entries on the command
    line, where YAML reads ``:`` in ``[...]`` as a mapping:
    ``-p 'topics:=["odom:nav_msgs/msg/Odometry", cmd_vel]'``).  Empty records every
    topic on the graph, re-scanned each second, except the recorder's own (``~/ready``),
    which says nothing about the recorded system.
qos_depth : int
    Keep-last depth of every subscription (>= 1, default 1000).
flush_interval : float
    Seconds of wall time after which received messages are written out and
    ``metadata.yaml`` rewritten (default 0.5; 0: only at full 64-KiB chunks).  A SIGKILL
    loses at most this window (measured in docs/bags.md); ``sdc-guidance bag repair`` makes
    the rest a complete bag.
compression : str
    MCAP chunk compression: ``none`` (default), ``zstd`` or ``lz4``.
max_bag_size : int
    Split the bag into a new file once the current one holds this many bytes (0: never),
    as ``ros2 bag record --max-bag-size``; files are ``<output name>_<i>.mcap``.
max_bag_duration : float
    Split once a file spans this many seconds of log time (0: never), as
    ``--max-bag-duration``.
snapshot_duration : float
    Snapshot mode when > 0: keep only the last this-many seconds in memory and write them
    to the bag at each call of the ``~/snapshot`` service (std_srvs/Trigger), as
    ``ros2 bag record --snapshot-mode``.  Default 0 (record everything).
ready_file : str
    File to create once the recorder is ready, for an orchestrator to wait on; removed again
    when the bag is closed.  Must lie outside the bag directory, which holds only what
    rosbag2 writes (``metadata.yaml`` and the ``.mcap`` files).  Default ``''``: none.

All parameters are read-only: they apply at start-up.

A listed topic takes its type from the graph.  If it is not on the graph yet but its
type is given in the entry or conventional (:data:`CONVENTIONAL_TYPES`), it is
subscribed at once, so an orchestrator can start the publishers after the recorder;
should the graph later show another type, the topic is re-subscribed with it.

Readiness: once every listed topic is subscribed (or after the first graph scan
when recording everything) the node logs ``recorder ready`` and creates ``ready_file``
if one is given.  Once, in addition, every publisher of every listed topic is
matched with its subscription, it publishes ``True`` on the latched ``~/ready``
(std_msgs/Bool): the simulator's ``start_triggers`` wait for it so that no message is lost
to endpoint matching.  A topic whose publishers are all transient-local is matched only once
it is subscribed transient-local, so a message sent while the publisher had not matched our
subscription yet is still delivered.  SIGINT and SIGTERM stop it: it then takes every message
DDS has already delivered (until no callback is ready for a moment), closes the bag and exits 0.
"""
from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from sdc_guidance.bag import McapBagWriter, MessageDefinitionNotFoundError
from sdc_guidance.bag.message_definitions import normalize_type_name
from sdc_guidance.bag.snapshot import SnapshotBuffer
from sdc_guidance.bag.writer import COMPRESSIONS, DEFAULT_FLUSH_INTERVAL_S
from sdc_guidance.nodes.message_types import message_class
from sdc_guidance.nodes.messages import ready_signal_qos
from sdc_guidance.errors import RecorderConfigError  # noqa: F401 (re-exported)
from sdc_guidance.nodes.parameters import ParameterError, Spec, declare
from sdc_guidance.nodes.process import run_node
from sdc_guidance.nodes.qos import qos_profiles_to_yaml, subscription_qos
from sdc_guidance.stamps import NS_PER_S, ns_to_seconds

__all__ = [
    'CONVENTIONAL_TYPES',
    'READY_LINE',
    'Recorder',
    'RecorderConfig',
    'RecorderConfigError',
    'conventional_type',
    'main',
]

#: Log lines an orchestrator waits for (or for ``ready_file``).
READY_LINE = 'recorder ready'
MATCHED_LINE = 'recorder matched every publisher'

#: Types assumed for listed topics that are not on the graph yet.  Keys starting with
#: '/' match a resolved name exactly, others match its last components (any namespace).
CONVENTIONAL_TYPES: dict[str, str] = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/rosout': 'rcl_interfaces/msg/Log',
    '/parameter_events': 'rcl_interfaces/msg/ParameterEvent',
    # sdc_guidance topic contract (simulator and tracker nodes)
    'odom': 'nav_msgs/msg/Odometry',
    'cmd_vel': 'geometry_msgs/msg/TwistStamped',
    'target/observation': 'geometry_msgs/msg/PointStamped',
    'target/ground_truth': 'geometry_msgs/msg/PointStamped',
}

_SCAN_PERIOD_S = 1.0
# Listed topics still missing are looked for more often so readiness follows discovery.
_PENDING_SCAN_PERIOD_S = 0.1
# A receive clock that steps back by less than this is jitter (or a sim clock that
# updated between two callbacks): keep receive order. Larger steps are clock resets.
_MAX_REORDER_NS = NS_PER_S
# Stopping: done once no callback became ready for this long (the wait set stayed empty, so
# DDS holds nothing more for us), or at the limit should publishers never fall silent.
_DRAIN_QUIET_S = 0.2
_DRAIN_LIMIT_S = 1.0
_INT32_MAX = 2**31 - 1


# Every parameter is read-only: the subscriptions, the bag file and its splitting are set up
# from them at start-up (a live change would need a new bag; start a new recorder instead).
RO = {'read_only': True}

PARAMETERS = (
    Spec('output', '', 'Bag directory to create (required), e.g. /tmp/run1.', **RO),
    Spec('topics', Parameter.Type.STRING_ARRAY,
         'Topics to record; relative names resolve in the node namespace; an entry may give '
         'its type as name:pkg/msg/Type. Empty: every topic on the graph, re-scanned each '
         'second.', **RO),
    Spec('qos_depth', 1000, 'Keep-last depth of each subscription.', low=1, high=_INT32_MAX,
         **RO),
    Spec('flush_interval', DEFAULT_FLUSH_INTERVAL_S,
         'Seconds after which received messages reach the file and metadata.yaml is rewritten '
         '(bounds the loss of a SIGKILL); 0: only at full chunks.', low=0.0, **RO),
    Spec('compression', 'none', 'MCAP chunk compression.', choices=COMPRESSIONS, **RO),
    Spec('max_bag_size', 0, 'Split into a new file at this many bytes (0: never).', low=0,
         high=2**62, **RO),
    Spec('max_bag_duration', 0.0, 'Split into a new file at this many seconds (0: never).',
         low=0.0, **RO),
    Spec('snapshot_duration', 0.0,
         'Snapshot mode when > 0: keep the last this-many seconds in memory and write them at '
         'each ~/snapshot service call.', low=0.0, **RO),
    Spec('ready_file', '', 'File to create once every listed topic is subscribed (removed when '
         'the bag closes), outside the bag directory; empty: none.', **RO),
)


@dataclass(frozen=True)
class RecorderConfig:
    """Validated recorder parameters."""

    output: Path
    #: Resolved names of the listed topics; empty means every topic.
    topics: tuple[str, ...]
    qos_depth: int
    #: Types given in ``name:type`` entries, by resolved name.
    type_hints: dict[str, str]
    flush_interval: float = DEFAULT_FLUSH_INTERVAL_S
    compression: str = 'none'
    max_bag_size: int = 0
    max_bag_duration: float = 0.0
    #: Snapshot window, s; 0 records everything.
    snapshot_duration: float = 0.0
    #: Created when ready, removed at the close; ``None``: none.
    ready_file: Path | None = None


def conventional_type(resolved_name: str) -> str | None:
    """Type conventionally carried by a topic name, if :data:`CONVENTIONAL_TYPES` has it."""
    for key, type_name in CONVENTIONAL_TYPES.items():
        if resolved_name == key or (not key.startswith('/') and resolved_name.endswith('/' + key)):
            return type_name
    return None


class Recorder(Node):
    """Node recording raw CDR messages into an :class:`McapBagWriter` bag.

    Parameters
    ----------
    **kwargs
        Forwarded to :class:`rclpy.node.Node` (e.g. ``context``).

    Raises
    ------
    RecorderConfigError
        If a parameter is missing or invalid, or the bag cannot be created there.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('recorder', **kwargs)
        try:
            self.config = self._read_config()
            self._writer = self._open_bag(self.config)
            if self.config.ready_file is not None:
                # one left by a killed recorder would announce this one before it is ready
                self.config.ready_file.unlink(missing_ok=True)
        except BaseException:
            self.destroy_node()
            raise
        self._subscriptions_by_topic: dict[str, Subscription] = {}
        self._skipped: set[str] = set()
        self._type_conflicts: set[str] = set()
        #: Topics a message arrived on (their QoS is then stored; no re-subscription).
        self._seen: set[str] = set()
        self._last_log_ns = 0
        self._ready = False
        self._matched = False
        # graph scans run on wall time: with use_sim_time, sim time stands still until the
        # simulator starts, and the simulator may be waiting for this node to be ready
        self._steady_clock = Clock(clock_type=ClockType.STEADY_TIME)
        # latched, so a simulator started later still hears it: "every publisher is matched"
        self._matched_pub = self.create_publisher(Bool, '~/ready', ready_signal_qos())
        #: Topics this node publishes of its own, left out when recording every topic.
        self._own_topics = frozenset({self._matched_pub.topic_name})
        self._snapshot: SnapshotBuffer | None = None
        if self.config.snapshot_duration > 0:
            self._snapshot = SnapshotBuffer(self.config.snapshot_duration)
            self._snapshot_service = self.create_service(Trigger, '~/snapshot', self._on_snapshot)
        # a chunk in progress is written out at least this often, also when messages pause
        self._flush_timer = None
        if self.config.flush_interval > 0:
            self._flush_timer = self.create_timer(
                self.config.flush_interval / 4, self._writer.flush_if_due,
                clock=self._steady_clock)
        self._log_start()
        self._scan_period = _PENDING_SCAN_PERIOD_S if self.config.topics else _SCAN_PERIOD_S
        self._scan_timer = self.create_timer(self._scan_period, self._scan_graph,
                                              clock=self._steady_clock)
        self._scan_graph()

    # -- configuration -------------------------------------------------------------

    def _read_config(self) -> RecorderConfig:
        try:
            p = declare(self, PARAMETERS)
        except ParameterError as err:
            raise RecorderConfigError(str(err)) from err
        if not p['output'].strip():
            raise RecorderConfigError(
                "parameter 'output' is required: pass --ros-args -p output:=<bag directory>"
            )
        names, hints = self._parse_topics(p['topics'] or [])
        output = Path(p['output'])
        ready_file = Path(p['ready_file']) if p['ready_file'].strip() else None
        if ready_file is not None and \
                ready_file.resolve().is_relative_to(output.resolve()):
            raise RecorderConfigError(
                f"parameter 'ready_file': {str(ready_file)!r} lies inside the bag directory "
                f"{str(output)!r}, which holds only the bag; put it elsewhere")
        return RecorderConfig(output, names, p['qos_depth'], hints,
                              p['flush_interval'], p['compression'], p['max_bag_size'],
                              p['max_bag_duration'], p['snapshot_duration'], ready_file)

    def _parse_topics(self, entries: Sequence[str]) -> tuple[tuple[str, ...], dict[str, str]]:
        """Resolve ``name`` / ``name:pkg/msg/Type`` entries; errors name the parameter."""
        names: list[str] = []
        hints: dict[str, str] = {}
        for entry in entries:
            # ':' cannot occur in a ROS name, so it can only separate a type.
            name, _, type_name = (part.strip() for part in entry.partition(':'))
            if not name:
                raise RecorderConfigError(f"parameter 'topics': entry {entry!r} has no topic name")
            try:
                resolved = self.resolve_topic_name(name)
            except Exception as err:  # noqa: BLE001 - rcl raises several types for bad names
                raise RecorderConfigError(
                    f"parameter 'topics': invalid topic name {name!r}: {err}"
                ) from err
            if type_name:
                try:
                    package, namespace, short = normalize_type_name(type_name)
                except ValueError as err:
                    raise RecorderConfigError(f"parameter 'topics': {err}") from err
                hints[resolved] = f'{package}/{namespace}/{short}'
            names.append(resolved)
        return tuple(dict.fromkeys(names)), hints

    @staticmethod
    def _open_bag(config: RecorderConfig) -> McapBagWriter:
        output = config.output
        try:
            return McapBagWriter(output, compression=config.compression,
                                 flush_interval=config.flush_interval,
                                 max_bag_size=config.max_bag_size,
                                 max_bag_duration=config.max_bag_duration)
        except OSError as err:
            raise RecorderConfigError(
                f"parameter 'output': cannot create bag at {str(output)!r}: {err}"
            ) from err

    def _log_start(self) -> None:
        if self.config.topics:
            what = 'topics ' + ', '.join(self.config.topics)
        else:
            what = f'all topics (graph re-scanned every {_SCAN_PERIOD_S:g} s)'
        c = self.config
        mode = f'snapshot mode, last {c.snapshot_duration:g} s' if c.snapshot_duration else \
            f'flush_interval {c.flush_interval:g} s'
        self.get_logger().info(
            f'recording {what} into {str(self._writer.path)!r} (qos_depth {c.qos_depth}, '
            f'{mode}, compression {c.compression})'
        )

    # -- discovery and subscription -------------------------------------------------

    def _wanted(self, name: str) -> bool:
        if self.config.topics:
            return name in self.config.topics
        # our own ~/ready tells of the recording, not of the system recorded (rosbag2 leaves
        # its own topics out too); listed by name, it is recorded like any topic
        return not topic_or_service_is_hidden(name) and name not in self._own_topics

    def _scan_graph(self) -> None:
        """Subscribe to wanted topics as they appear and keep subscribed ones current."""
        graph = dict(self.get_topic_names_and_types())
        for name, types in graph.items():
            if name in self._skipped:
                continue
            if name in self._subscriptions_by_topic:
                self._check_subscribed(name)
            elif self._wanted(name):
                if len(types) == 1:
                    self._subscribe(name, types[0])
                else:
                    self._skip(name, f'it has several types on the graph: {", ".join(types)}')
        for name in self.config.topics:
            if name in graph or name in self._subscriptions_by_topic or name in self._skipped:
                continue
            assumed = self.config.type_hints.get(name) or conventional_type(name)
            if assumed is not None:
                self._subscribe(name, assumed)
        if not self._ready and (not self.config.topics or self._all_listed_subscribed()):
            self._signal_ready()
        if self._ready and not self._matched and self._all_listed_matched():
            self._matched = True
            self._matched_pub.publish(Bool(data=True))
            self.get_logger().info(f'{MATCHED_LINE} ({self.resolve_topic_name("~/ready")})')
        if self._matched or not self.config.topics:
            self._set_scan_period(_SCAN_PERIOD_S)

    def _set_scan_period(self, period: float) -> None:
        if period != self._scan_period:
            self.destroy_timer(self._scan_timer)
            self._scan_period = period
            self._scan_timer = self.create_timer(period, self._scan_graph,
                                              clock=self._steady_clock)

    def _all_listed_subscribed(self) -> bool:
        return all(t in self._subscriptions_by_topic for t in self.config.topics)

    def _all_listed_matched(self) -> bool:
        """Every listed topic has publishers, and our subscription is matched with all.

        Graph discovery and DDS endpoint matching are separate: a node may see our
        subscription on the graph before its publisher is matched with it, and messages sent
        in between are lost.  An orchestrator starts the data flow only after this holds.
        """
        if not self.config.topics:
            return False
        for name in self.config.topics:
            subscription = self._subscriptions_by_topic.get(name)
            if subscription is None:
                return False
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers or subscription.get_publisher_count() < len(publishers):
                return False
            # The race behind a bag missing the first commands: a volatile subscription
            # counted as matched once the graph showed transient-local publishers, before
            # the re-subscription below; the publishers had not matched it yet and their
            # first messages never came.  Judged on the same publisher list as the count.
            if self._check_durability(name, publishers):
                return False
        return True

    def _skip(self, name: str, reason: str) -> None:
        """Report once and stop considering a topic."""
        self._skipped.add(name)
        self.get_logger().error(f'not recording {name}: {reason}')

    def _subscribe(self, name: str, type_name: str) -> None:
        try:
            msg_type = message_class(type_name)
        except (ImportError, ValueError) as err:
            self._skip(name, f'message type {type_name} is not installed here ({err})')
            return
        publishers = self.get_publishers_info_by_topic(name)
        offered = [info.qos_profile for info in publishers]
        try:
            self._writer.add_topic(
                name,
                type_name,
                qos_profiles_to_yaml(offered),
                type_description_hash=self._type_hash(name, type_name, publishers),
            )
        except (MessageDefinitionNotFoundError, ValueError) as err:
            self._skip(name, str(err))
            return
        self._create_subscription(name, msg_type, offered)

    def _create_subscription(
        self, name: str, msg_type: Any, offered: Sequence[QoSProfile]
    ) -> None:
        qos = subscription_qos(offered, self.config.qos_depth)
        self._subscriptions_by_topic[name] = self.create_subscription(
            msg_type, name, self._callback_for(name), qos, raw=True
        )
        self.get_logger().info(
            f'subscribed to {name} [{self._writer.topics[name]}] '
            f'({qos.reliability.name.lower()}, {qos.durability.name.lower()})'
        )

    def _check_subscribed(self, name: str) -> None:
        """Re-subscribe with the published type if an assumed one turned out wrong."""
        publishers = self.get_publishers_info_by_topic(name)
        if not publishers:
            return
        recorded = self._writer.topics[name]
        # Publishers only: our own subscription puts the recorded type on the graph too.
        published = sorted({info.topic_type for info in publishers})
        if recorded in published:
            self._check_durability(name, publishers)
            return
        if len(published) == 1 and not self._received(name):
            self._retype(name, recorded, published[0], publishers)
        elif name not in self._type_conflicts:
            self._type_conflicts.add(name)
            self.get_logger().warning(
                f'{name} is recorded as {recorded} but published as {", ".join(published)}; '
                'publishers of other types are not recorded'
            )

    def _check_durability(self, name: str, publishers: Sequence[Any]) -> bool:
        """Re-subscribe transient-local once every publisher turns out to offer it.

        A topic subscribed before its publishers appeared is volatile; with transient-local
        publishers, a transient-local subscription also receives what they sent before
        matching completed, so nothing is lost to discovery.  Only before the first message,
        so the bag never holds a sample twice.

        Returns
        -------
        bool
            Whether it re-subscribed (the new subscription is not matched yet).
        """
        subscription = self._subscriptions_by_topic[name]
        offered = [info.qos_profile for info in publishers]
        wanted = subscription_qos(offered, self.config.qos_depth)
        if (wanted.durability == subscription.qos_profile.durability
                or self._received(name)):
            return False
        msg_type = subscription.msg_type
        self.destroy_subscription(self._subscriptions_by_topic.pop(name))
        self._create_subscription(name, msg_type, offered)
        return True

    def _received(self, name: str) -> bool:
        """Whether a message of the topic arrived (written, or held for a snapshot)."""
        return self._writer.message_counts[name] != 0 or name in self._seen

    def _retype(self, name: str, assumed: str, actual: str, publishers: Sequence[Any]) -> None:
        """Re-subscribe a topic whose assumed type no publisher uses."""
        self._type_conflicts.add(name)  # one attempt: errors below are reported once
        try:
            msg_type = message_class(actual)
        except (ImportError, ValueError) as err:
            self.get_logger().error(f'{name} has type {actual}, which is not installed ({err})')
            return
        offered = [info.qos_profile for info in publishers]
        try:
            self._writer.replace_topic_type(
                name,
                actual,
                qos_profiles_to_yaml(offered),
                type_description_hash=self._type_hash(name, actual, publishers),
            )
        except (MessageDefinitionNotFoundError, ValueError) as err:
            self.get_logger().error(f'cannot record {name} as {actual}: {err}')
            return
        self._type_conflicts.discard(name)
        self.destroy_subscription(self._subscriptions_by_topic.pop(name))
        self.get_logger().warning(
            f'{name} was subscribed as {assumed}; it is published as {actual}'
        )
        self._create_subscription(name, msg_type, offered)

    def _type_hash(self, name: str, type_name: str, publishers: Sequence[Any]) -> str:
        """RIHS01 hash the graph reports for ``type_name`` on the topic, or ''.

        Only endpoints of the recorded type count: a wrong hash would make readers that
        verify it (rosbags) reject the whole bag.
        """
        endpoints = list(publishers) or list(self.get_subscriptions_info_by_topic(name))
        for info in endpoints:
            if info.topic_type != type_name:
                continue
            value = str(getattr(info, 'topic_type_hash', '') or '')
            prefix, _, digest = value.partition('_')
            # An all-zero digest is what endpoints without a type description report.
            if prefix == 'RIHS01' and digest.strip('0'):
                return value
        return ''

    def _signal_ready(self) -> None:
        self._ready = True
        if self.config.ready_file is not None:
            self.config.ready_file.parent.mkdir(parents=True, exist_ok=True)
            self.config.ready_file.touch()
        self.get_logger().info(READY_LINE)

    # -- recording -------------------------------------------------------------------

    def _callback_for(self, topic: str) -> Callable[[bytes], None]:
        def on_message(data: bytes) -> None:
            if topic not in self._seen:
                self._seen.add(topic)
                self._store_offered_qos(topic)
            if self._snapshot is not None:
                self._snapshot.add(topic, data, self._log_time_ns())
            else:
                self._writer.write(topic, data, self._log_time_ns())

        return on_message

    def _store_offered_qos(self, name: str) -> None:
        """Store the publishers' QoS of a topic that was subscribed before they existed.

        Listed topics are subscribed as soon as the recorder starts, usually before their
        publishers, so nothing was known of their QoS then.  A player needs it (a latched
        topic must be replayed transient-local), and at the first message the publisher is
        on the graph; the topic gets a new channel carrying it, as a re-typed one does.
        """
        if self._writer.offered_qos_profiles(name):
            return
        recorded = self._writer.topics[name]
        publishers = [info for info in self.get_publishers_info_by_topic(name)
                      if info.topic_type == recorded]
        if not publishers:
            return
        self._writer.replace_topic_type(
            name, recorded, qos_profiles_to_yaml([info.qos_profile for info in publishers]),
            type_description_hash=self._type_hash(name, recorded, publishers))

    def _log_time_ns(self) -> int:
        """Receive time on the node clock, never reordering messages by jitter."""
        now = self.get_clock().now().nanoseconds
        if now < self._last_log_ns:
            step = self._last_log_ns - now
            if step < _MAX_REORDER_NS:
                now = self._last_log_ns
            else:
                self.get_logger().warning(
                    f'clock jumped back by {ns_to_seconds(step):.3f} s; log times follow it'
                )
        self._last_log_ns = now
        return now

    def _on_snapshot(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        """``~/snapshot``: append the buffered window to the bag and flush it."""
        assert self._snapshot is not None
        taken = self._snapshot.take()
        for message in taken:
            self._writer.write(message.topic, message.data, message.log_time_ns)
        self._writer.flush()
        response.success = True
        span = ns_to_seconds(taken[-1].log_time_ns - taken[0].log_time_ns) if taken else 0.0
        response.message = f'wrote {len(taken)} messages ({span:.3f} s) into ' \
                           f'{self._writer.mcap_path.name}'
        self.get_logger().info(f'snapshot: {response.message}')
        return response

    @property
    def message_count(self) -> int:
        """Messages recorded so far over all topics."""
        return sum(self._writer.message_counts.values())

    @property
    def received_count(self) -> int:
        """Messages received so far (recorded, or held for a snapshot)."""
        held = len(self._snapshot) + self._snapshot.dropped if self._snapshot else 0
        return self.message_count + held

    def finish(self, executor: SingleThreadedExecutor) -> None:
        """The recorder's part of a stop (:mod:`sdc_guidance.nodes.process`): take what DDS
        has delivered (:meth:`drain`), then close the bag."""
        self.drain(executor)
        self.close()

    def drain(self, executor: SingleThreadedExecutor) -> None:
        """Process every message DDS has delivered before stopping.

        The recorder is taken off ``executor`` and spun alone: the other nodes of a
        composition keep timers that are always ready (a ready signal's poll), which would
        end every wait early.  Stops once a wait of ``_DRAIN_QUIET_S`` found no callback
        ready -- the measure is the wait set, not wall time between messages, so a recorder
        starved of CPU still takes everything queued -- or after ``_DRAIN_LIMIT_S`` if
        publishers of other processes keep sending (within the process's stop deadline).
        In a composition every message is in its reader once its publisher returned, so the
        first quiet wait ends it.
        """
        self._scan_timer.cancel()  # a ready timer would end a wait early
        if self._flush_timer is not None:
            self._flush_timer.cancel()
        executor.remove_node(self)
        alone = SingleThreadedExecutor(context=self.context)
        alone.add_node(self)
        try:
            deadline = time.monotonic() + _DRAIN_LIMIT_S
            while time.monotonic() < deadline:
                before = self.received_count
                started = time.monotonic()
                alone.spin_once(timeout_sec=_DRAIN_QUIET_S)
                waited = time.monotonic() - started
                if self.received_count == before and waited >= 0.9 * _DRAIN_QUIET_S:
                    return
        finally:
            alone.remove_node(self)
            alone.shutdown(timeout_sec=0)
            executor.add_node(self)

    def shutdown_report(self) -> str:
        """What the bag holds: the recorder's line at its stop (nodes/process.py)."""
        counts = self._writer.message_counts
        detail = ', '.join(f'{topic}: {n}' for topic, n in counts.items()) or 'no topics'
        closed = '' if self._writer.closed else '; the bag is not closed'
        return (f'recorded {sum(counts.values())} messages into {str(self._writer.path)!r} '
                f'({detail}){closed}')

    def close(self) -> None:
        """Close the bag (writes ``metadata.yaml``)."""
        if self._writer.closed:
            return
        self._scan_timer.cancel()
        if self._flush_timer is not None:
            self._flush_timer.cancel()
        for subscription in self._subscriptions_by_topic.values():
            self.destroy_subscription(subscription)
        self._subscriptions_by_topic.clear()
        self._writer.close()
        if self.config.ready_file is not None:
            # ready no more: an orchestrator of a next run must not take it for a new one
            self.config.ready_file.unlink(missing_ok=True)
        if self._snapshot is not None and len(self._snapshot):
            self.get_logger().info(
                f'snapshot mode: {len(self._snapshot)} buffered messages not asked for, '
                'not written')


def main(args: list[str] | None = None) -> int:
    """Run the recorder until SIGINT or SIGTERM (:func:`sdc_guidance.nodes.process.run_node`:
    its :meth:`Recorder.finish` takes what DDS delivered and closes the bag).

    Parameters
    ----------
    args : list of str, optional
        Command line (``--ros-args ...``); ``sys.argv`` when ``None``.

    Returns
    -------
    int
        0 after a clean stop, 2 for invalid parameters.
    """
    return run_node(Recorder, args)


if __name__ == '__main__':
    sys.exit(main())
