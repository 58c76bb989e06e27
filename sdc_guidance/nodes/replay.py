"""`replay` node: play a recorded MCAP bag onto its topics, like ``ros2 bag play``.

Publishes   every played topic as recorded (serialized CDR, byte for byte), ``/clock`` from
            bag time (``publish_clock``), ``/diagnostics`` (its counters, when playback ends)
Services    ``~/pause``, ``~/resume``, ``~/toggle_paused``, ``~/play_next``, ``~/burst``,
            ``~/seek``, ``~/set_rate``, ``~/is_paused``, ``~/get_rate`` (std_srvs/Trigger; the
            argument of burst, seek and
            set_rate is the live parameter ``burst.num_messages``, ``seek.time``,
            ``set_rate.rate``, named after rosbag2_interfaces' request field)

What is played when is decided by :class:`sdc_guidance.bag.playback.BagPlayer`,
:class:`~sdc_guidance.bag.playback.PlaybackCursor` and
:class:`~sdc_guidance.bag.playback_clock.PlaybackClock` (ROS-free); this node creates the
publishers, keeps time and answers the services.  Options: ``rate``, ``start_offset``, ``duration``,
``playback_until_sec``/``_nsec``, ``topics``, ``regex``, ``exclude_regex``, ``remap`` (or ROS
``-r`` rules), ``loop``, ``delay``, ``qos_profile_overrides_path``, ``adapt`` (convert a type,
e.g. a ``PoseStamped`` target into the tracker's ``PointStamped``), ``start_paused``; the
semantics of ``ros2 bag play``, compared side by side in docs/replay.md.  Live parameters:
``rate`` (applied when set, from the playback time reached), ``clock_frequency``, ``delay``,
``lockstep_timeout`` (read at use from ``self.params``) and the three
service arguments (from the parameter itself, at the call); every other one is read-only.

``/clock`` carries the recorded log time of each message just before the message, and
``clock_frequency`` times a second in between, so nodes with ``use_sim_time`` see the
bag's time (our recorder logs on sim time, so that is the simulation clock).  A recorded
``/clock`` topic is then not replayed.

Lockstep (``lockstep:=true``): after each message on ``lockstep_input`` (default ``odom``) it
waits, bounded by ``lockstep_timeout`` wall seconds, for a ``lockstep_output`` (default
``cmd_vel``) message with the same header stamp, ignoring the recorded timing: a controller
then gets every input in order however slow it is (``sdc-guidance rerun`` uses this).  An
unanswered step is counted (``lockstep_timeouts``) and playback goes on.
``required_subscribers``/``start_triggers`` hold the start until the listeners are matched.

Topics whose type is not installed here, or that are not CDR, are skipped and reported; a
truncated bag (killed recorder) plays up to its last readable message.  The node exits 0
when the bag is done (never with ``loop``), 2 for an invalid parameter.
"""
from __future__ import annotations

import math
import sys
import time
from typing import Any, Optional

from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from sdc_guidance import contract
from sdc_guidance.bag.adapters import parse_adapt_entries
from sdc_guidance.bag.playback import BagPlayer, PlaybackCursor, ScheduledMessage, topics_summary
from sdc_guidance.bag.playback_clock import PlaybackClock
from sdc_guidance.bag.playback_options import PlaybackOptions, parse_remap_entries
from sdc_guidance.bag.qos import read_qos_override_file
from sdc_guidance.errors import PlaybackError
from sdc_guidance.nodes.clock_source import ClockSource
from sdc_guidance.nodes.message_types import message_class
from sdc_guidance.nodes.messages import contract_qos, ns_to_stamp
from sdc_guidance.nodes.parameters import ParameterError, Spec
from sdc_guidance.nodes.process import run_node
from sdc_guidance.nodes.qos import publisher_qos
from sdc_guidance.nodes.spin import STOP_POLL_S, running, spin_once_of, spin_until
from sdc_guidance.nodes.start_gate import parse_required_subscribers
from sdc_guidance.stamps import ns_to_seconds, seconds_to_ns, stamp_to_ns

STRING_ARRAY = Parameter.Type.STRING_ARRAY

RO = {'read_only': True}        # fixed at start-up: publishers and the schedule depend on it

PARAMETERS = (
    Spec('bag', '', 'bag directory (metadata.yaml + .mcap) or .mcap file to play (required)', **RO),
    Spec('rate', 1.0, 'bag seconds per wall second (live; also set by ~/set_rate)', low=0.0,
         low_open=True),
    Spec('start_offset', 0.0, "start this many s after the bag's first message", low=0.0, **RO),
    Spec('duration', 0.0, 'play this many s of bag time; 0 = to the end', low=0.0, **RO),
    Spec('playback_until_sec', -1.0, 'stop before the first message recorded after this bag '
         'time, s (as ros2 bag play --playback-until-sec); < 0 = no limit; with duration the '
         'later end applies', **RO, unit='s'),
    Spec('playback_until_nsec', -1, 'the same in ns (--playback-until-nsec); set at most one '
         'of the two', **RO),
    Spec('topics', STRING_ARRAY, 'recorded topics to play; empty (and no regex) = all', **RO),
    Spec('regex', '', 'also play recorded topics whose whole name matches this regular '
         "expression (ros2 bag play --regex); '' = none", **RO),
    Spec('exclude_regex', '', 'do not play topics whose whole name matches it (ros2 bag play '
         "--exclude-regex), even if listed in topics; '' = none", **RO),
    Spec('remap', STRING_ARRAY, "'recorded:=published' names (relative names resolve in the "
         "node namespace); ROS -r rules apply as well", **RO),
    Spec('adapt', STRING_ARRAY, "'recorded_topic=adapter' converts its type, adapters: "
         'pose_to_point (PoseStamped -> PointStamped), odometry_to_point (Odometry -> '
         'PointStamped)', **RO),
    Spec('qos_profile_overrides_path', '', 'YAML file of QoS profiles by recorded topic, the '
         "format of ros2 bag play --qos-profile-overrides-path; '' = none", **RO),
    Spec('loop', False, 'start over after the last message', **RO),
    Spec('delay', 0.0, 'wall s to wait before playing, and before each loop pass (ros2 bag play '
         '--delay); live: read when a pass starts', low=0.0),
    Spec('start_paused', False, 'wait for ~/resume (or ~/play_next, ~/burst) before the first '
         'message; the pause state is then changed by the services', **RO),
    Spec('publish_clock', True, 'publish /clock from bag time (then a recorded /clock is not '
         'replayed)', **RO),
    Spec('clock_frequency', 100.0, '/clock messages per wall second between bag messages '
         '(ros2 bag play --clock HZ); live', low=0.0, low_open=True),
    Spec('default_qos_depth', 100, 'keep-last depth for topics the bag stores no QoS for',
         low=1, **RO),
    Spec('burst.num_messages', 0, 'messages ~/burst plays (rosbag2 Burst.num_messages); 0 = to '
         'the end of the bag (pass); live', low=0),
    Spec('seek.time', 0.0, 'bag time ~/seek moves to, s (rosbag2 Seek.time); before the start '
         '= the start; live', unit='s'),
    # unbounded: ~/set_rate itself refuses a rate <= 0 with an answer, as rosbag2's does
    Spec('set_rate.rate', 1.0, 'rate ~/set_rate applies (rosbag2 SetRate.rate; the service '
         'refuses <= 0); live'),
    Spec('required_subscribers', STRING_ARRAY, "start once each 'topic=count' (published "
         'names) has that many matched subscriptions', **RO),
    Spec('start_triggers', [''], 'also wait for True on each of these std_msgs/Bool topics '
         "(latched), e.g. ['recorder/ready', 'tracker/ready']; [''] = do not wait", **RO),
    Spec('start_timeout', 30.0, 'wall time to wait for them, s', low=0.0, low_open=True, **RO,
         unit='s'),
    Spec('lockstep', False, 'after each lockstep_input message wait for the lockstep_output '
         'message with its stamp, ignoring recorded timing', **RO),
    Spec('lockstep_input', 'odom', 'published topic whose messages must be answered', **RO),
    Spec('lockstep_output', 'cmd_vel', 'topic answering them, matched by header stamp', **RO),
    Spec('lockstep_output_type', 'geometry_msgs/msg/TwistStamped',
         'message type of lockstep_output', **RO),
    Spec('lockstep_timeout', 2.0, 'wall time to wait for an answer, s; then go on (counted in '
         'lockstep_timeouts); live', low=0.0, low_open=True, unit='s'),
    Spec('transient_local', False, 'subscribe lockstep_output transient-local, so an answer '
         'sent before its writer matched us is not lost (the writer must offer it)', **RO),
)



def _stamp_ns(msg: Any) -> Optional[int]:
    header = getattr(msg, 'header', None)
    if header is None:
        return None
    return stamp_to_ns(header.stamp)


def _playback_until_ns(p: dict) -> Optional[int]:
    """``playback_until_sec``/``_nsec`` as one bag time, ns (``None``: not set)."""
    sec, nsec = p['playback_until_sec'], p['playback_until_nsec']
    if sec >= 0 and nsec >= 0:
        raise ParameterError("parameter 'playback_until_sec': set it or "
                             "'playback_until_nsec', not both")
    if sec >= 0:
        return seconds_to_ns(sec)
    return nsec if nsec >= 0 else None


class ReplayNode(ClockSource):
    """ROS adapter around :class:`BagPlayer` and :class:`PlaybackClock`."""

    source = 'replay'

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('replay', PARAMETERS, **kwargs)
        p = self.params
        if not p['bag']:
            raise ParameterError("parameter 'bag' is required: pass --ros-args -p bag:=<bag "
                                 'directory or .mcap file>')
        self.required_subscribers = parse_required_subscribers(p['required_subscribers'] or [])
        try:
            adapters = parse_adapt_entries(p['adapt'] or [])
            options = PlaybackOptions(
                rate=p['rate'], start_offset=p['start_offset'], duration=p['duration'],
                topics=tuple(p['topics'] or ()), loop=p['loop'],
                remap=parse_remap_entries(p['remap'] or []),
                default_qos_depth=p['default_qos_depth'], regex=p['regex'],
                exclude_regex=p['exclude_regex'], playback_until_ns=_playback_until_ns(p),
                qos_overrides=read_qos_override_file(p['qos_profile_overrides_path'])
                if p['qos_profile_overrides_path'] else {})
            self.player = BagPlayer(p['bag'], options)
        except FileNotFoundError as exc:
            raise ParameterError(f"parameter 'bag': {exc}") from exc
        except PlaybackError as exc:
            raise ParameterError(str(exc)) from exc
        for topic in adapters:
            if topic not in self.player.info:
                raise ParameterError(f"parameter 'adapt': the bag has no topic {topic!r}")
            recorded = self.player.info[topic].type_name
            if recorded != adapters[topic].input_type:
                raise ParameterError(
                    f"parameter 'adapt': {topic} is {recorded}, adapter "
                    f"{adapters[topic].name} reads {adapters[topic].input_type}")
        self.adapters = {t: a for t, a in adapters.items() if t in self.player.topics}

        self.publishers_by_source: dict[str, Any] = {}
        self.input_classes: dict[str, Any] = {}
        self.output_classes: dict[str, Any] = {}
        self._create_publishers()
        self._last_clock_ns: Optional[int] = None

        self.paused_at_start = p['start_paused']
        self.clock: Optional[PlaybackClock] = None
        self.cursor: Optional[PlaybackCursor] = None
        # std_srvs/Trigger: rosbag2_interfaces has no PyPI wheel; a service's argument is the
        # parameter '<service>.<field>' named after rosbag2's request field (docs/replay.md)
        for name, handler in (('~/pause', self._on_pause), ('~/resume', self._on_resume),
                              ('~/toggle_paused', self._on_toggle),
                              ('~/play_next', self._on_play_next), ('~/burst', self._on_burst),
                              ('~/seek', self._on_seek), ('~/set_rate', self._on_set_rate),
                              ('~/is_paused', self._on_is_paused),
                              ('~/get_rate', self._on_get_rate)):
            self.create_service(Trigger, name, handler)

        self.lockstep_input = self.resolve_topic_name(p['lockstep_input'])
        self.lockstep_sub = None
        self._answered: set[int] = set()
        self._answers_any = 0
        if p['lockstep']:
            if self.lockstep_input not in {self._publisher_name(s) for s in
                                           self.publishers_by_source}:
                raise ParameterError(f"parameter 'lockstep_input': {self.lockstep_input} is "
                                     'not among the played topics')
            try:
                reply_type = message_class(p['lockstep_output_type'])
            except (ImportError, ValueError) as exc:
                raise ParameterError(f"parameter 'lockstep_output_type': {exc}") from exc
            self.lockstep_sub = self.create_subscription(
                reply_type, p['lockstep_output'], self._on_answer,
                contract_qos(p['transient_local']))
        self.counts = {'published': 0, 'lockstep_timeouts': 0,
                       'loops': 0, 'burst': 0, 'seeks': 0}
        self.make_start_gate(
            self.required_subscribers, self._own_publishers(),
            {p['lockstep_output']: self.lockstep_sub} if self.lockstep_sub is not None else {})
        self.get_logger().info(
            f"replaying {p['bag']} at rate {p['rate']:g}"
            f"{' (lockstep)' if p['lockstep'] else ''}:\n"
            + topics_summary([self.player.topics[s] for s in self.publishers_by_source]))
        for topic, reason in self.player.skipped.items():
            self.get_logger().warning(f'skipping {topic}: {reason}')
        if self.player.truncated:
            self.get_logger().warning(f"{p['bag']} was not closed cleanly (killed recorder?): "
                                      'playing up to its last readable message')
        for damage in self.player.damaged:
            self.get_logger().warning(f'{damage}; playing what is intact')
        for source, topic in self.player.topics.items():
            if topic.qos.overridden:
                self.get_logger().info(f'overriding QoS profile for topic {source}')
        if self.player.unused_qos_overrides:
            self.get_logger().warning(
                f"{p['qos_profile_overrides_path']}: no played topic "
                f"{', '.join(self.player.unused_qos_overrides)}: those overrides are unused")

    # ---- set-up -------------------------------------------------------------------------------
    def _publisher_name(self, source: str) -> str:
        return self.publishers_by_source[source].topic_name

    def _create_publishers(self) -> None:
        for source, topic in list(self.player.topics.items()):
            if self.params['publish_clock'] and topic.output == contract.CLOCK:
                self.player.skip(source, '/clock is published from bag time (publish_clock)')
                continue
            if topic.message_encoding != 'cdr':
                self.player.skip(source, f'message encoding {topic.message_encoding!r} is not '
                                         'ROS 2 CDR')
                continue
            adapter = self.adapters.get(source)
            try:
                input_class = message_class(topic.type_name)
                output_class = message_class(adapter.output_type) if adapter else input_class
            except (ImportError, ValueError) as exc:
                self.player.skip(source, f'message type {topic.type_name or "(no schema)"} is '
                                         f'not installed here ({exc})')
                continue
            try:
                publisher = self.create_publisher(output_class, topic.output,
                                                  publisher_qos(topic.qos))
            except Exception as exc:  # noqa: BLE001 - rcl raises several types for bad names
                raise ParameterError(f"parameter 'remap': cannot publish {source} as "
                                     f'{topic.output!r}: {exc}') from exc
            taken = [s for s, pub in self.publishers_by_source.items()
                     if pub.topic_name == publisher.topic_name]
            if taken:
                raise ParameterError(f"parameter 'remap': {source} and {taken[0]} would both be "
                                     f'published as {publisher.topic_name}')
            self.player.set_output(source, publisher.topic_name)
            self.publishers_by_source[source] = publisher
            self.input_classes[source] = input_class
            self.output_classes[source] = output_class
            if topic.qos.note:
                self.get_logger().warning(f'{source}: {topic.qos.note}')
        if not self.publishers_by_source:
            raise ParameterError(f"parameter 'topics': nothing to play in {self.params['bag']} "
                                 f'(skipped: {self.player.skipped or "none"})')

    def on_parameters_changed(self, changed: dict) -> None:
        """A new ``rate`` applies from the current playback time on."""
        if 'rate' in changed:
            self._apply_rate()

    # ---- services and inputs ------------------------------------------------------------------
    def _set_paused(self, paused: bool, response: Trigger.Response) -> Trigger.Response:
        now = time.monotonic()
        if self.clock is None:
            changed = self.paused_at_start != paused
            self.paused_at_start = paused
        else:
            changed = self.clock.pause(now) if paused else self.clock.resume(now)
        response.success = True
        response.message = ('paused' if paused else 'playing') + ('' if changed else ' already')
        self.get_logger().info(response.message)
        return response

    def _on_pause(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        return self._set_paused(True, response)

    def _on_resume(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        return self._set_paused(False, response)

    def _on_toggle(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        paused = self.clock.paused if self.clock is not None else self.paused_at_start
        return self._set_paused(not paused, response)

    @property
    def paused(self) -> bool:
        return self.clock.paused if self.clock is not None else self.paused_at_start

    def _argument(self, name: str) -> Any:
        """A service's argument: its parameter's value at the call (``ros2 param set``
        just before the call counts; the descriptor's range has checked it)."""
        value = self.get_parameter(name).value
        return float(value) if isinstance(self.params[name], float) else value

    def _step_refused(self, what: str) -> Optional[str]:
        """Why ``~/play_next`` or ``~/burst`` cannot run now (``None``: it can)."""
        if self.lockstep_sub is not None:
            return f'{what} is not available with lockstep (playback waits for answers)'
        if self.clock is None:
            return f'{what}: playback has not started yet (waiting for subscribers)'
        if not self.clock.paused:
            return f'{what} only while paused (as ros2 bag play)'
        return None

    def _play_step(self, messages: list[ScheduledMessage]) -> None:
        """Publish messages taken out of turn; the clock jumps to the last one, as rosbag2's."""
        for message in messages:
            self._publish(message)
        if messages:
            self.clock.hold(messages[-1].play_time_ns, time.monotonic())

    def _on_play_next(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        refused = self._step_refused('play_next')
        taken = self.cursor.take(1) if refused is None else []
        self._play_step(taken)
        response.success = bool(taken)
        response.message = refused or ('played the message at '
                                       f'{ns_to_seconds(taken[0].bag_time_ns):.9f} s' if taken else
                                       'nothing left to play')
        if not taken:
            self.get_logger().warning(response.message)
        return response

    def _on_burst(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        refused = self._step_refused('burst')
        if refused is not None:
            response.success, response.message = False, refused
            self.get_logger().warning(refused)
            return response
        taken = self.cursor.take(self._argument('burst.num_messages'))
        self._play_step(taken)
        self.counts['burst'] += len(taken)
        response.success = bool(taken)
        response.message = f'burst {len(taken)} messages'
        self.get_logger().info(response.message)
        return response

    def _on_seek(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        if self.cursor is None:
            response.success = False
            response.message = 'seek: playback has not started yet (waiting for subscribers)'
            self.get_logger().warning(response.message)
            return response
        seconds = self._argument('seek.time')
        if not math.isfinite(seconds):
            response.success, response.message = False, f'seek.time {seconds!r} is not finite'
            self.get_logger().warning(response.message)
            return response
        target_ns = seconds_to_ns(seconds)
        play_ns = self.cursor.seek(target_ns)
        self.clock.hold(play_ns, time.monotonic())
        self.counts['seeks'] += 1
        # /clock follows the jump, backwards too: use_sim_time nodes reset on a backward jump
        self._last_clock_ns = None
        self._publish_clock(max(target_ns, self.cursor.start_ns), again=True)
        nxt = self.cursor.peek()
        response.success = nxt is not None
        response.message = (f'next message at {ns_to_seconds(nxt.bag_time_ns):.9f} s' if nxt else
                            f'nothing recorded at or after {ns_to_seconds(target_ns):.9f} s')
        self.get_logger().info(f'seek to {ns_to_seconds(target_ns):.9f} s: {response.message}')
        return response

    def _on_set_rate(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        rate = self._argument('set_rate.rate')
        if not (math.isfinite(rate) and rate > 0):
            response.success, response.message = False, f'rate {rate!r} refused: must be > 0'
            self.get_logger().warning(response.message)
            return response
        # applied by the live-parameter callback (on_parameters_changed), as ros2 param set is
        result = self.set_parameters([Parameter('rate', value=float(rate))])[0]
        response.success = result.successful
        if result.successful:
            response.message = f'rate {rate:g}'
            self.get_logger().info(f'set rate to {rate:g}')
        else:
            response.message = f'rate {rate!r} refused: {result.reason}'
            self.get_logger().warning(response.message)
        return response

    def _on_is_paused(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        response.success = self.paused     # rosbag2 IsPaused.paused
        response.message = 'paused' if self.paused else 'playing'
        return response

    def _on_get_rate(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        rate = self.clock.rate if self.clock is not None else self.params['rate']
        response.success, response.message = True, f'{rate:g}'   # rosbag2 GetRate.rate
        return response

    def _apply_rate(self) -> None:
        """Follow the live ``rate`` parameter (``ros2 param set`` or ``~/set_rate``), from the
        playback time reached."""
        if self.clock is not None and self.params['rate'] != self.clock.rate:
            self.clock.set_rate(self.params['rate'], time.monotonic())

    def _on_answer(self, msg: Any) -> None:
        stamp = _stamp_ns(msg)
        if stamp is None:
            self._answers_any += 1
        else:
            self._answered.add(stamp)

    # ---- playback -----------------------------------------------------------------------------
    def _own_publishers(self) -> dict:
        """Our publishers on the ``required_subscribers`` topics, by the names given there."""
        ours = [*self.publishers_by_source.values(), self.clock_pub]
        return {topic: pub for topic in self.required_subscribers for pub in ours
                if pub is not None and pub.topic_name == self.resolve_topic_name(topic)}

    def _publish_clock(self, bag_ns: int, again: bool = False) -> None:
        """Publish bag time ``bag_ns`` on /clock unless it was reached already
        (``again``: also when it equals the last one)."""
        if self.clock_pub is None:
            return
        last = self._last_clock_ns
        if last is not None and (bag_ns < last or bag_ns == last and not again):
            return
        self.clock_pub.publish(Clock(clock=ns_to_stamp(bag_ns)))
        self._last_clock_ns = bag_ns

    def _publish(self, message: ScheduledMessage) -> tuple[bool, Optional[int]]:
        """Publish one message; return whether to wait for an answer (lockstep) and the
        stamp it must carry (``None``: the input has no header, any answer counts)."""
        source = message.source
        publisher = self.publishers_by_source[source]
        adapter = self.adapters.get(source)
        lockstep = self.lockstep_sub is not None and publisher.topic_name == self.lockstep_input
        decoded = None
        if adapter is not None or lockstep:
            try:
                decoded = deserialize_message(message.data, self.input_classes[source])
            except Exception as exc:  # noqa: BLE001 - a corrupt message is dropped, not fatal
                self.counts['dropped_undecodable'] = self.counts.get('dropped_undecodable', 0) + 1
                self.get_logger().warning(f'dropped an undecodable message on {source}: {exc}',
                                          throttle_duration_sec=5.0)
                return False, None
        self._publish_clock(message.bag_time_ns)
        if adapter is not None:
            publisher.publish(adapter.convert(decoded, self.output_classes[source]))
        else:
            publisher.publish(message.data)
        self.counts['published'] += 1
        return lockstep, _stamp_ns(decoded) if lockstep else None

    def _answered_yet(self, stamp: Optional[int], answers_before: int) -> bool:
        if stamp is None:
            return self._answers_any > answers_before
        if stamp in self._answered:
            self._answered.discard(stamp)
            return True
        return False

    def _lockstep(self, stamp: Optional[int], answers_before: int, spin_once) -> None:
        """Wait (bounded by ``lockstep_timeout``) for the answer to the step's input."""
        if spin_until(spin_once, lambda: self._answered_yet(stamp, answers_before),
                      self.params['lockstep_timeout'], context=self.context):
            return
        if not running(self):
            return
        self.counts['lockstep_timeouts'] += 1
        what = 'a message' if stamp is None else f'stamp {ns_to_seconds(stamp):.9f} s'
        self.get_logger().warning(
            f'no {self.params["lockstep_output"]} answer to {what} within '
            f'{self.params["lockstep_timeout"]:g} s; going on', throttle_duration_sec=5.0)

    def play(self, spin_once=None) -> None:
        """Play the bag to its end (forever with ``loop``), serving services meanwhile.

        Parameters
        ----------
        spin_once : callable, optional
            ``spin_once(timeout_s)`` processing this node's callbacks; by default its
            executor's (:func:`~sdc_guidance.nodes.spin.spin_until` of the node).  Tests pass
            an executor's that also spins theirs.
        """
        if spin_once is None:
            spin_once = spin_once_of(self)
        # meanwhile /clock carries the window's start, so that use_sim_time nodes already have
        # bag time when the first message comes
        start_ns = self.player.window[0]
        self.start_gate.wait(spin_once, lambda: self._publish_clock(start_ns, again=True))
        lockstep = self.lockstep_sub is not None
        cursor = self.cursor = self.player.cursor()
        self.clock = PlaybackClock(self.params['rate'], time.monotonic(), self.paused_at_start)
        self.clock.postpone(self.params['delay'])
        next_clock = time.monotonic()
        loop = 0
        answers_before = 0
        self.get_logger().info('playback started' + (' (paused)' if self.clock.paused else '')
                               + (f", {self.params['delay']:g} s delay"
                                  if self.params['delay'] else ''))
        try:
            # services (play_next, burst, seek) run inside spin_once and move the cursor: the
            # next message is looked up again after every spin
            while running(self):
                message = cursor.peek()
                if message is None and not self.clock.paused:
                    break           # the end; while paused a seek may still go back (rosbag2)
                if message is not None and message.loop != loop:
                    loop = message.loop
                    self.counts['loops'] = loop
                    self._last_clock_ns = None  # the bag clock starts over
                    self.clock.postpone(self.params['delay'])
                now = time.monotonic()
                wait = math.inf if message is None else \
                    0.0 if lockstep and not self.clock.paused else \
                    self.clock.wait_s(message.play_time_ns, now)
                if wait > 0:
                    if now >= next_clock and message is not None:
                        # bag time now: the next message's time less what is still to wait
                        self._publish_clock(message.bag_time_ns - max(0, int(
                            message.play_time_ns - self.clock.play_time_ns(now))))
                        next_clock = now + 1.0 / self.params['clock_frequency']
                    spin_once(max(0.0, min(wait, next_clock - now, STOP_POLL_S)))
                    continue
                cursor.next()
                wait_answer, stamp = self._publish(message)
                if wait_answer:
                    self._lockstep(stamp, answers_before, spin_once)
                    answers_before = self._answers_any
                    self.clock.hold(message.play_time_ns, time.monotonic())
                else:
                    spin_once(0.0)
            complete = running(self)   # else stopped by a signal
        except PlaybackError as exc:
            self.get_logger().error(str(exc))
            complete = False
        self.publish_diagnostics(run_complete=complete)
        for problem in self.player.problems:
            self.get_logger().warning(problem)
        self.get_logger().info(self.shutdown_report())

    def publish_diagnostics(self, run_complete: bool = False) -> None:
        """The counters on /diagnostics once playback ends (published, lockstep timeouts,
        ...): a recording of the replay holds them (sdc_guidance.app.rerun reads them there);
        ``run_complete``: the playback reached its end."""
        self.publish_counters(self.get_clock().now().to_msg(), 'replay',
                              dict(self.counts, run_complete=run_complete), ok_message='played')

    def shutdown_report(self) -> str:
        extra = ', '.join(f'{k}={v}' for k, v in self.counts.items() if k != 'published')
        return f'{self.player.report()}; {extra}'


def main(args=None) -> int:
    return run_node(ReplayNode, args, drive=ReplayNode.play)


if __name__ == '__main__':
    sys.exit(main())
