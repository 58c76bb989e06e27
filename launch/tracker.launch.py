"""The sdc_guidance tracker alone, to plug into your own stack.

    ros2 launch sdc_guidance tracker.launch.py namespace:=car1 use_sim_time:=true \
        odom_topic:=/car1/localization/odom cmd_vel_topic:=/car1/cmd_vel \
        observation_topic:=/perception/target params_file:=/path/my_tracker.yaml

The tracker subscribes `odom` (nav_msgs/Odometry) and `target/observation`, and publishes
`cmd_vel`; the *_topic arguments remap those names (relative names resolve in `namespace`).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'sdc_guidance'


def generate_launch_description():
    default_params = os.path.join(
        get_package_share_directory(PACKAGE), 'config', 'tracker.yaml')

    return LaunchDescription([
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='ROS namespace of the tracker'),
        DeclareLaunchArgument(
            'params_file', default_value=default_params,
            description='ROS 2 parameter file of the tracker'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false',
            description='follow /clock (true/false)'),
        DeclareLaunchArgument(
            'odom_topic', default_value='odom',
            description='odometry input (nav_msgs/Odometry)'),
        DeclareLaunchArgument(
            'cmd_vel_topic', default_value='cmd_vel',
            description='velocity command output'),
        DeclareLaunchArgument(
            'observation_topic', default_value='target/observation',
            description='target observation input'),

        Node(
            package=PACKAGE,
            executable='tracker',
            namespace=LaunchConfiguration('namespace'),
            parameters=[
                LaunchConfiguration('params_file'),
                # a substitution value is parsed as YAML: 'false' -> bool False
                {'use_sim_time': LaunchConfiguration('use_sim_time')},
            ],
            remappings=[
                ('odom', LaunchConfiguration('odom_topic')),
                ('cmd_vel', LaunchConfiguration('cmd_vel_topic')),
                ('target/observation', LaunchConfiguration('observation_topic')),
            ],
            output='screen',
            emulate_tty=True,
        ),
    ])
