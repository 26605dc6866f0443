"""The real iiwa 7: ``ros2 launch umanip_ros robot.launch.py data_root:=~/umanip``.

Starts, for teaching and running a policy on the arm:

- the lbr_fri_ros2_stack driver (``lbr_bringup``'s ``hardware.launch.py``, ``model:=iiwa7``) with
  the twist controller (``ctrl:=twist_controller``; its default, the joint trajectory
  controller, does not listen to ``/lbr/command/twist``) and its controller configuration
  (``ctrl_cfg_pkg`` / ``ctrl_cfg``, the driver's own by default), which holds the twist
  controller's ``inv_jac_ctrl.twist_in_tip_frame``;
- ``spacenav_node`` (package ``spacenav``) with its default scales;
- ``teleop_relay``, ``ee_pose``, ``curator`` and, once ``model_path`` names a policy, ``policy``
  (disabled: ``ros2 service call /policy/enable std_srvs/srv/SetBool '{data: true}'`` takes the
  arm from the relay), each with its ``config/<node>.yaml``.

``twist_in_tip_frame`` must equal the driver's setting: true for the current driver (its
default), false for an older one that reads twists in ``lbr_link_0``.  ``plane_z`` is the height
of the plane the relay and the policy hold (empty: the height where the flange is when the
relay starts); ``tool_offset`` the TCP in ``lbr_link_ee`` ("[x, y, z]" in m).  The README's
section "On the real arm" has the steps and the checklist.
"""

import os

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription, OpaqueFunction
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'umanip_ros'
ARGUMENTS = {
    'twist_in_tip_frame': ('true', "the driver's inv_jac_ctrl.twist_in_tip_frame"),
    'ctrl_cfg_pkg': ('lbr_ros2_control', "package of the driver's controller configuration"),
    'ctrl_cfg': ('config/lbr_controllers.yaml', 'the controller configuration in it'),
    'plane_z': ('', 'height (m) of the plane held; empty: where the flange is at the start'),
    'tool_offset': ('[0.0, 0.0, 0.0]', 'tool centre point in lbr_link_ee (m)'),
    'data_root': ('', 'recordings and curations go under it; empty: the working directory'),
    'session': ('', 'recording session name; empty: a timestamp name'),
    'model_path': ('', 'policy to run (a curation\'s policy/ folder); empty: no policy node'),
}


def config(name):
    return os.path.join(get_package_share_directory(PACKAGE), 'config', f'{name}.yaml')


def _nodes(context):
    """Our nodes, from the arguments' values (an empty plane_z or model_path is left out)."""
    arg = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    root = os.path.expanduser(arg['data_root'] or os.getcwd())
    sender = {'twist_in_tip_frame': yaml.safe_load(arg['twist_in_tip_frame'])}
    if arg['plane_z']:
        sender['plane_z'] = float(arg['plane_z'])
    nodes = [
        Node(package='spacenav', executable='spacenav_node', name='spacenav', output='screen'),
        Node(package=PACKAGE, executable='teleop_relay', name='teleop_relay', output='screen',
             parameters=[config('teleop_relay'), {
                 **sender, 'output_dir': os.path.join(root, 'demos'),
                 'session': arg['session']}]),
        Node(package=PACKAGE, executable='ee_pose', name='ee_pose', output='screen',
             parameters=[config('ee_pose'),
                         {'tool_offset': [float(v) for v in yaml.safe_load(arg['tool_offset'])]}]),
        Node(package=PACKAGE, executable='curator', name='curator', output='screen',
             parameters=[config('curator'), {'data_root': root}]),
    ]
    if arg['model_path']:
        nodes.append(Node(package=PACKAGE, executable='policy', name='policy', output='screen',
                          parameters=[config('policy'), {
                              **sender, 'model_path': os.path.expanduser(arg['model_path'])}]))
    return nodes


def generate_launch_description():
    arguments = [DeclareLaunchArgument(name, default_value=default, description=description)
                 for name, (default, description) in ARGUMENTS.items()]
    driver = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(os.path.join(
            get_package_share_directory('lbr_bringup'), 'launch', 'hardware.launch.py')),
        launch_arguments={'model': 'iiwa7', 'ctrl': 'twist_controller',
                          'ctrl_cfg_pkg': LaunchConfiguration('ctrl_cfg_pkg'),
                          'ctrl_cfg': LaunchConfiguration('ctrl_cfg')}.items())
    return LaunchDescription([*arguments, driver, OpaqueFunction(function=_nodes)])
