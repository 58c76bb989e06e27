"""tracker or wind_guidance on an autopilot: MAVROS, or ArduPilot's DDS interface.

    ros2 launch sdc_guidance vehicle.launch.py vehicle:=mavros
    ros2 launch sdc_guidance vehicle.launch.py vehicle:=ardupilot_dds node:=wind_guidance \
        params_file:=/path/my_wind_guidance.yaml goal_topic:=/mission/goal

The node reads its own parameter file (``params_file``: the shipped config/<node>.yaml by
default), then the vehicle's profile (config/vehicles/<vehicle>.yaml: state input, frames,
command frame), and its state and command topics are remapped onto the stack's
(sdc_guidance.vehicle_interface.VEHICLES):

    mavros         odom:=/mavros/local_position/odom  cmd_vel:=/mavros/setpoint_velocity/cmd_vel
    ardupilot_dds  pose:=/ap/pose/filtered  twist:=/ap/twist/filtered  cmd_vel:=/ap/cmd_vel

Mode, arming and the stack's command timeout are the stack's: docs/robot.md.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

from sdc_guidance.vehicle_interface import VEHICLE_NODES, VEHICLES

PACKAGE = 'sdc_guidance'


def controller(profile, config_dir):
    """The node for one vehicle profile, started when ``vehicle`` names it."""
    vehicle = LaunchConfiguration('vehicle')
    return Node(
        package=PACKAGE,
        executable=LaunchConfiguration('node'),
        namespace=LaunchConfiguration('namespace'),
        parameters=[
            LaunchConfiguration('params_file'),
            os.path.join(config_dir, profile.parameters_file),
            # a substitution value is parsed as YAML: 'false' -> bool False
            {'use_sim_time': LaunchConfiguration('use_sim_time')},
        ],
        remappings=[
            *profile.remaps,
            ('target/observation', LaunchConfiguration('observation_topic')),
            ('goal', LaunchConfiguration('goal_topic')),
            ('wind', LaunchConfiguration('wind_topic')),
        ],
        output='screen',
        emulate_tty=True,
        condition=IfCondition(PythonExpression(["'", vehicle, f"' == '{profile.name}'"])),
    )


def generate_launch_description():
    config_dir = os.path.join(get_package_share_directory(PACKAGE), 'config')
    return LaunchDescription([
        DeclareLaunchArgument(
            'vehicle', default_value='mavros', choices=list(VEHICLES),
            description='the autopilot stack: ' + '; '.join(
                f'{p.name} = {p.description}' for p in VEHICLES.values())),
        DeclareLaunchArgument(
            'node', default_value='tracker', choices=list(VEHICLE_NODES),
            description='the commanding node to start'),
        DeclareLaunchArgument(
            'params_file', default_value=[config_dir + os.sep, LaunchConfiguration('node'),
                                          '.yaml'],
            description="the node's own parameter file (the vehicle profile is read after it)"),
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='ROS namespace of the node (the stack topics are absolute)'),
        DeclareLaunchArgument(
            'use_sim_time', default_value='false',
            description='follow /clock (true/false): true only in a simulation publishing it'),
        DeclareLaunchArgument(
            'observation_topic', default_value='target/observation',
            description='tracker: the target observation input'),
        DeclareLaunchArgument(
            'goal_topic', default_value='goal',
            description='wind_guidance: the goal input'),
        DeclareLaunchArgument(
            'wind_topic', default_value='wind',
            description='wind_guidance: the wind estimate input (W2 laws)'),
        *(controller(profile, config_dir) for profile in VEHICLES.values()),
    ])
