"""The QoS profiles a topic's publishers offer, in the form rosbag2 records them in a bag.

``ros2 bag record`` writes, for each topic, the profiles its publishers offered, so that
``ros2 bag play`` offers the same again; :func:`offered_qos` asks the graph the same way for the
relay's bags (``umanip_ros.core.data.schema.qos_profile`` is the form).  :data:`LATCHED` is the
profile of the latest-state topics (a late subscriber gets the last message).
"""

from rclpy.qos import DurabilityPolicy, QoSProfile

#: Transient local, depth 1: the latest state (``~/status``, ``~/progress``) for late subscribers.
LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
_INFINITE_NS = 2 ** 63 - 1


def _duration(duration):
    ns = min(int(duration.nanoseconds), _INFINITE_NS)
    return {'sec': ns // 10 ** 9, 'nsec': ns % 10 ** 9}


def qos_dict(qos):
    """An rclpy ``QoSProfile`` as a rosbag2 (metadata version 9) profile dict."""
    return {'history': qos.history.name.lower(), 'depth': int(qos.depth),
            'reliability': qos.reliability.name.lower(),
            'durability': qos.durability.name.lower(), 'deadline': _duration(qos.deadline),
            'lifespan': _duration(qos.lifespan), 'liveliness': qos.liveliness.name.lower(),
            'liveliness_lease_duration': _duration(qos.liveliness_lease_duration),
            'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions)}


def offered_qos(node, topics):
    """``{topic: [profile, ...]}`` of the publishers ``node`` sees now (topics without any are
    left out)."""
    offered = {}
    for topic in topics:
        profiles = [qos_dict(info.qos_profile)
                    for info in node.get_publishers_info_by_topic(topic)]
        if profiles:
            offered[topic] = profiles
    return offered
