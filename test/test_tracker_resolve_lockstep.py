"""A lockstep run whose standoff distance is changed mid-run equals its off-line twin.

The test plays the simulator over DDS (``/clock``, the sighting, then the odometry of each
step; it waits for the command stamped with it) against a tracker on sim time, with the
simulator's world (:class:`~sdc_guidance.sim.world.TrackingWorld`, built as
:func:`~sdc_guidance.sim.tracking_twin.tracking_twin_run` builds it).  At t = 5 s it sets
``nominal_distance`` 50 -> 35 through the parameter service and keeps stepping: every step
is answered while the child process solves; the new table commands from the documented
swap point (the first odometry stamped at or after the node-clock time the table was
ready), whose stamp the node reports (``table_since_ns``).  The twin, given that swap, then
reproduces every command bit for bit, and the vehicle circles at 35 m.
"""
import math
import time

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from ros_helpers import spin_until
from sdc_guidance.nodes.messages import make_odometry, seconds_to_stamp
from sdc_guidance.policy.defaults import load_default_tracking_table
from sdc_guidance.policy.store import TableStore
from sdc_guidance.policy.tracking_law import TrackingLaw
from sdc_guidance.sim.observation import AlwaysObserved
from sdc_guidance.sim.targets import BrownianTarget
from sdc_guidance.sim.tracking_twin import tracking_twin_run
from sdc_guidance.sim.world import TrackingWorld
from sdc_guidance.stamps import ns_to_seconds, seconds_on_stamp, seconds_to_ns
from test_parameters_live import ParameterClient
from test_tracker_node import Harness

STEP_S = 0.05
SEED = 3
CHANGE_AT_S = 5.0
#: simulated time after the swap: 30 s to settle on the new circle, 20 s measured
AFTER_SWAP_S = 50.0
MEASURED_S = 20.0
#: wall time, s, the child may take to solve (about 0.6 s alone; its steps run meanwhile, as
#: fast as the loop goes, so the steps it takes are no measure of it)
SOLVE_TIMEOUT_S = 120.0


@pytest.fixture
def store(tmp_path, monkeypatch):
    monkeypatch.setenv('SDC_GUIDANCE_TABLE_STORE', str(tmp_path / 'store'))
    return TableStore(str(tmp_path / 'store'))


class Lockstep:
    """The simulator's side of the loop, in the test's process."""

    def __init__(self, h: Harness, target_noise: float = 5.0):
        self.h = h
        self.clock = h.peer.create_publisher(Clock, '/clock', 10)
        assert spin_until(h.executor, lambda: self.clock.get_subscription_count() >= 1, 15.0)
        self.world = TrackingWorld(speed=10.0, max_turn_rate=1.0,
                                   target_model=BrownianTarget(target_noise), seed=SEED,
                                   vehicle_x=-80.0, vehicle_y=0.0, heading=1.5707963,
                                   observation=AlwaysObserved())
        self.turn_rate, self.distance, self.time = [], [], []

    def step(self) -> None:
        """Publish the state at t_k (each input waited for, so their order is the
        simulator's), take the command answering it, step the world."""
        h, w = self.h, self.world
        stamp = seconds_on_stamp(w.time)
        # the clock goes first (the tracker's node clock is /clock)
        for _ in range(3):
            self.clock.publish(Clock(clock=seconds_to_stamp(w.time)))
            if spin_until(h.executor, lambda: ns_to_seconds(
                    h.tracker.get_clock().now().nanoseconds) >= stamp - 1e-9, 2.0):
                break
        else:
            raise AssertionError(f'/clock {w.time} not seen')
        h.send_observation(w.target_x, w.target_y, stamp=w.time)
        c = h.tracker.controller
        assert spin_until(h.executor, lambda: c.target == (w.target_x, w.target_y) and
                          c.seen_at == stamp, 5.0), f'sighting at {w.time} not taken'
        before = len(h.commands)
        h.odom.publish(make_odometry(seconds_to_stamp(w.time), 'map', 'base_link',
                                     w.vehicle_x, w.vehicle_y, w.heading, 10.0, 0.0))
        assert h.settle(before + 1), f'the odometry at {w.time} s was not answered'
        command = h.commands[-1]
        assert abs(command.header.stamp.sec + command.header.stamp.nanosec * 1e-9
                   - stamp) < 1e-9
        u = command.twist.angular.z
        self.time.append(w.time)
        self.turn_rate.append(u)
        self.distance.append(math.hypot(w.target_x - w.vehicle_x, w.target_y - w.vehicle_y))
        w.step(u, STEP_S)


def test_a_standoff_change_in_lockstep_is_reproduced_by_the_twin(ros_context, store):
    h = Harness(ros_context, [Parameter('use_sim_time', value=True),
                              Parameter('diagnostics_period', value=1.0)])
    client = ParameterClient(ros_context, h.executor, 'tracker')
    try:
        loop = Lockstep(h)
        for _ in range(int(round(CHANGE_AT_S / STEP_S))):
            loop.step()
        result = client.set({'nominal_distance': 35.0})
        assert result.successful, result.reason
        assert h.tracker.tables.job is not None
        # every step answered (Lockstep.step asserts it) while the child solves
        steps_during = 0
        deadline = time.monotonic() + SOLVE_TIMEOUT_S     # wall time the child may take
        while h.tracker.tables.in_force.since_ns is None:
            assert time.monotonic() < deadline, 'no swap'
            loop.step()
            steps_during += 1
        assert steps_during >= 1
        swap_ns = h.tracker.tables.in_force.since_ns
        assert swap_ns == seconds_to_ns(loop.time[-1])          # at a step's odometry
        k = len(loop.time) - 1                                   # the swap step
        assert h.tracker.tables.report()['table_swaps'] == 1
        for _ in range(int(round(AFTER_SWAP_S / STEP_S))):
            loop.step()
        law35 = h.tracker.law
        assert law35.table.parameters['nominal_distance'] == 35.0

        table50, _ = load_default_tracking_table()
        law50 = TrackingLaw(table50, 'linear', 1.0)
        duration = (len(loop.time) - 1) * STEP_S
        twin = tracking_twin_run(law50, duration=duration, seed=SEED, step=STEP_S,
                                 swaps=[(swap_ns, law35, None)])
        differ = np.flatnonzero(twin.turn_rate != np.array(loop.turn_rate))
        assert differ.size == 0, (f'{differ.size} commands differ from step {differ[:5]} on '
                                  f'(swap at step {k}, {steps_during} steps during the solve)')
        # without the swap the twin differs from the swap on: the swap is what it reproduces
        fixed = tracking_twin_run(law50, duration=duration, seed=SEED, step=STEP_S)
        assert fixed.turn_rate[:k].tolist() == loop.turn_rate[:k]
        assert fixed.turn_rate[k:].tolist() != loop.turn_rate[k:]
        # it circles at 35 m: the mean distance of the last 20 s
        last = np.array(loop.distance[-int(round(MEASURED_S / STEP_S)):])
        assert abs(last.mean() - 35.0) < 3.0, last.mean()
        assert abs(fixed.distance[-last.size:].mean() - 50.0) < 3.0
    finally:
        client.destroy()
        h.destroy()


def test_adapt_to_target_in_lockstep_decides_as_the_twin_and_is_reproduced(ros_context,
                                                                           store):
    """A sigma = 1 target with ``adapt_to_target``: the node's watch decides at the same
    sighting and for the same sigma as the off-line twin's (the same TargetWatch on the same
    sightings), and with the reported swap the twin reproduces every command."""
    from sdc_guidance.sim.adaptive_twin import TableSource, adaptive_twin_run
    h = Harness(ros_context, [Parameter('use_sim_time', value=True),
                              Parameter('adapt_to_target', value=True)])
    try:
        loop = Lockstep(h, target_noise=1.0)
        decided = None
        deadline = time.monotonic() + SOLVE_TIMEOUT_S     # wall time the child may take
        while h.tracker.tables.in_force.since_ns is None:
            assert time.monotonic() < deadline, 'no swap'
            loop.step()
            if decided is None and h.tracker.tables.job is not None:
                decided = (seconds_to_ns(loop.time[-1]), h.tracker.params['target_noise'])
        swap_ns = h.tracker.tables.in_force.since_ns
        for _ in range(int(round(10.0 / STEP_S))):
            loop.step()
        assert h.tracker.noise.adaptations == 1 and decided is not None
        assert 0.75 <= decided[1] <= 1.25
        duration = (len(loop.time) - 1) * STEP_S
        # delay 0: the twin's table commands from its decision's own step
        twin = adaptive_twin_run(TableSource.shipped(), 1.0, duration=duration, seed=SEED)
        assert twin.swaps[0] == decided
        table50, _ = load_default_tracking_table()
        replay = tracking_twin_run(TrackingLaw(table50, 'linear', 1.0), duration=duration,
                                   seed=SEED, step=STEP_S, target_noise=1.0,
                                   swaps=[(swap_ns, h.tracker.law, None)])
        assert replay.turn_rate.tolist() == loop.turn_rate
    finally:
        h.destroy()
