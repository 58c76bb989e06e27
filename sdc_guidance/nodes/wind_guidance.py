"""`wind_guidance` node: minimum-expected-time guidance of a Dubins vehicle to a goal in wind.

Subscribes  odom (nav_msgs/Odometry; or pose and twist, ArduPilot's shape: ``state_input``),
            goal (geometry_msgs/PointStamped), and for the W2 laws wind
            (geometry_msgs/Vector3Stamped: wind velocity in the odom frame, m/s)
Publishes   cmd_vel (geometry_msgs/TwistStamped, or Twist; the velocity in the body or the
            world frame: ``command_frame``), /diagnostics, ~/markers
            (visualization_msgs/MarkerArray: goal and target disc), wind_guidance/ready
            (std_msgs/Bool, latched: True once odom and goal are matched with a publisher)

``law`` selects the feedback (dissertation ch. 5): ``table`` (a W1 or W2 stochastic policy table,
:class:`~sdc_guidance.policy.wind_law.TableWindLaw`) or the analytic ``gpp``, ``opp`` (W1
state) and ``gpn``, ``opn`` (W2 state) laws.  Commands: ``command_rate`` 0 (default) answers
every accepted odometry with a command stamped with its stamp, which a lockstep simulator
waits for; ``command_rate`` > 0 publishes at that fixed rate on the node clock from the latest
odometry.  Diagnostics report the distance to the goal, arrival inside delta and the
time-to-go estimate (the table's expected time; T_DV for OPP).

Lifecycle (:mod:`sdc_guidance.nodes.managed`, ``autostart`` true by default): configure loads
the table, deactivate withholds commands.  Every parameter applies live or is read-only; a
live table swap also moves ``wind_model`` and the parameters the table was solved for.  The
parameters that identify the table (speed, min_turn_radius, target_radius and the wind's
statistics) apply by re-solving the base table's problem in the background while the table
in force commands (:mod:`sdc_guidance.nodes.table_resolve`; swap at the first odometry
stamped at or after the node-clock time the table was ready, or the next fixed-rate
command); at start-up one left at its default takes the base table's value.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.event_handler import SubscriptionEventCallbacks
from visualization_msgs.msg import MarkerArray

from sdc_guidance import contract
from sdc_guidance.input_gate import DropLog, InputGate
from sdc_guidance.models.wind import relative_state
from sdc_guidance.nodes.markers import SEEN, circle_marker, point_marker
from sdc_guidance.nodes.messages import (contract_qos, diagnostics_qos, make_diagnostics,
                                         odometry_pose, stamp_to_seconds)
from sdc_guidance.nodes.managed import ManagedNode
from sdc_guidance.nodes.parameters import ParameterError, Spec
from sdc_guidance.nodes.qos import input_qos, qos_spec
from sdc_guidance.nodes.ready import ReadySignal, inputs_matched
from sdc_guidance.nodes.process import run_node
from sdc_guidance.nodes.table_resolve import (WIND_PARAMETERS, LiveTable, WindWatch,
                                              describe_wind, table_for, wind_base,
                                              wind_problem, wind_relevant)
from sdc_guidance.nodes.time_jump import watch_backward_jumps
from sdc_guidance.nodes.vehicle_io import (VehicleStateInput, state_topic, vehicle_specs,
                                           velocity_command)
from sdc_guidance.policy.store import TableStore
from sdc_guidance.policy.table import PolicyTable, PolicyTableError
from sdc_guidance.policy.wind_law import AnalyticWindLaw, TableWindLaw
from sdc_guidance.stamps import ns_to_seconds, seconds_to_ns, stamp_to_ns

#: Said of the parameters that identify the table.
_RESOLVED = ('; with the table law a change re-solves the table in the background (the table '
             "in force commands until the new one is ready); at start-up the default takes "
             "the base table's value")

PARAMETERS = (
    Spec('law', 'table', 'feedback law: the stochastic policy table or an analytic law',
         choices=('table', 'gpp', 'opp', 'gpn', 'opn')),
    Spec('wind_model', 'w1', "wind model of the table law: 'w1' (Brownian) or 'w2' (known "
         'speed, diffusing direction; needs the wind topic)', choices=('w1', 'w2')),
    Spec('policy_table', '', "policy-table file (.npz); '' = the table shipped for wind_model"),
    Spec('interpolation', 'nearest', 'how controls are read from the table',
         choices=('nearest', 'linear')),
    Spec('speed', 1.0, 'air speed commanded as linear.x, m/s' + _RESOLVED,
         low=0.0, low_open=True, unit='m/s'),
    Spec('min_turn_radius', 1.0, 'rho_min, m' + _RESOLVED, low=0.0, low_open=True, unit='m'),
    Spec('target_radius', 0.1, 'delta, m: arrival radius' + _RESOLVED, low=0.0,
         low_open=True),
    Spec('wind_intensity', 0.1, 'W1 sigma_W the table is solved for, m/sqrt(s)' + _RESOLVED,
         low=0.0, unit='m/sqrt(s)'),
    Spec('wind_speed', 0.5, 'W2 v_w the table is solved for, m/s' + _RESOLVED, low=0.0, unit='m/s'),
    Spec('direction_intensity', 0.1, 'W2 sigma_theta the table is solved for, rad/sqrt(s)'
         + _RESOLVED, low=0.0, unit='rad/sqrt(s)'),
    Spec('adapt_to_wind', False, 'with a W2 table: re-solve for the wind measured on the wind '
         'input (wind_speed_estimate, direction_intensity_estimate on /diagnostics) when an '
         "estimate's 95 % interval leaves the band adapt_band around the table's value; sets "
         'wind_speed / direction_intensity'),
    Spec('adapt_band', 0.25, 'relative half-width b of the band [x / (1 + b), x (1 + b)] a '
         'table solved for x serves', low=0.0, low_open=True),
    Spec('wind_window', 30.0, 'the wind samples of the last wind_window s make the estimates, '
         's', low=0.0, low_open=True, unit='s'),
    Spec('command_rate', 0.0, 'Hz on the node clock; 0 = one command per accepted odometry',
         low=0.0),
    Spec('frame_id', 'map', 'frame of odom (or pose), goal and wind; other frames are dropped'),
    # the type and QoS of a publisher are fixed: its subscribers would be orphaned
    Spec('stamped_cmd_vel', True, 'publish TwistStamped (true) or plain Twist (false)',
         read_only=True),
    Spec('transient_local', False, 'publish cmd_vel transient-local (loss-free recording)',
         read_only=True),
    Spec('max_odom_age', 0.5, 'odometry older than this (s) on arrival is dropped', low=0.0,
         low_open=True),
    Spec('max_wind_age', 5.0, 'a wind estimate older than this (s) is not used', low=0.0,
         low_open=True),
    Spec('diagnostics_period', 1.0, 'period of /diagnostics and ~/markers, s', low=0.0,
         low_open=True, unit='s'),
    *vehicle_specs(),
    qos_spec(),
)

TABLE_MODEL = {'w1': 'wind_w1', 'w2': 'wind_w2'}

#: Live parameters that rebuild the law: a table and the parameters it was solved for change
#: together (one request), or the table check refuses the request.
LAW_PARAMETERS = frozenset({'law', 'wind_model', 'policy_table', 'interpolation', 'speed',
                            'min_turn_radius', 'target_radius', 'wind_intensity', 'wind_speed',
                            'direction_intensity'})


#: The parameters a wind table of each model is solved for: a live table swap moves them.
TABLE_IDENTIFIED = {'wind_w1': ('speed', 'min_turn_radius', 'target_radius', 'wind_intensity'),
                    'wind_w2': ('speed', 'min_turn_radius', 'target_radius', 'wind_speed',
                                'direction_intensity')}


def table_path(p: dict) -> str:
    """The table file the parameters ``p`` name ('' = the one shipped for ``wind_model``)."""
    return p['policy_table'] or default_wind_table_path(TABLE_MODEL[p['wind_model']])


def build_law(p: dict, table: PolicyTable | None = None):
    """The law described by validated parameters; a table (``table``, already loaded from
    :func:`table_path`, or loaded here) is checked against them.

    Raises
    ------
    ParameterError
        Naming ``policy_table`` for a missing, malformed or mismatching table.
    """
    if p['law'] != 'table':
        return AnalyticWindLaw(p['law'], p['speed'], p['min_turn_radius'], p['wind_speed'])
    model = TABLE_MODEL[p['wind_model']]
    expected = {'speed': p['speed'], 'min_turn_radius': p['min_turn_radius'],
                'target_radius': p['target_radius']}
    if model == 'wind_w1':
        expected['wind_intensity'] = p['wind_intensity']
    else:
        expected.update(wind_speed=p['wind_speed'],
                        direction_intensity=p['direction_intensity'])
    try:
        if table is None:
            table = PolicyTable.load(table_path(p))
        if table.problem != model:
            raise PolicyTableError(f"table is for problem '{table.problem}', wind_model "
                                   f"{p['wind_model']!r} needs '{model}'")
        return TableWindLaw(table, p['interpolation'], expected)
    except PolicyTableError as exc:
        raise ParameterError(f"parameter 'policy_table': {exc}") from exc


def default_wind_table_path(model: str) -> str:
    from importlib import resources
    return str(resources.files('sdc_guidance') / 'data' / f'{model}_default.npz')


class WindGuidanceNode(ManagedNode):
    """Thin ROS adapter around a wind law (:mod:`sdc_guidance.policy.wind_law`); a lifecycle
    node (:class:`~sdc_guidance.nodes.managed.ManagedNode`): configure loads the table."""

    def __init__(self, **kwargs):
        super().__init__('wind_guidance', PARAMETERS, **kwargs)

    def configure(self) -> None:
        p = self.params
        self.store = TableStore()
        self.table_law, path = None, ''
        if p['law'] == 'table':
            base = wind_base(table_path(p))
            self.take_base_values(base)
            table, path = table_for(base, {k: p[k] for k in wind_relevant(p)}, wind_problem,
                                    self.store, self.get_logger().info)
            self.law = self.table_law = build_law(p, table)
        else:
            self.law = build_law(p)
        self.tables = LiveTable(self, WIND_PARAMETERS, self._accept, self._install, path,
                                describe_wind, wind_problem, self.store, wind_relevant)
        if self.table_law is None:
            self.tables.in_force.values = {}    # no table in force: the first one is asked for
        self.wind_watch = WindWatch(self, self.tables)
        self.needs_wind = getattr(self.law, 'ndim', 2) == 3

        cmd_type = TwistStamped if p['stamped_cmd_vel'] else Twist
        self.cmd_pub = self.create_lifecycle_publisher(cmd_type, contract.CMD_VEL,
                                                       contract_qos(p['transient_local']))
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              diagnostics_qos())
        self.marker_pub = self.create_publisher(MarkerArray, '~/markers', 10)
        # the goal is latched (transient-local), unless best effort, which gets no history.
        # A transient-local reader matches only transient-local writers: a goal from RViz,
        # a planner or a sensor-data bridge (volatile, often best effort) would never
        # arrive; with 'auto' a second, volatile best-effort reader matches any writer, so
        # the first one's incompatible-QoS warning would only mislead
        auto = p['qos'] == 'auto'
        self.drop_log = DropLog(self.get_logger().warn)
        goal_readers = [self.create_subscription(
            PointStamped, contract.GOAL, self.on_goal,
            input_qos(p['qos'], transient_local=p['qos'] != 'best_effort'),
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=lambda status: None)
            if auto else None)]
        if auto:
            goal_readers.append(self.create_subscription(
                PointStamped, contract.GOAL, self.on_goal, input_qos('best_effort')))
        self.last_goal_message = None
        self.inputs = list(goal_readers)
        self.wind_sub = None
        if self.needs_wind:
            self.inputs.append(self.subscribe_wind())
        # odometry last: when inputs are ready together the older subscriptions go first
        self.vehicle = VehicleStateInput(self, self.on_odom, p['qos'], log=self.drop_log)
        self.inputs += self.vehicle.required
        streams = inputs_matched(self.inputs[len(goal_readers):])
        self.ready = ReadySignal(self, contract.WIND_GUIDANCE_READY,
                                 lambda: streams() and any(sub.get_publisher_count() > 0
                                                           for sub in goal_readers))
        self.diag_timer = self.create_timer(p['diagnostics_period'], self.publish_diagnostics)
        self.command_timer = None
        self.start_command_timer()

        frame = p['frame_id']
        self.odom_gate = InputGate(state_topic(p), p['max_odom_age'], frame, log=self.drop_log)
        self.goal_gate = InputGate('goal', math.inf, frame, log=self.drop_log)
        self.wind_gate = InputGate('wind', p['max_wind_age'], frame, log=self.drop_log)
        self.goal = None
        self.wind_direction, self.wind_stamp = None, -math.inf
        self.pose = None              # latest accepted (stamp, x, y, yaw, child_frame_id)
        self.state = None             # latest relative state fed to the law
        self.regime = 'waiting for goal'
        self.commands_sent = 0
        self.arrived_at = None
        self.last_solve_ms = math.nan
        self.time_resets = 0
        self.clock_jumps = watch_backward_jumps(self, self.follow_clock)
        self.get_logger().info(f"wind guidance with law {p['law']}"
                               + (f" ({p['wind_model']} table)" if p['law'] == 'table' else ''))

    def subscribe_wind(self):
        self.wind_sub = self.create_subscription(Vector3Stamped, contract.WIND, self.on_wind,
                                                 input_qos(self.params['qos']))
        return self.wind_sub

    def start_command_timer(self) -> None:
        """The fixed-rate command timer of ``command_rate`` (none for 0)."""
        if self.command_timer is not None:
            self.destroy_timer(self.command_timer)
            self.command_timer = None
        if self.params['command_rate'] > 0:
            self.command_timer = self.create_timer(1.0 / self.params['command_rate'],
                                                   self.on_command_timer)

    def take_base_values(self, base) -> None:
        """Start-up: an identifying parameter left at its default takes the value the base
        table was solved for (as a live table swap moves them)."""
        from rclpy.parameter import Parameter
        defaults = {spec.name: spec.default for spec in PARAMETERS}
        moved = {k: v for k, v in base.values.items()
                 if self.params[k] == defaults[k] != v}
        if moved:
            self.set_parameters([Parameter(k, value=v) for k, v in moved.items()])

    def release_resources(self) -> None:
        if getattr(self, 'tables', None) is not None:
            self.tables.close()          # a solve in progress ends with its child process
            self.tables = None
        self.law = self.table_law = self._staged = None

    def _accept(self, table, path: str, values: dict):
        """A finished table, checked against what was asked for (:meth:`LiveTable.poll`)."""
        return build_law({**self.params, **values, 'law': 'table'}, table)

    def _install(self, law, values: dict) -> None:
        """The swap (:meth:`LiveTable.take`); an analytic law chosen meanwhile stays."""
        if self.params['law'] != 'table':
            return
        if law.interpolation != self.params['interpolation']:
            law = TableWindLaw(law.table, self.params['interpolation'], law.expected)
        self.law = self.table_law = law
        self.follow_law()

    def follow_law(self) -> None:
        self.needs_wind = getattr(self.law, 'ndim', 2) == 3
        if self.needs_wind and self.wind_sub is None:
            self.subscribe_wind()     # a W2 law from now on; the ready signal was W1's

    # ---- live parameters (see sdc_guidance.nodes.parameters.apply_live) ----------------------
    _peeked = None     # (path, table) loaded for the request being set

    def complete_parameters(self, request: dict) -> dict:
        """A request that changes the table (``policy_table``, ``wind_model`` with the
        shipped table, ``law`` back to ``table``) also sets the wind model and the
        parameters the table was solved for, unless it sets them itself."""
        self._peeked = None
        if not request.keys() & {'policy_table', 'wind_model', 'law'}:
            return {}
        p = {**self.params, **request}
        if p['law'] != 'table':
            return {}
        path = table_path(p)
        table = PolicyTable.load(path)
        self._peeked = (path, table)
        extra = {k: table.parameters[k] for k in TABLE_IDENTIFIED.get(table.problem, ())
                 if k in table.parameters}
        models = {m: w for w, m in TABLE_MODEL.items()}
        if table.problem in models:
            extra['wind_model'] = models[table.problem]
        return extra

    def validate_parameters(self, new: dict, changed: dict) -> None:
        """Build the law a request asks for, or plan the table it needs (refusing what no
        table can be solved for), so that applying it cannot fail."""
        if not changed.keys() & LAW_PARAMETERS:
            self._staged = (self.law, self.table_law, None)
            return
        if new['law'] != 'table':
            self._staged = (build_law(new), self.table_law, 'cancel')
            return
        peeked = self._peeked
        path = table_path(new)
        base = wind_base(path, peeked[1] if peeked is not None and peeked[0] == path
                         else None)
        asks = changed if self.table_law is not None and 'law' not in changed else \
            {k: new[k] for k in WIND_PARAMETERS}      # back to the table law: all of it
        plan = self.tables.plan(new, asks, base)
        table_law = self.table_law
        if plan is not None and plan.action == 'now':
            table_law = build_law(new, plan.table)
        elif table_law is not None and table_law.interpolation != new['interpolation']:
            table_law = TableWindLaw(table_law.table, new['interpolation'], table_law.expected)
        # until a table is made, the analytic law chosen before (if any) commands
        law = table_law if table_law is not None else self.law
        self._staged = (law, table_law, plan)

    def on_parameters_changed(self, changed: dict) -> None:
        p = self.params
        self.law, self.table_law, plan = self._staged
        if plan == 'cancel':
            self.tables.cancel()
        else:
            self.tables.apply(plan)
        self.follow_law()
        self.wind_watch.follow(p)
        self.odom_gate.max_age, self.wind_gate.max_age = p['max_odom_age'], p['max_wind_age']
        for gate in (self.odom_gate, self.goal_gate, self.wind_gate):
            gate.frame_id = p['frame_id']
        self.diag_timer.timer_period_ns = seconds_to_ns(p['diagnostics_period'])
        if 'command_rate' in changed:
            self.start_command_timer()

    # ---- inputs -------------------------------------------------------------------------------
    def now_seconds(self) -> float:
        return ns_to_seconds(self.get_clock().now().nanoseconds)

    def follow_clock(self, now: float | None = None) -> float:
        """Now on the node clock, s; a new run if the clock went back behind the inputs
        (called by the clock's jump callback and before each input is admitted)."""
        now = self.now_seconds() if now is None else now
        if self.odom_gate.ahead_of(now) or self.wind_gate.ahead_of(now):
            self.reset_run(f'clock went back to {now:.3f} s')
        return now

    def reset_run(self, reason: str) -> None:
        """Time went back (a simulator reset, a looped bag): forget the run so far -- input
        gates, pose, wind estimate and arrival; the goal (latched) stays."""
        self.time_resets += 1
        self.get_logger().warn(f'{reason}: new run, run state reset '
                               f'({self.time_resets} time resets)')
        for gate in (self.odom_gate, self.goal_gate, self.wind_gate):
            gate.reset()
        self.wind_direction, self.wind_stamp = None, -math.inf
        self.wind_watch.new_run()
        self.pose = self.state = None
        self.arrived_at = None

    def on_goal(self, msg: PointStamped) -> None:
        g = msg.point
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id,
               g.x, g.y, g.z)
        if key == self.last_goal_message:
            return          # the same message through the other goal reader (qos auto)
        self.last_goal_message = key
        # a goal may be re-sent with an old stamp (latched): only values and frame are checked
        if self.goal_gate.check(stamp_to_seconds(msg.header.stamp), (g.x, g.y, g.z),
                                stamp_to_seconds(msg.header.stamp), msg.header.frame_id) is None:
            if self.goal != (g.x, g.y):
                self.arrived_at = None
            self.goal = (g.x, g.y)

    def on_wind(self, msg: Vector3Stamped) -> None:
        v = msg.vector
        stamp = stamp_to_seconds(msg.header.stamp)
        if self.wind_gate.check(stamp, (v.x, v.y, v.z), self.follow_clock(),
                                msg.header.frame_id) is None and (v.x or v.y):
            self.wind_direction, self.wind_stamp = math.atan2(v.y, v.x), stamp
            self.wind_watch.observe(stamp, v.x, v.y)

    def on_odom(self, msg: Odometry) -> None:
        x, y, yaw, _ = odometry_pose(msg)
        stamp = stamp_to_seconds(msg.header.stamp)
        if self.odom_gate.check(stamp, (x, y, yaw), self.follow_clock(),
                                msg.header.frame_id) is not None:
            return
        self.pose = (msg.header.stamp, x, y, yaw, msg.child_frame_id)
        self.tables.take(stamp, stamp_to_ns(msg.header.stamp))   # a re-solved table's swap
        if self.params['command_rate'] == 0:
            self.publish_command(msg.header.stamp)

    def on_command_timer(self) -> None:
        # never on stale state: when the state stops, so do the commands, and the stack's
        # command timeout (ArduPilot GUIDED: 3 s) stops the vehicle
        if self.pose is not None and \
                self.now_seconds() - self.pose_stamp_s() <= self.params['max_odom_age']:
            now = self.get_clock().now()
            self.tables.take(ns_to_seconds(now.nanoseconds), now.nanoseconds)
            self.publish_command(now.to_msg())

    # ---- the law ------------------------------------------------------------------------------
    def compute(self) -> float:
        """Turn rate (rad/s) for the latest pose; sets ``regime`` and ``state``."""
        _, x, y, yaw, _ = self.pose
        if self.goal is None:
            self.regime = 'waiting for goal'
            return 0.0                # fly straight rather than circle somewhere arbitrary
        dx, dy = x - self.goal[0], y - self.goal[1]
        fresh_wind = (self.wind_direction is not None and
                      self.pose_stamp_s() - self.wind_stamp <= self.params['max_wind_age'])
        if self.needs_wind and not fresh_wind:
            # no wind estimate: pure pursuit, which needs none (the dissertation's GPP)
            r, phi = relative_state(dx, dy, yaw)
            self.state = (float(r), float(phi))
            self.regime = 'no wind estimate: gpp'
            u = float(AnalyticWindLaw('gpp').command(np.array([[r], [phi]]))[0])
        else:
            state = relative_state(dx, dy, yaw, self.wind_direction if self.needs_wind else None)
            self.state = tuple(float(s) for s in state)
            self.regime = self.params['law']
            u = float(np.asarray(self.law.command(np.array(self.state)[:, None]))[0])
        if self.state[0] <= self.target_radius() and self.arrived_at is None:
            self.arrived_at = self.pose_stamp_s()
        return u * self.law.max_turn_rate       # the vehicle of the law in force

    def target_radius(self) -> float:
        """delta of the table in force (an analytic law: the parameter), m."""
        return getattr(self.law, 'target_radius', self.params['target_radius'])

    def pose_stamp_s(self) -> float:
        return stamp_to_seconds(self.pose[0])

    def publish_command(self, stamp) -> None:
        if self.withhold():
            return
        start = time.perf_counter()
        rate = self.compute()
        if not math.isfinite(rate):
            self.get_logger().error('non-finite command suppressed')
            return
        self.cmd_pub.publish(velocity_command(self.params, stamp, self.pose[4], self.pose[3],
                                              self.law.speed, rate))
        self.commands_sent += 1
        self.last_solve_ms = 1e3 * (time.perf_counter() - start)

    # ---- reporting ----------------------------------------------------------------------------
    def time_to_go(self) -> float:
        if self.state is None or not hasattr(self.law, 'time_to_go') or \
                len(self.state) != getattr(self.law, 'ndim', len(self.state)):
            return math.nan
        return float(np.asarray(self.law.time_to_go(np.array(self.state)[:, None]))[0])

    def publish_diagnostics(self) -> None:
        stamp = self.get_clock().now().to_msg()
        arrived = self.arrived_at is not None
        distance = self.state[0] if self.state is not None else math.nan
        values = {'law': self.params['law'], 'regime': self.regime, 'time_resets': self.time_resets,
                  'distance_to_goal': distance, 'arrived': arrived,
                  'arrival_time': self.arrived_at if arrived else math.nan,
                  'time_to_go_estimate': self.time_to_go(),
                  'commands_sent': self.commands_sent, 'solve_time_ms': self.last_solve_ms}
        values.update(self.tables.report())
        values.update(self.wind_watch.report())
        for gate in (self.odom_gate, self.goal_gate, self.wind_gate):
            values.update(gate.report())
        values.update(self.vehicle.report())
        ok = self.goal is not None and not self.regime.startswith('no wind')
        self.diag_pub.publish(self.with_lifecycle(make_diagnostics(
            stamp, f'{self.get_fully_qualified_name()}: wind guidance',
            self.get_fully_qualified_name(),
            (DiagnosticStatus.OK if ok else DiagnosticStatus.WARN)[0],
            'arrived' if arrived else self.regime, values)))
        if self.goal is not None:
            frame = self.params['frame_id']
            self.marker_pub.publish(MarkerArray(markers=[
                point_marker(stamp, frame, 'goal', 0, *self.goal, 0.05, SEEN),
                circle_marker(stamp, frame, 'target_set', 1, *self.goal,
                              self.target_radius(), SEEN, width=0.01)]))

    def shutdown_report(self) -> str:
        if not hasattr(self, 'odom_gate'):
            return 'never configured'
        dropped = sum(sum(g.rejected.values()) for g in
                      (self.odom_gate, self.goal_gate, self.wind_gate))
        arrival = f'{self.arrived_at:.3f}' if self.arrived_at is not None else 'none'
        return f'published {self.commands_sent} commands, dropped {dropped} inputs, ' \
               f'arrival_time={arrival}, time_resets={self.time_resets}'


def main(args=None) -> int:
    return run_node(WindGuidanceNode, args)


if __name__ == '__main__':
    sys.exit(main())
