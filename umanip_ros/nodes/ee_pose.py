"""``ee_pose``: the end effector's pose on ``/<robot_name>/state/pose``, from the joint states.

The FRI driver publishes joint states and TF but no end-effector pose topic, and tf2 is not
available here, so this node computes it: the tool centre point (``tool_offset`` in
``<robot_name>_link_ee``; by default the flange itself) in ``<robot_name>_link_0`` by
:func:`umanip_ros.core.robot.iiwa7.forward_kinematics`, as a PoseStamped carrying the joint
state's stamp.  ``robot_name`` is the driver's launch argument (``lbr``), the prefix of its
topics, frames and joints.  It works the same behind the real driver and behind ``iiwa_sim``.  A
joint state that lacks one of ``joint_names``, holds NaN / inf, or whose arrays disagree in
length is logged (throttled to one warning per ``warn_throttle_s``) and skipped.  The joint
states are taken by a thread of their own (:mod:`umanip_ros.nodes.input_thread`): an executor
round per message would cost more than the kinematics.
"""

import sys
from types import SimpleNamespace

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import JointState

from umanip_ros.core import checks
from umanip_ros.core.data.cdr import pose_stamped_to_cdr
from umanip_ros.core.data.schema import robot_names, ROBOT_NAME
from umanip_ros.core.errors import DataError, UmanipError
from umanip_ros.core.robot import iiwa7
from umanip_ros.nodes import convert, wire
from umanip_ros.nodes.input_thread import InputThread
from umanip_ros.nodes.run import declare_parameters, run_node
from umanip_ros.nodes.throttle import WarnThrottle

NODE_NAME = 'ee_pose'
PARAMETERS = {
    'robot_name': (ROBOT_NAME, "the driver's robot_name: topic prefix and frame / joint prefix"),
    'joint_names': (Parameter.Type.STRING_ARRAY, 'joints A1..A7 in order; unset: '
                                                 '<robot_name>_A1 .. <robot_name>_A7'),
    'tool_offset': ([0.0, 0.0, 0.0], 'tool centre point in <robot_name>_link_ee (m)'),
    'warn_throttle_s': (5.0, 's between warnings about bad joint states'),
}
# Reliable, as state streams are published (a best-effort subscriber takes them too).
POSE_QOS = QoSProfile(depth=10)


class EndEffectorPublisher(Node):
    """The ``ee_pose`` node; ``kwargs`` go to :class:`rclpy.node.Node` (context, overrides)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETERS)
        names = robot_names(p['robot_name'])
        self._joint_names = list(p['joint_names'] or names['joints'])
        if len(set(self._joint_names)) != iiwa7.N_JOINTS or \
                len(self._joint_names) != iiwa7.N_JOINTS:
            checks.fail('joint_names', f'{iiwa7.N_JOINTS} distinct names', self._joint_names)
        offset = np.asarray(p['tool_offset'], dtype=np.float64)
        if offset.shape != (3,) or not np.isfinite(offset).all():
            checks.fail('tool_offset', '3 finite numbers (x, y, z in m)', p['tool_offset'])
        self._tool_offset = offset if offset.any() else None
        self._throttled = WarnThrottle(
            self.get_logger(), checks.positive(p['warn_throttle_s'], 'warn_throttle_s'))
        self._frame, self._topic = names['base_frame'], names['joint_states']
        self.skipped = 0
        self._pub = self.create_publisher(PoseStamped, names['pose'], POSE_QOS)
        self._input = InputThread(self, name='ee_pose-input')
        self._input.subscribe(JointState, self._topic, self._on_joint_state,
                              qos_profile_sensor_data, raw=True)
        self._input.start()
        self.get_logger().info(f'{self._topic} -> {names["pose"]}: {names["ee_frame"]} + '
                               f'{offset.tolist()} m in {self._frame}')

    def _on_joint_state(self, data):
        # As bytes both ways: no message object in, none out (nodes/wire.py, core/data/cdr.py).
        try:
            stamp_ns, names, positions = wire.joint_state_from_bytes(data)
            q = self._positions(names, positions)
            position, quat = iiwa7.forward_kinematics(q, self._tool_offset)
        except (KeyError, UmanipError) as err:
            self.skipped += 1
            self._throttled(
                f'{self._topic}: skipping a bad joint state ({self.skipped} so far): {err}')
            return
        self._pub.publish(pose_stamped_to_cdr(stamp_ns, self._frame, [*position, *quat]))

    def _positions(self, names, positions):
        if len(positions) != len(names):
            raise DataError(f'{len(names)} names but {len(positions)} positions')
        q, _ = convert.joint_state_to_arrays(
            SimpleNamespace(name=names, position=positions, velocity=()), self._joint_names)
        # forward_kinematics rejects NaN / inf with a DataError.
        return q

    def destroy_node(self):
        self._input.stop()
        return super().destroy_node()


def main(args=None):
    return run_node(EndEffectorPublisher, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
