"""Serialized messages read without a message object: the relay's 1 kHz inputs and poses, the
poses of the policy node and of the demo's watcher, the joint states of ``ee_pose``.

The bytes are read directly (:mod:`umanip_ros.core.data.cdr`); what that does not take (another
encapsulation) goes through rclpy's deserializer and :mod:`umanip_ros.nodes.convert`.
"""

from geometry_msgs.msg import PoseStamped, Twist
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from umanip_ros.core.data import cdr
from umanip_ros.core.errors import DataError
from umanip_ros.nodes import convert


def twist_from_bytes(data):
    """The six numbers ``vx .. wz`` of a Twist's serialized bytes."""
    try:
        return cdr.twist_from_cdr(data)
    except DataError:
        return convert.twist_to_array(deserialize_message(data, Twist))


def pose_stamped_from_bytes(data):
    """``(pose7, frame_id, record)`` of a PoseStamped's serialized bytes; ``record()`` gives the
    bytes for a bag: ``data`` itself, or the message serialized again in plain CDR."""
    try:
        frame_id, pose7 = cdr.pose_stamped_from_cdr(data)
        return pose7, frame_id, lambda: data
    except DataError:
        msg = deserialize_message(data, PoseStamped)
        return convert.pose_to_array(msg), msg.header.frame_id, lambda: serialize_message(msg)


def stamp_ns_from_bytes(data):
    """The header stamp (ns) of a PoseStamped's serialized bytes."""
    try:
        return cdr.stamp_ns_from_cdr(data)
    except DataError:
        return convert.time_to_ns(deserialize_message(data, PoseStamped).header.stamp)


def joint_state_from_bytes(data):
    """``(stamp_ns, names, positions)`` of a JointState's serialized bytes."""
    try:
        return cdr.joint_state_from_cdr(data)
    except DataError:
        msg = deserialize_message(data, JointState)
        return convert.time_to_ns(msg.header.stamp), list(msg.name), list(msg.position)
