"""Self-triggered sampling demo (dissertation ch. 7): sampled plant + self_trigger (+ MCAP
recorder).

    ros2 launch sdc_guidance self_trigger_demo.launch.py                 # the wheeled cart
    ros2 launch sdc_guidance self_trigger_demo.launch.py system:=linear rule:=cd record:=false

The sampled plant owns simulated time (it publishes /clock, so it runs with use_sim_time
false) and serves a sample only when self_trigger asks for it; self_trigger and the recorder
follow its clock (use_sim_time true).  Topics (`state`, `control`, `sample_request`,
`self_trigger/next_update`) are relative, so they live in `namespace`.  control and the
schedule are transient-local on both sides, recorded or not.  The launch shuts down when the
plant exits (end of its `duration`), which also closes the bag.  For the linear system pass a
plant parameter file with a step of ~2e-5 s (see config/sampled_plant.yaml).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, Shutdown
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from sdc_guidance.contract import (LOCKSTEP_QOS, RECORDED_SELF_TRIGGER,
                                   RECORDED_SELF_TRIGGER_PLANT, SELF_TRIGGER_TOPICS)
from sdc_guidance.launch_environment import lockstep_environment_actions

PACKAGE = 'sdc_guidance'


def plant(condition, overrides):
    """The sampled plant; it owns sim time, and the launch ends when it does."""
    params = os.path.join(get_package_share_directory(PACKAGE), 'config', 'sampled_plant.yaml')
    return Node(
        package=PACKAGE,
        executable='sampled_plant',
        namespace=LaunchConfiguration('namespace'),
        parameters=[params, {'use_sim_time': False,
                             'system': ParameterValue(LaunchConfiguration('system'),
                                                      value_type=str),
                             # self_trigger publishes control transient-local: match it
                             'transient_local': True, **overrides}],
        output='screen',
        emulate_tty=True,
        on_exit=[Shutdown(reason='sampled_plant exited')],
        condition=condition,
    )


def generate_launch_description():
    config_dir = os.path.join(get_package_share_directory(PACKAGE), 'config')
    trigger_params = os.path.join(config_dir, 'self_trigger.yaml')

    namespace = LaunchConfiguration('namespace')
    record = LaunchConfiguration('record')

    return LaunchDescription([
        # Fast DDS settings for lockstep between processes, unless the user set them
        *lockstep_environment_actions(config_dir),
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='ROS namespace of the plant, self_trigger and recorder (and topics)'),
        DeclareLaunchArgument(
            'system', default_value='cart',
            description="the dissertation's §7.5 example: cart (eq. 7.52) or linear (Tabuada)"),
        DeclareLaunchArgument(
            'rule', default_value='ab',
            description='ab (Theorem 7.4.1), cd (Theorem 7.4.2) or periodic (§7.5.1)'),
        DeclareLaunchArgument(
            'record', default_value='true',
            description='also start the MCAP recorder (true/false)'),
        DeclareLaunchArgument(
            'bag', default_value='runs/latest_self_trigger/bag',
            description='output path of the recorder (relative to the working directory)'),

        # recording: the plant waits until the recorder is matched with every publisher, so
        # the bag starts at t = 0 (see sdc_guidance.contract)
        plant(IfCondition(record), RECORDED_SELF_TRIGGER_PLANT),
        plant(UnlessCondition(record), LOCKSTEP_QOS),
        Node(
            package=PACKAGE,
            executable='self_trigger',
            namespace=namespace,
            parameters=[
                trigger_params,
                {
                    'use_sim_time': True,
                    # transient-local control and schedule: a recorder matched late still
                    # gets every message (the plant subscribes transient-local to match)
                    **RECORDED_SELF_TRIGGER,
                    'system': ParameterValue(LaunchConfiguration('system'), value_type=str),
                    'rule': ParameterValue(LaunchConfiguration('rule'), value_type=str),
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
                'output': ParameterValue(LaunchConfiguration('bag'), value_type=str),
                'topics': SELF_TRIGGER_TOPICS,
            }],
            output='screen',
            emulate_tty=True,
            condition=IfCondition(record),
        ),
    ])
