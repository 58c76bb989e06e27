"""`team_simulator` node: N noisy unicycles (6.1), each in its own namespace.

Publishes   /clock, <prefix><i>/odom (nav_msgs/Odometry) for i = 0 … N − 1, /diagnostics
Subscribes  <prefix><i>/cmd_vel (TwistStamped: angular.z turn rate, linear.x the speed to
            reach by the end of the step)

Lockstep (always): publish every agent's odometry stamped t_k, wait (wall-time bounded,
counted) for every agent's command stamped t_k, then step all agents by Euler–Maruyama with
the model's noise σ_θ, σ_v:  θ += Δt ω + σ_θ √Δt ξ,  v = v_cmd + σ_v √Δt ξ,  position by the
old heading and speed — the same discretisation as :mod:`sdc_guidance.sim.team_run`.  An agent
whose command does not come keeps its turn rate and speed.  Initial positions are seeded
random (:func:`sdc_guidance.sim.team_run.random_starts`).
"""
from __future__ import annotations

import math
import sys
from functools import partial

import numpy as np
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock

from sdc_guidance import contract
from sdc_guidance.models.team import team_distances
from sdc_guidance.nodes.clock_source import ClockSource
from sdc_guidance.nodes.messages import (contract_qos, make_odometry, seconds_to_stamp,
                                         stamp_to_seconds)
from sdc_guidance.nodes.parameters import Spec
from sdc_guidance.nodes.qos import input_qos, qos_spec
from sdc_guidance.nodes.process import run_node
from sdc_guidance.nodes.spin import running, spin_until
from sdc_guidance.sim.team_run import random_starts

# A run's scenario is fixed at start-up (read-only); the lockstep wait applies live.
PARAMETERS = (
    Spec('agents', 5, 'number of unicycles N', low=1, high=64, read_only=True),
    Spec('namespace_prefix', 'agent', 'agent i lives in namespace <prefix><i>', read_only=True),
    Spec('step', 0.1, 'simulated time per step, s', low=0.0, high=10.0, low_open=True,
         read_only=True, unit='s'),
    Spec('duration', 40.0, 'simulated time to run, s', low=0.0, low_open=True, read_only=True,
         unit='s'),
    Spec('sigma_theta', 0.1, 'heading noise σ_θ, rad/√s', low=0.0, read_only=True),
    Spec('sigma_v', 0.1, 'speed noise σ_v, m/s/√s', low=0.0, read_only=True),
    Spec('speed', 2.5, 'common initial speed, m/s', low=0.0, read_only=True, unit='m/s'),
    Spec('half_width', 10.0, 'initial positions uniform in a square of this half-width, m',
         low=0.0, low_open=True, read_only=True, unit='m'),
    Spec('min_separation', 2.0, 'initial pairwise distance at least this, m', low=0.0,
         read_only=True, unit='m'),
    Spec('heading_spread', 45.0, 'initial headings within ± this of a random direction, deg',
         low=0.0, high=180.0, read_only=True),
    Spec('seed', 1, 'random seed (initial states, noise)', low=0, read_only=True),
    Spec('lockstep_timeout', 5.0, 'wall time to wait for all commands of a step, s', low=0.0,
         low_open=True, unit='s'),
    Spec('odom_subscribers', 0, 'start once every odom has this many subscribers '
         '(0 = N: the agent and its N − 1 neighbours)', low=0, read_only=True),
    Spec('start_triggers', [''], "also wait for True on these latched std_msgs/Bool topics "
         "(e.g. ['recorder/ready']); every agent's formation_agent/ready is always waited for",
         read_only=True),
    Spec('start_timeout', 60.0, 'wall time to wait for them, s', low=0.0, low_open=True,
         read_only=True, unit='s'),
    Spec('transient_local', False, 'subscribe cmd_vel transient-local (the agents must publish '
         'so: their transient_local)', read_only=True),
    Spec('frame_id', 'map', 'world frame', read_only=True),
    qos_spec(),
)


class TeamSimulatorNode(ClockSource):
    source = 'the simulator'

    def __init__(self, **kwargs):
        super().__init__('team_simulator', PARAMETERS, **kwargs)
        p = self.params
        n = p['agents']
        self.names = [f'{p["namespace_prefix"]}{i}' for i in range(n)]
        rng = np.random.default_rng(p['seed'])
        self.team = random_starts(1, n, rng, p['speed'], p['half_width'], p['min_separation'],
                                  math.radians(p['heading_spread']))[0]
        self.rng = rng
        self.time = 0.0
        self.turn = np.zeros(n)
        self.speed_cmd = self.team[:, 3].copy()
        self.fresh = np.zeros(n, bool)
        qos = contract_qos()
        self.odom_pubs = [self.create_publisher(Odometry, f'/{a}/{contract.ODOM}', qos)
                          for a in self.names]
        self.cmd_subs = [self.create_subscription(TwistStamped, f'/{a}/{contract.CMD_VEL}',
                                                  partial(self.on_command, i),
                                                  input_qos(p['qos'], p['transient_local']))
                         for i, a in enumerate(self.names)]
        need = p['odom_subscribers'] or n
        odom_topics = [f'/{a}/{contract.ODOM}' for a in self.names]
        self.make_start_gate(
            {t: need for t in odom_topics}, dict(zip(odom_topics, self.odom_pubs)),
            {f'{a}/{contract.CMD_VEL}': sub for a, sub in zip(self.names, self.cmd_subs)},
            [f'/{a}/{contract.FORMATION_AGENT_READY}' for a in self.names])
        self.counts = {'steps': 0, 'commands': 0, 'lockstep_timeouts': 0,
                       'missing_commands': 0, 'commands_dropped_not_finite': 0,
                       'commands_dropped_stale': 0, 'commands_dropped_ahead': 0,
                       'commands_dropped_earlier_run': 0}
        self.min_distance = math.inf

    def on_command(self, i: int, msg: TwistStamped, info) -> None:
        if self.start_gate.earlier_run(info):
            self.counts['commands_dropped_earlier_run'] += 1
            return
        w, v = msg.twist.angular.z, msg.twist.linear.x
        if not (math.isfinite(w) and math.isfinite(v)):
            self.counts['commands_dropped_not_finite'] += 1
            return
        stamp = stamp_to_seconds(msg.header.stamp)
        if stamp < self.time - 1e-9:
            self.counts['commands_dropped_stale'] += 1
            return
        if stamp > self.time + 1e-9:
            self.counts['commands_dropped_ahead'] += 1   # answers no state it has published
            return
        self.turn[i], self.speed_cmd[i] = w, v
        self.fresh[i] = True
        self.counts['commands'] += 1

    def publish_state(self) -> None:
        stamp = seconds_to_stamp(self.time)
        self.clock_pub.publish(Clock(clock=stamp))
        for i, pub in enumerate(self.odom_pubs):
            x, y, th, v = self.team[i]
            pub.publish(make_odometry(stamp, self.params['frame_id'], f'{self.names[i]}/base_link',
                                      x, y, th, v, float(self.turn[i])))
        r = team_distances(self.team)
        np.fill_diagonal(r, np.inf)
        self.min_distance = min(self.min_distance, float(r.min()))

    def publish_diagnostics(self, run_complete: bool = False) -> None:
        """The counters on /diagnostics; ``run_complete`` marks the report after the last
        step."""
        self.publish_counters(seconds_to_stamp(self.time), 'team simulation',
                              dict(self.counts, sim_time=self.time,
                                   min_distance=self.min_distance, run_complete=run_complete))

    def wait_for_commands(self) -> None:
        if not spin_until(self, lambda: self.fresh.all(), self.params['lockstep_timeout']) \
                and running(self):
            self.counts['lockstep_timeouts'] += 1
            self.counts['missing_commands'] += int((~self.fresh).sum())

    def step(self) -> None:
        p = self.params
        dt = p['step']
        w = self.rng.standard_normal((len(self.names), 2)) * np.sqrt(dt) * \
            np.array([p['sigma_theta'], p['sigma_v']])
        x, y, th, v = (self.team[:, i].copy() for i in range(4))
        self.team[:, 0] = x + dt * v * np.cos(th)
        self.team[:, 1] = y + dt * v * np.sin(th)
        self.team[:, 2] = th + dt * self.turn + w[:, 0]
        self.team[:, 3] = self.speed_cmd + w[:, 1]
        self.time = (self.counts['steps'] + 1) * dt
        self.counts['steps'] += 1

    def run(self) -> None:
        p = self.params
        self.start_gate.wait()
        self.get_logger().info(f'simulating {len(self.names)} unicycles for {p["duration"]:g} s')
        total = int(round(p['duration'] / p['step']))
        diag_every = max(1, int(round(1.0 / p['step'])))
        while running(self) and self.counts['steps'] < total:
            self.fresh[:] = False
            self.publish_state()
            if self.counts['steps'] % diag_every == 0:
                self.publish_diagnostics()
            self.wait_for_commands()
            self.step()
        if not running(self):
            return
        self.fresh[:] = False
        self.publish_state()
        self.publish_diagnostics(run_complete=True)
        self.wait_for_commands()

    def shutdown_report(self) -> str:
        return ', '.join(f'{k}={v}' for k, v in self.counts.items()) + \
            f', sim_time={self.time:.3f}, min_distance={self.min_distance:.3f}'


def main(args=None) -> int:
    return run_node(TeamSimulatorNode, args, drive=TeamSimulatorNode.run)


if __name__ == '__main__':
    sys.exit(main())
