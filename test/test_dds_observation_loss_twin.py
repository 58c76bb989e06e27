"""A lockstep run with observation loss equals its off-line twin, once the target input is
detector-style (``observation_type: pose_array``): the simulator reports at every step, with
no pose while the target is unseen, so the tracker waits for the report of each step and a
first sighting after a loss no longer races its odometry (with PointStamped, sent only while
seen, nothing announces it).  One run: the composed run's delivery is by protocol, so a
second run of the same seed repeats the same assertion (the demo repetitions of
bench/demo_repetition.py are the check against chance)."""

import numpy as np

from sdc_guidance.bag.reader import read_messages
from sdc_guidance.app.demo import run_demo
from sdc_guidance.sim.tracking_twin import twin_of_demo

DURATION_S = 20.0
#: seed 4: two losses and two recoveries in the first 20 s (112 of 401 steps unseen)
SIMULATOR = {'observation': 'exponential', 'loss_rate': 0.05, 'recovery_rate': 0.5,
             'seed': 4, 'observation_type': 'pose_array'}
TRACKER = {'observation_type': 'pose_array',
           'policy_table': 'builtin:observation_loss_0.05_0.5'}


def test_loss_run_is_its_offline_twin(tmp_path, loss_tables):
    summary = run_demo(str(tmp_path / 'runs'), duration=DURATION_S,
                       simulator_overrides=SIMULATOR, tracker_overrides=TRACKER)
    assert summary['lockstep_timeouts'] == 0
    summary['simulator_parameters'].update(SIMULATOR)
    summary['tracker_parameters'].update(TRACKER)
    twin = twin_of_demo(summary)
    commands = [m.twist.angular.z for _, _, m in read_messages(summary['bag'], ['/cmd_vel'])]
    assert len(commands) == int(round(DURATION_S / 0.05)) + 1
    assert commands == twin.turn_rate.tolist()
    # the scenario really loses the target, and no report was waited for in vain
    seen = np.array([len(m.poses) > 0 for _, _, m in
                     read_messages(summary['bag'], ['/target/observation'])])
    assert seen.size == len(commands) and 0 < (~seen).sum() < seen.size
    assert summary['observations_missed'] == 0
