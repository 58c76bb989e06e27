"""The tracker node over real DDS: parameters, bad inputs, commands, diagnostics."""
import math
import subprocess
import sys

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Pose, PointStamped, PoseArray, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from ros_helpers import spin_until, status_with
from sdc_guidance.models.geometry import relative_state
from sdc_guidance.nodes.messages import make_odometry, seconds_to_stamp
from sdc_guidance.nodes.parameters import ParameterError
from sdc_guidance.nodes.tracker import TrackerNode
from sdc_guidance.policy.defaults import load_default_tracking_table
from sdc_guidance.policy.tracking_law import TrackingLaw


class Harness:
    """A test node that plays the simulator's role towards one tracker."""

    def __init__(self, context, tracker_overrides=(), stamped=True, observation=PointStamped):
        overrides = [Parameter('use_sim_time', value=False), *tracker_overrides]
        self.tracker = TrackerNode(context=context, parameter_overrides=overrides)
        self.peer = rclpy.create_node('peer', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.tracker)
        self.executor.add_node(self.peer)
        self.odom = self.peer.create_publisher(Odometry, 'odom', 10)
        self.obs = self.peer.create_publisher(observation, 'target/observation', 10)
        self.commands = []
        self.diagnostics = []
        self.peer.create_subscription(TwistStamped if stamped else Twist, 'cmd_vel',
                                      self.commands.append, 10)
        self.peer.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append, 10)
        assert spin_until(self.executor, lambda: self.odom.get_subscription_count() >= 1
                          and self.obs.get_subscription_count() >= 1
                          and self.peer.count_publishers('/cmd_vel') >= 1), 'discovery timed out'

    def now(self):
        return self.peer.get_clock().now().nanoseconds * 1e-9

    def send_observation(self, x, y, stamp=None, frame='map'):
        msg = PointStamped()
        msg.header.stamp = seconds_to_stamp(self.now() if stamp is None else stamp)
        msg.header.frame_id = frame
        msg.point.x, msg.point.y = x, y
        self.obs.publish(msg)

    def send_odom(self, x, y, yaw, stamp=None, frame='map'):
        self.odom.publish(make_odometry(seconds_to_stamp(self.now() if stamp is None else stamp),
                                        frame, 'base_link', x, y, yaw, 10.0, 0.0))

    def settle(self, commands, timeout=5.0):
        return spin_until(self.executor, lambda: len(self.commands) >= commands, timeout)

    def report(self, commands_sent, timeout=5.0):
        """The first of the tracker's /diagnostics statuses that counts ``commands_sent``
        commands (waited for): a report published before the last message was handled may
        still arrive after that message's command."""
        def found():
            return status_with(self.diagnostics, 'commands_sent', str(commands_sent))
        assert spin_until(self.executor, lambda: found() is not None, timeout), \
            f'no report of {commands_sent} commands'
        return found()

    def destroy(self):
        self.executor.shutdown()
        self.tracker.destroy_node()
        self.peer.destroy_node()


def test_command_matches_table_law_and_echoes_stamp(ros_context):
    h = Harness(ros_context)
    try:
        h.send_observation(0.0, 0.0)
        assert spin_until(h.executor, lambda: h.tracker.controller.target is not None)
        stamp = h.now()
        h.send_odom(-60.0, 5.0, 1.2, stamp=stamp)
        assert h.settle(1)
        cmd = h.commands[-1]
        table, _ = load_default_tracking_table()
        r, phi = relative_state(-60.0, 5.0, 1.2, 0.0, 0.0)
        expected = float(TrackingLaw(table, 'linear').command(r, phi)[0])
        assert cmd.twist.angular.z == pytest.approx(expected, abs=1e-12)
        assert cmd.twist.linear.x == 10.0
        assert cmd.header.stamp == seconds_to_stamp(stamp)
        assert cmd.header.frame_id == 'base_link'
    finally:
        h.destroy()


def test_bad_inputs_are_dropped_counted_and_never_commanded(ros_context):
    h = Harness(ros_context, [Parameter('diagnostics_period', value=0.1)])
    try:
        now = h.now()
        h.send_observation(0.0, 0.0, stamp=now)
        assert spin_until(h.executor, lambda: h.tracker.controller.target == (0.0, 0.0))
        # observations: NaN, wrong frame, stale, out of order -> the target must not move
        h.send_observation(math.nan, 1.0)
        h.send_observation(5.0, 5.0, frame='odom')
        h.send_observation(5.0, 5.0, stamp=now - 30.0)
        h.send_observation(5.0, 5.0, stamp=now - 1e-3)
        gate = h.tracker.observation_gate
        assert spin_until(h.executor, lambda: sum(gate.rejected.values()) == 4)
        assert h.tracker.controller.target == (0.0, 0.0)
        # odometry: NaN position, inf yaw via NaN quaternion, stale, wrong frame -> no command;
        # one at a time: the tracker keeps the newest odometry only (a burst is overwritten)
        bad = make_odometry(seconds_to_stamp(h.now()), 'map', 'base_link', 0.0, 0.0, 0.0, 10.0, 0.0)
        bad.pose.pose.orientation.w = math.inf
        for i, send in enumerate([lambda: h.send_odom(math.nan, 0.0, 0.0),
                                  lambda: h.odom.publish(bad),
                                  lambda: h.send_odom(-50.0, 0.0, 0.0, stamp=h.now() - 30.0),
                                  lambda: h.send_odom(-50.0, 0.0, 0.0, frame='odom')]):
            send()
            assert spin_until(h.executor,
                              lambda: sum(h.tracker.odom_gate.rejected.values()) == i + 1)
        assert h.commands == []
        # then a good message is served normally
        h.send_odom(-50.0, 0.0, 0.0)
        assert h.settle(1)
        assert all(math.isfinite(c.twist.angular.z) for c in h.commands)
        values = {kv.key: kv.value for kv in h.report(commands_sent=1).values}
        assert values['observation_dropped_not_finite'] == '1'
        assert values['observation_dropped_wrong_frame'] == '1'
        assert values['observation_dropped_stale'] == '1'
        assert values['observation_dropped_out_of_order'] == '1'
        assert int(values['odom_dropped_not_finite']) == 2
        assert values['odom_dropped_stale'] == '1'
        assert values['odom_dropped_wrong_frame'] == '1'
        assert values['commands_sent'] == '1'
    finally:
        h.destroy()


def test_outside_table_domain_commands_fallback_and_warns(ros_context):
    h = Harness(ros_context, [Parameter('diagnostics_period', value=0.1)])
    try:
        h.send_observation(0.0, 0.0)
        assert spin_until(h.executor, lambda: h.tracker.controller.target is not None)
        # 500 m away, target 0.1 rad to the left of the heading: turn left (u > 0)
        yaw = -0.1
        h.send_odom(-500.0, 0.0, yaw)
        assert h.settle(1)
        assert 0.0 < h.commands[-1].twist.angular.z <= 1.0
        status = h.report(commands_sent=1)
        assert status.level == b'\x01'  # WARN
        assert 'approach' in status.message
    finally:
        h.destroy()


def test_plain_twist_option(ros_context):
    h = Harness(ros_context, [Parameter('stamped_cmd_vel', value=False)], stamped=False)
    try:
        h.send_observation(0.0, 0.0)
        assert spin_until(h.executor, lambda: h.tracker.controller.target is not None)
        h.send_odom(-50.0, 0.0, 0.0)
        assert h.settle(1)
        assert isinstance(h.commands[-1], Twist)
    finally:
        h.destroy()


@pytest.mark.parametrize('override, name', [
    ('nominal_distance:=5.0', 'nominal_distance'),   # inside the smallest turn: no table
    ('recovery_rate:=0.5', 'recovery_rate'),         # a continuous table has no recovery
    ('update_rule:=self_triggered', 'update_rule'),  # with a loss table
    ('interpolation:=cubic', 'interpolation'),
    ('max_observation_age:=-1.0', 'max_observation_age'),
    ('policy_table:=/nonexistent/table.npz', 'policy_table'),
    ('policy_table:=builtin:no_such_table', 'policy_table'),
    ('tau_clock:=gps', 'tau_clock'),
])
def test_invalid_parameter_stops_startup_naming_it(override, name, ros_domain_env):
    loss = ['-p', 'policy_table:=builtin:observation_loss_0.05_0.5'] \
        if override.startswith('update_rule') else []
    proc = subprocess.run([sys.executable, '-m', 'sdc_guidance.nodes.tracker', '--ros-args',
                           '-p', override, *loss], env=ros_domain_env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 2
    assert f"parameter '{name}'" in proc.stderr


def test_parameter_error_in_process(ros_context):
    with pytest.raises(ParameterError, match="'interpolation'"):
        TrackerNode(context=ros_context,
                    parameter_overrides=[Parameter('interpolation', value='spline')])


@pytest.mark.parametrize('clock', ['stamps', 'node'])
def test_loss_table_reads_tau_since_last_sighting(ros_context, loss_tables, clock):
    """With an observation-loss table the command is u(r, phi, tau) with (r, phi) measured to
    the last sighting and tau the time since it, on the configured clock; a new sighting
    resets tau to 0; diagnostics publish tau and the regime."""
    from sdc_guidance.policy.defaults import builtin_table_path
    name = 'observation_loss_0.01_0.1'
    law = TrackingLaw(loss_tables[name], 'linear')
    h = Harness(ros_context, [Parameter('policy_table', value=f'builtin:{name}'),
                              Parameter('tau_clock', value=clock),
                              Parameter('max_observation_age', value=30.0),
                              Parameter('diagnostics_period', value=0.05)])
    try:
        assert h.tracker.table_path == builtin_table_path(name)
        # a sighting 12.5 s old on arrival (accepted: younger than max_observation_age)
        seen = h.now() - 12.5
        h.send_observation(0.0, 0.0, stamp=seen)
        assert spin_until(h.executor, lambda: h.tracker.controller.target is not None)
        h.send_odom(-40.0, 0.0, -2.0, stamp=seen + 12.5)
        assert h.settle(1)
        # tau is how far the odometry is from the sighting: by stamps 12.5 s; by the node clock
        # the (small) wall time between the sighting's and the odometry's arrival
        tau = h.tracker.controller.last_state[2]
        if clock == 'stamps':
            assert tau == pytest.approx(12.5)
        else:
            assert 0.0 <= tau < 5.0
        r, phi = relative_state(-40.0, 0.0, -2.0, 0.0, 0.0)     # phi = 2 rad, r = 40 m
        assert h.commands[-1].twist.angular.z == pytest.approx(
            float(law.command(r, phi, tau)[0]), abs=1e-12)
        if clock == 'stamps':
            assert float(law.command(r, phi, tau)[0]) != float(law.command(r, phi, 0.0)[0])
            assert spin_until(h.executor, lambda: any(
                {kv.key: kv.value for kv in st.values}.get('target') ==
                'lost: anticipating policy' for d in h.diagnostics for st in d.status))
            again = h.now()
            h.send_observation(5.0, 0.0, stamp=again)           # found again: tau resets
            assert spin_until(h.executor, lambda: h.tracker.controller.target == (5.0, 0.0))
            h.send_odom(-40.0, 0.0, -2.0, stamp=again)
            assert h.settle(2)
            assert h.tracker.controller.last_state[2] == 0.0
    finally:
        h.destroy()


def _report(stamp: float, target=None) -> PoseArray:
    """A detector's report at ``stamp``: the target's pose, or no pose (not seen)."""
    msg = PoseArray()
    msg.header.stamp, msg.header.frame_id = seconds_to_stamp(stamp), 'map'
    if target is not None:
        pose = Pose()
        pose.position.x, pose.position.y = target
        msg.poses.append(pose)
    return msg


@pytest.mark.parametrize('pair', [True, False])
def test_pair_observations_answers_odometry_with_the_report_of_its_stamp(ros_context, pair):
    """Lockstep over DDS (pair_observations): an odometry message that overtook its step's
    report is held until that report comes -- or a newer odometry message, which answers it
    with what is known -- never for a wall time.  Unpaired, odometry is answered at once."""
    table, _ = load_default_tracking_table()
    law = TrackingLaw(table, 'linear')

    def expected(target):
        return float(law.command(*relative_state(-60.0, 5.0, 1.2, *target))[0])

    h = Harness(ros_context, [Parameter('observation_type', value='pose_array'),
                              Parameter('pair_observations', value=pair),
                              Parameter('max_odom_age', value=30.0),
                              Parameter('max_observation_age', value=30.0)],
                observation=PoseArray)
    reports = h.obs
    try:
        # steps 50 ms apart from 1 s ago: none of them ahead of the node's clock (that would
        # read as a clock gone back, a new run)
        t = h.now() - 1.0
        reports.publish(_report(t, (0.0, 0.0)))
        assert spin_until(h.executor, lambda: h.tracker.controller.target is not None)
        h.send_odom(-60.0, 5.0, 1.2, stamp=t)
        assert h.settle(1)
        # step 2: the odometry comes before the report of its stamp
        t2 = t + 0.05
        h.send_odom(-60.0, 5.0, 1.2, stamp=t2)
        if pair:
            assert spin_until(h.executor, lambda: h.tracker.pending is not None)
            spin_until(h.executor, lambda: len(h.commands) > 1, timeout=0.5)
            assert len(h.commands) == 1                      # held, not answered
        else:
            assert h.settle(2)
            assert h.commands[-1].twist.angular.z == pytest.approx(expected((0.0, 0.0)),
                                                                   abs=1e-12)
        reports.publish(_report(t2, (8.0, -3.0)))
        assert spin_until(h.executor, lambda: h.tracker.controller.target == (8.0, -3.0))
        assert h.settle(2)
        waits = h.tracker.waits
        if not pair:
            assert waits == {'observation_waits': 0, 'observations_missed': 0,
                             'observations_late': 0}
            return
        assert h.commands[-1].twist.angular.z == pytest.approx(expected((8.0, -3.0)),
                                                               abs=1e-12)
        assert h.commands[-1].header.stamp == seconds_to_stamp(t2)
        assert waits == {'observation_waits': 1, 'observations_missed': 0,
                         'observations_late': 0}

        def overtaken(held: float, newer: float, answered: int) -> None:
            """Odometry at ``held`` is held for its report; odometry at ``newer`` answers
            it, ``answered`` commands in all."""
            h.send_odom(-60.0, 5.0, 1.2, stamp=held)
            assert spin_until(h.executor, lambda: h.tracker.pending is not None)
            h.send_odom(-60.0, 5.0, 1.2, stamp=newer)
            assert h.settle(answered)

        # step 3: its report never comes; the odometry of step 4 answers it with the last
        # sighting, then waits for its own report (not seen: an empty one)
        t3, t4 = t2 + 0.05, t2 + 0.1
        overtaken(t3, t4, 3)
        assert h.commands[-1].header.stamp == seconds_to_stamp(t3)
        assert h.commands[-1].twist.angular.z == pytest.approx(expected((8.0, -3.0)),
                                                               abs=1e-12)
        reports.publish(_report(t4))
        assert h.settle(4)
        assert h.commands[-1].header.stamp == seconds_to_stamp(t4)
        assert waits == {'observation_waits': 3, 'observations_missed': 1,
                         'observations_late': 0}
        # step 5 answered by step 6's odometry, then step 5's report: counted late, and
        # it does not release step 6, whose own report does
        t5, t6 = t4 + 0.05, t4 + 0.1
        overtaken(t5, t6, 5)
        reports.publish(_report(t5, (1.0, 1.0)))
        assert spin_until(h.executor, lambda: waits['observations_late'] == 1)
        assert len(h.commands) == 5 and h.tracker.pending is not None
        reports.publish(_report(t6, (1.0, 1.0)))
        assert h.settle(6)
        assert h.commands[-1].twist.angular.z == pytest.approx(expected((1.0, 1.0)),
                                                               abs=1e-12)
        assert waits == {'observation_waits': 5, 'observations_missed': 2,
                         'observations_late': 1}
    finally:
        h.destroy()


def test_pair_observations_needs_per_step_reports(ros_context):
    with pytest.raises(ParameterError, match="'pair_observations': needs observation_type"):
        TrackerNode(context=ros_context,
                    parameter_overrides=[Parameter('pair_observations', value=True)])


def test_diagnostics_keep_a_history_a_lockstep_run_can_repair(ros_context):
    """A lockstep run publishes a report per simulated second in a fraction of a wall second;
    a report lost in transit is resent only while still in the writer's history, after its
    next heartbeat (3 s), so every node's /diagnostics keeps DIAGNOSTICS_HISTORY reports."""
    import ast
    import pathlib

    import sdc_guidance.nodes as nodes
    from sdc_guidance.nodes.messages import DIAGNOSTICS_HISTORY

    h = Harness(ros_context)
    try:
        assert h.tracker.diag_pub.qos_profile.depth == DIAGNOSTICS_HISTORY
    finally:
        h.destroy()
    # and every node creates its /diagnostics publisher with diagnostics_qos()
    found = {}
    for path in pathlib.Path(nodes.__file__).parent.glob('*.py'):
        for call in ast.walk(ast.parse(path.read_text())):
            if (isinstance(call, ast.Call) and getattr(call.func, 'attr', '') == 'create_publisher'
                    and call.args and getattr(call.args[0], 'id', '') == 'DiagnosticArray'):
                qos = call.args[2]
                found[path.stem] = isinstance(qos, ast.Call) and qos.func.id == 'diagnostics_qos'
    # the four lockstep sources through their base (nodes/clock_source.py)
    assert found == dict.fromkeys(('clock_source', 'tracker', 'wind_guidance',
                                   'formation_agent', 'self_trigger'), True), found
    from sdc_guidance.nodes.clock_source import ClockSource
    from sdc_guidance.nodes.replay import ReplayNode
    from sdc_guidance.nodes.sampled_plant import SampledPlantNode
    from sdc_guidance.nodes.simulator import SimulatorNode
    from sdc_guidance.nodes.team_simulator import TeamSimulatorNode
    assert all(issubclass(source, ClockSource) for source in (
        ReplayNode, SampledPlantNode, SimulatorNode, TeamSimulatorNode))
