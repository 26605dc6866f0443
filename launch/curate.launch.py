"""The curation service: ``ros2 launch umanip_ros curate.launch.py data_root:=~/demos``.

Starts ``curator`` with ``config/curator.yaml``.  Then
``ros2 service call /curator/resolve_conflicts std_srvs/srv/Trigger`` curates ``bag_path`` (a
bag or a recorded session, inside ``data_root``) into ``<output_dir>/<bag name>_<timestamp>/``;
``ros2 param set /curator bag_path <session>`` picks another input between calls.  Arguments:
``data_root`` (empty: the working directory), ``bag_path``, ``output_dir`` (empty:
``<data_root>/curated``).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    config = os.path.join(get_package_share_directory('umanip_ros'), 'config', 'curator.yaml')
    names = {
        'data_root': 'paths outside it are refused; empty: the working directory',
        'bag_path': 'bag or session folder to curate (relative: to data_root)',
        'output_dir': 'parent of the output folders; empty: <data_root>/curated',
    }
    arguments = [DeclareLaunchArgument(name, default_value='', description=description)
                 for name, description in names.items()]
    curator = Node(
        package='umanip_ros', executable='curator', name='curator', output='screen',
        parameters=[config, {name: ParameterValue(LaunchConfiguration(name), value_type=str)
                             for name in names}])
    return LaunchDescription([*arguments, curator])
