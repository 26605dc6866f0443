"""The serialized messages the nodes read as bytes (umanip_ros.nodes.wire), as rclpy writes."""

from geometry_msgs.msg import PoseStamped, Twist
from rclpy.serialization import serialize_message

from umanip_ros.nodes import convert, wire

POSE = (0.5, -0.25, 0.3, 0.0, 1.0, 0.0, 0.0)


def test_a_pose_and_its_stamp_come_out_of_rclpys_bytes():
    stamp_ns = 1_797_733_554_157_677_978
    data = serialize_message(convert.array_to_pose(POSE, stamp_ns, 'lbr_link_0'))
    pose7, frame_id, record = wire.pose_stamped_from_bytes(data)
    assert tuple(pose7) == POSE and frame_id == 'lbr_link_0' and record() == data
    assert wire.stamp_ns_from_bytes(data) == stamp_ns
    assert wire.stamp_ns_from_bytes(serialize_message(PoseStamped())) == 0


def test_a_twist_comes_out_of_rclpys_bytes():
    data = serialize_message(convert.array_to_twist([0.1, -0.2, 0.0, 0.0, 0.0, 0.3]))
    assert tuple(wire.twist_from_bytes(data)) == (0.1, -0.2, 0.0, 0.0, 0.0, 0.3)
    assert tuple(wire.twist_from_bytes(serialize_message(Twist()))) == (0.0,) * 6
