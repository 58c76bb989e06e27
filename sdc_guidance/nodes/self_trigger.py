"""`self_trigger` node: sample-and-hold feedback with self-triggered sampling (dissertation ch. 7).

Subscribes  state (sensor_msgs/JointState: header.stamp = sample time, name = state names,
            position = state values), /clock (with use_sim_time: to request on sim time)
Publishes   control (sensor_msgs/JointState: header.stamp = the stamp of the sample it answers,
            name = input names, effort = the input k(x_i)), sample_request (std_msgs/Empty),
            ~/next_update (builtin_interfaces/Time: the scheduled time t_i + tau_i),
            self_trigger/ready (std_msgs/Bool, latched), /diagnostics

For each accepted sample x_i the node computes the feedback k(x_i) of the §7.5 example, publishes
it on ``control`` (the actuator holds it), computes tau_i(|x_i|) by Theorem 7.4.1 (A/B),
Theorem 7.4.2 (C/D) or the periodic rule (:class:`sdc_guidance.trigger.solver.InterExecutionRule`,
a few microseconds), publishes the schedule t_i + tau_i on ``~/next_update``, and at that time
(node clock: sim time from /clock, or wall time) publishes ``sample_request``.

Why two messages: std_msgs/Empty carries no time, so the request means "sample now".  The
schedule is also published, stamped, before the request: a plant that owns sim time (the
``sampled_plant`` node) reads it, advances exactly to that time and waits there for the
request, which makes the loop over DDS deterministic; a real sensor just answers the request.

A sample that is not finite, has the wrong number of values or other names, the wrong frame,
or is stale, out of order or from the future is dropped, counted (diagnostics) and answered by
an immediate new request, never by a control.

Lifecycle (:mod:`sdc_guidance.nodes.managed`, ``autostart`` true by default): while inactive
samples are withheld (no control, schedule or request; counted); activating again requests a
fresh sample.  Every parameter applies live (the rule and its constants, rebuilt as a whole)
or is read-only (``system``, ``transient_local``, ``use_sim_time``).
"""
from __future__ import annotations

import math
import sys
from functools import partial

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty

from sdc_guidance import contract
from sdc_guidance.input_gate import DropLog, InputGate
from sdc_guidance.nodes.messages import (contract_qos, diagnostics_qos, make_diagnostics,
                                         ns_to_stamp, stamp_to_seconds)
from sdc_guidance.nodes.managed import ManagedNode
from sdc_guidance.nodes.parameters import ParameterError, Spec, use_sim_time_read_only
from sdc_guidance.nodes.qos import input_qos, qos_spec
from sdc_guidance.nodes.ready import ReadySignal
from sdc_guidance.nodes.process import run_node
from sdc_guidance.nodes.time_jump import watch_backward_jumps
from sdc_guidance.stamps import ns_to_seconds, seconds_to_ns, stamp_to_ns
from sdc_guidance.trigger.analytic import TriggerParams
from sdc_guidance.trigger.examples import EXAMPLES, example
from sdc_guidance.trigger.solver import InterExecutionRule

#: -1 in these parameters means "the dissertation's value for `system`" (see trigger/examples.py).
EXAMPLE_VALUE = -1.0

PARAMETERS = (
    Spec('system', 'cart', "the §7.5 example whose feedback is applied: 'linear' (Tabuada, "
         "u = x1 - 4 x2) or 'cart' (eq. 7.52, u = [k1 x1, k2 x2])", choices=EXAMPLES,
         read_only=True),   # it fixes the state and input names the plant exchanges
    Spec('rule', 'ab', "'ab' = Theorem 7.4.1 (A, B; noise need not vanish), 'cd' = Theorem "
         "7.4.2 (C, D; g(0,0) = 0), 'periodic' = the periodic rule of §7.5.1",
         choices=('ab', 'cd', 'periodic')),
    Spec('placement', 'outside', "where d_alpha enters: 'outside' = theta alpha_v(B) + "
         "d_alpha (eq. 7.50, reproduces §7.5), 'inside' = theta alpha_v(B + d_alpha) (7.39)",
         choices=('outside', 'inside')),
    Spec('K', EXAMPLE_VALUE, "monotone-growth constant of (7.10), 1/s; -1 = the example's",
         low=EXAMPLE_VALUE, unit='1/s'),
    Spec('L_m', EXAMPLE_VALUE, "Lipschitz constant of (7.11), 1/s^2; -1 = the example's",
         low=EXAMPLE_VALUE, unit='1/s^2'),
    Spec('theta', EXAMPLE_VALUE, "theta of (7.24), in (0, 1); -1 = the example's",
         low=EXAMPLE_VALUE, high=1.0),
    Spec('d_alpha', EXAMPLE_VALUE, 'offset d_alpha of the rule, state units^2, >= 0; -1 = the '
         "example's", low=EXAMPLE_VALUE),
    Spec('k1', EXAMPLE_VALUE, "cart gain k1, 1/s; -1 = the dissertation's 0.5", low=EXAMPLE_VALUE,
         unit='1/s'),
    Spec('k2', EXAMPLE_VALUE, "cart gain k2, 1/s; -1 = the dissertation's 0.5", low=EXAMPLE_VALUE,
         unit='1/s'),
    Spec('max_interval', 10.0, 'longest interval between samples, s (the C/D rule never '
         'samples again at x = 0)', low=0.0, low_open=True, unit='s'),
    Spec('frame_id', '', "required header.frame_id of state samples; '' = any"),
    Spec('max_sample_age', 1.0, 'samples older than this (s) on arrival are dropped',
         low=0.0, low_open=True),
    Spec('transient_local', False, 'publish control, ~/next_update and sample_request '
         'transient-local, so a recorder matched late still gets them', read_only=True),
    Spec('diagnostics_period', 1.0, 'period of /diagnostics, s (node clock)', low=0.0,
         low_open=True, unit='s'),
    qos_spec(),
)


def rule_parameters(p: dict) -> tuple[object, TriggerParams]:
    """The example and the rule constants described by validated node parameters.

    Raises
    ------
    ParameterError
        Naming the constant that makes the rule invalid (e.g. theta outside (0, 1)).
    """
    overrides = {k: p[k] for k in ('k1', 'k2') if p[k] != EXAMPLE_VALUE}
    ex = example(p['system'], **overrides)
    base = ex.params
    values = {}
    for name in ('K', 'L_m', 'theta', 'd_alpha'):
        values[name] = getattr(base, name) if p[name] == EXAMPLE_VALUE else p[name]
    checks = {'K': values['K'] > 0, 'L_m': values['L_m'] > 0,
              'theta': 0 < values['theta'] < 1, 'd_alpha': values['d_alpha'] >= 0}
    for name, ok in checks.items():
        if not ok:
            raise ParameterError(f"parameter '{name}' is invalid for the rule: "
                                 f'{values[name]!r}')
    if p['rule'] == 'ab' and not values['d_alpha'] > 0:
        raise ParameterError("parameter 'd_alpha' must be > 0 for rule 'ab' (Theorem 7.4.1)")
    if p['rule'] == 'periodic':
        values['d_alpha'] = 0.0       # the periodic rule is the C/D rule with d_alpha = 0
    params = TriggerParams(theta_d=base.theta_d, placement=p['placement'], **values)
    return ex, params


#: Live parameters that rebuild the feedback and the rule.
RULE_PARAMETERS = frozenset({'rule', 'placement', 'K', 'L_m', 'theta', 'd_alpha', 'k1', 'k2'})


def build_rule(p: dict):
    """(example, rule constants, :class:`InterExecutionRule`) for validated parameters."""
    ex, params = rule_parameters(p)
    return ex, params, InterExecutionRule(params, 'ab' if p['rule'] == 'ab' else 'cd')


class SelfTriggerNode(ManagedNode):
    """Thin ROS adapter around the example's feedback and :class:`InterExecutionRule`; a
    lifecycle node (:class:`~sdc_guidance.nodes.managed.ManagedNode`)."""

    def __init__(self, **kwargs):
        super().__init__('self_trigger', PARAMETERS, **kwargs)
        # how requests follow the clock (timer or /clock) is decided at configure
        use_sim_time_read_only(self, 'requests follow the clock chosen at start-up')

    def configure(self) -> None:
        p = self.params
        self.example, self.rule_params, self.rule = build_rule(p)
        self.sim_time = bool(self.get_parameter('use_sim_time').value)

        qos = input_qos(p['qos'])
        out_qos = contract_qos(p['transient_local'])
        self.control_pub = self.create_lifecycle_publisher(JointState, contract.CONTROL, out_qos)
        self.schedule_pub = self.create_lifecycle_publisher(Time, contract.NEXT_UPDATE, out_qos)
        # the plant subscribes volatile (no old requests); a recorder re-subscribes transient-
        # local and so also gets the first request, sent before it was matched
        self.request_pub = self.create_lifecycle_publisher(Empty, contract.SAMPLE_REQUEST,
                                                           out_qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                              diagnostics_qos())
        self.state_sub = self.create_subscription(JointState, contract.STATE, self.on_state,
                                                  input_qos(p['qos'], newest=True))
        if self.sim_time:
            # request on sim time: compare the schedule with /clock itself, in one callback
            self.create_subscription(ClockMsg, contract.CLOCK, self.on_clock, qos)
        self.diag_timer = self.create_timer(p['diagnostics_period'], self.publish_diagnostics)
        # latched True once state has a publisher and control, sample_request a subscriber:
        # a plant waits for it, as the simulator waits for tracker/ready (one-sided matching)
        self.ready = ReadySignal(self, contract.SELF_TRIGGER_READY, self.peers_matched)

        self.gate = InputGate('state', p['max_sample_age'], p['frame_id'] or None,
                              log=DropLog(self.get_logger().warn))
        self.dropped_shape = 0
        self.request_at_ns = None     # scheduled sample time not yet requested, ns
        self.request_timer = None
        self.updates = 0
        self.requests = 0
        self.taus = []                 # every scheduled tau_i, s
        self.first_stamp = self.last_stamp = math.nan
        self.time_resets = 0
        self.clock_jumps = watch_backward_jumps(self, self.follow_clock)
        self.get_logger().info(
            f"{p['system']} system, rule {p['rule']} ({p['placement']}): K = "
            f'{self.rule_params.K:g}, L_m = {self.rule_params.L_m:g}, theta = '
            f'{self.rule_params.theta:g}, d_alpha = {self.rule_params.d_alpha:g}')

    def release_resources(self) -> None:
        self.rule = self._staged = None
        self.request_timer = self.request_at_ns = None

    def activate(self) -> None:
        if getattr(self, 'updates', 0) > 0:
            self.request_sample()      # after a pause: the loop goes on from a fresh sample

    def deactivate(self) -> None:
        self.cancel_request()

    # ---- live parameters (see sdc_guidance.nodes.parameters.apply_live) ----------------------
    def validate_parameters(self, new: dict, changed: dict) -> None:
        """Build the rule a request asks for (refusing constants the theorems exclude)."""
        if new['system'] != 'cart' and changed.keys() & {'k1', 'k2'}:
            raise ParameterError("parameters 'k1', 'k2' are gains of the cart system, "
                                 f"not of {new['system']!r}")
        self._staged = build_rule(new) if changed.keys() & RULE_PARAMETERS else None

    def on_parameters_changed(self, changed: dict) -> None:
        p = self.params
        if self._staged is not None:
            self.example, self.rule_params, self.rule = self._staged
        self.gate.max_age, self.gate.frame_id = p['max_sample_age'], p['frame_id'] or None
        self.diag_timer.timer_period_ns = seconds_to_ns(p['diagnostics_period'])

    def peers_matched(self) -> bool:
        return (self.state_sub.get_publisher_count() > 0 and
                self.control_pub.get_subscription_count() > 0 and
                self.request_pub.get_subscription_count() > 0)

    def now_seconds(self) -> float:
        return ns_to_seconds(self.get_clock().now().nanoseconds)

    def follow_clock(self, now: float | None = None) -> float:
        """Now on the node clock, s; a new run if the clock went back behind the samples
        (called by the clock's jump callback and before each sample is admitted)."""
        now = self.now_seconds() if now is None else now
        if self.gate.ahead_of(now):
            self.reset_run(f'clock went back to {now:.3f} s')
        return now

    def reset_run(self, reason: str) -> None:
        """Time went back (a plant restarted): forget the run so far -- the input gate and
        the scheduled request (it would fire only at the old run's time)."""
        self.time_resets += 1
        self.get_logger().warn(f'{reason}: new run, run state reset '
                               f'({self.time_resets} time resets)')
        self.gate.reset()
        self.request_at_ns = None
        if self.request_timer is not None:
            self.request_timer.cancel()
            self.destroy_timer(self.request_timer)
            self.request_timer = None
        self.first_stamp = self.last_stamp = math.nan

    # ---- samples ---------------------------------------------------------------------------------
    def on_state(self, msg: JointState) -> None:
        if self.withhold():
            return                      # inactive: neither control nor schedule nor request
        names = tuple(msg.name)
        values = tuple(msg.position)
        stamp = stamp_to_seconds(msg.header.stamp)
        if len(values) != len(self.example.state_names) or \
                (names and names != self.example.state_names):
            self.dropped_shape += 1
            self.request_sample()      # ask again rather than stall the loop
            return
        if self.gate.check(stamp, values, self.follow_clock(), msg.header.frame_id) is not None:
            self.request_sample()
            return
        x = np.asarray(values, dtype=float)
        u = self.example.feedback(x)
        if not np.all(np.isfinite(u)):   # cannot happen for finite x; never actuate on it
            self.get_logger().error('non-finite input suppressed')
            return
        tau = self.rule.tau_scalar(math.hypot(*values))
        tau = min(tau, self.params['max_interval'])
        stamp_ns = stamp_to_ns(msg.header.stamp)
        next_ns = stamp_ns + max(1, seconds_to_ns(tau))
        out = JointState()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = msg.header.frame_id
        out.name = list(self.example.input_names)
        out.effort = [float(v) for v in u]
        self.control_pub.publish(out)
        self.schedule_pub.publish(ns_to_stamp(next_ns))
        self.updates += 1
        self.taus.append(tau)
        if not math.isfinite(self.first_stamp):
            self.first_stamp = stamp
        self.last_stamp = stamp
        self.arm_request(next_ns)

    def cancel_request(self) -> None:
        if self.request_timer is not None:
            self.request_timer.cancel()
            self.destroy_timer(self.request_timer)
            self.request_timer = None
        self.request_at_ns = None

    def arm_request(self, next_ns: int) -> None:
        """Request the next sample at ``next_ns`` on the node clock."""
        self.cancel_request()
        if self.sim_time:
            self.request_at_ns = next_ns      # on_clock publishes the request
            return
        delay = max(1e-9, ns_to_seconds(next_ns - self.get_clock().now().nanoseconds))
        self.request_timer = self.create_timer(delay, partial(self.fire_request, next_ns))

    def fire_request(self, due_ns: int) -> None:
        if self.request_timer is not None:
            self.request_timer.cancel()
        self.request_sample()

    def on_clock(self, msg: ClockMsg) -> None:
        now = stamp_to_ns(msg.clock)
        if self.request_at_ns is not None and now >= self.request_at_ns:
            self.request_at_ns = None
            self.request_sample()

    def request_sample(self) -> None:
        self.request_pub.publish(Empty())
        self.requests += 1

    # ---- reporting -------------------------------------------------------------------------------
    def tau_summary(self) -> dict:
        taus = np.asarray(self.taus)
        span = self.last_stamp - self.first_stamp
        out = {'updates': self.updates, 'requests': self.requests,
               'updates_per_second': self.updates / span if span > 0 else math.nan}
        if taus.size:
            out.update({'tau_last': float(taus[-1]), 'tau_mean': float(taus.mean()),
                        'tau_min': float(taus.min()), 'tau_max': float(taus.max())})
        return out

    def publish_diagnostics(self) -> None:
        dropped = sum(self.gate.rejected.values()) + self.dropped_shape
        level = DiagnosticStatus.OK if dropped == 0 else DiagnosticStatus.WARN
        values = {'system': self.params['system'], 'rule': self.params['rule'],
                  'placement': self.params['placement'], **self.tau_summary(),
                  'state_dropped_bad_shape': self.dropped_shape, 'time_resets': self.time_resets}
        values.update(self.gate.report())
        self.diag_pub.publish(self.with_lifecycle(make_diagnostics(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: self-trigger',
            self.get_fully_qualified_name(), level[0],
            'sampling' if dropped == 0 else f'{dropped} samples dropped', values)))

    def shutdown_report(self) -> str:
        if not hasattr(self, 'gate'):
            return 'never configured'
        s = self.tau_summary()
        dropped = sum(self.gate.rejected.values()) + self.dropped_shape
        text = (f"{s['updates']} updates, {s['requests']} requests, dropped {dropped} samples, "
                f'time_resets={self.time_resets}')
        if 'tau_mean' in s:
            text += f", tau mean {s['tau_mean']:.6g} s, min {s['tau_min']:.6g} s"
        return text


def main(args=None) -> int:
    return run_node(SelfTriggerNode, args)


if __name__ == '__main__':
    sys.exit(main())
