"""`formation_agent` node: one unicycle of a formation (dissertation ch. 6), one process per agent.

Subscribes  odom (own, nav_msgs/Odometry), /<ns>/odom of every listed neighbour (or pose and
            twist, /<ns>/pose and /<ns>/twist: ``state_input``)
Publishes   cmd_vel (TwistStamped: angular.z = ω_R + ω, linear.x = speed integrated from
            a_R + a over one step, or that speed along the heading in the world frame:
            ``command_frame``), predicted_path (visualization_msgs/MarkerArray: the
            smoothed trajectory the agent expects for itself and its neighbours),
            /diagnostics (solve time, CUF horizon, formation error, neighbours dropped),
            formation_agent/ready (std_msgs/Bool, latched: every odom input is matched)

No communication beyond observing neighbours.  One command per accepted own odometry, stamped
with its stamp, computed at once with the latest states (a robot on wall time, where a
neighbour's odometry never carries the own stamp), or, with ``pair_neighbours`` (lockstep
runs over DDS, ``contract.LOCKSTEP_FORMATION_AGENT``), once every live neighbour's odometry
of that stamp has come -- or a newer own odometry, which answers it with the latest states:
a pairing by stamp, never by wall time, so the run does not depend on delivery order.  A
neighbour whose last odometry is older than ``neighbour_timeout`` is dropped from the cost
and reported, not waited for.
Setting ``nominal_distances`` at run time morphs the formation (Fig. 6.9); every parameter
applies live or is read-only (``neighbours``, ``dt`` and the cmd_vel type and QoS).  A
lifecycle node (:mod:`sdc_guidance.nodes.managed`, ``autostart`` true by default): configure
compiles the smoother, deactivate withholds commands.  The maths is
:mod:`sdc_guidance.smoothing.path_integral`; before it subscribes to anything (so before its
ready signal) the node compiles, or loads from numba's disk cache, the compiled smoother, so
that its first command is not late.
"""
from __future__ import annotations

import math
import sys
import time
from functools import partial

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point, Twist, TwistStamped
from nav_msgs.msg import Odometry
from visualization_msgs.msg import Marker, MarkerArray

from sdc_guidance import contract
from sdc_guidance.input_gate import DropLog, InputGate
from sdc_guidance.laws.flocking import FlockingGains
from sdc_guidance.models.geometry import wrap_to_pi
from sdc_guidance.models.team import FormationParameters, drift, in_formation, measurement
from sdc_guidance.nodes.messages import (contract_qos, diagnostics_qos, make_diagnostics,
                                         odometry_pose, stamp_to_seconds)
from sdc_guidance.nodes.managed import ManagedNode
from sdc_guidance.nodes.parameters import ParameterError, Spec
from sdc_guidance.nodes.qos import qos_spec
from sdc_guidance.nodes.ready import ReadySignal, inputs_matched
from sdc_guidance.nodes.process import run_node
from sdc_guidance.nodes.time_jump import watch_backward_jumps
from sdc_guidance.nodes.vehicle_io import (VehicleStateInput, state_topic, vehicle_specs,
                                           velocity_command)
from sdc_guidance.smoothing import path_integral
from sdc_guidance.smoothing.path_integral import MODES, control
from sdc_guidance.stamps import ns_to_seconds, seconds_to_ns

PARAMETERS = (
    Spec('mode', 'cuf', "correction added to the reference law: 'reference' = none, 'cuf' = "
         "control until formation (Algorithm 1), 'ih' = discounted infinite horizon "
         '(Algorithm 2)', choices=MODES),
    Spec('neighbours', [''], 'namespaces of the observed neighbours, e.g. [agent1, agent2]',
         read_only=True),   # they fix the subscriptions and the size of the smoother
    Spec('nominal_distances', [0.0], 'nominal distance δ_m to each neighbour, m (same order); '
         'settable at run time (morphing)', unit='m'),
    Spec('dt', 0.1, "control and smoother step Δt, s (the plant's step)", low=0.0,
         low_open=True, read_only=True, unit='s'),
    Spec('lam', 100.0, 'λ of the log transform', low=0.0, low_open=True),
    Spec('sigma_theta', 0.1, 'heading noise σ_θ (own and neighbours), rad/√s', low=0.0,
         low_open=True),
    Spec('sigma_v', 0.1, 'speed noise σ_v (own and neighbours), m/s/√s', low=0.0, low_open=True),
    Spec('q', 100.0, 'state-cost weight, Q = q I', low=0.0, low_open=True),
    Spec('beta', 0.5, 'IH discount rate β, 1/s', low=0.0, low_open=True, unit='1/s'),
    Spec('horizon', 10.0, 'IH horizon T, s', low=0.0, low_open=True, unit='s'),
    Spec('cuf_horizons', [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0],
         'CUF hitting times τ_i, s', unit='s'),
    Spec('eps_r', 0.1, 'formation tolerance on distances, m', low=0.0, low_open=True, unit='m'),
    Spec('eps_theta_deg', 10.0, 'formation tolerance on headings, deg', low=0.0, low_open=True),
    Spec('eps_v', 0.1, 'formation tolerance on speeds, m/s', low=0.0, low_open=True, unit='m/s'),
    Spec('k_p', 1.0, 'reference law potential gain; k_p = k_v = 0 drops the reference law, as '
         "the dissertation's morph to a line does (Fig. 6.9)", low=0.0),
    Spec('k_v', 1.0, 'reference law velocity-alignment gain, 1/s', low=0.0, unit='1/s'),
    Spec('neighbour_timeout', 1.0, 'a neighbour silent for longer than this (odom stamps, s) '
         'is dropped from the cost', low=0.0, low_open=True),
    Spec('pair_neighbours', False, "hold each own odometry message until every live "
         "neighbour's odometry of its stamp (or a later one) has come, or a newer own "
         'odometry message (lockstep runs over DDS); false = answer at once with the latest '
         'states (on a robot a neighbour never publishes the own stamp)'),
    Spec('max_odom_age', 1.0, 'odometry older than this (s) on arrival is dropped', low=0.0,
         low_open=True),
    Spec('frame_id', 'map', 'world frame of every odom; other frames are dropped'),
    # the type and QoS of a publisher are fixed: its subscribers would be orphaned
    Spec('stamped_cmd_vel', True, 'publish TwistStamped (true) or plain Twist (false)',
         read_only=True),
    Spec('transient_local', False, 'publish cmd_vel transient-local (loss-free recording)',
         read_only=True),
    Spec('publish_path', True, 'publish the predicted smoothed trajectory as markers'),
    Spec('diagnostics_period', 1.0, 'period of /diagnostics, s', low=0.0, low_open=True, unit='s'),
    *vehicle_specs(),
    qos_spec(),
)

READY_TOPIC = 'formation_agent/ready'



def formation_parameters(p: dict) -> FormationParameters:
    """Core parameters from validated node parameters."""
    return FormationParameters(
        dt=p['dt'], lam=p['lam'], sigma_theta=p['sigma_theta'], sigma_v=p['sigma_v'], q=p['q'],
        beta=p['beta'], horizon=p['horizon'], cuf_horizons=tuple(p['cuf_horizons']),
        eps_r=p['eps_r'], eps_theta=math.radians(p['eps_theta_deg']), eps_v=p['eps_v'],
        gains=FlockingGains(k_p=p['k_p'], k_v=p['k_v']))


def check_distances(neighbours: list[str], distances) -> np.ndarray:
    d = np.asarray(list(distances), float)
    if len(d) != len(neighbours):
        raise ParameterError(f"parameter 'nominal_distances' needs one value per neighbour "
                             f'({len(neighbours)}), got {len(d)}')
    if not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise ParameterError(f"parameter 'nominal_distances' must be finite and > 0, got "
                             f'{d.tolist()}')
    return d


def check_horizons(horizons) -> None:
    if not horizons or any(t <= 0 or not math.isfinite(t) for t in horizons):
        raise ParameterError("parameter 'cuf_horizons' must be positive times")


class FormationAgentNode(ManagedNode):
    """Thin ROS adapter around :func:`sdc_guidance.smoothing.path_integral.control`; a
    lifecycle node (:class:`~sdc_guidance.nodes.managed.ManagedNode`): configure compiles the
    smoother kernels."""

    def __init__(self, **kwargs):
        super().__init__('formation_agent', PARAMETERS, **kwargs)

    def configure(self) -> None:
        p = self.params
        self.neighbours = [n.strip('/') for n in p['neighbours'] if n.strip('/')]
        if not self.neighbours:
            raise ParameterError("parameter 'neighbours' must list at least one namespace")
        if len(set(self.neighbours)) != len(self.neighbours):
            raise ParameterError(f"parameter 'neighbours' has duplicates: {self.neighbours}")
        self.delta = check_distances(self.neighbours, p['nominal_distances'])
        check_horizons(p['cuf_horizons'])
        self.core = formation_parameters(p)
        if p['mode'] != 'reference':
            # numba compiles on first use (seconds; cached on disk after the first run): do it
            # now, before any subscription or the ready signal, so no command is late for it
            self.warm_up()

        cmd_type = TwistStamped if p['stamped_cmd_vel'] else Twist
        self.cmd_pub = self.create_lifecycle_publisher(cmd_type, contract.CMD_VEL,
                                                       contract_qos(p['transient_local']))
        self.path_pub = self.create_publisher(MarkerArray, 'predicted_path', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              diagnostics_qos())
        frame, topic, log = p['frame_id'], state_topic(p), DropLog(self.get_logger().warn)
        self.own_gate = InputGate(topic, p['max_odom_age'], frame, log=log)
        self.gates = {n: InputGate(f'{n}_{topic}', p['max_odom_age'], frame, log=log)
                      for n in self.neighbours}
        self.vehicles = [VehicleStateInput(self, self.on_own_odom, p['qos'], log=log)]
        self.vehicles += [VehicleStateInput(self, partial(self.on_neighbour_odom, n), p['qos'],
                                            prefix=f'/{n}/', name=f'{n}_', newest=False, log=log)
                          for n in self.neighbours]
        self.inputs = [sub for vehicle in self.vehicles for sub in vehicle.required]
        self.ready = ReadySignal(self, READY_TOPIC, inputs_matched(self.inputs))
        self.diag_timer = self.create_timer(p['diagnostics_period'], self.publish_diagnostics)

        self.own = None               # (stamp, x, y, θ, v, child_frame)
        self.answered = -math.inf     # stamp of the last command
        self.states = {}              # neighbour -> (stamp, x, y, θ, v)
        self.dropped = set()
        self.commands_sent = 0
        self.solve_ms = []
        self.last = {'formation_error': math.nan, 'in_formation': False, 'horizon': math.nan,
                     'omega': 0.0, 'a': 0.0}
        self.time_resets = 0
        self.clock_jumps = watch_backward_jumps(self, self.follow_clock)
        self.get_logger().info(f'{p["mode"]} formation agent observing {self.neighbours} at '
                               f'{self.delta.tolist()} m')

    def warm_up(self) -> None:
        seconds = path_integral.warm_up()
        self.get_logger().info(f'smoother: {path_integral.BACKEND}, ready in {seconds:.2f} s')

    def release_resources(self) -> None:
        self.core = self._staged = None

    # ---- live parameters (see sdc_guidance.nodes.parameters.apply_live) --------------------
    def validate_parameters(self, new: dict, changed: dict) -> None:
        """Morph (``nominal_distances``) or retune the model, cost and tolerances: the whole
        request is checked, and the smoother compiled for a mode that needs it, before any
        of it is used."""
        delta = check_distances(self.neighbours, new['nominal_distances'])
        check_horizons(new['cuf_horizons'])
        self._staged = (formation_parameters(new), delta)
        if changed.get('mode', 'reference') != 'reference':
            self.warm_up()            # at once if already compiled (or cached on disk)

    def on_parameters_changed(self, changed: dict) -> None:
        p = self.params
        self.core, self.delta = self._staged
        for gate in (self.own_gate, *self.gates.values()):
            gate.max_age, gate.frame_id = p['max_odom_age'], p['frame_id']
        self.diag_timer.timer_period_ns = seconds_to_ns(p['diagnostics_period'])

    # ---- inputs ----------------------------------------------------------------------------
    def now_seconds(self) -> float:
        return ns_to_seconds(self.get_clock().now().nanoseconds)

    def follow_clock(self, now: float | None = None) -> float:
        """Now on the node clock, s; a new run if the clock went back behind any input, own
        or a neighbour's (called by the clock's jump callback and before each input)."""
        now = self.now_seconds() if now is None else now
        if any(g.ahead_of(now) for g in (self.own_gate, *self.gates.values())):
            self.reset_run(f'clock went back to {now:.3f} s')
        return now

    def reset_run(self, reason: str) -> None:
        """Time went back (a team simulator restarted): forget the run so far -- input gates,
        own and neighbour states (the neighbour buffers), the pending step."""
        self.time_resets += 1
        self.get_logger().warn(f'{reason}: new run, run state reset '
                               f'({self.time_resets} time resets)')
        for gate in (self.own_gate, *self.gates.values()):
            gate.reset()
        self.own = None
        self.answered = -math.inf
        self.states = {}
        self.dropped = set()

    def _accept(self, gate: InputGate, msg: Odometry):
        x, y, yaw, v = odometry_pose(msg)
        stamp = stamp_to_seconds(msg.header.stamp)
        if gate.check(stamp, (x, y, yaw, v), self.follow_clock(), msg.header.frame_id) is None:
            return stamp, x, y, yaw, v
        return None

    def on_own_odom(self, msg: Odometry) -> None:
        state = self._accept(self.own_gate, msg)
        if state is not None:
            # a held older step is answered now, with the latest states
            self.try_command(force=True)
            self.own = (*state, msg.header.stamp, msg.child_frame_id)
            self.try_command(force=False)

    def on_neighbour_odom(self, name: str, msg: Odometry) -> None:
        state = self._accept(self.gates[name], msg)
        if state is not None:
            self.states[name] = state
            self.try_command(force=False)

    # ---- control ---------------------------------------------------------------------------
    def live_neighbours(self, stamp: float) -> list[int]:
        timeout = self.params['neighbour_timeout']
        live = [i for i, n in enumerate(self.neighbours)
                if n in self.states and stamp - self.states[n][0] <= timeout]
        dropped = {n for i, n in enumerate(self.neighbours) if i not in live}
        for n in dropped - self.dropped:
            self.get_logger().warn(f'neighbour {n} silent for > {timeout:g} s: dropped from '
                                   'the cost')
        for n in self.dropped - dropped:
            self.get_logger().info(f'neighbour {n} heard again')
        self.dropped = dropped
        return live

    def try_command(self, force: bool) -> None:
        if self.own is None or self.own[0] <= self.answered:
            return
        if self.withhold():             # inactive: this stamp is not answered
            self.answered = self.own[0]
            return
        stamp = self.own[0]
        live = self.live_neighbours(stamp)
        # never heard yet counts as on its way (start-up), as does one a step behind
        waiting = [n for n in self.neighbours if n not in self.states] + \
            [self.neighbours[i] for i in live if self.states[self.neighbours[i]][0] < stamp]
        if waiting and not force and self.params['pair_neighbours']:
            return                      # a neighbour's odometry of this stamp is on its way
        start = time.perf_counter()
        _, x, y, theta, v, ros_stamp, child = self.own
        if live:
            view, delta = self.view(live)
            f = drift(view[None], delta[None], self.core.gains)[0]
            omega_r, a_r = float(f[0]), float(f[1])
            h = measurement(view[None])[0]
            self.last['formation_error'] = float(np.max(np.abs(h[:len(live)] - delta)))
            inside = bool(in_formation(view[None], delta[None], self.core)[0])
            self.last['in_formation'] = inside
            mode = self.params['mode']
            if mode == 'cuf' and inside:
                mode = 'reference'      # Algorithm 1 ends inside F
            result = control(mode, view[None], delta[None], self.core,
                             trajectories=self.params['publish_path'] and mode != 'reference')
            omega, a = float(result.u[0, 0]), float(result.u[0, 1])
            if result.horizon is not None:
                self.last['horizon'] = float(result.horizon[0])
            if result.trajectory is not None:
                self.publish_path(ros_stamp, x, y, result.trajectory[0], [self.neighbours[i]
                                                                          for i in live])
        else:
            omega_r = a_r = omega = a = 0.0     # nobody to form with: hold course and speed
        turn = omega_r + omega
        speed = v + self.core.dt * (a_r + a)
        if not (math.isfinite(turn) and math.isfinite(speed)):
            self.get_logger().error('non-finite command suppressed')
            return
        self.cmd_pub.publish(velocity_command(self.params, ros_stamp, child, theta, speed, turn))
        self.answered = stamp
        self.commands_sent += 1
        self.last.update(omega=omega, a=a)
        self.solve_ms.append(1e3 * (time.perf_counter() - start))
        del self.solve_ms[:-500]

    def view(self, live: list[int]):
        """This agent's state (2 + 4M,) and δ over the live neighbours."""
        _, x, y, theta, v = self.own[:5]
        th = float(wrap_to_pi(theta))
        out = [th, v]
        for i in live:
            _, xm, ym, thm, vm = self.states[self.neighbours[i]]
            out += [x - xm, y - ym, th + float(wrap_to_pi(thm - th)), vm]
        return np.array(out), self.delta[live]

    def publish_path(self, stamp, x: float, y: float, traj: np.ndarray, names: list[str]) -> None:
        """Own predicted positions integrated from the smoothed (θ, v); neighbours' from the
        smoothed relative positions."""
        dt = self.core.dt
        own = np.empty((traj.shape[0], 2))
        own[0] = x, y
        steps = dt * traj[:-1, 1:2] * np.column_stack([np.cos(traj[:-1, 0]), np.sin(traj[:-1, 0])])
        own[1:] = own[0] + np.cumsum(steps, axis=0)
        arr = MarkerArray()
        paths = [('self', own)] + [(n, own - traj[:, 2 + 4 * j: 4 + 4 * j])
                                   for j, n in enumerate(names)]
        for i, (label, xy) in enumerate(paths):
            mk = Marker()
            mk.header.stamp, mk.header.frame_id = stamp, self.params['frame_id']
            mk.ns, mk.id = f'predicted/{label}', i
            mk.type, mk.action = Marker.LINE_STRIP, Marker.ADD
            mk.scale.x = 0.1
            mk.color.r, mk.color.g, mk.color.b, mk.color.a = (0.1, 0.6, 1.0, 1.0) if i == 0 \
                else (1.0, 0.5, 0.1, 0.6)
            mk.pose.orientation.w = 1.0
            mk.points = [Point(x=float(px), y=float(py)) for px, py in xy]
            arr.markers.append(mk)
        self.path_pub.publish(arr)

    def publish_diagnostics(self) -> None:
        level = DiagnosticStatus.WARN if self.dropped else DiagnosticStatus.OK
        values = {'mode': self.params['mode'], 'smoother': path_integral.BACKEND,
                  'commands_sent': self.commands_sent,
                  'neighbours_live': len(self.neighbours) - len(self.dropped),
                  'neighbours_dropped': ','.join(sorted(self.dropped)) or 'none',
                  'nominal_distances': ','.join(f'{d:g}' for d in self.delta), **self.last}
        if self.solve_ms:
            values.update(solve_ms_p50=float(np.median(self.solve_ms)),
                          solve_ms_max=float(np.max(self.solve_ms)))
        values.update(self.own_gate.report(), time_resets=self.time_resets)
        for gate in self.gates.values():
            values.update(gate.report())
        for vehicle in self.vehicles:
            values.update(vehicle.report())
        message = 'in formation' if self.last['in_formation'] else 'forming'
        if self.dropped:
            message += f'; dropped {",".join(sorted(self.dropped))}'
        self.diag_pub.publish(self.with_lifecycle(make_diagnostics(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: formation',
            self.get_fully_qualified_name(), level[0], message, values)))

    def shutdown_report(self) -> str:
        if not hasattr(self, 'own_gate'):
            return 'never configured'
        dropped = sum(sum(g.rejected.values()) for g in [self.own_gate, *self.gates.values()])
        return (f'published {self.commands_sent} commands, dropped {dropped} inputs, '
                f'time_resets={self.time_resets}')


def main(args=None) -> int:
    return run_node(FormationAgentNode, args)


if __name__ == '__main__':
    sys.exit(main())
