"""Teleoperation with recording: ``ros2 launch umanip_ros teleop.launch.py``.

Starts the space mouse driver (``spacenav_node`` of the ``spacenav`` package, with its default
scales: full deflection is +-1.0) and ``teleop_relay`` with ``config/teleop_relay.yaml``:
``/spacenav/twist`` drives ``/lbr/command/twist`` (full deflection is the relay's largest speed,
0.1 m/s), the plane and the tool orientation held, in the frame the driver reads, and
demonstrations are recorded under ``<output_dir>/<session>/``.  The robot (the lbr_fri_ros2_stack
driver with the twist controller and ``ee_pose``, see ``robot.launch.py``, or ``iiwa_sim`` +
``ee_pose``) is started separately.  Arguments: ``output_dir``, ``session`` (empty: a timestamp
name), ``twist_in_tip_frame`` (must equal the driver's), ``spacenav`` (false: no space mouse
driver, e.g. with the scripted teacher), ``use_sim_time``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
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
        DeclareLaunchArgument('twist_in_tip_frame', default_value='true',
                              description="the driver's inv_jac_ctrl.twist_in_tip_frame"),
        DeclareLaunchArgument('spacenav', default_value='true',
                              description='start the space mouse driver (spacenav_node)'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='follow /clock (with iiwa_sim)'),
    ]
    spacenav = Node(package='spacenav', executable='spacenav_node', name='spacenav',
                    output='screen', condition=IfCondition(LaunchConfiguration('spacenav')))
    relay = Node(
        package='umanip_ros', executable='teleop_relay', name='teleop_relay', output='screen',
        parameters=[config, {
            'output_dir': ParameterValue(LaunchConfiguration('output_dir'), value_type=str),
            'session': ParameterValue(LaunchConfiguration('session'), value_type=str),
            'twist_in_tip_frame': ParameterValue(LaunchConfiguration('twist_in_tip_frame'),
                                                 value_type=bool),
            'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'), value_type=bool),
        }])
    return LaunchDescription([*arguments, spacenav, relay])
