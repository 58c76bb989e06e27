"""The self_trigger node over real DDS (in-process peer): feedback, schedule, requests on sim
time, dropped samples, diagnostics, parameters; and the sampled_plant's parameter checks."""
import math
import subprocess
import sys
from functools import partial

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Empty

from ros_helpers import spin_until as _spin_until, status_with
from sdc_guidance.nodes.parameters import ParameterError
from sdc_guidance.nodes.self_trigger import SelfTriggerNode
from sdc_guidance.trigger.examples import example
from sdc_guidance.trigger.solver import InterExecutionRule

NS = 1_000_000_000


spin_until = partial(_spin_until, poll=0.02)


def stamp(ns):
    return Time(sec=ns // NS, nanosec=ns % NS)


class Harness:
    """A peer playing the plant towards one self_trigger node."""

    def __init__(self, context, overrides=(), sim_time=True):
        self.node = SelfTriggerNode(context=context, parameter_overrides=[
            Parameter('use_sim_time', value=sim_time), *overrides])
        self.peer = rclpy.create_node('plant_peer', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.state = self.peer.create_publisher(JointState, 'state', 10)
        self.clock = self.peer.create_publisher(Clock, '/clock', 10)
        self.controls, self.schedules, self.requests, self.diagnostics = [], [], [], []
        self.ready = []
        self.peer.create_subscription(JointState, 'control', self.controls.append, 10)
        self.peer.create_subscription(Time, 'self_trigger/next_update', self.schedules.append, 10)
        self.peer.create_subscription(Empty, 'sample_request', self.requests.append, 10)
        self.peer.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append, 10)
        from sdc_guidance.nodes.messages import ready_signal_qos
        self.peer.create_subscription(Bool, 'self_trigger/ready', self.ready.append,
                                      ready_signal_qos())
        # both sides of every stream matched; the node's latched ready says it hears `state`
        assert spin_until(self.executor, lambda: self.state.get_subscription_count() >= 1
                          and (self.clock.get_subscription_count() >= 1 or not sim_time)
                          and bool(self.ready)
                          and self.peer.count_publishers('/sample_request') >= 1), 'discovery'

    def send_clock(self, ns):
        self.clock.publish(Clock(clock=stamp(ns)))

    def send_state(self, ns, values, names=('x1', 'x2'), frame=''):
        msg = JointState()
        msg.header.stamp = stamp(ns)
        msg.header.frame_id = frame
        msg.name = list(names)
        msg.position = [float(v) for v in values]
        self.state.publish(msg)

    def destroy(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()


def test_sample_gets_feedback_schedule_and_a_request_at_the_scheduled_sim_time(ros_context):
    h = Harness(ros_context)
    try:
        ex = example('cart')
        rule = InterExecutionRule(ex.params, 'ab')
        t0 = 2 * NS + 5
        h.send_clock(t0)
        x = (3.0, -4.0)
        h.send_state(t0, x)
        assert spin_until(h.executor, lambda: h.controls and h.schedules)
        control = h.controls[-1]
        assert control.header.stamp == stamp(t0)
        assert list(control.name) == ['v', 'phi_dot']
        np.testing.assert_array_equal(control.effort, ex.feedback(np.array(x)))   # [k1 x1, k2 x2]
        tau = rule.tau_scalar(5.0)
        due = t0 + int(round(tau * 1e9))
        assert h.schedules[-1] == stamp(due)
        # no request before sim time reaches the schedule, one when it does
        h.send_clock(due - 1)
        assert not spin_until(h.executor, lambda: h.requests, timeout=0.5)
        h.send_clock(due)
        assert spin_until(h.executor, lambda: len(h.requests) == 1)
        h.send_clock(due + 10)
        assert not spin_until(h.executor, lambda: len(h.requests) > 1, timeout=0.3)
        assert h.node.updates == 1 and h.node.taus == [pytest.approx(tau, rel=1e-15)]
    finally:
        h.destroy()


def test_bad_samples_are_dropped_counted_reported_and_asked_again(ros_context):
    h = Harness(ros_context, [Parameter('diagnostics_period', value=0.05),
                              Parameter('frame_id', value='plant')])
    try:
        t = 10 * NS
        h.send_clock(t)
        h.send_state(t, (1.0, 2.0), frame='plant')
        assert spin_until(h.executor, lambda: len(h.controls) == 1)
        requests = len(h.requests)
        # one at a time: the node keeps the newest state only (a burst is overwritten)
        for i, (stamp, values, names, frame) in enumerate([
                (t + 1, (math.nan, 2.0), (), 'plant'),            # not finite
                (t + 2, (1.0, 2.0, 3.0), (), 'plant'),            # wrong size
                (t + 3, (1.0, 2.0), ('a', 'b'), 'plant'),         # other names
                (t + 4, (1.0, 2.0), (), 'odom'),                  # wrong frame
                (t - 1, (1.0, 2.0), (), 'plant'),                 # out of order
                (t - 5 * NS, (1.0, 2.0), (), 'plant')]):          # stale
            h.send_state(stamp, values, names=names or ('x1', 'x2'), frame=frame)
            assert spin_until(h.executor, lambda: len(h.requests) == requests + i + 1)
        assert len(h.controls) == 1 and len(h.schedules) == 1          # none of them actuated
        gate = h.node.gate.report()
        # stale: 5 s older than the node's sim clock (10 s, from /clock); max_sample_age 1 s
        assert (gate['state_dropped_not_finite'], gate['state_dropped_wrong_frame'],
                gate['state_dropped_out_of_order'], gate['state_dropped_stale']) == (1, 1, 1, 1)
        assert h.node.dropped_shape == 2
        # diagnostics tick on the node clock, i.e. sim time: advance it until a report counts
        # the last of them (one published before it was handled may arrive after)
        ticks = iter(range(1, 10**6))

        def final():
            return status_with(h.diagnostics, 'state_dropped_stale', '1')

        def advanced():
            h.send_clock(t + next(ticks) * NS // 100)
            return final() is not None
        assert spin_until(h.executor, advanced)
        status = final()
        values = {kv.key: kv.value for kv in status.values}
        assert values['state_dropped_bad_shape'] == '2'
        assert values['state_dropped_not_finite'] == '1'
        assert values['updates'] == '1'
        assert status.level == b'\x01'                                     # WARN
    finally:
        h.destroy()


def test_periodic_rule_and_wall_clock_requests(ros_context):
    """On wall time the request comes from a timer after tau; the periodic rule's tau does
    not depend on the sample (linear example: 3.48e-5 s)."""
    h = Harness(ros_context, [Parameter('system', value='linear'),
                              Parameter('rule', value='periodic')], sim_time=False)
    try:
        now = h.peer.get_clock().now().nanoseconds
        h.send_state(now, (0.3, 0.4))
        assert spin_until(h.executor, lambda: h.requests and h.controls)
        assert h.controls[-1].effort[0] == pytest.approx(0.3 - 4 * 0.4)   # u = x1 - 4 x2
        assert h.node.taus[0] == pytest.approx(3.4822e-5, rel=1e-4)
    finally:
        h.destroy()


def test_parameter_error_in_process(ros_context):
    with pytest.raises(ParameterError, match="'theta'"):
        SelfTriggerNode(context=ros_context, parameter_overrides=[Parameter('theta', value=0.0)])


@pytest.mark.parametrize('node, override, name', [
    ('self_trigger', 'theta:=1.5', 'theta'),
    ('self_trigger', 'system:=pendulum', 'system'),
    ('self_trigger', 'd_alpha:=0.0', 'd_alpha'),       # Theorem 7.4.1 needs d_alpha > 0
    ('self_trigger', 'max_interval:=0.0', 'max_interval'),
    ('sampled_plant', 'initial_state:=[1.0,2.0,3.0]', 'initial_state'),
    ('sampled_plant', 'use_sim_time:=true', 'use_sim_time'),
    ('sampled_plant', 'step:=-1.0', 'step'),
])
def test_invalid_parameter_stops_startup_naming_it(node, override, name, ros_domain_env):
    proc = subprocess.run([sys.executable, '-m', f'sdc_guidance.nodes.{node}', '--ros-args',
                           '-p', override], env=ros_domain_env, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert f"parameter '{name}'" in proc.stderr


def test_tracker_self_triggered_mode_holds_the_command_between_updates(ros_context):
    """The tracker with update_rule self_triggered answers every odometry message (lockstep)
    but recomputes its command only at the §3.4 schedule, at the last message no later than
    it; updates are counted and reported."""
    from test_tracker_node import Harness as TrackerHarness

    from sdc_guidance.models.geometry import relative_state
    from sdc_guidance.policy.defaults import load_default_tracking_table
    from sdc_guidance.policy.tracking_law import TrackingLaw
    from sdc_guidance.trigger.table_rule import TableTrigger, problem_for_table

    h = TrackerHarness(ros_context, [Parameter('update_rule', value='self_triggered'),
                                     Parameter('diagnostics_period', value=0.1),
                                     Parameter('max_odom_age', value=10.0),
                                     Parameter('max_observation_age', value=10.0)])
    try:
        table, _ = load_default_tracking_table()
        law = TrackingLaw(table, 'linear')
        rule = TableTrigger(problem_for_table(table), table, tolerance=100.0, horizon=1.0)
        # 2 s of 20 Hz stamps, all within the gate's window [now - 10 s, now + 1 s]
        t0 = h.now() - 1.0
        h.send_observation(0.0, 0.0, stamp=t0)
        assert spin_until(h.executor, lambda: h.tracker.controller.target is not None)
        # circling at the standoff distance: 10 m/s on a 50 m circle, 20 Hz odometry
        poses = []
        for k in range(40):
            a = 0.2 * 0.05 * k
            poses.append((50 * math.cos(a), 50 * math.sin(a), a + math.pi / 2 + 0.1))
            h.send_odom(*poses[-1], stamp=t0 + 0.05 * k)
            assert h.settle(k + 1)
        z = [c.twist.angular.z for c in h.commands]
        # replay the schedule: update at message k iff t_k + 0.05 > next update
        expected, next_update, held = [], -math.inf, None
        for k, (x, y, yaw) in enumerate(poses):
            t = 0.05 * k
            if k == 0 or t + 0.05 > next_update + 1e-9:
                r, phi = relative_state(x, y, yaw, 0.0, 0.0)
                held = float(law.command(r, phi)[0])
                next_update = t + min(rule.interval((r, phi), held), 1.0)
            expected.append(held)
        np.testing.assert_allclose(z, expected, rtol=0, atol=1e-12)
        updates = h.tracker.controller.schedule.updates
        assert 1 < updates < 40 and h.tracker.commands_sent == 40
        # the report once all 40 were handled (seen: an earlier one, the rate over 38 periods)
        values = {kv.key: kv.value for kv in h.report(commands_sent=40).values}
        assert values['update_rule'] == 'self_triggered'
        assert values['command_updates'] == str(updates)
        assert float(values['updates_per_second']) == pytest.approx(updates / 1.95, rel=1e-3)
    finally:
        h.destroy()


def test_tracker_rejects_an_unknown_update_rule(ros_domain_env):
    proc = subprocess.run([sys.executable, '-m', 'sdc_guidance.nodes.tracker', '--ros-args',
                           '-p', 'update_rule:=sometimes'], env=ros_domain_env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "parameter 'update_rule'" in proc.stderr
