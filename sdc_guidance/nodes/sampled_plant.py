"""`sampled_plant` node: the §7.5 plants (linear system, wheeled cart) served sample by sample.

Publishes   /clock, state (sensor_msgs/JointState, only when asked), /diagnostics
Subscribes  control (sensor_msgs/JointState, effort = the input to hold), sample_request
            (std_msgs/Empty), self_trigger/next_update (builtin_interfaces/Time)

The plant owns sim time and runs in lockstep with the controller, so a run depends on its seed
only:

1. at t_0 = 0 it publishes the first sample x(0) (the controller's first update);
2. it waits (wall-time bounded) for the ``control`` stamped with that sample's time, and for a
   schedule on ``next_update`` later than it;
3. it holds the input and integrates the SDE with Euler-Maruyama steps of ``step`` up to
   exactly the scheduled time (the last step is shortened to land on it; time is kept in
   integer nanoseconds), publishing /clock every ``clock_period`` and at that time;
4. it waits there for ``sample_request`` (std_msgs/Empty: "sample now") and answers with the
   state at its current time, which is then exactly the scheduled time; back to 2.

A request that arrives while it waits for a control is answered at once (the controller dropped
a sample and asks again).  Without an answer within ``lockstep_timeout`` it counts a timeout,
keeps the held input and samples again ``timeout_hold`` s later.  The run ends at ``duration``.
The physics is :class:`sdc_guidance.trigger.examples.SampledPlant`, built by
:func:`~sdc_guidance.trigger.examples.make_plant`;
:func:`sdc_guidance.app.self_trigger_demo.replay_run`
repeats a run off-line with the same steps, so a recorded run can be checked sample by sample.
"""
from __future__ import annotations

import math
import sys

import numpy as np
from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty

from sdc_guidance import contract
from sdc_guidance.nodes.clock_source import ClockSource
from sdc_guidance.nodes.messages import contract_qos, ns_to_stamp
from sdc_guidance.nodes.parameters import ParameterError, Spec
from sdc_guidance.nodes.qos import input_qos, qos_spec
from sdc_guidance.nodes.process import run_node
from sdc_guidance.nodes.spin import running, spin_until
from sdc_guidance.nodes.start_gate import parse_required_subscribers
from sdc_guidance.stamps import NS_PER_S, seconds_to_ns, stamp_to_ns
from sdc_guidance.trigger.examples import EXAMPLES, example, make_plant

#: -1 in these parameters means "the dissertation's value for `system`".
EXAMPLE_VALUE = -1.0

# A run's scenario is fixed at start-up (read-only); the lockstep wait and the hold after a
# timeout apply live.
PARAMETERS = (
    Spec('system', 'cart', "'linear' (Tabuada's system, §7.5.1) or 'cart' (eq. 7.52)",
         choices=EXAMPLES, read_only=True),
    Spec('sigma', EXAMPLE_VALUE, "constant noise intensity sigma; -1 = the dissertation's (linear "
         '0.1, cart 0.4)', low=EXAMPLE_VALUE, read_only=True),
    Spec('sigma_x', EXAMPLE_VALUE, 'linear: state-proportional noise sigma_x; -1 = 0.1',
         low=EXAMPLE_VALUE, read_only=True),
    Spec('initial_state', [0.0], 'x(0); [0.0] (one value) = a random direction (seeded) of '
         'norm initial_norm', read_only=True),
    Spec('initial_norm', 5.0, '|x(0)| when initial_state is not given', low=0.0, read_only=True),
    Spec('step', 1e-3, 'Euler-Maruyama step, s; keep it far below the shortest tau_i '
         '(cart ~0.02 s; the linear system needs ~2e-5 s)', low=0.0, high=1.0, low_open=True,
         read_only=True, unit='s'),
    Spec('clock_period', 0.01, 'sim time between /clock messages while integrating, s',
         low=0.0, low_open=True, read_only=True, unit='s'),
    Spec('duration', 10.0, 'simulated time to run, s', low=0.0, low_open=True, read_only=True,
         unit='s'),
    Spec('lockstep_timeout', 2.0, 'wall time to wait for a control, a schedule or a request, '
         's', low=0.0, low_open=True, unit='s'),
    Spec('timeout_hold', 0.1, 'after a timeout, hold the input this long and sample again, s',
         low=0.0, low_open=True, unit='s'),
    Spec('required_subscribers', [f'{contract.STATE}=1'], "start once each 'topic=count' has "
         'that many subscribers (e.g. the controller and a recorder)', read_only=True),
    Spec('start_triggers', [contract.SELF_TRIGGER_READY], 'also wait for True on each of these '
         "latched std_msgs/Bool topics; [''] = none", read_only=True),
    Spec('start_timeout', 30.0, 'wall time to wait for them, s', low=0.0, low_open=True,
         read_only=True, unit='s'),
    Spec('transient_local', False, 'subscribe control and next_update transient-local (the '
         'controller must publish them transient-local)', read_only=True),
    Spec('frame_id', '', 'header.frame_id of the published state', read_only=True),
    Spec('seed', 1, 'random seed (initial direction, Wiener increments)', low=0, read_only=True),
    qos_spec(),
)


class SampledPlantNode(ClockSource):
    """ROS adapter around :class:`SampledPlant`."""

    source = 'the plant'

    def __init__(self, **kwargs):
        super().__init__('sampled_plant', PARAMETERS, **kwargs)
        p = self.params
        overrides = {k: p[k] for k in ('sigma', 'sigma_x') if p[k] != EXAMPLE_VALUE}
        self.example = ex = example(p['system'], **overrides)
        n = len(ex.state_names)
        if len(p['initial_state']) not in (1, n):
            raise ParameterError(f"parameter 'initial_state' needs {n} values (or one for a "
                                 f"random direction), got {len(p['initial_state'])}")
        self.plant = make_plant(ex, p['step'], p['seed'], p['initial_norm'],
                                p['initial_state'] if len(p['initial_state']) == n else None)
        self._clock_ns = max(1, seconds_to_ns(p['clock_period']))
        self._end_ns = seconds_to_ns(p['duration'])

        qos = contract_qos()
        in_qos = input_qos(p['qos'], p['transient_local'])
        self.state_pub = self.create_publisher(JointState, contract.STATE, qos)
        self.control_sub = self.create_subscription(JointState, contract.CONTROL,
                                                    self.on_control, in_qos)
        self.schedule_sub = self.create_subscription(Time, 'self_trigger/next_update',
                                                     self.on_schedule, in_qos)
        self.request_sub = self.create_subscription(Empty, contract.SAMPLE_REQUEST,
                                                    self.on_request, input_qos(p['qos']))
        self.make_start_gate(
            parse_required_subscribers(p['required_subscribers']),
            {contract.CLOCK: self.clock_pub, contract.STATE: self.state_pub},
            {'control': self.control_sub, 'sample_request': self.request_sub,
             'next_update': self.schedule_sub})
        self.sample_ns = None         # time of the last published sample, ns
        self.answered = False         # its control arrived
        self.schedule_ns = None       # latest schedule later than the last sample, ns
        self.requested = False
        self.counts = {'samples': 0, 'controls': 0, 'requests': 0, 'lockstep_timeouts': 0,
                       'controls_dropped_not_finite': 0, 'controls_dropped_bad_shape': 0,
                       'controls_dropped_stale': 0, 'inputs_dropped_earlier_run': 0}

    # ---- inputs -------------------------------------------------------------------------------
    def on_control(self, msg: JointState, info) -> None:
        if self.start_gate.earlier_run(info):
            self.counts['inputs_dropped_earlier_run'] += 1
            return
        values = tuple(msg.effort)
        if len(values) != len(self.example.input_names):
            self.counts['controls_dropped_bad_shape'] += 1
            return
        if not all(math.isfinite(v) for v in values):
            self.counts['controls_dropped_not_finite'] += 1
            return
        stamp = stamp_to_ns(msg.header.stamp)
        if self.sample_ns is None or stamp != self.sample_ns:
            # an answer to another sample (e.g. replayed by a transient-local writer)
            self.counts['controls_dropped_stale'] += 1
            return
        self.plant.hold(values)
        self.answered = True
        self.counts['controls'] += 1

    def on_schedule(self, msg: Time, info) -> None:
        # a schedule carries no stamp: only when it was written tells an earlier run's apart
        if self.start_gate.earlier_run(info):
            self.counts['inputs_dropped_earlier_run'] += 1
            return
        t = stamp_to_ns(msg)
        if self.sample_ns is not None and t > self.sample_ns:
            self.schedule_ns = t

    def on_request(self, msg: Empty) -> None:
        self.requested = True
        self.counts['requests'] += 1

    # ---- outputs ------------------------------------------------------------------------------
    def publish_clock(self) -> None:
        t = self.plant.time_ns
        self.clock_pub.publish(Clock(clock=ns_to_stamp(t)))

    def publish_sample(self) -> None:
        t = self.plant.time_ns
        msg = JointState()
        msg.header.stamp = ns_to_stamp(t)
        msg.header.frame_id = self.params['frame_id']
        msg.name = list(self.example.state_names)
        msg.position = [float(v) for v in self.plant.state]
        self.sample_ns, self.answered, self.schedule_ns, self.requested = t, False, None, False
        self.state_pub.publish(msg)
        self.counts['samples'] += 1

    def publish_diagnostics(self, run_complete: bool = False) -> None:
        """The counters on /diagnostics; ``run_complete`` marks the report at the end of
        the run."""
        values = dict(self.counts, sim_time=self.plant.time, state_norm=float(
            np.linalg.norm(self.plant.state)), steps=self.plant.steps,
            run_complete=run_complete)
        self.publish_counters(self.clock_msg_stamp(), 'sampled plant', values)

    def clock_msg_stamp(self) -> Time:
        t = self.plant.time_ns
        return ns_to_stamp(t)

    # ---- main loop ----------------------------------------------------------------------------
    def spin_until(self, predicate) -> bool:
        """Spin until ``predicate()``; False after ``lockstep_timeout`` of wall time."""
        return spin_until(self, predicate, self.params['lockstep_timeout'])

    def run(self) -> None:
        p = self.params
        self.start_gate.wait()
        self.get_logger().info(f'{p["system"]} plant, |x(0)| = '
                               f'{np.linalg.norm(self.plant.state):.4g}, {p["duration"]:g} s, '
                               f'step {p["step"]:g} s')
        self.publish_clock()
        self.publish_sample()
        next_diag = 0
        while running(self) and self.plant.time_ns < self._end_ns:
            # the controller answers the sample with a control and a schedule; a request
            # instead means it dropped the sample and asks again
            ok = self.spin_until(lambda: (self.answered and self.schedule_ns is not None)
                                 or self.requested)
            if not running(self):
                return
            if self.requested and not self.answered:
                self.publish_sample()
                continue
            if not ok:
                self.counts['lockstep_timeouts'] += 1
                target = self.plant.time_ns + seconds_to_ns(p['timeout_hold'])
            else:
                target = self.schedule_ns
            target = min(target, self._end_ns)
            # integrate to exactly the scheduled time with the same steps as
            # SampledPlant.advance_to (so a run can be replayed off-line), publishing /clock
            # once per clock_period on the way and at the scheduled time
            step_ns = self.plant.step_ns
            while self.plant.time_ns < target:
                before = self.plant.time_ns // self._clock_ns
                self.plant.advance_step(min(step_ns, target - self.plant.time_ns))
                if self.plant.time_ns // self._clock_ns != before or \
                        self.plant.time_ns == target:
                    self.publish_clock()
                if self.plant.time_ns >= next_diag:
                    self.publish_diagnostics()
                    next_diag = self.plant.time_ns + NS_PER_S
            if self.plant.time_ns >= self._end_ns:
                break
            if ok and not self.spin_until(lambda: self.requested):
                self.counts['lockstep_timeouts'] += 1
            if not running(self):
                return
            self.publish_sample()
        self.publish_diagnostics(run_complete=True)

    def shutdown_report(self) -> str:
        return ', '.join(f'{k}={v}' for k, v in self.counts.items()) + \
            f', steps={self.plant.steps}, sim_time={self.plant.time:.6f}'


def main(args=None) -> int:
    return run_node(SampledPlantNode, args, drive=SampledPlantNode.run)


if __name__ == '__main__':
    sys.exit(main())
