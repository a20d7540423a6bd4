# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Start the simulator and the controller on one params file, and optionally the recorder.

    ros2 launch hyperarm hyperarm.launch.py
    ros2 launch hyperarm hyperarm.launch.py params_file:=/path/to/preset.yaml lockstep:=true
    ros2 launch hyperarm hyperarm.launch.py record:=true bag:=runs/my_run
    ros2 launch hyperarm hyperarm.launch.py namespace:=arm2   # a second arm beside the first
    ros2 launch hyperarm hyperarm.launch.py rviz:=true        # and RViz2 on the backbone

Every topic name is relative: under ``namespace:=arm2`` the state is /arm2/hyperarm/state,
and the presets' ``/**/hyperarm_sim`` sections still match the namespaced nodes. RViz2 runs
in the same namespace, and its config (rviz/hyperarm.rviz) names the backbone relatively, so
it shows /arm2/hyperarm/backbone there.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description() -> LaunchDescription:
    """Describe the nodes and their arguments."""
    share = get_package_share_directory('hyperarm')
    params = LaunchConfiguration('params_file')
    lockstep = ParameterValue(LaunchConfiguration('lockstep'), value_type=bool)
    namespace = LaunchConfiguration('namespace')
    record = ParameterValue(LaunchConfiguration('record'), value_type=bool)
    return LaunchDescription([
        DeclareLaunchArgument(
            'params_file', default_value=os.path.join(share, 'params', 'gravity.yaml'),
            description='ROS params file with the /**, hyperarm_sim and hyperarm_controller '
                        'sections (default: the certified-stable preset with gravity on)'),
        DeclareLaunchArgument(
            'namespace', default_value='',
            description='namespace of the arm: every topic and service moves into it'),
        DeclareLaunchArgument(
            'lockstep', default_value='false',
            description='true: the simulator owns /clock and waits for every command'),
        DeclareLaunchArgument(
            'record', default_value='false',
            description='true: also start the recorder, writing a rosbag2 MCAP bag'),
        DeclareLaunchArgument(
            'bag', default_value='hyperarm_bag',
            description='bag directory for the recorder (it must not hold a bag yet)'),
        DeclareLaunchArgument(
            'rviz', default_value='false',
            description='true: also start RViz2 on the backbone marker (needs rviz2 installed)'),
        Node(package='hyperarm', executable='recorder_node', name='hyperarm_recorder',
             namespace=namespace,
             parameters=[params, {'output': LaunchConfiguration('bag')}], output='screen',
             condition=IfCondition(LaunchConfiguration('record'))),
        Node(package='hyperarm', executable='sim_node', name='hyperarm_sim',
             namespace=namespace,
             # The run starts at the controller's first answer (the simulator's default), and
             # with a recorder only once it follows every topic, so that the bag begins with
             # the first state.
             parameters=[params, {'lockstep': lockstep, 'wait_for_subscribers': 1,
                                  'wait_for_all_readers': record}], output='screen'),
        Node(package='hyperarm', executable='controller_node', name='hyperarm_controller',
             namespace=namespace,
             parameters=[params], output='screen'),
        # In the arm's namespace, so that the config's relative topic resolves to this arm's.
        Node(package='rviz2', executable='rviz2', namespace=namespace,
             arguments=['-d', os.path.join(share, 'rviz', 'hyperarm.rviz')], output='screen',
             condition=IfCondition(LaunchConfiguration('rviz'))),
    ])
