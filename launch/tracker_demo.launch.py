"""Closed-loop tracking demo: stochastic simulator + MCA tracker (+ optional MCAP recorder).

    ros2 launch sdc_guidance tracker_demo.launch.py
    ros2 launch sdc_guidance tracker_demo.launch.py namespace:=car1 record:=false
    ros2 launch sdc_guidance tracker_demo.launch.py policy_table:=/path/table.npz bag:=runs/x/bag

The simulator owns simulated time (it publishes /clock, so it runs with use_sim_time false);
the tracker and the recorder follow it (use_sim_time true). All topics (`odom`, `cmd_vel`,
`target/observation`, `target/ground_truth`) are relative, so they live in `namespace`.
The launch shuts down when the simulator exits (end of `duration`), which also closes the bag.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, Shutdown
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from sdc_guidance.contract import (LOCKSTEP_QOS, RECORDED_RUN_SIMULATOR, RECORDED_RUN_TRACKER,
                                   TRACKING_TOPICS)
from sdc_guidance.launch_environment import lockstep_environment_actions

PACKAGE = 'sdc_guidance'


def simulator(condition, overrides):
    """The simulator node; it owns sim time, and the launch ends when it does."""
    params = os.path.join(get_package_share_directory(PACKAGE), 'config', 'simulator.yaml')
    return Node(
        package=PACKAGE,
        executable='simulator',
        namespace=LaunchConfiguration('namespace'),
        parameters=[params, {'use_sim_time': False, **overrides}],
        output='screen',
        emulate_tty=True,
        on_exit=[Shutdown(reason='simulator exited')],
        condition=condition,
    )


def generate_launch_description():
    config_dir = os.path.join(get_package_share_directory(PACKAGE), 'config')
    tracker_params = os.path.join(config_dir, 'tracker.yaml')

    namespace = LaunchConfiguration('namespace')
    policy_table = LaunchConfiguration('policy_table')
    record = LaunchConfiguration('record')
    bag = LaunchConfiguration('bag')

    return LaunchDescription([
        # Fast DDS settings for lockstep between processes, unless the user set them
        *lockstep_environment_actions(config_dir),
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='ROS namespace of the simulator, tracker and recorder (and their topics)'),
        DeclareLaunchArgument(
            'policy_table', default_value='',
            description="path to a .npz policy table; '' = the table shipped with the package"),
        DeclareLaunchArgument(
            'record', default_value='true',
            description='also start the MCAP recorder (true/false)'),
        DeclareLaunchArgument(
            'bag', default_value='runs/latest/bag',
            description='output path of the recorder (relative to the working directory)'),

        # recording: the simulator waits until the recorder is matched with every publisher,
        # so the bag starts at t = 0 (see sdc_guidance.contract)
        simulator(IfCondition(record), RECORDED_RUN_SIMULATOR),
        simulator(UnlessCondition(record), {**LOCKSTEP_QOS, 'observation_type': 'pose_array'}),
        Node(
            package=PACKAGE,
            executable='tracker',
            namespace=namespace,
            parameters=[
                tracker_params,
                {
                    'use_sim_time': True,
                    # transient-local cmd_vel: a recorder matched late still gets every
                    # command; pair_observations: each step answered with its own report
                    **RECORDED_RUN_TRACKER,
                    # value_type=str: keep '' (and paths YAML would retype) a string
                    'policy_table': ParameterValue(policy_table, value_type=str),
                },
            ],
            output='screen',
            emulate_tty=True,
        ),
        Node(
            package=PACKAGE,
            executable='recorder',
            namespace=namespace,
            parameters=[{
                'use_sim_time': True,
                'output': ParameterValue(bag, value_type=str),
                'topics': TRACKING_TOPICS,
            }],
            output='screen',
            emulate_tty=True,
            condition=IfCondition(record),
        ),
    ])
