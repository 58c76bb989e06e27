"""Five formation_agent processes, a team_simulator and a recorder over DDS (lockstep, sim time).

3 s of CUF from the seeded start: in the ROS-free core, CUF cuts the largest pentagon-distance
error by ~40-55 % in its first 3-5 s while the reference law alone cuts it by < 10 %
(test_formation_control.py, bench/formation_closed_loop.py), so requiring a 25 % cut can fail
only if the loop is broken.
"""
import subprocess
import sys

import pytest

from demo_runs import demo_run
from sdc_guidance.app.resources import config_file
from sdc_guidance.bag.reader import read_messages


@pytest.fixture(scope='module')
def formation_run(tmp_path_factory):
    # config/formation_demo.yaml: five agents, CUF, seed 1 (also test_scenario_run's run)
    done = demo_run(tmp_path_factory, '--scenario', config_file('formation_demo.yaml'),
                    '--duration', '3')
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return done.summary


def test_five_agent_processes_close_the_loop_in_lockstep(formation_run):
    s = formation_run
    assert s['lockstep_timeouts'] == 0
    assert s['steps_recorded'] == 31                      # t = 0 … 3 s at 0.1 s
    assert s['final_formation_error_m'] < 0.75 * s['initial_formation_error_m']
    assert s['min_pair_distance_m'] > 0.5


def test_bag_holds_every_agents_commands_stamped_like_its_odometry(formation_run):
    bag = formation_run['bag']
    for i in range(5):
        cmds = [m.header.stamp for _, _, m in read_messages(bag, [f'/agent{i}/cmd_vel'])]
        odom = [m.header.stamp for _, _, m in read_messages(bag, [f'/agent{i}/odom'])]
        assert len(cmds) == len(odom) == 31
        assert [(c.sec, c.nanosec) for c in cmds] == [(o.sec, o.nanosec) for o in odom]


def test_analyze_finds_the_team_and_agrees_with_the_run(formation_run, tmp_path):
    from sdc_guidance.app.bag_metrics import analyze_bag
    result = analyze_bag(formation_run['bag'], tmp_path, plots=False)
    formation = result['metrics']['formation']
    assert formation['agents'] == [f'agent{i}' for i in range(5)]
    for key in ('final_formation_error_m', 'initial_formation_error_m', 'min_pair_distance_m',
                'steps_recorded'):
        assert formation[key] == pytest.approx(formation_run[key])
    assert {'tracking', 'goal', 'self_trigger'} <= set(result['not_applicable'])


def test_bad_nominal_distances_stop_start_up_naming_the_parameter(ros_domain_env):
    result = subprocess.run(
        [sys.executable, '-m', 'sdc_guidance.nodes.formation_agent', '--ros-args',
         '-p', 'neighbours:=[agent1,agent2]', '-p', 'nominal_distances:=[5.0]'],
        env=ros_domain_env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'nominal_distances' in result.stderr
