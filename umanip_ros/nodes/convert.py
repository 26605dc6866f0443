"""Message <-> numpy conversion: the one place that knows the message layouts and types.

Vectors follow the bag schema's field order (``umanip_ros.core.data.schema``): a twist is
``(vx, vy, vz, wx, wy, wz)``, a pose ``(x, y, z, qx, qy, qz, qw)``.
"""

import importlib
import json

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, Joy

from umanip_ros.core.data.schema import BASE_FRAME, POSE_FRAME
from umanip_ros.core.errors import ConfigError


def message_class(msgtype):
    """The rclpy message class of a type name such as ``geometry_msgs/msg/Twist``."""
    package, _, name = msgtype.rpartition('/')
    try:
        return getattr(importlib.import_module(package.replace('/', '.')), name)
    except (ImportError, AttributeError, ValueError) as err:
        raise ConfigError(f'message type {msgtype} is not installed ({err})') from err


def twist_to_array(msg):
    return np.array([msg.linear.x, msg.linear.y, msg.linear.z,
                     msg.angular.x, msg.angular.y, msg.angular.z], dtype=np.float64)


def array_to_twist(v):
    v = np.asarray(v, dtype=np.float64)
    msg = Twist()
    msg.linear.x, msg.linear.y, msg.linear.z = float(v[0]), float(v[1]), float(v[2])
    msg.angular.x, msg.angular.y, msg.angular.z = float(v[3]), float(v[4]), float(v[5])
    return msg


def pose_to_array(msg):
    """A ``PoseStamped`` as (x, y, z, qx, qy, qz, qw)."""
    p, q = msg.pose.position, msg.pose.orientation
    return np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w], dtype=np.float64)


def array_to_pose(v, stamp, frame_id=POSE_FRAME):
    """(x, y, z, qx, qy, qz, qw) as a ``PoseStamped``; ``stamp`` is a Time message or ns."""
    v = np.asarray(v, dtype=np.float64)
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = _time(stamp)
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = float(v[0]), float(v[1]), float(v[2])
    q.x, q.y, q.z, q.w = float(v[3]), float(v[4]), float(v[5]), float(v[6])
    return msg


def joint_state_to_arrays(msg, names):
    """Positions and velocities (zeros if absent) of ``names``; KeyError names a missing joint."""
    index = {n: i for i, n in enumerate(msg.name)}
    try:
        rows = [index[n] for n in names]
    except KeyError as err:
        raise KeyError(f'joint {err.args[0]!r} missing from JointState (has {list(msg.name)})')
    q = np.asarray(msg.position, dtype=np.float64)[rows]
    v = np.asarray(msg.velocity, dtype=np.float64)
    dq = v[rows] if len(v) == len(msg.name) else np.zeros(len(rows))
    return q, dq


def arrays_to_joint_state(names, q, dq, stamp):
    msg = JointState()
    msg.header.stamp = _time(stamp)
    msg.name = list(names)
    msg.position = [float(x) for x in q]
    msg.velocity = [float(x) for x in dq]
    return msg


def _time(stamp):  # a Time message, or integer ns
    return stamp if isinstance(stamp, Time) else ns_to_time(stamp)


def ns_to_time(ns):
    ns = int(ns)
    return Time(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)


def time_to_ns(stamp):
    return int(stamp.sec) * 10 ** 9 + int(stamp.nanosec)


def ns_to_clock(ns):
    """A ``rosgraph_msgs/Clock`` at ``ns`` nanoseconds."""
    return Clock(clock=ns_to_time(ns))


def arrays_to_joy(axes, buttons, stamp):
    """A ``sensor_msgs/Joy`` as the spacenav driver sends it; ``stamp`` is a Time or ns."""
    msg = Joy()
    msg.header.stamp = _time(stamp)
    msg.axes = [float(a) for a in axes]
    msg.buttons = [int(b) for b in buttons]
    return msg


# The simulator's contact report: one DiagnosticStatus of this name, WARN while the arm touches.
CONTACT_STATUS_NAME = 'iiwa_sim: contact'


def contacts_to_diagnostics(contacts, stamp, frame_id=BASE_FRAME):
    """The arm's contacts (objects with link, body, position, depth) as a ``DiagnosticArray``.

    Its one status has level WARN while there is a contact; values ``in_contact``
    (``'true'``/``'false'``), ``bodies`` and ``links`` (comma-separated, sorted) and ``contacts``
    (a JSON list of ``{link, body, position, depth}``, positions in ``frame_id``, m).
    """
    msg = DiagnosticArray()
    msg.header.stamp = _time(stamp)
    msg.header.frame_id = frame_id
    items = [{'link': c.link, 'body': c.body,
              'position': [round(float(x), 6) for x in c.position],
              'depth': round(float(c.depth), 6)} for c in contacts]
    status = DiagnosticStatus(
        name=CONTACT_STATUS_NAME, hardware_id='iiwa_sim',
        level=DiagnosticStatus.WARN if items else DiagnosticStatus.OK,
        message=describe_contacts(items) if items else 'no contact')
    status.values = [KeyValue(key='in_contact', value='true' if items else 'false'),
                     KeyValue(key='bodies', value=','.join(sorted({c['body'] for c in items}))),
                     KeyValue(key='links', value=','.join(sorted({c['link'] for c in items}))),
                     KeyValue(key='contacts', value=json.dumps(items))]
    msg.status = [status]
    return msg


def diagnostics_to_contacts(msg):
    """A contact report's contacts as dicts (none: empty); KeyError if it is no contact report."""
    for status in msg.status:
        if status.name == CONTACT_STATUS_NAME:
            values = {kv.key: kv.value for kv in status.values}
            return json.loads(values.get('contacts', '[]'))
    raise KeyError(f'no {CONTACT_STATUS_NAME!r} status in DiagnosticArray')


def describe_contacts(contacts):
    """One line saying what touches what, for contacts as :func:`diagnostics_to_contacts` gives."""
    return '; '.join(f"{c['link']} touches {c['body']}" for c in contacts)
