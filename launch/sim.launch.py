"""The simulated robot and operator: iiwa_sim + ee_pose + scripted_teacher.

``ros2 launch umanip_ros sim.launch.py`` runs the pybullet iiwa 7 in real time and as the real
FRI driver with its twist controller behaves (twists read in the flange frame, nothing held or
clamped); ``publish_clock:=true real_time_factor:=0.0`` runs the graph on sim time as fast as the
simulator can go.  The teacher's ``/spacenav/twist`` reaches the robot through the teleoperation
relay, which holds the plane and the tool orientation: ``ros2 launch umanip_ros
teleop.launch.py spacenav:=false`` (with ``use_sim_time:=true`` beside ``publish_clock:=true``).
Each node reads its defaults from ``config/<node>.yaml``; the arguments below override them.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'umanip_ros'


def config(name):
    return PathJoinSubstitution([FindPackageShare(PACKAGE), 'config', f'{name}.yaml'])


def generate_launch_description():
    scenario = LaunchConfiguration('scenario')
    publish_clock = ParameterValue(LaunchConfiguration('publish_clock'), value_type=bool)
    real_time_factor = ParameterValue(LaunchConfiguration('real_time_factor'), value_type=float)
    autostart = ParameterValue(LaunchConfiguration('autostart'), value_type=bool)
    demonstrations = ParameterValue(LaunchConfiguration('demonstrations'), value_type=int)
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='one_obstacle',
                              description='scenario name or path (config/scenarios)'),
        DeclareLaunchArgument('publish_clock', default_value='false',
                              description='iiwa_sim owns /clock; the others use_sim_time'),
        DeclareLaunchArgument('real_time_factor', default_value='1.0',
                              description='with publish_clock: sim / wall time, <= 0 max'),
        DeclareLaunchArgument('autostart', default_value='false',
                              description='the teacher runs its demonstrations at once'),
        DeclareLaunchArgument('demonstrations', default_value='0',
                              description='how many (0: the scenario\'s number)'),
        Node(package=PACKAGE, executable='iiwa_sim', name='iiwa_sim', output='screen',
             parameters=[config('iiwa_sim'),
                         {'scenario': scenario, 'publish_clock': publish_clock,
                          'real_time_factor': real_time_factor}]),
        # ee_pose stamps each pose with its joint state's stamp: it needs no clock.
        Node(package=PACKAGE, executable='ee_pose', name='ee_pose', output='screen',
             parameters=[config('ee_pose')]),
        Node(package=PACKAGE, executable='scripted_teacher', name='scripted_teacher',
             output='screen',
             parameters=[config('scripted_teacher'),
                         {'scenario': scenario, 'use_sim_time': publish_clock,
                          'autostart': autostart, 'demonstrations': demonstrations}]),
    ])
