"""``ee_pose``: the end effector's pose on ``/lbr/state/pose``, from ``/lbr/joint_states``.

The FRI driver publishes joint states and TF but no end-effector pose topic, and tf2 is not
available here, so this node computes it: ``lbr_link_ee`` in ``lbr_link_0`` by
:func:`umanip_ros.core.robot.iiwa7.forward_kinematics`, as a PoseStamped carrying the joint state's
stamp.  It works the same behind the real driver and behind ``iiwa_sim``. A joint state that lacks
one of ``joint_names``, holds NaN / inf, or whose arrays disagree in length is logged (throttled to
one warning per ``warn_throttle_s``) and skipped.
"""

import sys

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

from umanip_ros.core import checks
from umanip_ros.core.data.schema import JOINT_STATE_TOPIC, POSE_FRAME, POSE_TOPIC
from umanip_ros.core.errors import DataError, UmanipError
from umanip_ros.core.robot import iiwa7
from umanip_ros.nodes import convert
from umanip_ros.nodes.run import declare_parameters, run_node

NODE_NAME = 'ee_pose'
PARAMETERS = {
    'joint_names': (list(iiwa7.JOINT_NAMES), 'joints A1..A7 in order, as the driver names them'),
    'warn_throttle_s': (5.0, 's between warnings about bad joint states'),
}


class EndEffectorPublisher(Node):
    """The ``ee_pose`` node; ``kwargs`` go to :class:`rclpy.node.Node` (context, overrides)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        p = declare_parameters(self, PARAMETERS)
        self._joint_names = list(p['joint_names'])
        if len(set(self._joint_names)) != iiwa7.N_JOINTS or \
                len(self._joint_names) != iiwa7.N_JOINTS:
            checks.fail('joint_names', f'{iiwa7.N_JOINTS} distinct names', self._joint_names)
        self._throttle_s = checks.positive(p['warn_throttle_s'], 'warn_throttle_s')
        self.skipped = 0
        self._pub = self.create_publisher(PoseStamped, POSE_TOPIC, qos_profile_sensor_data)
        self.create_subscription(JointState, JOINT_STATE_TOPIC, self._on_joint_state,
                                 qos_profile_sensor_data)

    def _on_joint_state(self, msg):
        try:
            q = self._positions(msg)
            position, quat = iiwa7.forward_kinematics(q)
        except (KeyError, UmanipError) as err:
            self.skipped += 1
            self.get_logger().warning(
                f'{JOINT_STATE_TOPIC}: skipping a bad joint state ({self.skipped} so far): '
                f'{err}', throttle_duration_sec=self._throttle_s)
            return
        self._pub.publish(convert.array_to_pose(np.concatenate([position, quat]),
                                                msg.header.stamp, POSE_FRAME))

    def _positions(self, msg):
        if len(msg.position) != len(msg.name):
            raise DataError(f'{len(msg.name)} names but {len(msg.position)} positions')
        q, _ = convert.joint_state_to_arrays(msg, self._joint_names)
        # forward_kinematics rejects NaN / inf with a DataError.
        return q


def main(args=None):
    return run_node(EndEffectorPublisher, NODE_NAME, args)


if __name__ == '__main__':
    sys.exit(main())
