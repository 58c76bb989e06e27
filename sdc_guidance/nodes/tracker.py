"""`tracker` node: keeps a Dubins vehicle at a standoff distance from a target (dissertation ch. 4).

Subscribes  odom (nav_msgs/Odometry; or pose and twist, ArduPilot's shape: ``state_input``),
            target/observation (geometry_msgs/PointStamped, or PoseStamped, or a detector's
            PoseArray: ``observation_type``); QoS: ``qos``
Publishes   cmd_vel (geometry_msgs/TwistStamped, or Twist; the velocity in the body or the
            world frame: ``command_frame``), /diagnostics,
            tracker/ready (std_msgs/Bool, latched: True once odom and target/observation are
            matched with a publisher), ~/markers (visualization_msgs/MarkerArray: last-seen
            target and standoff circle, at the diagnostics rate)

One command per accepted odometry message, stamped with the odometry's stamp (the simulator's
lockstep waits for exactly that stamp).  DDS orders messages per topic only, so over DDS a
step's observation can reach us after that step's odometry.  With ``pair_observations`` and
a detector's PoseArray reports at every step (``observation_type: pose_array``, an empty one
saying "not seen") each odometry message is held until the report of its stamp (or a later
one) has come -- or a newer odometry message, which answers it with what is known: a
pairing by stamp, never by wall time, so a lockstep run over DDS does not depend on delivery
order.  (Composed in one process with its source, the observation is in our reader before
the odometry is published, and no pairing is needed: :mod:`sdc_guidance.nodes.composition`.)
When the clock goes back (a simulator restarted, a looped bag) the run state is reset
(:mod:`sdc_guidance.nodes.time_jump`).  Diagnostics count the held odometry messages
(``observation_waits``), those a newer one released without their report
(``observations_missed``) and, while pairing is on, the reports stamped no later than an
odometry message already answered (``observations_late``).  The decisions
are :class:`sdc_guidance.policy.tracking_controller.TrackingController` (the law:
:class:`sdc_guidance.policy.tracking_law.TrackingLaw`); this file only wires them to ROS.

Observation loss (dissertation §4.2): tau is the time since the last accepted observation and (r,
phi)
are measured to that last-seen position.  An observation-loss table (axes r, phi, tau) reads
its command at tau; a continuous-observation table acts on the last observation as if it were
current, as the dissertation's baseline does.

Self-triggered updates (``update_rule: self_triggered``, the dissertation's §3.4): the command is
recomputed
only when the §3.4 rule (:class:`sdc_guidance.trigger.table_rule.TableTrigger`) says the loop
must close; in between the last command is held and republished, one per odometry message and
with its stamp, so a lockstep simulator still gets an answer to every state.  The command is
recomputed at the last odometry message that arrives no later than the scheduled time
(:class:`sdc_guidance.trigger.schedule.UpdateSchedule`), and at every message while outside the
table (approach, evade) or before the first sighting.  Diagnostics report the updates per
second beside the commands.

Lifecycle (:mod:`sdc_guidance.nodes.managed`): configure loads and checks the table, activate
starts commanding, deactivate withholds commands (counted, reported on /diagnostics);
``autostart`` (default true) does configure and activate at start-up.  Every parameter applies
live or is read-only (see PARAMETERS).  The parameters that identify the table (speed,
standoff distance, turn-rate bound, target noise, loss and recovery rates) apply by
re-solving the base table's problem in the background while the table in force commands
(:mod:`sdc_guidance.nodes.table_resolve`); a live ``policy_table`` swap moves them to the
values the new table was solved for.  At start-up one left at its default takes the base
table's value.  The target's intensity is measured from the sightings
(``target_noise_estimate`` on /diagnostics) and, with ``adapt_to_target``, re-solved for.
"""
from __future__ import annotations

import math
import sys
import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseArray, PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from visualization_msgs.msg import MarkerArray

from sdc_guidance import contract
from sdc_guidance.input_gate import DropLog, InputGate
from sdc_guidance.models.observation_loss import PROBLEM_NAME as OBSERVATION_LOSS_PROBLEM
from sdc_guidance.nodes.markers import standoff_markers
from sdc_guidance.nodes.messages import (contract_qos, diagnostics_qos, make_diagnostics,
                                         odometry_pose, stamp_to_seconds)
from sdc_guidance.nodes.managed import ManagedNode
from sdc_guidance.nodes.parameters import ParameterError, Spec
from sdc_guidance.nodes.qos import input_qos, qos_spec
from sdc_guidance.nodes.ready import ReadySignal, inputs_matched
from sdc_guidance.nodes.process import run_node
from sdc_guidance.nodes.table_resolve import (LiveTable, NoiseWatch, check_tracker_request,
                                              describe_tracking, table_for, tracker_base,
                                              tracker_problem)
from sdc_guidance.nodes.time_jump import watch_backward_jumps
from sdc_guidance.nodes.vehicle_io import (VehicleStateInput, state_topic, vehicle_specs,
                                           velocity_command)
from sdc_guidance.policy.store import TableStore
from sdc_guidance.policy.table import PolicyTableError
from sdc_guidance.policy.table_problem import TRACKING_IDENTIFIED
from sdc_guidance.policy.tracking_controller import TrackingController
from sdc_guidance.policy.tracking_law import Regime, TrackingLaw
from sdc_guidance.stamps import ns_to_seconds, seconds_to_ns, stamp_to_ns
from sdc_guidance.trigger.schedule import UPDATE_RULES

#: target/observation message types (the ``observation_type`` parameter of tracker and
#: simulator).
OBSERVATION_TYPES = ('point', 'pose', 'pose_array')
_OBSERVATION_MSGS = {'point': PointStamped, 'pose': PoseStamped, 'pose_array': PoseArray}

#: Said of the parameters that identify the table.
_RESOLVED = ('; a change re-solves the table in the background (the table in force commands '
             "until the new one is ready); at start-up the default takes the base table's "
             'value')

PARAMETERS = (
    Spec('policy_table', '', "the base policy table (.npz): a continuous-observation (r, phi) "
         "or an observation-loss (r, phi, tau) table; '' = the continuous table shipped with "
         "the package; 'builtin:observation_loss_0.01_0.1' or "
         "'builtin:observation_loss_0.05_0.5' = the dissertation's loss tables (solved and "
         'stored on first use); its problem is re-solved for speed, nominal_distance, ... '
         'when they differ from its own; a change moves them to its own'),
    Spec('interpolation', 'linear', 'how controls are read from the table',
         choices=('linear', 'nearest')),
    Spec('speed', 10.0, 'vehicle speed commanded as linear.x, m/s' + _RESOLVED,
         low=0.0, low_open=True, unit='m/s'),
    Spec('nominal_distance', 50.0, 'standoff distance d, m' + _RESOLVED, low=0.0,
         low_open=True, unit='m'),
    Spec('max_turn_rate', 1.0, "turn-rate bound u_max, rad/s (the table's r_min is speed / "
         'u_max)' + _RESOLVED, low=0.0, low_open=True, unit='rad/s'),
    Spec('target_noise', 5.0, "the target's diffusion intensity sigma the table is solved "
         'for, m/sqrt(s)' + _RESOLVED, low=0.0, unit='m/sqrt(s)'),
    Spec('loss_rate', 0.0, 'lambda_12, the rate of losing the target that the table '
         'anticipates, 1/s: 0 = a continuous-observation (r, phi) table, > 0 = an '
         'observation-loss (r, phi, tau) table' + _RESOLVED, low=0.0),
    Spec('recovery_rate', 0.1, 'lambda_21, the rate of finding it again, 1/s (loss_rate > 0 '
         'only)' + _RESOLVED, low=0.0, unit='1/s'),
    Spec('adapt_to_target', False, "re-solve for the target's measured intensity "
         '(target_noise_estimate on /diagnostics) when its 95 % interval leaves the band '
         'adapt_band around the target_noise of the table in force; sets target_noise'),
    Spec('adapt_band', 0.25, 'relative half-width b of the band [sigma / (1 + b), '
         'sigma (1 + b)] a table solved for sigma serves', low=0.0, low_open=True),
    Spec('noise_window', 30.0, 'the sightings of the last noise_window s make the target '
         'noise estimate, s', low=0.0, low_open=True, unit='s'),
    Spec('frame_id', 'map', 'frame of odom (or pose) and target/observation; other frames are '
         'dropped'),
    # the type and QoS of a publisher are fixed: its subscribers would be orphaned
    Spec('stamped_cmd_vel', True, 'publish TwistStamped (true) or plain Twist (false)',
         read_only=True),
    Spec('transient_local', False, 'publish cmd_vel transient-local, so a recorder matched late '
         'still gets every command; keep false if an actuator subscribes transient-local',
         read_only=True),
    Spec('max_observation_age', 1.0, 'observations older than this (s) on arrival are dropped',
         low=0.0, low_open=True),
    Spec('max_odom_age', 0.5, 'odometry older than this (s) on arrival is dropped',
         low=0.0, low_open=True),
    Spec('diagnostics_period', 1.0, 'period of /diagnostics, s', low=0.0, low_open=True, unit='s'),
    Spec('tau_clock', 'stamps', "how tau (time since the last sighting) is measured: 'stamps' = "
         "odometry stamp minus observation stamp (follows sim time and bag replay), 'node' = "
         "the node clock (wall time, or /clock with use_sim_time) at the odometry's arrival",
         # the last sighting's time is on this clock: switching would mix the two
         choices=('stamps', 'node'), read_only=True),
    Spec('lost_after', 0.5, 'diagnostics report the target lost once its last sighting is '
         'older than this, s (the law itself reads tau directly)', low=0.0, unit='s'),
    Spec('update_rule', 'every_sample', "when the command is recomputed: 'every_sample' (each "
         "odometry message) or 'self_triggered' (at the times of the dissertation's §3.4 rule, "
         'holding the command in between; continuous-observation tables only)',
         choices=UPDATE_RULES),
    Spec('trigger_tolerance', 100.0, 'self_triggered: added to k in the rule (3.21), the rate '
         'at which the held command may let the cost-to-go grow, m^2 (V per s); 0 = '
         "the dissertation's rule, which near the standoff circle asks for an update at every "
         'sample',
         low=0.0, unit='m^2'),
    Spec('max_update_interval', 1.0, 'self_triggered: longest time between updates, s',
         low=0.0, low_open=True, unit='s'),
    Spec('pair_observations', False, 'hold each odometry message until the target/observation '
         'report of its stamp (or a later one) has come, or a newer odometry message: lockstep '
         'runs over DDS with a source reporting at every step (needs observation_type '
         'pose_array); false = answer at once with the latest observation (real vehicles)'),
    Spec('observation_type', 'point', "message type of target/observation: 'point' "
         "(geometry_msgs/PointStamped, sent only when the target is seen), 'pose' "
         "(geometry_msgs/PoseStamped, likewise) or 'pose_array' (geometry_msgs/PoseArray, a "
         "detector's output: sent at every step, no pose = not seen at that stamp, several = "
         'the first is taken)', choices=OBSERVATION_TYPES, read_only=True),
    *vehicle_specs(),
    qos_spec(),
)

TABLE_PROBLEMS = ('tracking', OBSERVATION_LOSS_PROBLEM)

#: The parameters that identify the table (with ``policy_table``, the base): changed, they
#: re-solve it; a live ``policy_table`` swap moves them to the new table's values.
TABLE_IDENTIFIED = TRACKING_IDENTIFIED
TABLE_PARAMETERS = ('policy_table', *TABLE_IDENTIFIED)
#: Live parameters that rebuild the self-triggered rule.
TRIGGER_PARAMETERS = frozenset({'update_rule', 'trigger_tolerance', 'max_update_interval'})

REGIME_NAMES = {None: 'waiting for target', Regime.TABLE: 'table',
                Regime.APPROACH: 'approach (r > r_max)', Regime.EVADE: 'evade (r < r_min)'}


class TrackerNode(ManagedNode):
    """Thin ROS adapter around :class:`TrackingController`; a lifecycle node
    (:class:`~sdc_guidance.nodes.managed.ManagedNode`): configure loads and checks the table."""

    _peeked = None     # the Base loaded for the request being set

    def __init__(self, **kwargs):
        super().__init__('tracker', PARAMETERS, **kwargs)

    def configure(self) -> None:
        p = self.params
        check_pairing(p)
        self.store = TableStore()
        base = tracker_base(p['policy_table'], self.store)
        self.take_base_values(base)
        defaults = {spec.name: spec.default for spec in PARAMETERS}
        check_tracker_request(p, {k: v for k, v in p.items() if defaults.get(k, v) != v})
        table, path = table_for(base, {k: p[k] for k in TABLE_PARAMETERS}, tracker_problem,
                                self.store, self.get_logger().info)
        self.law, self.table_path = self._law(table, path, p, p['interpolation'])
        self.tables = LiveTable(self, TABLE_PARAMETERS, self._accept, self._install, path,
                                describe_tracking, tracker_problem, self.store)
        self.noise = NoiseWatch(self, self.tables)
        self.controller = TrackingController(
            self.law, self._load_trigger(p, self.law),
            waiting_turn_rate=self.waiting_turn_rate(),
            max_update_interval=p['max_update_interval'])

        qos = input_qos(self.params['qos'])
        cmd_type = TwistStamped if self.params['stamped_cmd_vel'] else Twist
        self.cmd_pub = self.create_lifecycle_publisher(
            cmd_type, contract.CMD_VEL, contract_qos(self.params['transient_local']))
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              diagnostics_qos())
        self.marker_pub = self.create_publisher(MarkerArray, '~/markers', 10)
        self.drop_log = DropLog(self.get_logger().warn)
        # observation first: when both are ready, the executor serves the older subscription first
        self.inputs = [
            self.create_subscription(_OBSERVATION_MSGS[self.params['observation_type']],
                                     contract.OBSERVATION, self.on_observation, qos)]
        self.vehicle = VehicleStateInput(self, self.on_odom, self.params['qos'], log=self.drop_log)
        self.inputs += self.vehicle.required
        self.diag_timer = self.create_timer(self.params['diagnostics_period'],
                                            self.publish_diagnostics)
        self.ready = ReadySignal(self, contract.TRACKER_READY, inputs_matched(self.inputs))

        frame = self.params['frame_id']
        self.odom_gate = InputGate(state_topic(self.params), self.params['max_odom_age'], frame,
                                   log=self.drop_log)
        self.observation_gate = InputGate('observation', self.params['max_observation_age'], frame,
                                          log=self.drop_log)
        self.commands_sent = 0
        self.pending = None           # held odometry: (message, stamp, pose, tau-clock time)
        self.announced = None         # stamp of the last admitted pose_array (seen or not), s
        self.answered = -math.inf     # stamp of the last odometry answered, s
        self.waits = {'observation_waits': 0, 'observations_missed': 0,
                      'observations_late': 0}
        self.latency = deque(maxlen=2000)
        self.time_resets = 0
        self.clock_jumps = watch_backward_jumps(self, self.follow_clock)
        loss = (f'anticipating observation loss up to tau = {self.law.tau_max:g} s'
                if self.law.anticipates_loss else 'holding the last observation when lost')
        self.get_logger().info(
            f'tracking with table {self.table_path} ({self.params["interpolation"]} '
            f'interpolation, r in [{self.law.r_min:g}, {self.law.r_max:g}] m, {loss})')

    def take_base_values(self, base) -> None:
        """Start-up: an identifying parameter left at its default takes the value the base
        table was solved for (as a live ``policy_table`` swap moves them)."""
        defaults = {spec.name: spec.default for spec in PARAMETERS}
        moved = {k: v for k, v in base.values.items()
                 if k in TABLE_IDENTIFIED and self.params[k] == defaults[k] != v}
        if moved:
            self.set_parameters([Parameter(k, value=v) for k, v in moved.items()])

    def _law(self, table, path: str, values: dict, interpolation: str
             ) -> tuple[TrackingLaw, str]:
        """The law of ``table`` (at ``path``), checked against the identifying ``values``."""
        try:
            if table.problem not in TABLE_PROBLEMS:
                raise PolicyTableError(f"policy table is for problem '{table.problem}', "
                                       f"not one of {', '.join(TABLE_PROBLEMS)}")
            table.check_parameters({k: values[k] for k in
                                    ('speed', 'nominal_distance', 'max_turn_rate')})
        except PolicyTableError as exc:
            raise ParameterError(f"parameter 'policy_table': {exc}") from exc
        return TrackingLaw(table, interpolation, values['max_turn_rate']), path

    @property
    def in_force(self) -> dict:
        """The identifying parameters the table in force was solved for (commands carry
        its speed; the markers show its standoff circle)."""
        return self.tables.in_force.values

    def waiting_turn_rate(self) -> float:
        """Before the first sighting: the standoff circle of the table in force, rad/s."""
        f = self.in_force
        return min(f['speed'] / f['nominal_distance'], f['max_turn_rate'])

    def _accept(self, table, path: str, values: dict):
        """A finished table, validated against what was asked for, with the rule for it."""
        law, path = self._law(table, path, values, self.params['interpolation'])
        return law, path, self._load_trigger(self.params, law)

    def _install(self, staged, values: dict) -> None:
        """The swap (:meth:`LiveTable.take`, on the executor thread); an interpolation set
        since the table was accepted applies to it too."""
        law, path, trigger = staged
        if law.interpolation != self.params['interpolation']:
            law = TrackingLaw(law.table, self.params['interpolation'], law.max_turn_rate)
            trigger = self._load_trigger(self.params, law)
        self._put_in_force(law, path, trigger)

    def _put_in_force(self, law, path: str, trigger) -> None:
        c = self.controller
        if law is not self.law or trigger is not c.trigger:
            self.law, self.table_path = law, path
            c.law, c.trigger = law, trigger
            c.schedule.next_update = -math.inf   # the new law or rule decides the next sample
        c.waiting_turn_rate = self.waiting_turn_rate()

    def _load_trigger(self, p: dict, law: TrackingLaw):
        """The §3.4 rule for ``law``'s table, or None for the fixed-rate loop."""
        if p['update_rule'] != 'self_triggered':
            return None
        from sdc_guidance.trigger.table_rule import TableTrigger, problem_for_table
        table = law.table
        if law.anticipates_loss:
            raise ParameterError("parameter 'update_rule': self_triggered needs a "
                                 'continuous-observation (r, phi) table')
        try:
            return TableTrigger(problem_for_table(table), table,
                                tolerance=p['trigger_tolerance'],
                                horizon=p['max_update_interval'])
        except PolicyTableError as exc:
            raise ParameterError(f"parameter 'update_rule': {exc}") from exc

    def release_resources(self) -> None:
        if getattr(self, 'tables', None) is not None:
            self.tables.close()          # a solve in progress ends with its child process
            self.tables = None
        self.law = self._staged = None
        if hasattr(self, 'controller'):
            self.controller.law = self.controller.trigger = None

    # ---- live parameters (see sdc_guidance.nodes.parameters.apply_live) ----------------------
    def base(self, setting: str):
        """The base table ``policy_table`` = ``setting`` names (the one loaded for the
        request being set, if it is that)."""
        if self._peeked is not None and self._peeked.setting == setting:
            return self._peeked
        return tracker_base(setting, self.store)

    def complete_parameters(self, request: dict) -> dict:
        """A request naming ``policy_table`` also sets the parameters the table was solved
        for, unless it sets them itself."""
        self._peeked = None
        if 'policy_table' not in request:
            return {}
        self._peeked = self.base(request['policy_table'])
        return dict(self._peeked.values)

    def validate_parameters(self, new: dict, changed: dict) -> None:
        """Plan what a request needs (refusing what no table can be solved for) and build
        the law and rule it asks for now, so that applying it cannot fail."""
        check_pairing(new)
        law, path, trigger = self.law, self.table_path, self.controller.trigger
        check_tracker_request(new, changed)
        plan = None
        if changed.keys() & set(TABLE_PARAMETERS):
            plan = self.tables.plan(new, changed, self.base(new['policy_table']))
        if plan is not None and plan.action == 'now':
            law, path = self._law(plan.table, plan.path, new, new['interpolation'])
        elif 'interpolation' in changed:
            law = TrackingLaw(law.table, new['interpolation'], law.max_turn_rate)
        if law is not self.law or changed.keys() & TRIGGER_PARAMETERS:
            trigger = self._load_trigger(new, law)
        self._staged = (law, path, trigger, plan)

    def on_parameters_changed(self, changed: dict) -> None:
        p, c = self.params, self.controller
        law, path, trigger, plan = self._staged
        self.tables.apply(plan)
        self._put_in_force(law, path, trigger)
        self.noise.follow(p)
        c.max_update_interval = p['max_update_interval']
        self.odom_gate.max_age, self.observation_gate.max_age = (p['max_odom_age'],
                                                                 p['max_observation_age'])
        self.odom_gate.frame_id = self.observation_gate.frame_id = p['frame_id']
        self.diag_timer.timer_period_ns = seconds_to_ns(p['diagnostics_period'])
        if not p['pair_observations'] and self.pending is not None:
            self.release()               # answered now: pairing is off

    def now_seconds(self) -> float:
        return ns_to_seconds(self.get_clock().now().nanoseconds)

    def clock_time(self, stamp) -> float:
        """Now on the tau clock: the message stamp, or the node clock at its arrival."""
        return stamp_to_seconds(stamp) if self.params['tau_clock'] == 'stamps' else \
            self.now_seconds()

    def follow_clock(self, now: float | None = None) -> float:
        """Now on the node clock, s; a new run if the clock went back behind the inputs
        (called by the clock's jump callback and before each input is admitted, so a jump
        the callback did not report is caught at the next input)."""
        now = self.now_seconds() if now is None else now
        if self.odom_gate.ahead_of(now) or self.observation_gate.ahead_of(now):
            self.reset_run(f'clock went back to {now:.3f} s')
        return now

    def reset_run(self, reason: str) -> None:
        """Time went back (a simulator reset, a looped bag): forget the run so far -- input
        gates, last sighting and tau, schedule, held command and held odometry."""
        self.time_resets += 1
        self.get_logger().warn(f'{reason}: new run, run state reset '
                               f'({self.time_resets} time resets)')
        self.odom_gate.reset()
        self.observation_gate.reset()
        self.controller.reset()
        self.tables.new_run()
        self.noise.new_run()
        self.pending = None
        self.announced = None
        self.answered = -math.inf

    def on_observation(self, msg) -> None:
        """A sighting (PointStamped, PoseStamped) or a detector's report (PoseArray: no pose =
        not seen at its stamp; the first of several)."""
        stamp = stamp_to_seconds(msg.header.stamp)
        now = self.follow_clock()
        if isinstance(msg, PoseArray):
            p = msg.poses[0].position if msg.poses else None
        else:
            p = msg.point if isinstance(msg, PointStamped) else msg.pose.position
        if self.observation_gate.check(stamp, (p.x, p.y, p.z) if p is not None else (), now,
                                       msg.header.frame_id) is not None:
            return
        if isinstance(msg, PoseArray):
            self.announced = stamp
        if p is not None:
            self.controller.observe(p.x, p.y, self.clock_time(msg.header.stamp))
            self.noise.observe(stamp, p.x, p.y)
        if self.params['pair_observations'] and stamp <= self.answered:
            self.waits['observations_late'] += 1   # its step was answered without it
        if self.pending is not None and stamp >= self.pending[1]:
            self.release()

    def on_odom(self, msg: Odometry) -> None:
        start = time.perf_counter()
        x, y, yaw, _ = odometry_pose(msg)
        stamp = stamp_to_seconds(msg.header.stamp)
        clock = self.follow_clock()            # first: it may start a new run
        if self.odom_gate.check(stamp, (x, y, yaw), clock, msg.header.frame_id) is not None:
            return
        if self.pending is not None:      # a newer state came first: answer the older one now
            self.waits['observations_missed'] += 1
            self.release()
        self.tables.take(stamp, stamp_to_ns(msg.header.stamp))   # a re-solved table's swap
        due = self.controller.sample(stamp)   # False: self-triggered, hold the command
        now = self.clock_time(msg.header.stamp)   # at arrival, also for a held message
        if due and self.params['pair_observations'] and \
                (self.announced is None or self.announced < stamp):
            # every stamp is reported, seen or not: its report is on its way
            self.pending = (msg, stamp, (x, y, yaw), now)
            self.waits['observation_waits'] += 1
            return
        self.answer(msg, stamp, (x, y, yaw), now, start, due)

    def release(self) -> None:
        """Answer the held odometry now (its latency counts from here; waits are counted
        apart).  Only odometry whose command is due is ever held."""
        self.answer(*self.pending, time.perf_counter(), True)

    def answer(self, msg: Odometry, stamp: float, pose: tuple, now: float, start: float,
               due: bool) -> None:
        """Publish the command for the accepted odometry ``msg`` stamped ``stamp`` (s), the
        vehicle at ``pose`` (x, y m, yaw rad) and ``now`` (s) on the tau clock: recomputed if
        ``due``, else the held one."""
        self.pending = None
        self.answered = stamp
        u = self.controller.command(stamp, *pose, now, due)
        if not math.isfinite(u):  # cannot happen for finite inputs; never actuate on it anyway
            self.get_logger().error('non-finite command suppressed')
            return
        self.publish_command(msg, u, start)

    def publish_command(self, msg: Odometry, u: float, start: float) -> None:
        """cmd_vel answering ``msg`` (its stamp, its child frame, its heading) with turn rate
        ``u``."""
        if self.withhold():
            return
        self.cmd_pub.publish(velocity_command(
            self.params, msg.header.stamp, msg.child_frame_id, odometry_pose(msg)[2],
            self.in_force['speed'], u))
        self.commands_sent += 1
        self.latency.append(time.perf_counter() - start)

    def publish_diagnostics(self) -> None:
        c, schedule = self.controller, self.controller.schedule
        regime = REGIME_NAMES[c.regime]
        level = DiagnosticStatus.OK if c.regime == Regime.TABLE else DiagnosticStatus.WARN
        r, phi, tau = c.last_state
        values = {'regime': regime, 'r': r, 'phi': phi, 'tau': tau,
                  'target': observation_state(tau, self.params['lost_after'],
                                              self.law.anticipates_loss),
                  'commands_sent': self.commands_sent, 'time_resets': self.time_resets,
                  'policy_table': self.table_path,
                  'interpolation': self.params['interpolation'],
                  'update_rule': self.params['update_rule'],
                  'command_updates': schedule.updates,
                  'updates_per_second': schedule.updates_per_second,
                  'last_update_interval': schedule.last_interval,
                  'next_update': schedule.next_update}
        values.update(self.tables.report())
        values.update(self.noise.report())
        values.update(self.odom_gate.report())
        values.update(self.observation_gate.report())
        values.update(self.vehicle.report())
        values.update(self.waits)
        if self.latency:
            lat = np.asarray(self.latency)
            values.update({'latency_p50_ms': 1e3 * float(np.percentile(lat, 50)),
                           'latency_p99_ms': 1e3 * float(np.percentile(lat, 99))})
        stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(self.with_lifecycle(make_diagnostics(
            stamp, f'{self.get_fully_qualified_name()}: tracking',
            self.get_fully_qualified_name(), level[0], regime, values)))
        if c.target is not None:
            lost = math.isfinite(tau) and tau > self.params['lost_after']
            self.marker_pub.publish(standoff_markers(stamp, self.params['frame_id'], *c.target,
                                                     self.in_force['nominal_distance'], lost))

    def shutdown_report(self) -> str:
        if not hasattr(self, 'controller'):
            return 'never configured'
        dropped = (sum(self.odom_gate.rejected.values())
                   + sum(self.observation_gate.rejected.values()))
        schedule = self.controller.schedule
        rate = schedule.updates_per_second   # NaN before two updates span any time
        return (f'published {self.commands_sent} commands, dropped {dropped} inputs, '
                f'{schedule.updates} command updates'
                + (f' ({rate:.3f} per second)' if math.isfinite(rate) else '') + ', '
                f'time_resets={self.time_resets}, '
                + ', '.join(f'{k}={v}' for k, v in self.waits.items()))


def check_pairing(params: dict) -> None:
    """Refuse ``pair_observations`` without per-step reports: a PointStamped or PoseStamped
    observation comes only while the target is seen, so a held odometry message would wait
    for a report that never comes whenever it is not."""
    if params['pair_observations'] and params['observation_type'] != 'pose_array':
        raise ParameterError("parameter 'pair_observations': needs observation_type "
                             f"pose_array (a report at every step), not "
                             f"{params['observation_type']!r}")


def observation_state(tau: float, current_within: float, anticipates_loss: bool) -> str:
    """Diagnostic text for the observation regime at time-since-sighting ``tau`` (s); a
    sighting younger than ``current_within`` s counts as current."""
    if not math.isfinite(tau):
        return 'not seen yet'
    if tau <= current_within:
        return 'seen'
    return ('lost: anticipating policy' if anticipates_loss
            else 'lost: holding last observation')


def main(args=None) -> int:
    return run_node(TrackerNode, args)


if __name__ == '__main__':
    sys.exit(main())
