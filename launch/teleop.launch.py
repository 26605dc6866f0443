"""Teleoperation with recording: ``ros2 launch umanip_ros teleop.launch.py``.

Starts ``teleop_relay`` with ``config/teleop_relay.yaml``: ``/spacenav/twist`` is relayed to
``/lbr/command/twist`` and demonstrations are recorded under ``<output_dir>/<session>/``.  The
space mouse driver (``ros2 run spacenav spacenav``) and the robot (the lbr_fri_ros2_stack driver
or ``iiwa_sim`` + ``ee_pose``) are started separately.  Arguments: ``output_dir``, ``session``
(empty: a timestamp name), ``use_sim_time``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    config = os.path.join(get_package_share_directory('umanip_ros'), 'config',
                          'teleop_relay.yaml')
    arguments = [
        DeclareLaunchArgument('output_dir', default_value='umanip_demos',
                              description='folder of the recording sessions'),
        DeclareLaunchArgument('session', default_value='',
                              description='session folder name; empty: a timestamp name'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='follow /clock (with iiwa_sim)'),
    ]
    relay = Node(
        package='umanip_ros', executable='teleop_relay', name='teleop_relay', output='screen',
        parameters=[config, {
            'output_dir': ParameterValue(LaunchConfiguration('output_dir'), value_type=str),
            'session': ParameterValue(LaunchConfiguration('session'), value_type=str),
            'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'), value_type=bool),
        }])
    return LaunchDescription([*arguments, relay])
