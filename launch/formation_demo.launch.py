"""Formation demo (dissertation ch. 6): team_simulator + five formation_agent nodes (+ recorder).

    ros2 launch sdc_guidance formation_demo.launch.py
    ros2 launch sdc_guidance formation_demo.launch.py mode:=ih record:=false

Agent i lives in namespace agent<i>, observes the four others and aims for the regular
pentagon of side 5 m (diagonal 5φ).  The simulator owns sim time; the launch ends with it.
It starts stepping only when every agent's latched formation_agent/ready is True and, when
recording, also the recorder's recorder/ready (matched with every publisher) and every odom has
the recorder among its subscribers -- as `sdc-guidance demo` does -- so the bag starts at t = 0.
Morph to a line at run time (Fig. 6.9), e.g. for agent0 (the seed also drops the reference
law: k_p = k_v = 0 on every agent):
    ros2 param set /agent0/formation_agent nominal_distances "[5.0, 10.0, 15.0, 20.0]"
    ros2 param set /agent0/formation_agent k_p 0.0
    ros2 param set /agent0/formation_agent k_v 0.0
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, Shutdown
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from sdc_guidance.contract import (LOCKSTEP_FORMATION_AGENT, LOCKSTEP_QOS,
                                   RECORDED_FORMATION_AGENT, formation_topics,
                                   recorded_formation_simulator)
from sdc_guidance.launch_environment import lockstep_environment_actions
from sdc_guidance.models.team import pentagon_distances

PACKAGE = 'sdc_guidance'
AGENTS = 5


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    D = pentagon_distances()
    names = [f'agent{i}' for i in range(AGENTS)]
    agents = []
    for i, name in enumerate(names):
        others = [j for j in range(AGENTS) if j != i]
        agents.append(Node(
            package=PACKAGE, executable='formation_agent', namespace=name,
            parameters=[os.path.join(config, 'formation_agent.yaml'),
                        {'mode': LaunchConfiguration('mode'), 'use_sim_time': True,
                         **LOCKSTEP_FORMATION_AGENT, **RECORDED_FORMATION_AGENT,
                         'neighbours': [names[j] for j in others],
                         'nominal_distances': [float(D[i, j]) for j in others]}],
            output='screen'))
    record = LaunchConfiguration('record')
    recorder = Node(package=PACKAGE, executable='recorder',
                    parameters=[{'output': LaunchConfiguration('bag'),
                                 'topics': formation_topics(names, predicted_path=True),
                                 'use_sim_time': True}],
                    condition=IfCondition(record), output='screen')

    def simulator(condition, overrides):
        """The team simulator; it owns sim time, and the launch ends when it does."""
        return Node(
            package=PACKAGE, executable='team_simulator',
            parameters=[os.path.join(config, 'formation_team_simulator.yaml'),
                        {'use_sim_time': False, 'agents': AGENTS,
                         'seed': LaunchConfiguration('seed'), **overrides}],
            on_exit=[Shutdown(reason='team_simulator exited')], output='screen',
            condition=condition)

    return LaunchDescription([
        # Fast DDS settings for lockstep between processes, unless the user set them
        *lockstep_environment_actions(config),
        DeclareLaunchArgument('mode', default_value='cuf', description='reference, cuf or ih'),
        DeclareLaunchArgument('record', default_value='true'),
        DeclareLaunchArgument('bag', default_value='runs/formation/bag'),
        DeclareLaunchArgument('seed', default_value='1'),
        recorder, *agents,
        # one simulator per value of `record`: the recorded one also waits for the recorder
        simulator(IfCondition(record), recorded_formation_simulator(AGENTS)),
        simulator(UnlessCondition(record), LOCKSTEP_QOS)])
