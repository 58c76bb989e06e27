"""`simulator` node: a Dubins vehicle and a moving target, for closing the loop over ROS.

Publishes   /clock, odom (nav_msgs/Odometry), target/ground_truth (PointStamped, always),
            target/observation (PointStamped, only while the target is seen; or PoseStamped,
            or a PoseArray at every step, empty while unseen: ``observation_type``), /diagnostics
Subscribes  cmd_vel (geometry_msgs/TwistStamped, or Twist)

Lockstep mode (default): after publishing the state at t_k it waits (wall-time bounded) for the
command stamped t_k, then advances one step, so results do not depend on machine load and
the run goes as fast as the controller answers.  Otherwise it steps on a wall timer at
``real_time_factor``.  The physics is :class:`sdc_guidance.sim.world.TrackingWorld`.
"""
from __future__ import annotations

import math
import sys
import time

from geometry_msgs.msg import (Pose, PointStamped, PoseArray, PoseStamped, Twist, TwistStamped,
                               Vector3Stamped)
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock

from sdc_guidance import contract
from sdc_guidance.nodes.clock_source import ClockSource
from sdc_guidance.nodes.messages import (contract_qos, make_odometry, ready_signal_qos,
                                         seconds_to_stamp, stamp_to_seconds)
from sdc_guidance.nodes.parameters import Spec
from sdc_guidance.nodes.qos import input_qos, qos_spec
from sdc_guidance.nodes.process import run_node
from sdc_guidance.nodes.spin import running, spin_until
from sdc_guidance.nodes.start_gate import parse_required_subscribers
from sdc_guidance.sim.observation import OBSERVATION_PROCESSES, observation_process
from sdc_guidance.sim.targets import BrownianTarget, SinusoidalTarget, StationaryTarget
from sdc_guidance.sim.wind_world import WindWorld
from sdc_guidance.sim.world import TrackingWorld

# A run's scenario is fixed at start-up (read-only); the lockstep wait applies live.
PARAMETERS = (
    Spec('speed', 10.0, 'vehicle speed, m/s', low=0.0, low_open=True, read_only=True, unit='m/s'),
    Spec('max_turn_rate', 1.0, 'turn-rate bound, rad/s; commands are clipped to it',
         low=0.0, low_open=True, read_only=True, unit='rad/s'),
    Spec('step', 0.05, 'simulated time per step, s (command zero-order hold)',
         low=0.0, high=10.0, low_open=True, read_only=True, unit='s'),
    Spec('duration', 200.0, 'simulated time to run, s; 0 = until stopped', low=0.0,
         read_only=True, unit='s'),
    Spec('lockstep', True, 'wait for the command to each state before stepping', read_only=True),
    Spec('lockstep_timeout', 2.0, 'wall time to wait for that command, s; then hold the '
         'previous command', low=0.0, low_open=True, unit='s'),
    Spec('real_time_factor', 1.0, 'sim/wall speed when lockstep is false', low=0.0,
         low_open=True, read_only=True),
    Spec('required_subscribers', ['odom=1'], "start once each 'topic=count' has that many "
         'subscribers (e.g. the tracker and a recorder); cmd_vel counts include the simulator',
         read_only=True),
    Spec('start_triggers', [''], "also wait for True on each of these std_msgs/Bool topics "
         "(latched), e.g. ['recorder/ready', 'tracker/ready']; [''] = none", read_only=True),
    Spec('start_timeout', 30.0, 'wall time to wait for them, s', low=0.0, low_open=True,
         read_only=True, unit='s'),
    Spec('transient_local', False, 'subscribe cmd_vel transient-local, so a command sent before '
         "the controller's writer matched us is not lost (it must publish transient-local)",
         read_only=True),
    Spec('frame_id', 'map', 'world frame of odom and target topics', read_only=True),
    Spec('child_frame_id', 'base_link', 'vehicle body frame', read_only=True),
    Spec('stamped_cmd_vel', True, 'cmd_vel is TwistStamped (true) or plain Twist (false)',
         read_only=True),
    Spec('vehicle_x', -80.0, 'initial vehicle x, m', read_only=True, unit='m'),
    Spec('vehicle_y', 0.0, 'initial vehicle y, m', read_only=True, unit='m'),
    Spec('vehicle_heading', math.pi / 2, 'initial heading, rad (REP 103: CCW from x)',
         read_only=True, unit='rad'),
    Spec('target_model', 'brownian', 'target motion',
         choices=('brownian', 'sinusoidal', 'stationary'), read_only=True),
    Spec('target_noise', 5.0, 'Brownian target noise sigma, m/sqrt(s)', low=0.0, read_only=True,
         unit='m/sqrt(s)'),
    Spec('target_speed', 4.0, 'sinusoidal target speed, m/s', low=0.0, read_only=True, unit='m/s'),
    Spec('observation', 'always', "observation process; 'once' = seen at t = 0 only",
         choices=OBSERVATION_PROCESSES, read_only=True),
    Spec('loss_rate', 0.01, 'lambda_12: rate of losing the target, 1/s', low=0.0, read_only=True,
         unit='1/s'),
    Spec('recovery_rate', 0.1, 'lambda_21: rate of finding it again, 1/s', low=0.0,
         low_open=True, read_only=True, unit='1/s'),
    Spec('seen_duration', 10.0, 'alternating: seen period, s', low=0.0, low_open=True,
         read_only=True, unit='s'),
    Spec('unseen_duration', 5.0, 'alternating: unseen period, s', low=0.0, read_only=True,
         unit='s'),
    Spec('seed', 1, 'random seed (target motion, observation process, wind)', low=0,
         read_only=True),
    Spec('wind_model', 'none', "'none' = the tracking scenario; 'w1' (Brownian wind) or 'w2' "
         "(wind of known speed, diffusing direction) = fly to the goal in wind "
         '(dissertation ch. 5)',
         choices=('none', 'w1', 'w2'), read_only=True),
    Spec('goal_x', 0.0, 'wind scenario: goal x, m', read_only=True, unit='m'),
    Spec('goal_y', 0.0, 'wind scenario: goal y, m', read_only=True, unit='m'),
    Spec('target_radius', 0.1, 'wind scenario: radius delta of the target disc, m', low=0.0,
         low_open=True, read_only=True, unit='m'),
    Spec('wind_intensity', 0.1, 'W1: sigma_W, m/sqrt(s)', low=0.0, read_only=True,
         unit='m/sqrt(s)'),
    Spec('wind_speed', 0.5, 'W2: v_w, m/s', low=0.0, read_only=True, unit='m/s'),
    Spec('direction_intensity', 0.1, 'W2: sigma_theta, rad/sqrt(s)', low=0.0, read_only=True,
         unit='rad/sqrt(s)'),
    Spec('wind_direction', 0.0, 'W2: initial direction the wind blows toward, rad',
         read_only=True, unit='rad'),
    Spec('stop_at_goal', True, 'wind scenario: end the run when the vehicle enters the disc',
         read_only=True),
    Spec('observation_type', 'point', "message type of target/observation: 'point' "
         "(PointStamped) or 'pose' (PoseStamped), published while the target is seen; "
         "'pose_array' (PoseArray) at every step, empty while it is not (a lockstep tracker "
         'then knows at every step whether to wait)', choices=('point', 'pose', 'pose_array'),
         read_only=True),
    qos_spec(),
)


def build_world(p: dict) -> TrackingWorld | WindWorld:
    """The simulated scenario described by validated parameters."""
    if p['wind_model'] != 'none':
        return WindWorld(wind_model=p['wind_model'], speed=p['speed'],
                         max_turn_rate=p['max_turn_rate'], goal_x=p['goal_x'],
                         goal_y=p['goal_y'], target_radius=p['target_radius'],
                         wind_intensity=p['wind_intensity'], wind_speed=p['wind_speed'],
                         direction_intensity=p['direction_intensity'],
                         wind_direction=p['wind_direction'], seed=p['seed'],
                         vehicle_x=p['vehicle_x'], vehicle_y=p['vehicle_y'],
                         heading=p['vehicle_heading'])
    targets = {'brownian': lambda: BrownianTarget(p['target_noise']),
               'sinusoidal': lambda: SinusoidalTarget(speed=p['target_speed']),
               'stationary': StationaryTarget}
    return TrackingWorld(speed=p['speed'], max_turn_rate=p['max_turn_rate'],
                         target_model=targets[p['target_model']](),
                         observation=observation_process(
                             p['observation'], p['loss_rate'], p['recovery_rate'],
                             p['seen_duration'], p['unseen_duration']), seed=p['seed'],
                         vehicle_x=p['vehicle_x'], vehicle_y=p['vehicle_y'],
                         heading=p['vehicle_heading'])


class SimulatorNode(ClockSource):
    """ROS adapter around :class:`TrackingWorld`."""

    source = 'the simulator'

    def __init__(self, **kwargs):
        super().__init__('simulator', PARAMETERS, **kwargs)
        p = self.params
        self.world = build_world(p)
        qos = contract_qos()
        self.odom_pub = self.create_publisher(Odometry, contract.ODOM, qos)
        self.truth_pub = self.create_publisher(PointStamped, contract.GROUND_TRUTH, qos)
        self.obs_pub = self.create_publisher(
            {'point': PointStamped, 'pose': PoseStamped, 'pose_array': PoseArray}[
                p['observation_type']], contract.OBSERVATION, qos)
        self.wind_scenario = isinstance(self.world, WindWorld)
        if self.wind_scenario:
            # the goal is latched: a controller started later still learns it
            self.goal_pub = self.create_publisher(PointStamped, contract.GOAL,
                                                  ready_signal_qos())
            self.wind_pub = self.create_publisher(Vector3Stamped, contract.WIND, qos)
        cmd_type = TwistStamped if p['stamped_cmd_vel'] else Twist
        self.cmd_sub = self.create_subscription(cmd_type, contract.CMD_VEL, self.on_command,
                                                input_qos(p['qos'], p['transient_local']))
        own = {contract.CLOCK: self.clock_pub, contract.ODOM: self.odom_pub,
               contract.GROUND_TRUTH: self.truth_pub, contract.OBSERVATION: self.obs_pub}
        if self.wind_scenario:
            own.update({contract.GOAL: self.goal_pub, contract.WIND: self.wind_pub})
        # in lockstep the controller's cmd_vel must be matched, or the first command is lost
        self.make_start_gate(parse_required_subscribers(p['required_subscribers']), own,
                             {'cmd_vel': self.cmd_sub} if p['lockstep'] else {})

        self.turn_rate = 0.0              # held command, rad/s
        self.command_stamp = -math.inf    # stamp of the last accepted command, s
        self.fresh_command = False
        self.counts = {'steps': 0, 'commands': 0, 'lockstep_timeouts': 0,
                       'commands_dropped_not_finite': 0, 'commands_dropped_out_of_order': 0,
                       'commands_dropped_wrong_frame': 0, 'commands_dropped_ahead': 0,
                       'commands_dropped_earlier_run': 0, 'commands_clipped': 0}

    # ---- inputs -------------------------------------------------------------------------------
    def on_command(self, msg, info) -> None:
        if self.start_gate.earlier_run(info):
            self.counts['commands_dropped_earlier_run'] += 1
            return
        stamped = isinstance(msg, TwistStamped)
        twist = msg.twist if stamped else msg
        u = twist.angular.z
        if not math.isfinite(u) or not math.isfinite(twist.linear.x):
            self.counts['commands_dropped_not_finite'] += 1
            return
        if stamped and msg.header.frame_id not in ('', self.params['child_frame_id']):
            self.counts['commands_dropped_wrong_frame'] += 1
            return
        stamp = stamp_to_seconds(msg.header.stamp) if stamped else self.world.time
        if stamped and stamp > self.world.time + 1e-9:
            self.counts['commands_dropped_ahead'] += 1   # answers no state it has published
            return
        if stamped and stamp < self.command_stamp:
            self.counts['commands_dropped_out_of_order'] += 1
            return
        bound = self.params['max_turn_rate']
        if abs(u) > bound:
            self.counts['commands_clipped'] += 1
        self.turn_rate, self.command_stamp = min(max(u, -bound), bound), stamp
        self.counts['commands'] += 1
        if stamp >= self.world.time - 1e-9:
            self.fresh_command = True

    # ---- outputs ------------------------------------------------------------------------------
    def publish_state(self) -> None:
        w, p = self.world, self.params
        stamp = seconds_to_stamp(w.time)
        self.clock_pub.publish(Clock(clock=stamp))
        if self.wind_scenario:
            self.publish_wind_state(stamp)
            return
        truth = PointStamped()
        truth.header.stamp, truth.header.frame_id = stamp, p['frame_id']
        truth.point.x, truth.point.y = w.target_x, w.target_y
        self.truth_pub.publish(truth)
        kind = p['observation_type']
        if kind == 'pose_array':
            seen = PoseArray(header=truth.header)
            if w.seen:
                seen.poses = [_pose(truth)]
            self.obs_pub.publish(seen)
        elif w.seen:
            self.obs_pub.publish(truth if kind == 'point' else
                                 PoseStamped(header=truth.header, pose=_pose(truth)))
        # odometry last: the tracker answers each odometry message
        self.odom_pub.publish(make_odometry(stamp, p['frame_id'], p['child_frame_id'],
                                            w.vehicle_x, w.vehicle_y, w.heading, p['speed'],
                                            float(self.turn_rate)))

    def publish_wind_state(self, stamp) -> None:
        w, p = self.world, self.params
        if w.steps == 0:
            goal = PointStamped()
            goal.header.stamp, goal.header.frame_id = stamp, p['frame_id']
            goal.point.x, goal.point.y = w.goal_x, w.goal_y
            self.goal_pub.publish(goal)
        if w.wind_model == 'w2':
            wind = Vector3Stamped()
            wind.header.stamp, wind.header.frame_id = stamp, p['frame_id']
            wind.vector.x, wind.vector.y = w.wind_velocity
            self.wind_pub.publish(wind)
        self.odom_pub.publish(make_odometry(stamp, p['frame_id'], p['child_frame_id'],
                                            w.vehicle_x, w.vehicle_y, w.heading, p['speed'],
                                            float(self.turn_rate)))

    def publish_diagnostics(self, run_complete: bool = False) -> None:
        """The counters on /diagnostics; ``run_complete`` marks the report after the last
        step, without which a recording lacks the end of the run."""
        values = dict(self.counts, sim_time=self.world.time, target_seen=self.world.seen,
                      run_complete=run_complete)
        if self.wind_scenario:
            values.update(distance_to_goal=self.world.distance_to_goal,
                          arrived=self.world.arrived,
                          arrival_time=self.world.arrival_time
                          if self.world.arrived else math.nan)
        self.publish_counters(seconds_to_stamp(self.world.time), 'simulation', values)

    # ---- main loop ----------------------------------------------------------------------------
    def run(self) -> None:
        p = self.params
        self.start_gate.wait()
        scenario = (f'wind {p["wind_model"]}, goal ({p["goal_x"]:g}, {p["goal_y"]:g})'
                    if self.wind_scenario else
                    f'target {p["target_model"]}, observation {p["observation"]}')
        self.get_logger().info(f'simulating {p["duration"]:g} s, {scenario}, '
                               f'{"lockstep" if p["lockstep"] else "real time"}')
        total_steps = int(round(p['duration'] / p['step'])) if p['duration'] > 0 else None
        diag_every = max(1, int(round(1.0 / p['step'])))
        wall_start = time.monotonic()
        while running(self) and (total_steps is None or self.counts['steps'] < total_steps):
            if self.wind_scenario and self.world.arrived and p['stop_at_goal']:
                break
            self.fresh_command = False
            self.publish_state()
            if self.counts['steps'] % diag_every == 0:
                self.publish_diagnostics()
            if p['lockstep']:
                self.wait_for_command()
            else:
                next_step = (self.counts['steps'] + 1) * p['step'] / p['real_time_factor']
                target_wall = wall_start + next_step
                spin_until(self, None, target_wall - time.monotonic())
            self.world.step(self.turn_rate, p['step'])
            self.counts['steps'] += 1
        if not running(self):  # stopped (SIGINT/SIGTERM): no final state to publish
            return
        self.fresh_command = False
        self.publish_state()
        self.publish_diagnostics(run_complete=True)
        if p['lockstep']:
            # the controller answers the final state too; exiting before that would tear the
            # writers down while its inputs may still be in flight
            self.wait_for_command()

    def wait_for_command(self) -> None:
        if not spin_until(self, lambda: self.fresh_command, self.params['lockstep_timeout']) \
                and running(self):
            self.counts['lockstep_timeouts'] += 1

    def shutdown_report(self) -> str:
        report = ', '.join(f'{k}={v}' for k, v in self.counts.items()) + \
            f', sim_time={self.world.time:.3f}'
        if self.wind_scenario:
            arrival = self.world.arrival_time
            report += f', arrival_time={arrival:.3f}' if arrival is not None else \
                ', arrival_time=none'
        return report


def _pose(point: PointStamped) -> Pose:
    """The target's pose: its position, identity orientation (a point target has none)."""
    pose = Pose()
    pose.position.x, pose.position.y = point.point.x, point.point.y
    return pose


def main(args=None) -> int:
    return run_node(SimulatorNode, args, drive=SimulatorNode.run)


if __name__ == '__main__':
    sys.exit(main())
