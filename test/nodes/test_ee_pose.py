"""``ee_pose`` over real DDS: the pose equals pybullet's, keeps the stamp, survives bad input."""

import threading

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState

from umanip_ros.core import paths
from umanip_ros.core.errors import ConfigError
from umanip_ros.core.robot import iiwa7
from umanip_ros.core.robot.world import IiwaWorld
from umanip_ros.nodes import convert
from umanip_ros.nodes.ee_pose import EndEffectorPublisher


class Poses:
    def __init__(self, node):
        self.by_stamp = {}
        self.frames = set()
        self._lock = threading.Lock()
        node.create_subscription(PoseStamped, '/lbr/state/pose', self._on_pose,
                                 qos_profile_sensor_data)

    def _on_pose(self, msg):
        with self._lock:
            self.by_stamp[convert.time_to_ns(msg.header.stamp)] = convert.pose_to_array(msg)
            self.frames.add(msg.header.frame_id)

    def __len__(self):
        with self._lock:
            return len(self.by_stamp)


@pytest.fixture
def pose_graph(ros_graph):
    graph = ros_graph()
    node = graph.add(EndEffectorPublisher(context=graph.context))
    probe = graph.probe('probe')
    pub = probe.create_publisher(JointState, '/lbr/joint_states', 10)
    poses = Poses(probe)
    graph.wait_for(lambda: probe.count_subscribers('/lbr/joint_states') > 0 and
                   probe.count_publishers('/lbr/state/pose') > 0, 10.0, 'ee_pose to match')
    return graph, node, pub, poses


def test_yaml_matches_declared_defaults(ros_graph, declared_defaults):
    graph = ros_graph()
    node = graph.add(EndEffectorPublisher(context=graph.context))
    text = (paths.config_dir() / 'ee_pose.yaml').read_text()
    assert yaml.safe_load(text) == {'ee_pose': {'ros__parameters': declared_defaults(node)}}


@pytest.mark.parametrize('name, value', [('joint_names', ['a', 'b']),
                                         ('tool_offset', [0.0, 0.1]),
                                         ('robot_name', 'my arm')])
def test_bad_configuration_raises(ros_graph, name, value):
    graph = ros_graph()
    with pytest.raises(ConfigError, match=name):
        EndEffectorPublisher(context=graph.context,
                             parameter_overrides=[Parameter(name, value=value)])


def test_pose_matches_pybullet_and_keeps_the_stamp(pose_graph):
    graph, node, pub, poses = pose_graph
    expected = {}
    with IiwaWorld(start_xy=(0.6, 0.05), plane_height=0.4) as sim:
        sim.set_twist([-0.08, 0.06, 0.0, 0.0, 0.0, 0.0])
        for k in range(40):
            sim.step(2)
            if k % 10 == 0:
                sim.set_twist([-0.08, 0.06 * (-1) ** (k // 10), 0.0, 0.0, 0.0, 0.0])
            stamp = 1_000_000_000 + 20_000_000 * k
            expected[stamp] = sim.ee_pose()
            # Joint order shuffled: ee_pose must go by the names.
            order = np.array([3, 0, 6, 1, 5, 2, 4])
            q, dq = sim.joint_positions(), sim.joint_velocities()
            pub.publish(convert.arrays_to_joint_state(np.array(iiwa7.JOINT_NAMES)[order],
                                                      q[order], dq[order], stamp))
            graph.wait_for(lambda: stamp in poses.by_stamp, 5.0, f'the pose stamped {stamp}')
    assert poses.frames == {'lbr_link_0'}
    worst_mm, worst_rad = 0.0, 0.0
    for stamp, (position, quat) in expected.items():
        got = poses.by_stamp[stamp]
        worst_mm = max(worst_mm, 1e3 * np.linalg.norm(got[:3] - position))
        relative = Rotation.from_quat(got[3:]).inv() * Rotation.from_quat(quat)
        worst_rad = max(worst_rad, relative.magnitude())
    print(f'ee_pose vs pybullet: worst {worst_mm:.4f} mm, {worst_rad:.2e} rad over '
          f'{len(expected)} poses')
    assert worst_mm < 1.0
    assert worst_rad < 1e-3


def test_bad_joint_states_are_skipped_and_the_node_stays_up(pose_graph):
    graph, node, pub, poses = pose_graph
    names = list(iiwa7.JOINT_NAMES)
    q = iiwa7.Q_REST
    bad = [
        convert.arrays_to_joint_state(names[:6], q[:6], q[:6] * 0, 1),            # missing A7
        convert.arrays_to_joint_state(names, [np.nan, *q[1:]], q * 0, 2),         # NaN
        convert.arrays_to_joint_state(names, q, q * 0, 3),                        # too short
    ]
    bad[2].position = bad[2].position[:6]
    for msg in bad:
        pub.publish(msg)
    graph.wait_for(lambda: node.skipped == 3, 5.0, 'three skipped joint states')
    pub.publish(convert.arrays_to_joint_state(names, q, q * 0, 4))
    graph.wait_for(lambda: 4 in poses.by_stamp, 5.0, 'a pose for the good joint state')
    assert set(poses.by_stamp) == {4}
    position, quat = iiwa7.forward_kinematics(q)
    assert np.allclose(poses.by_stamp[4][:3], position)


def test_robot_name_and_tool_offset_make_it_fit_another_set_up(ros_graph):
    # A driver launched with robot_name:=arm and a stylus 8 cm along the flange's z.
    graph = ros_graph()
    graph.add(EndEffectorPublisher(context=graph.context, parameter_overrides=[
        Parameter('robot_name', value='arm'), Parameter('tool_offset', value=[0.0, 0.0, 0.08])]))
    probe = graph.probe('probe')
    pub = probe.create_publisher(JointState, '/arm/joint_states', 10)
    got = []
    probe.create_subscription(PoseStamped, '/arm/state/pose', got.append,
                              qos_profile_sensor_data)
    graph.wait_for(lambda: probe.count_subscribers('/arm/joint_states') > 0 and
                   probe.count_publishers('/arm/state/pose') > 0, 10.0, 'ee_pose as arm')
    q = iiwa7.Q_REST
    names = [f'arm_A{i}' for i in range(1, 8)]

    def publish():
        pub.publish(convert.arrays_to_joint_state(names, q, q * 0, 7))
        return got
    graph.wait_for(publish, 5.0, 'a pose of the arm')
    assert got[0].header.frame_id == 'arm_link_0'
    flange, _ = iiwa7.forward_kinematics(q)
    position = convert.pose_to_array(got[0])[:3]
    # The tool points down here: the TCP lies 8 cm below the flange.
    np.testing.assert_allclose(position - flange, [0.0, 0.0, -0.08], atol=1e-3)
